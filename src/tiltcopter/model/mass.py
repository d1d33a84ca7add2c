"""Configuration-dependent mass distribution: the body with the parts its joints move.

The vehicle is a tree of rigid parts: the body (B, the central part) and per arm the alpha
link (``Joint.part`` of ``alpha``: what the alpha joint turns and the beta joint does not) and
the beta link (``beta``'s: motor, propeller and whatever else the beta joint turns, the spinning
part included as a rigid body).  ``Body.mass`` and ``Body.inertia`` are the whole vehicle's
with the joints at rest, its centre of mass at B's origin O there; the body's own part is what
is left (``body_part``).  At other angles the centre of mass ``c = S / M`` (``S = sum m_k c_k``)
and the inertia about O ``J_O = sum I_k + m_k (|c_k|^2 E - c_k c_k^T)`` move with the joints.

Equations of motion (body axes, derivatives in the world), for every part ``k`` with centre
``c_k``, its velocity ``c'_k`` and acceleration ``c''_k`` relative to B, its angular velocity
``rho_k`` relative to B and ``psi_k = d rho_k/dt|_B + omega x rho_k``, all of the joints'
prescribed motion (servo angles, rates, accelerations):

    Q_F = omega x (omega x S) + sum m_k (2 omega x c'_k + c''_k)
    Q_M = sum m_k c_k x (2 omega x c'_k + c''_k)
          + sum [I_k psi_k + omega x I_k rho_k + rho_k x I_k omega + rho_k x I_k rho_k]
    J_c domega = M_O - omega x J_O omega - Q_M - S x (F - Q_F) / M
    a_O = g_B + (F - Q_F - domega x S) / M

with ``J_c = J_O - (|S|^2 E - S S^T) / M`` the inertia about the centre of mass, ``F`` and
``M_O`` the rotors' and the air's force and moment about O (the rotors' spin terms, reaction and
gyroscopic, in ``M_O``: ``kinematics.rotor_moments``) and ``a_O`` the inertial acceleration of
O.  These are the whole system's momentum balance, exact for the tree; ``J_O``'s rate of change
is in ``Q_M``'s ``2 omega x c'`` and ``I psi`` terms.  The parts' inertial terms are the
servos' whole reaction: with this model ``plant.servo.servo_reaction_torque`` is not added.
Without parts (``S = 0``, ``J_O = J``) the equations are ``rigid_body.state_derivative``'s.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from .rotations import R_X, R_Y, quat_to_rot

__all__ = ["part_arrays", "parts_at_rest", "body_part", "check_parts", "link_frames", "parts_motion",
           "mass_properties", "moving_terms", "moving_acceleration", "moving_wrench", "moving_state_derivative"]


def part_arrays(vehicle) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(mass (N, 2), position (N, 2, 3), principal inertia (N, 2, 3))`` of the alpha and beta
    joints' parts (zeros where a joint has none)."""
    m, c, inertia = [], [], []
    for a in vehicle.arms:
        parts = [a.alpha.part, a.beta.part]
        m.append([0.0 if p is None else p.mass for p in parts])
        c.append([(0.0, 0.0, 0.0) if p is None else p.position for p in parts])
        inertia.append([(0.0, 0.0, 0.0) if p is None else p.inertia for p in parts])
    return np.array(m, dtype=float), np.array(c, dtype=float), np.array(inertia, dtype=float)


def link_frames(vehicle, alpha, beta):
    """``(R_A, R_P, j_a, j_b, r_P)``: the alpha link's and the propeller's rotations in B
    ``(..., N, 3, 3)``, the alpha joint, the beta joint and the propeller centre ``(..., N, 3)``."""
    return _frames(vehicle.arrays, alpha, beta)


def _frames(A, alpha, beta):
    a = np.where(A.alpha_tilt, np.asarray(alpha, dtype=float), A.alpha_fixed)
    b = np.where(A.beta_tilt, np.asarray(beta, dtype=float), A.beta_fixed)
    R_A = A.R_BA @ R_X(a - np.pi / 2)
    R_P = R_A @ R_Y(b - np.pi)
    j_a = np.broadcast_to(A.offset, R_A.shape[:-1])
    j_b = j_a + np.einsum("...ij,...j->...i", R_A, A.L)
    r_P = j_b + np.einsum("...ij,...j->...i", R_P, A.l)
    return R_A, R_P, j_a, j_b, r_P


def _parts_at(A, alpha, beta):
    """Per part (axis -2: alpha's, beta's): centre ``(..., N, 2, 3)`` and inertia in B ``(..., N, 2, 3, 3)``."""
    R_A, R_P, j_a, j_b, r_P = _frames(A, alpha, beta)
    R = np.stack([R_A, R_P], axis=-3)
    origin = np.stack([j_a, r_P], axis=-2)
    c = origin + np.einsum("...ij,...j->...i", R, A.part_position)
    inertia = np.einsum("...ij,...j,...kj->...ik", R, A.part_inertia, R)
    return c, inertia


