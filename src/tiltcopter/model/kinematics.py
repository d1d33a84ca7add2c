"""Rotor kinematics and wrench, paper Sec. 2.1-2.2 (Eqs. 1-17), for any N and offsets.

All functions take arrays of joint angles ``alpha``, ``beta`` (rad) and propeller speeds
``omega`` (rad/s) of shape ``(..., N)`` and broadcast over the leading axes.  The angle of a
joint that a vehicle does not have is its fixed angle, whatever is passed: the single-tilt
and traditional vehicles are this same code with fixed joints (Eqs. 18-23).

Spin: ``omega`` is the speed in the sense that gives thrust along +x_P (Eq. 13); rotor i
spins about ``-spin_i x_P``, so its drag and acceleration react on the body as
``spin_i (b w|w| + I_s dw/dt) x_P`` (Eqs. 16-17, the paper's sign for ``spin = +1``).  The
spinning part is the propeller and the motor's rotor: ``I_s = I_p + I_m``
(``Rotor.spinning_inertia``), the inertia the motor spins up, in the paper's ``I_p``'s place.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from .rotations import R_X, R_Y
from ..validation import ROTORS, VEC3, VEHICLE, Arg, checked

HALF_PI = np.pi / 2
# beyond the plausibility limit of a rotor's max_speed (1e5 rad/s) k w|w| would overflow
OMEGA = ROTORS(lo=-1e5, hi=1e5)
OMEGA_DOT = ROTORS(lo=-1e9, hi=1e9)


def joint_angles(vehicle, alpha, beta) -> tuple[np.ndarray, np.ndarray]:
    """The angles actually taken: the fixed angle for an absent joint. Shapes ``(..., N)``."""
    A = vehicle.arrays
    alpha = np.where(A.alpha_tilt, np.asarray(alpha, dtype=float), A.alpha_fixed)
    beta = np.where(A.beta_tilt, np.asarray(beta, dtype=float), A.beta_fixed)
    return alpha, beta


@checked(vehicle=VEHICLE)
def arm_rotation(vehicle) -> np.ndarray:
    """``R_B'i^B``: the arm placement, ``R_Z((i-1) 2 pi/N)`` for axisymmetric frames. (N, 3, 3)."""
    return vehicle.arrays.R_BA


def arm_joint_rotation(alpha) -> np.ndarray:
    """``R_Ai^B'i = R_X(alpha - pi/2)`` (Eq. 1 without the placement)."""
    return R_X(np.asarray(alpha) - HALF_PI)


def propeller_joint_rotation(beta) -> np.ndarray:
    """``R_Pi^Ai = R_Y(beta - pi)`` (Eq. 4)."""
    return R_Y(np.asarray(beta) - np.pi)


@checked(alpha=Arg(), beta=Arg())
def rotor_rotation_in_arm(alpha, beta) -> np.ndarray:
    """``R_Pi^B'i = R_X(alpha - pi/2) R_Y(beta - pi)``, the matrix of Eq. (7)."""
    return arm_joint_rotation(alpha) @ propeller_joint_rotation(beta)


@checked("vehicle", vehicle=VEHICLE, alpha=ROTORS, beta=ROTORS)
def rotor_rotation(vehicle, alpha, beta) -> np.ndarray:
    """``R_Pi^B`` (Eq. 7): propeller frames in body axes, shape ``(..., N, 3, 3)``."""
    a, b = joint_angles(vehicle, alpha, beta)
    return arm_rotation(vehicle) @ rotor_rotation_in_arm(a, b)


@checked("vehicle", vehicle=VEHICLE, alpha=ROTORS, beta=ROTORS)
def rotor_position(vehicle, alpha, beta) -> np.ndarray:
    """``r_Pi^B`` (Eq. 8 for general ``L`` and ``l``): propeller centres in B, ``(..., N, 3)``.

    ``r = offset + R_B'i (R_X(alpha - pi/2) L + R_Pi^B'i l)``; with ``L = L e_x`` and
    ``l = l e_x`` this is Eq. (8).
    """
    A = vehicle.arrays
    a, b = joint_angles(vehicle, alpha, beta)
    RA = arm_joint_rotation(a)
    RP = RA @ propeller_joint_rotation(b)
    in_arm = np.einsum("...ij,...j->...i", RA, A.L) + np.einsum("...ij,...j->...i", RP, A.l)
    return A.offset + np.einsum("nij,...nj->...ni", A.R_BA, in_arm)


