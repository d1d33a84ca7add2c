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

    def residual(x):
        a_O, dw = x[:3], x[3:]
        force = -np.asarray(F_body, dtype=float)
        moment = np.zeros(3)

        def add(part, R, o, a_o, Om, dOm):
            nonlocal force, moment
            c = o + R @ np.asarray(part.com, dtype=float)
            a_c = a_o + np.cross(dOm, c - o) + np.cross(Om, np.cross(Om, c - o))
            I = R @ part.inertia @ R.T
            f = part.mass * (a_c - g_B)
            force = force + f
            moment = moment + np.cross(c, f) + I @ dOm + np.cross(Om, I @ Om)

        body_R = np.eye(3)
        add(body, body_R, np.zeros(3), a_O, w, dw)
        for i, arm in enumerate(arms):
            R_A, R_P, j_a, j_b, c_r, ua, ub = _frames(arm, alpha[i], beta[i])
            a_ja = a_O + np.cross(dw, j_a) + np.cross(w, np.cross(w, j_a))
            Om_A = w + alpha_dot[i] * ua
            dOm_A = dw + alpha_ddot[i] * ua + np.cross(w, alpha_dot[i] * ua)
            add(arm.alpha_link, R_A, j_a, a_ja, Om_A, dOm_A)
            a_jb = a_ja + np.cross(dOm_A, j_b - j_a) + np.cross(Om_A, np.cross(Om_A, j_b - j_a))
            Om_P = Om_A + beta_dot[i] * ub
            dOm_P = dOm_A + beta_ddot[i] * ub + np.cross(Om_A, beta_dot[i] * ub)
            add(arm.beta_link, R_P, j_b, a_jb, Om_P, dOm_P)
            a_cr = a_jb + np.cross(dOm_P, c_r - j_b) + np.cross(Om_P, np.cross(Om_P, c_r - j_b))
            d = R_P @ EX
            us = -arm.spin * d
            Om_R = Om_P + omega[i] * us
            dOm_R = dOm_P + omega_dot[i] * us + np.cross(Om_P, omega[i] * us)
            add(arm.rotor, R_P, c_r, a_cr, Om_R, dOm_R)
            # the air on the rotor: thrust along x_P at its centre, drag torque against its spin
            ww = omega[i] * abs(omega[i])
            thrust = arm.k * ww * d
            force = force - thrust
            moment = moment - np.cross(c_r, thrust) + arm.b * ww * us
        return np.concatenate([force, moment])

    r0 = residual(np.zeros(6))
    A = np.column_stack([residual(e) - r0 for e in np.eye(6)])
    x = np.linalg.solve(A, -r0)
    return x[:3], x[3:]