def _shift(m, c):
    """``m (|c|^2 E - c c^T)`` for ``m (...)`` and ``c (..., 3)``: ``(..., 3, 3)``."""
    cc = np.einsum("...i,...j->...ij", c, c)
    return np.asarray(m)[..., None, None] * (np.einsum("...i,...i->...", c, c)[..., None, None] * np.eye(3) - cc)


def parts_at_rest(A) -> tuple[np.ndarray, np.ndarray]:
    """``(S (3,), J_O (3, 3))``: the moving parts' first moment and inertia about O with the
    joints at rest, of a ``VehicleArrays``."""
    c, inertia = _parts_at(A, A.alpha_fixed, A.beta_fixed)
    m = A.part_mass
    return np.einsum("nk,nki->i", m, c), (inertia + _shift(m, c)).sum(axis=(0, 1))


def body_part(A) -> tuple[float, np.ndarray, np.ndarray]:
    """``(mass, S_0 (3,), J_0 (3, 3))`` of the body's own part, of a ``VehicleArrays`` (its
    ``body_part``): the vehicle's mass, first moment (0 at rest) and inertia about O less those
    of the moving parts with the joints at rest (``A.parts_rest``, ``parts_at_rest``)."""
    S, J = A.parts_rest
    return float(A.mass - A.part_mass.sum()), -S, A.J - J


def check_parts(vehicle) -> None:
    """Refuse (``InputError``, one line) a vehicle whose moving parts the body's mass and inertia
    cannot hold: the body's own part must keep a positive mass and a positive definite inertia.
    (Only the moving mass distribution uses the parts: a vehicle that extends a preset with more
    arms may outweigh its body with them and still fly the constant one.)"""
    A = vehicle.arrays
    m0, S0, J0 = A.body_part
    if m0 <= 0:
        raise InputError(f"vehicle {vehicle.name!r}: its joints' moving parts weigh {A.part_mass.sum():.6g} kg, not "
                         f"less than body.mass {A.mass:.6g} kg (the whole vehicle's): give body.mass with the parts in "
                         f"it, or lighter parts, for moving_mass")
    c0 = S0 / m0
    eig = np.linalg.eigvalsh(J0 - m0 * (c0 @ c0 * np.eye(3) - np.outer(c0, c0)))
    if eig.min() <= 0:
        raise InputError(f"vehicle {vehicle.name!r}: body.inertia less its moving parts' at rest leaves the body "
                         f"an inertia with eigenvalues {np.round(eig, 9).tolist()} kg m^2, not positive: give "
                         f"body.inertia of the whole vehicle, parts included, for moving_mass")


def parts_motion(vehicle, alpha, beta, alpha_dot, beta_dot, alpha_ddot, beta_ddot):
    """The parts' motion relative to B: ``c, dc, ddc (..., N, 2, 3)`` (centre, velocity,
    acceleration), ``rho, drho (..., N, 2, 3)`` (angular velocity and its rate in B) and the
    inertia in B ``(..., N, 2, 3, 3)``.  Absent joints do not move."""
    A = vehicle.arrays
    R_A, _, j_a, j_b, _ = _frames(A, alpha, beta)
    c, inertia = _parts_at(A, alpha, beta)
    ad = np.where(A.alpha_tilt, np.asarray(alpha_dot, dtype=float), 0.0)[..., None]
    bd = np.where(A.beta_tilt, np.asarray(beta_dot, dtype=float), 0.0)[..., None]
    add = np.where(A.alpha_tilt, np.asarray(alpha_ddot, dtype=float), 0.0)[..., None]
    bdd = np.where(A.beta_tilt, np.asarray(beta_ddot, dtype=float), 0.0)[..., None]
    ua, ub = A.R_BA[:, :, 0], R_A[..., :, 1]          # the joints' axes in B
    rho_a, drho_a = ad * ua, add * ua
    rho_b = rho_a + bd * ub
    drho_b = drho_a + bdd * ub + ad * bd * np.cross(ua, ub)
    d_a, e, d_b = c[..., 0, :] - j_a, j_b - j_a, c[..., 1, :] - j_b
    dc_a = np.cross(rho_a, d_a)
    ddc_a = np.cross(drho_a, d_a) + np.cross(rho_a, dc_a)
    de = np.cross(rho_a, e)
    dd_b = np.cross(rho_b, d_b)
    dc_b = de + dd_b
    ddc_b = np.cross(drho_a, e) + np.cross(rho_a, de) + np.cross(drho_b, d_b) + np.cross(rho_b, dd_b)
    st = lambda x, y: np.stack([x, y], axis=-2)  # noqa: E731
    return c, st(dc_a, dc_b), st(ddc_a, ddc_b), st(rho_a, rho_b), st(drho_a, drho_b), inertia