@checked("vehicle", vehicle=VEHICLE, alpha=ROTORS, beta=ROTORS)
def thrust_direction(vehicle, alpha, beta) -> np.ndarray:
    """Unit thrust direction ``x_Pi`` in B, ``(..., N, 3)``; the vector of Eq. (12)."""
    return rotor_rotation(vehicle, alpha, beta)[..., :, 0]


def rotor_thrust(vehicle, omega) -> np.ndarray:
    """``F_Ti = k w|w|`` (Eq. 13), N."""
    w = np.asarray(omega, dtype=float)
    return vehicle.arrays.k * w * np.abs(w)


def rotor_drag_torque(vehicle, omega, omega_dot=0.0) -> np.ndarray:
    """``M_Ti = b w|w| + I_s dw/dt`` (Eq. 17 with ``I_s = I_p + I_m``), N m, before the spin sign."""
    A = vehicle.arrays
    w = np.asarray(omega, dtype=float)
    return A.b * w * np.abs(w) + A.spin_inertia * np.asarray(omega_dot, dtype=float)


@checked("vehicle", vehicle=VEHICLE, alpha=ROTORS, beta=ROTORS, omega=OMEGA)
def rotor_forces(vehicle, alpha, beta, omega) -> np.ndarray:
    """``F_i`` (Eq. 12) in body axes, ``(..., N, 3)``."""
    return thrust_direction(vehicle, alpha, beta) * rotor_thrust(vehicle, omega)[..., None]


@checked("vehicle", vehicle=VEHICLE, alpha=ROTORS, beta=ROTORS, omega=OMEGA, omega_dot=OMEGA_DOT,
         omega_B=VEC3(optional=True), alpha_dot=ROTORS(optional=True), beta_dot=ROTORS(optional=True),
         gyroscopic=Arg("bool"))
def rotor_moments(vehicle, alpha, beta, omega, omega_dot=0.0, *, omega_B=None,
                  alpha_dot=None, beta_dot=None, gyroscopic=False) -> np.ndarray:
    """``M_Fi + M_Mi`` (Eqs. 14-17) per rotor in body axes, ``(..., N, 3)``.

    ``M_Fi = r_Pi x F_i`` about the centre of mass (Eq. 15 for the paper's offsets).  With
    ``gyroscopic=True`` the torque of the spinning rotors' angular momentum
    ``h_i = -spin_i I_s w_i x_Pi`` is added: ``-omega_B x h_i`` (needs ``omega_B``) and, when
    joint rates are given, ``-dh_i/dt`` from the tilting axis (the part of ``-dh_i/dt`` from
    ``dw/dt`` is the reaction term of ``M_Ti``).
    """
    A = vehicle.arrays
    d = thrust_direction(vehicle, alpha, beta)
    F = d * rotor_thrust(vehicle, omega)[..., None]
    r = rotor_position(vehicle, alpha, beta)
    M = np.cross(r, F) + d * (A.spin * rotor_drag_torque(vehicle, omega, omega_dot))[..., None]
    if gyroscopic:
        w = np.asarray(omega, dtype=float)
        h_gain = (A.spin * A.spin_inertia * w)[..., None]  # h_i = -h_gain * d_i
        if omega_B is not None:
            M = M + h_gain * np.cross(np.asarray(omega_B, dtype=float)[..., None, :], d)
        if alpha_dot is not None or beta_dot is not None:
            M = M + h_gain * _thrust_direction_rate(vehicle, alpha, beta, alpha_dot, beta_dot)
    return M


