"""Six discrete PIDs and the attitude error they act on.

State layout (one float array, shape ``(..., 18)``)::

    s[..., 0:6]   I       integral of the error, error units x s
    s[..., 6:12]  e_prev  error at the previous step
    s[..., 12:18] D       filtered derivative of the error, error units / s

Axes 0-2 are the world-frame position error ``p_ref_W - p_W`` (m), axes 3-5 the body-frame
attitude error (rad, ``attitude_error``).  One step of period ``dt`` (s), per axis ``j``::

    I'      = clip(I + e dt, -I_max, I_max)          I_max = integral_limit / ki  (inf if ki = 0)
    a       = tau / (tau + dt)
    D'      = a D + (1 - a) (e - e_prev) / dt        backward-Euler first-order filter
    u       = kp e + ki I' + kd D'
    s'      = (I', e, D')

``initial_state(e0)`` sets ``I = 0``, ``e_prev = e0``, ``D = 0``, so the first step has no
derivative kick.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..model.rotations import quat_mul
from ..validation import POSITIVE, QUAT, Arg, checked

__all__ = ["STATE_SIZE", "initial_state", "pid_step", "attitude_error", "gain_arrays"]

STATE_SIZE = 18
GAIN = Arg(last=6, broadcast=False)


def gain_arrays(config) -> tuple[np.ndarray, ...]:
    """``(kp, ki, kd, tau, i_max)``, each shape (6,), from a ``ControllerConfig``.

    ``i_max = integral_limit / ki`` bounds the integral state (inf where ``ki = 0``).
    """
    pos, att = config.position, config.attitude
    kp = np.array(pos.kp + att.kp, dtype=float)
    ki = np.array(pos.ki + att.ki, dtype=float)
    kd = np.array(pos.kd + att.kd, dtype=float)
    tau = np.array([pos.tau] * 3 + [att.tau] * 3, dtype=float)
    lim = np.array(pos.integral_limit + att.integral_limit, dtype=float)
    return kp, ki, kd, tau, integral_bound(ki, lim)


def slowed_gains(kp, ki, kd, r) -> tuple[np.ndarray, ...]:
    """Attitude gains slowed by the factor ``r`` (``FaultConfig.attitude_slowdown``) once a rotor
    is out: ``(kp r^2, ki r^3, kd r)``, for arrays of any matching shapes."""
    return kp * (r * r), ki * (r * r * r), kd * r


def out_gain_arrays(config) -> tuple[np.ndarray, ...]:
    """``gain_arrays`` once a rotor is out: the attitude gains slowed by
    ``r = config.faults.attitude_slowdown`` (``slowed_gains``, the integral limit kept)."""
    kp, ki, kd, tau, _ = gain_arrays(config)
    kp, ki, kd = kp.copy(), ki.copy(), kd.copy()
    kp[3:], ki[3:], kd[3:] = slowed_gains(kp[3:], ki[3:], kd[3:], config.faults.attitude_slowdown)
    lim = np.array(config.position.integral_limit + config.attitude.integral_limit, dtype=float)
    return kp, ki, kd, tau, integral_bound(ki, lim)


def integral_bound(ki: np.ndarray, limit: np.ndarray) -> np.ndarray:
    """``i_max = integral_limit / ki``, the bound of the integral state (inf where ``ki = 0``)."""
    with np.errstate(divide="ignore"):
        return np.where(ki > 0, limit / np.where(ki > 0, ki, 1.0), np.inf)


@checked(e0=Arg(last=6, what="position 3, attitude 3"))
def initial_state(e0) -> np.ndarray:
    """PID state ``(..., 18)`` for a first error ``e0`` ``(..., 6)``: zero integral and derivative."""
    e0 = np.asarray(e0, dtype=float)
    if e0.shape[-1:] != (6,):
        raise InputError(f"the error must end in an axis of 6 (position 3, attitude 3), got shape {e0.shape}")
    s = np.zeros(e0.shape[:-1] + (STATE_SIZE,))
    s[..., 6:12] = e0
    return s


@checked(state=Arg(last=18), e=Arg(last=6), dt=POSITIVE, kp=GAIN, ki=GAIN, kd=GAIN, tau=GAIN, i_max=GAIN(finite=False))
def pid_step(state, e, dt: float, kp, ki, kd, tau, i_max) -> tuple[np.ndarray, np.ndarray]:
    """One step of the six PIDs (module docstring for the equations).

    Parameters
    ----------
    state : (..., 18) — ``(I, e_prev, D)``.
    e : (..., 6) — error now (m for 0-2, rad for 3-5).
    dt : float — period, s.
    kp, ki, kd, tau, i_max : (6,) — gains, filter time constants (s) and integral bounds.

    Returns
    -------
    u : (..., 6) — PID outputs: world force (N) for 0-2, body torque (N m) for 3-5, without feedforward.
    state : (..., 18) — the new state.
    """
    s = np.asarray(state, dtype=float)
    e = np.asarray(e, dtype=float)
    kp, ki, kd, tau, i_max = (np.asarray(g, dtype=float) for g in (kp, ki, kd, tau, i_max))
    integral = np.clip(s[..., 0:6] + e * dt, -i_max, i_max)
    a = tau / (tau + dt)
    deriv = a * s[..., 12:18] + (1.0 - a) * (e - s[..., 6:12]) / dt
    u = kp * e + ki * integral + kd * deriv
    new = np.empty(np.broadcast_shapes(s.shape, e.shape[:-1] + (STATE_SIZE,)))
    new[..., 0:6] = integral
    new[..., 6:12] = e
    new[..., 12:18] = deriv
    return u, new


@checked(q_WB=QUAT, q_ref_WB=QUAT)
def attitude_error(q_WB, q_ref_WB) -> np.ndarray:
    """Body-frame attitude error, rad, shape ``(..., 3)``; free of Euler-angle singularities.

    ``q_e = conj(q_WB) * q_ref_WB`` (the reference seen from the body), taken with
    ``w >= 0`` (the shorter way round), and ``e = 2 q_e.xyz = 2 sin(theta/2) n`` for a
    rotation by ``theta`` about the body axis ``n``: the rotation vector for small errors.
    """
    q = np.asarray(q_WB, dtype=float)
    conj = q * np.array([-1.0, -1.0, -1.0, 1.0])
    qe = quat_mul(conj, q_ref_WB)
    sign = np.where(qe[..., 3:4] < 0, -1.0, 1.0)
    return 2.0 * sign * qe[..., 0:3]