def mass_properties(vehicle, alpha, beta) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(c (..., 3), J_c (..., 3, 3), J_O (..., 3, 3))``: the centre of mass in B, the inertia
    about it and about O at the given joint angles."""
    A = vehicle.arrays
    m0, S0, J0 = A.body_part
    c, inertia = _parts_at(A, alpha, beta)
    S = S0 + np.einsum("nk,...nki->...i", A.part_mass, c)
    J_O = J0 + (inertia + _shift(A.part_mass, c)).sum(axis=(-4, -3))
    return S / A.mass, J_O - _shift(1.0 / A.mass, S), J_O


def moving_terms(vehicle, omega_B, alpha, beta, alpha_dot, beta_dot, alpha_ddot, beta_ddot):
    """``(S (3,), J_O (3, 3), Q_F (3,), Q_M (3,))`` of the module's equations for one state: body
    rate ``omega_B`` (rad/s), joint angles, rates and accelerations ``(N,)``."""
    A = vehicle.arrays
    m0, S0, J0 = A.body_part
    w = np.asarray(omega_B, dtype=float)
    c, dc, ddc, rho, drho, inertia = parts_motion(vehicle, alpha, beta, alpha_dot, beta_dot, alpha_ddot, beta_ddot)
    m = A.part_mass
    S = S0 + np.einsum("nk,nki->i", m, c)
    J_O = J0 + (inertia + _shift(m, c)).sum(axis=(0, 1))
    rel = 2.0 * np.cross(w, dc) + ddc                       # each centre's acceleration beyond the body's
    Q_F = np.cross(w, np.cross(w, S)) + np.einsum("nk,nki->i", m, rel)
    Iw = np.einsum("nkij,j->nki", inertia, w)
    Ir = np.einsum("nkij,nkj->nki", inertia, rho)
    psi = drho + np.cross(w, rho)
    Q_M = (np.einsum("nk,nki->i", m, np.cross(c, rel))
           + (np.einsum("nkij,nkj->nki", inertia, psi) + np.cross(w, Ir) + np.cross(rho, Iw)
              + np.cross(rho, Ir)).sum(axis=(0, 1)))
    return S, J_O, Q_F, Q_M


def moving_acceleration(vehicle, omega_B, g_B, F, M, alpha, beta, alpha_dot, beta_dot, alpha_ddot, beta_ddot):
    """``(a_O (3,), domega_B (3,))`` of the module's equations for one state: body rate
    ``omega_B`` (rad/s), gravity in body axes ``g_B`` (m/s^2), force ``F`` (N) and moment about
    O ``M`` (N m) of everything but gravity, joint angles, rates and accelerations ``(N,)``."""
    A = vehicle.arrays
    w = np.asarray(omega_B, dtype=float)
    S, J_O, Q_F, Q_M = moving_terms(vehicle, w, alpha, beta, alpha_dot, beta_dot, alpha_ddot, beta_ddot)
    F = np.asarray(F, dtype=float)
    rhs = np.asarray(M, dtype=float) - np.cross(w, J_O @ w) - Q_M - np.cross(S, F - Q_F) / A.mass
    J_c = J_O - _shift(1.0 / A.mass, S)
    dw = np.linalg.solve(J_c, rhs)
    a_O = np.asarray(g_B, dtype=float) + (F - Q_F - np.cross(dw, S)) / A.mass
    return a_O, dw


def moving_wrench(vehicle, omega_B, F, M, alpha, beta, alpha_dot, beta_dot, alpha_ddot, beta_ddot):
    """``(F (3,), M_O (3,))``: the force and moment about O that give the body with its moving
    parts the accelerations the rigid body (``rigid_body``: constant ``J``, centre of mass at O)
    has under ``F``, ``M``; the inverse of ``moving_acceleration``: with the rigid body's
    ``domega = J^-1 (M - omega x J omega)``, ``F' = F + Q_F + domega x S`` and
    ``M_O = J_c domega + omega x J_O omega + Q_M + S x (F + domega x S) / M``.  The controller's
    feed-forward of the moving parts (``Controller.moving_parts_wrench``)."""
    A = vehicle.arrays
    w = np.asarray(omega_B, dtype=float)
    S, J_O, Q_F, Q_M = moving_terms(vehicle, w, alpha, beta, alpha_dot, beta_dot, alpha_ddot, beta_ddot)
    dw = A.J_inv @ (np.asarray(M, dtype=float) - np.cross(w, A.J @ w))
    Fr = np.asarray(F, dtype=float) + np.cross(dw, S)
    J_c = J_O - _shift(1.0 / A.mass, S)
    return Fr + Q_F, J_c @ dw + np.cross(w, J_O @ w) + Q_M + np.cross(S, Fr) / A.mass


def moving_state_derivative(vehicle, x, F, M, alpha, beta, alpha_dot, beta_dot, alpha_ddot, beta_ddot):
    """``rigid_body.state_derivative`` with the moving mass distribution: ``dv_B/dt = a_O -
    omega x v_B`` and ``domega_B/dt`` of ``moving_acceleration``; one state ``x`` (13,)."""
    from .rigid_body import state_derivative

    A = vehicle.arrays
    x = np.asarray(x, dtype=float)
    dx = state_derivative(x, F, M, A.mass, A.J, A.J_inv, A.gravity)
    g_B = -A.gravity * quat_to_rot(x[3:7])[2, :]
    a_O, dw = moving_acceleration(vehicle, x[10:13], g_B, F, M, alpha, beta, alpha_dot, beta_dot, alpha_ddot,
                                  beta_ddot)
    dx[7:10] = a_O - np.cross(x[10:13], x[7:10])
    dx[10:13] = dw
    return dx