def _thrust_direction_rate(vehicle, alpha, beta, alpha_dot, beta_dot) -> np.ndarray:
    """d(x_Pi)/dt in B from the joint rates (absent joints do not move)."""
    A = vehicle.arrays
    a, b = joint_angles(vehicle, alpha, beta)
    ad = np.where(A.alpha_tilt, 0.0 if alpha_dot is None else np.asarray(alpha_dot, float), 0.0)
    bd = np.where(A.beta_tilt, 0.0 if beta_dot is None else np.asarray(beta_dot, float), 0.0)
    # d = (-cb, ca sb, sa sb) in B'i
    dd = np.stack([
        np.sin(b) * bd,
        -np.sin(a) * np.sin(b) * ad + np.cos(a) * np.cos(b) * bd,
        np.cos(a) * np.sin(b) * ad + np.sin(a) * np.cos(b) * bd,
    ], axis=-1)
    return np.einsum("nij,...nj->...ni", A.R_BA, dd)


def as_rotor_array(x, N: int, name: str, bound: float = np.inf) -> np.ndarray:
    """``x`` as finite floats ending in one entry per rotor (a scalar applies to every rotor),
    each of magnitude at most ``bound``."""
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be numbers, one per rotor, got {type(x).__name__}") from None
    if a.ndim and a.shape[-1] not in (1, N):
        raise InputError(f"{name} must end in an axis of {N} (one per rotor), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name} holds NaN or infinite values; give finite numbers")
    if np.any(np.abs(a) > bound):
        raise InputError(f"{name} holds {float(np.max(np.abs(a))):.3g}, beyond the {bound:g} any rotor reaches")
    return a


def rotor_wrench(vehicle, alpha, beta, omega, omega_dot=0.0, *, omega_B=None,
                 alpha_dot=None, beta_dot=None, gyroscopic=False) -> tuple[np.ndarray, np.ndarray]:
    """Total propeller force and moment on the body, in body axes.

    Parameters
    ----------
    alpha, beta : array (..., N), rad — joint angles (ignored for absent joints).
    omega : array (..., N), rad/s — propeller speeds, signed (Eq. 13).
    omega_dot : array (..., N), rad/s^2 — propeller accelerations (Eq. 17), default 0.
    omega_B : array (..., 3), rad/s — body rate, for the gyroscopic torque.
    alpha_dot, beta_dot : array (..., N), rad/s — joint rates, for the gyroscopic torque.
    gyroscopic : bool — add the torque of the rotors' angular momentum (off in the paper's analysis).

    Returns
    -------
    F_B, M_B : arrays (..., 3) — N and N m, about the centre of mass.
    """
    N = vehicle.n_arms
    # speeds beyond the plausibility limit of a rotor's max_speed (1e5 rad/s) would overflow k w|w|
    alpha, beta, omega, omega_dot = (as_rotor_array(x, N, name, bound) for x, name, bound in (
        (alpha, "alpha", np.inf), (beta, "beta", np.inf), (omega, "omega", 1e5), (omega_dot, "omega_dot", 1e9)))
    try:
        np.broadcast_shapes(alpha.shape, beta.shape, omega.shape, omega_dot.shape)
    except ValueError:
        raise InputError(f"alpha, beta, omega and omega_dot must broadcast together, got shapes {alpha.shape}, "
                         f"{beta.shape}, {omega.shape}, {omega_dot.shape}") from None
    return rotor_wrench_unchecked(vehicle, alpha, beta, omega, omega_dot, omega_B=omega_B, alpha_dot=alpha_dot,
                                  beta_dot=beta_dot, gyroscopic=gyroscopic)


def rotor_wrench_unchecked(vehicle, alpha, beta, omega, omega_dot=0.0, *, omega_B=None, alpha_dot=None,
                           beta_dot=None, gyroscopic=False) -> tuple[np.ndarray, np.ndarray]:
    """``rotor_wrench`` without the checks of its arguments, for loops whose state may go
    non-finite on purpose (the reference engine reports it as a status)."""
    F = rotor_forces(vehicle, alpha, beta, omega).sum(axis=-2)
    M = rotor_moments(vehicle, alpha, beta, omega, omega_dot, omega_B=omega_B,
                      alpha_dot=alpha_dot, beta_dot=beta_dot, gyroscopic=gyroscopic).sum(axis=-2)
    return F, M
