"""An independent multibody model of a vehicle with tilting rotors, for the tests.

The tree of rigid parts, per arm: body - alpha link (turns about x of the arm frame B'i) -
beta link (turns about y of the alpha link's frame) - rotor (spins about the beta link's x).
Newton-Euler of every part, written from the joints alone: each link's angular velocity and
acceleration and each point's acceleration by the recursion over the joints, then the body's
linear and angular acceleration solved from the whole system's momentum balance about the
body frame's origin.  Nothing of ``tiltcopter.model`` is used: the joint transforms are
Rodrigues rotations about the joint axes, the rotor wrench is the thrust on the rotor and the
air's torque on it.

Vectors are body-axis components; derivatives are taken in the inertial frame.  Each part is
``Part(mass, com, inertia)`` with ``com`` (m) in its link's frame from the link's joint point
and ``inertia`` (kg m^2) about its centre of mass in the link's frame; a rotor's inertia must be
symmetric about its spin axis x (its spin angle does not then matter).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

EX, EY, EZ = np.eye(3)


def cross(a, b) -> np.ndarray:
    """``a x b`` of two 3-vectors (``np.cross`` costs ten times more on one pair)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def rotation(axis, angle) -> np.ndarray:
    """Rodrigues: the rotation by ``angle`` (rad) about the unit ``axis``."""
    u = np.asarray(axis, dtype=float)
    u = u / np.linalg.norm(u)
    K = np.array([[0.0, -u[2], u[1]], [u[2], 0.0, -u[0]], [-u[1], u[0], 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * (K @ K)


@dataclass(frozen=True)
class Part:
    mass: float = 0.0
    com: tuple = (0.0, 0.0, 0.0)
    inertia: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))


@dataclass(frozen=True)
class ArmTree:
    """One arm's joints and parts; ``R_BA`` (3, 3) and ``offset`` (3,) place the arm joint."""

    R_BA: np.ndarray
    offset: np.ndarray
    L: np.ndarray
    l: np.ndarray  # noqa: E741 - the paper's name
    spin: int
    k: float
    b: float
    alpha_link: Part
    beta_link: Part
    rotor: Part


def _frames(arm: ArmTree, alpha, beta):
    """Rotations and joint points of the arm's links in B, and the joint axes."""
    R_A = arm.R_BA @ rotation(EX, alpha - np.pi / 2)     # alpha link
    R_P = R_A @ rotation(EY, beta - np.pi)                 # beta link and rotor
    j_a = np.asarray(arm.offset, dtype=float)
    j_b = j_a + R_A @ np.asarray(arm.L, dtype=float)
    c_r = j_b + R_P @ np.asarray(arm.l, dtype=float)
    axis_a = arm.R_BA @ EX
    axis_b = R_A @ EY
    return R_A, R_P, j_a, j_b, c_r, axis_a, axis_b


def mass_properties(body: Part, arms, alpha, beta):
    """``(total mass, centre of mass (3,), inertia about it (3, 3))`` in B at the given angles."""
    parts = []
    for i, arm in enumerate(arms):
        R_A, R_P, j_a, j_b, c_r, _, _ = _frames(arm, alpha[i], beta[i])
        for part, R, o in ((arm.alpha_link, R_A, j_a), (arm.beta_link, R_P, j_b), (arm.rotor, R_P, c_r)):
            parts.append((part.mass, o + R @ np.asarray(part.com, dtype=float), R @ part.inertia @ R.T))
    parts.append((body.mass, np.asarray(body.com, dtype=float), np.asarray(body.inertia, dtype=float)))
    m = sum(p[0] for p in parts)
    c = sum(p[0] * p[1] for p in parts) / m
    J = sum(p[2] + p[0] * ((p[1] - c) @ (p[1] - c) * np.eye(3) - np.outer(p[1] - c, p[1] - c)) for p in parts)
    return m, c, J


def body_acceleration(body: Part, arms, R_WB, omega_B, gravity, alpha, beta, alpha_dot, beta_dot,
                      alpha_ddot, beta_ddot, omega, omega_dot, F_body=(0.0, 0.0, 0.0)):
    """The body frame origin's inertial acceleration and the body's angular acceleration, body
    axes, ``(a_O (3,), domega_B (3,))``, with the joints' motions and the rotors' speeds
    ``omega`` (signed: positive gives thrust along x_P; rotor i spins about ``-spin_i x_P``) and
    accelerations prescribed (the servos and motors give whatever torque that takes).
    ``F_body``: a further force on the body at its origin, N, body axes."""
    g_B = np.asarray(R_WB, dtype=float).T @ np.array([0.0, 0.0, -gravity])
    w = np.asarray(omega_B, dtype=float)

    parts = []      # (mass, centre, inertia in B) of every part, for the residual's linear part

    def residual(x):
        a_O, dw = x[:3], x[3:]
        force = -np.asarray(F_body, dtype=float)
        moment = np.zeros(3)

        def add(part, R, o, a_o, Om, dOm):
            nonlocal force, moment
            c = o + R @ np.asarray(part.com, dtype=float)
            a_c = a_o + cross(dOm, c - o) + cross(Om, cross(Om, c - o))
            I = R @ part.inertia @ R.T
            f = part.mass * (a_c - g_B)
            force = force + f
            moment = moment + cross(c, f) + I @ dOm + cross(Om, I @ Om)
            parts.append((part.mass, c, I))

        body_R = np.eye(3)
        add(body, body_R, np.zeros(3), a_O, w, dw)
        for i, arm in enumerate(arms):
            R_A, R_P, j_a, j_b, c_r, ua, ub = _frames(arm, alpha[i], beta[i])
            a_ja = a_O + cross(dw, j_a) + cross(w, cross(w, j_a))
            Om_A = w + alpha_dot[i] * ua
            dOm_A = dw + alpha_ddot[i] * ua + cross(w, alpha_dot[i] * ua)
            add(arm.alpha_link, R_A, j_a, a_ja, Om_A, dOm_A)
            a_jb = a_ja + cross(dOm_A, j_b - j_a) + cross(Om_A, cross(Om_A, j_b - j_a))
            Om_P = Om_A + beta_dot[i] * ub
            dOm_P = dOm_A + beta_ddot[i] * ub + cross(Om_A, beta_dot[i] * ub)
            add(arm.beta_link, R_P, j_b, a_jb, Om_P, dOm_P)
            a_cr = a_jb + cross(dOm_P, c_r - j_b) + cross(Om_P, cross(Om_P, c_r - j_b))
            d = R_P @ EX
            us = -arm.spin * d
            Om_R = Om_P + omega[i] * us
            dOm_R = dOm_P + omega_dot[i] * us + cross(Om_P, omega[i] * us)
            add(arm.rotor, R_P, c_r, a_cr, Om_R, dOm_R)
            # the air on the rotor: thrust along x_P at its centre, drag torque against its spin
            ww = omega[i] * abs(omega[i])
            thrust = arm.k * ww * d
            force = force - thrust
            moment = moment - cross(c_r, thrust) + arm.b * ww * us
        return np.concatenate([force, moment])

    r0 = residual(np.zeros(6))
    # the residual is affine in (a_O, domega): each part adds m a_O + m domega x c to the force and
    # c x (m a_O + m domega x c) + I domega to the moment
    A = np.zeros((6, 6))
    for m, c, I in parts:
        cx = np.array([[0.0, -c[2], c[1]], [c[2], 0.0, -c[0]], [-c[1], c[0], 0.0]])
        A[:3, :3] += m * np.eye(3)
        A[:3, 3:] -= m * cx
        A[3:, :3] += m * cx
        A[3:, 3:] += I + m * (c @ c * np.eye(3) - np.outer(c, c))
    x = np.linalg.solve(A, -r0)
    return x[:3], x[3:]


# ---- the double-tilt preset's moving parts, per arm (the values its servo inertias come from) ----
def preset_parts(vehicle):
    """``(body part, arm trees, model vehicle)``: per arm the beta servo (HS-311, 43 g, a
    40 x 20 x 36.5 mm box) on the alpha link at the motor joint, and the motor (54 g, a cylinder
    r = 16 mm, 26 mm long, assumed) with the propeller (9 g, a rod across d = 0.2 m) at the
    propeller centre, spinning with ``I_s`` (the preset's counts the whole motor as its rotor);
    the body's own part is what is left of the preset's mass and inertia at rest.  The model
    vehicle is the preset with the servos' inertias of these parts at rest, so that the two
    differ only in how the mass distribution moves with the angles."""
    A = vehicle.arrays
    N = vehicle.n_arms
    m_servo, box = 0.043, np.array([0.040, 0.020, 0.0365])
    I_box = m_servo / 12 * np.diag([box[1] ** 2 + box[2] ** 2, box[0] ** 2 + box[2] ** 2, box[0] ** 2 + box[1] ** 2])
    m_rot = 0.054 + 0.009
    I_s = float(A.spin_inertia[0])
    I_t = 0.009 * 0.2 ** 2 / 24 + 0.054 * (3 * 0.016 ** 2 + 0.026 ** 2) / 12   # prop averaged over its spin, motor
    trees = [ArmTree(A.R_BA[i], A.offset[i], A.L[i], A.l[i], int(A.spin[i]), float(A.k[i]), float(A.b[i]),
                     alpha_link=Part(m_servo, tuple(A.L[i]), I_box),
                     beta_link=Part(0.0, (0.0, 0.0, 0.0), np.zeros((3, 3))),
                     rotor=Part(m_rot, (0.0, 0.0, 0.0), np.diag([I_s, I_t, I_t]))) for i in range(N)]
    rest_a, rest_b = A.alpha_fixed, A.beta_fixed
    m_arms, c_arms, J_arms = mass_properties(Part(0.0, (0, 0, 0), np.zeros((3, 3))), trees, rest_a, rest_b)
    c_arms = np.where(np.abs(c_arms) < 1e-15, 0.0, c_arms)
    m_body = A.mass - m_arms
    # the body's part about its own centre, which puts the vehicle's at B's origin
    c_body = -m_arms * c_arms / m_body
    shift = lambda m, c: m * (c @ c * np.eye(3) - np.outer(c, c))  # noqa: E731
    J_body = A.J - (J_arms + shift(m_arms, c_arms)) - shift(m_body, c_body)
    body = Part(m_body, tuple(c_body), J_body)
    m, c, J = mass_properties(body, trees, rest_a, rest_b)
    assert abs(m - A.mass) < 1e-12 and np.allclose(c, 0, atol=1e-12) and np.allclose(J, A.J, atol=1e-12)
    I_alpha = I_box[0, 0] + m_rot * A.l[0] @ A.l[0] + I_t     # about the arm, the rotor's axis across it at rest
    I_beta = m_rot * A.l[0] @ A.l[0] + I_t
    model = vehicle.replace(arms__alpha__servo__inertia=float(I_alpha), arms__beta__servo__inertia=float(I_beta))
    return body, trees, model
