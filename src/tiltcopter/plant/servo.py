"""Servo-driven tilt joints: a low-pass on the commanded angle with rate and angle limits.

State per joint, arrays of shape ``(..., N)`` (one entry per arm, for the alpha or the beta
joints): ``theta`` (rad) and ``theta_dot`` (rad/s).  Parameters: a :class:`ServoParams` of
``(N,)`` arrays (from :func:`servo_params`), broadcast against the leading axes.

Let ``c = clip(command, theta_min, theta_max)`` (a servo cannot be sent past its travel),
``r`` the rate limit and ``w_c = 2 pi cutoff_hz``.

* kind 1, first order:  ``dtheta/dt = clip(w_c (c - theta), -r, r)``.  The ``theta_dot``
  slot is not a state: its derivative is 0 and :func:`servo_project` sets it after every step
  to the rate at the new angle, ``clip(w_c (c - theta), -r, r)``.
* kind 2, second order: ``dtheta/dt = clip(theta_dot, -r, r)``,
  ``dtheta_dot/dt = a = w_n^2 (c - theta) - 2 zeta w_n theta_dot``, except ``a = 0`` where
  ``theta_dot >= r`` and ``a > 0`` or ``theta_dot <= -r`` and ``a < 0`` (the rate saturates).
  ``w_n = w_c / g(zeta)`` with ``g(zeta) = sqrt(1 - 2 zeta^2 + sqrt((1 - 2 zeta^2)^2 + 1))``,
  so that ``cutoff_hz`` is the -3 dB frequency for every damping ratio.
* kind 0, ideal: both derivatives 0; :func:`servo_project` sets ``theta = c``, ``theta_dot = 0``.

Limits hold exactly after every step because :func:`servo_project` runs after it:
``theta = clip(theta, theta_min, theta_max)``, ``theta_dot = clip(theta_dot, -r, r)``, and a
second-order joint at a limit loses the rate that points out of it.  Within a step, each RK4
stage's ``dtheta/dt`` lies in ``[-r, r]``, so ``|theta_{k+1} - theta_k| <= r dt`` too.

Reaction torque (the paper's analysis neglects it, its simulator has it): the servo drives
the moving part (arm or motor) with ``I theta_ddot`` about the joint axis ``a_B`` and the
body receives ``-I theta_ddot a_B`` and the rest of the rate of the driven parts' momentum
``I theta_dot a_B`` (:func:`servo_reaction_torque`: the beta axis turned by alpha, the momentum
turned by the body's rotation); the shift of the moving parts' centre of mass and the change of
the body's inertia with the angles are neglected (``tiltcopter.model.mass`` has them, and with
it the parts' own inertial terms replace this torque).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..validation import ROTORS, VEHICLE, Arg, checked

__all__ = [
    "ServoParams", "servo_params", "servo_derivative", "servo_project", "servo_acceleration",
    "servo_reaction_torque", "bandwidth_ratio", "IDEAL", "FIRST_ORDER", "SECOND_ORDER",
]

IDEAL, FIRST_ORDER, SECOND_ORDER = 0, 1, 2


@checked(zeta=Arg(lo=1e-300))
def bandwidth_ratio(zeta):
    """``w_-3dB / w_n`` of ``w_n^2 / (s^2 + 2 zeta w_n s + w_n^2)``; 1 at ``zeta = 1/sqrt 2``."""
    z2 = np.asarray(zeta, dtype=float) ** 2
    return np.sqrt(1.0 - 2.0 * z2 + np.sqrt((1.0 - 2.0 * z2) ** 2 + 1.0))


@dataclass(frozen=True)
class ServoParams:
    """Servo parameters per joint, each an array of shape ``(N,)`` (or broadcastable)."""

    kind: np.ndarray
    """0 ideal, 1 first order, 2 second order (int)."""
    omega_c: np.ndarray
    """``2 pi cutoff_hz``, rad/s (first order)."""
    omega_n: np.ndarray
    """Natural frequency ``w_c / g(zeta)``, rad/s (second order)."""
    zeta: np.ndarray
    """Damping ratio (second order)."""
    rate_limit: np.ndarray
    """rad/s; ``inf`` when unlimited."""
    theta_min: np.ndarray
    """rad."""
    theta_max: np.ndarray
    """rad."""
    inertia: np.ndarray
    """Moving part about the joint axis, kg m^2."""

    @classmethod
    @checked(kind=Arg(lo=0, hi=2), cutoff_hz=Arg(), theta_min=Arg(), theta_max=Arg(), zeta=Arg(), rate_limit=Arg(finite=False),
             inertia=Arg(lo=0.0))
    def make(cls, kind, cutoff_hz, theta_min, theta_max, *, zeta=math.sqrt(0.5), rate_limit=np.inf,
             inertia=0.0) -> ServoParams:
        """Build from plain values (broadcast together); ``cutoff_hz`` is the -3 dB frequency, Hz."""
        kind, f, lo, hi, z, r, inertia = np.broadcast_arrays(
            np.asarray(kind, dtype=int), np.asarray(cutoff_hz, dtype=float), np.asarray(theta_min, dtype=float),
            np.asarray(theta_max, dtype=float), np.asarray(zeta, dtype=float), np.asarray(rate_limit, dtype=float),
            np.asarray(inertia, dtype=float))
        if np.any((kind < 0) | (kind > 2)):
            raise InputError(f"servo kind must be 0 (ideal), 1 or 2 (order), got {np.unique(kind).tolist()}")
        if np.any((kind > 0) & ~(f > 0)):
            raise InputError("servo cutoff_hz must be > 0 for a first- or second-order servo")
        if np.any(~(r > 0)):
            raise InputError("servo rate_limit must be > 0 rad/s (use inf for unlimited)")
        if np.any(~(z > 0)):
            raise InputError("servo damping ratio zeta must be > 0")
        if np.any(lo > hi):
            raise InputError("servo angle limits out of order: theta_min must not exceed theta_max")
        w = 2 * np.pi * np.where(kind > 0, f, 1.0)
        return cls(kind.copy(), w, w / bandwidth_ratio(z), z.copy(), r.copy(), lo.copy(), hi.copy(), inertia.copy())


SERVO = Arg("type", types=(ServoParams,))


@checked(vehicle=VEHICLE, joint=Arg("choice", types=("alpha", "beta")))
def servo_params(vehicle, joint: str) -> ServoParams:
    """Pack the servos of one joint of every arm (``joint`` is ``"alpha"`` or ``"beta"``), ``(N,)``.

    An absent joint (``tilt=False``) is ideal with ``theta_min = theta_max = fixed``; a
    present joint without a servo is ideal within its limits.
    """
    if joint not in ("alpha", "beta"):
        raise InputError(f"joint must be 'alpha' or 'beta', got {joint!r}")
    kind, f, lo, hi, z, r, inertia = [], [], [], [], [], [], []
    for arm in vehicle.arms:
        j = getattr(arm, joint)
        s = j.servo if j.tilt else None
        kind.append(IDEAL if s is None else s.order)
        f.append(1.0 if s is None else s.cutoff_hz)
        z.append(math.sqrt(0.5) if s is None else s.damping)
        r.append(np.inf if s is None or s.rate_limit is None else s.rate_limit)
        inertia.append(0.0 if s is None else s.inertia)
        lo.append(j.min if j.tilt else j.fixed)
        hi.append(j.max if j.tilt else j.fixed)
    return ServoParams.make(kind, f, lo, hi, zeta=z, rate_limit=r, inertia=inertia)


def _clip(x, lo, hi):
    return np.minimum(np.maximum(x, lo), hi)


@checked("params", theta=ROTORS, theta_dot=ROTORS, command=ROTORS, params=SERVO)
def servo_derivative(theta, theta_dot, command, params: ServoParams) -> tuple[np.ndarray, np.ndarray]:
    """``(dtheta/dt, dtheta_dot/dt)``, rad/s and rad/s^2, shapes ``(..., N)``; equations in the module doc."""
    theta = np.asarray(theta, dtype=float)
    theta_dot = np.asarray(theta_dot, dtype=float)
    p = params
    c = _clip(np.asarray(command, dtype=float), p.theta_min, p.theta_max)
    r = p.rate_limit
    d1 = _clip(p.omega_c * (c - theta), -r, r)
    a = p.omega_n ** 2 * (c - theta) - 2.0 * p.zeta * p.omega_n * theta_dot
    a = np.where(((theta_dot >= r) & (a > 0)) | ((theta_dot <= -r) & (a < 0)), 0.0, a)
    d2 = _clip(theta_dot, -r, r)
    dtheta = np.where(p.kind == FIRST_ORDER, d1, np.where(p.kind == SECOND_ORDER, d2, 0.0))
    dtheta_dot = np.where(p.kind == SECOND_ORDER, a, 0.0)
    return dtheta, dtheta_dot


@checked("params", theta=ROTORS, theta_dot=ROTORS, command=ROTORS, params=SERVO)
def servo_project(theta, theta_dot, command, params: ServoParams) -> tuple[np.ndarray, np.ndarray]:
    """Enforce the limits after a step; returns the new ``(theta, theta_dot)``, shapes ``(..., N)``."""
    p = params
    c = _clip(np.asarray(command, dtype=float), p.theta_min, p.theta_max)
    th = _clip(np.asarray(theta, dtype=float), p.theta_min, p.theta_max)
    th = np.where(p.kind == IDEAL, c, th)
    r = p.rate_limit
    td2 = _clip(np.asarray(theta_dot, dtype=float), -r, r)
    td2 = np.where(((th >= p.theta_max) & (td2 > 0)) | ((th <= p.theta_min) & (td2 < 0)), 0.0, td2)
    td1 = _clip(p.omega_c * (c - th), -r, r)
    td = np.where(p.kind == FIRST_ORDER, td1, np.where(p.kind == SECOND_ORDER, td2, 0.0))
    return th, td


@checked("params", theta=ROTORS, theta_dot=ROTORS, command=ROTORS, params=SERVO)
def servo_acceleration(theta, theta_dot, command, params: ServoParams) -> np.ndarray:
    """Joint acceleration ``theta_ddot``, rad/s^2, ``(..., N)``, for the reaction torque.

    Second order: ``dtheta_dot/dt``.  First order under a held command: ``-w_c dtheta/dt``
    while the rate is not saturated, 0 when it is.  Ideal: 0 (an ideal joint's jumps are
    impulses, not modelled).
    """
    p = params
    theta = np.asarray(theta, dtype=float)
    c = _clip(np.asarray(command, dtype=float), p.theta_min, p.theta_max)
    v = p.omega_c * (c - theta)
    a1 = np.where(np.abs(v) < p.rate_limit, -p.omega_c * v, 0.0)
    _, a2 = servo_derivative(theta, theta_dot, command, params)
    return np.where(p.kind == FIRST_ORDER, a1, np.where(p.kind == SECOND_ORDER, a2, 0.0))


@checked("R_BA", R_BA=Arg(last=3, ndim=3, broadcast=False), alpha=ROTORS(whole=True), alpha_ddot=ROTORS, beta_ddot=ROTORS,
         inertia_alpha=ROTORS(lo=0.0), inertia_beta=ROTORS(lo=0.0), alpha_dot=ROTORS(optional=True),
         beta_dot=ROTORS(optional=True), omega_B=Arg(last=3, optional=True))
def servo_reaction_torque(R_BA, alpha, alpha_ddot, beta_ddot, inertia_alpha, inertia_beta, *,
                          alpha_dot=None, beta_dot=None, omega_B=None) -> np.ndarray:
    """Torque of the servos' reaction on the body, body axes, N m, shape ``(..., 3)``.

    ``M_B = -sum_i (I_alpha,i alpha_ddot_i a_i + I_beta,i beta_ddot_i b_i)`` with the joint
    axes in B: ``a_i = R_BA,i e_x`` (alpha turns about x of B'i, Eq. 1) and
    ``b_i = R_BA,i R_X(alpha_i - pi/2) e_y = R_BA,i (0, sin alpha_i, -cos alpha_i)`` (Eq. 4).
    With the joint rates, the rest of ``-dH_i/dt`` for the driven parts' momentum
    ``H_i = I_alpha,i alpha_dot_i a_i + I_beta,i beta_dot_i b_i``: the beta axis turned by
    alpha (``db_i/dt = alpha_dot_i a_i x b_i``) and, with ``omega_B``, ``-omega_B x H_i``.
    These are exact for driven parts whose inertia about their joint is the same about every
    axis; otherwise a part's momentum has components off its axis (and its inertia in B changes
    with the angles), which this model leaves out.

    ``R_BA`` (N, 3, 3) is ``vehicle.arrays.R_BA``; angles, rates and accelerations ``(..., N)``;
    inertias ``(N,)`` in kg m^2 (``ServoParams.inertia``); ``omega_B`` ``(..., 3)``, rad/s.
    """
    alpha = np.asarray(alpha, dtype=float)
    a_axis = R_BA[:, :, 0]
    b_local = np.stack([np.zeros_like(alpha), np.sin(alpha), -np.cos(alpha)], axis=-1)
    b_axis = np.einsum("nij,...nj->...ni", R_BA, b_local)
    I_a, I_b = np.asarray(inertia_alpha, dtype=float), np.asarray(inertia_beta, dtype=float)
    ta = (I_a * np.asarray(alpha_ddot, dtype=float))[..., None]
    tb = (I_b * np.asarray(beta_ddot, dtype=float))[..., None]
    M = ta * a_axis + tb * b_axis
    if alpha_dot is not None and beta_dot is not None:
        ad, bd = np.asarray(alpha_dot, dtype=float), np.asarray(beta_dot, dtype=float)
        M = M + (I_b * ad * bd)[..., None] * np.cross(a_axis, b_axis)
        if omega_B is not None:
            H = (I_a * ad)[..., None] * a_axis + (I_b * bd)[..., None] * b_axis
            M = M + np.cross(np.asarray(omega_B, dtype=float)[..., None, :], H)
    return -M.sum(axis=-2)
