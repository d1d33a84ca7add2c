"""Fixed-step RK4 for the rigid body under given rotor inputs (open loop, reference code)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .errors import InputError
from .model.kinematics import rotor_wrench
from .model.rigid_body import Q, STATE_SIZE, state_derivative


def rk4_step(f: Callable[[float, np.ndarray], np.ndarray], t: float, x: np.ndarray, dt: float) -> np.ndarray:
    """One classical Runge-Kutta step of ``dx/dt = f(t, x)``."""
    k1 = f(t, x)
    k2 = f(t + dt / 2, x + dt / 2 * k1)
    k3 = f(t + dt / 2, x + dt / 2 * k2)
    k4 = f(t + dt, x + dt * k3)
    return x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def step_count(t_final: float, dt: float) -> int:
    """The number of steps ``dt`` (s) in ``t_final`` (s); refuses a step or a time that is not one."""
    if not all(isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool) for x in (dt, t_final)):
        raise InputError(f"t_final and dt must be numbers of seconds, got {t_final!r} and {dt!r}")
    if not (dt > 0 and np.isfinite(dt)):
        raise InputError(f"dt must be a positive finite step in s, got {dt!r}")
    if not (t_final >= 0 and np.isfinite(t_final)):
        raise InputError(f"t_final must be a non-negative finite time in s, got {t_final!r}")
    n = int(round(t_final / dt))
    if abs(n * dt - t_final) > 1e-9 * max(1.0, t_final):
        raise InputError(f"t_final={t_final} s is not a whole number of steps dt={dt} s")
    return n


def normalise_quaternion(x: np.ndarray) -> np.ndarray:
    x = x.copy()
    x[..., Q] /= np.linalg.norm(x[..., Q], axis=-1, keepdims=True)
    return x


@dataclass(frozen=True)
class RotorInputs:
    """Rotor inputs held over a step: angles (rad), speeds (rad/s), accelerations (rad/s^2)."""

    alpha: np.ndarray
    beta: np.ndarray
    omega: np.ndarray
    omega_dot: np.ndarray | float = 0.0


@dataclass(frozen=True)
class Trajectory:
    t: np.ndarray
    """Sample times, s, shape (T,)."""
    x: np.ndarray
    """States, shape (T, ..., 13)."""


def vehicle_dynamics(vehicle, inputs: RotorInputs, *, gyroscopic: bool = False,
                     external_force_B=None, external_moment_B=None):
    """``f(t, x)`` of the rigid body with the rotors' wrench (and optional extra wrench) applied."""
    A = vehicle.arrays

    def f(t, x):
        omega_B = x[..., 10:13]
        F, M = rotor_wrench(vehicle, inputs.alpha, inputs.beta, inputs.omega, inputs.omega_dot,
                            omega_B=omega_B, gyroscopic=gyroscopic)
        if external_force_B is not None:
            F = F + external_force_B
        if external_moment_B is not None:
            M = M + external_moment_B
        return state_derivative(x, F, M, A.mass, A.J, A.J_inv, A.gravity)

    return f


def integrate(vehicle, x0, t_final: float, dt: float,
              inputs: RotorInputs | Callable[[float, np.ndarray], RotorInputs],
              *, gyroscopic: bool = False, normalise: bool = True) -> Trajectory:
    """Integrate from ``x0`` (..., 13) to ``t_final`` with RK4 at step ``dt`` (s).

    ``inputs`` is fixed, or a callable ``(t, x) -> RotorInputs`` evaluated once per step and
    held over it (zero-order hold).  The batch rides on the leading axes of ``x0`` and inputs.
    """
    n = step_count(t_final, dt)
    if not (callable(inputs) or isinstance(inputs, RotorInputs)):
        raise InputError(f"inputs must be RotorInputs or a callable (t, x) -> RotorInputs, got {type(inputs).__name__}")
    try:
        x = np.asarray(x0, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"x0 must be an array of numbers, got {type(x0).__name__}") from None
    if x.ndim == 0 or x.shape[-1] != STATE_SIZE:
        raise InputError(f"x0 must end in an axis of {STATE_SIZE} (p_W, q_WB, v_B, omega_B), got shape {x.shape}")
    ts = np.arange(n + 1) * dt
    xs = np.empty((n + 1,) + x.shape)
    xs[0] = x
    for i in range(n):
        u = inputs(ts[i], x) if callable(inputs) else inputs
        x = rk4_step(vehicle_dynamics(vehicle, u, gyroscopic=gyroscopic), ts[i], x, dt)
        if normalise:
            x = normalise_quaternion(x)
        xs[i + 1] = x
    return Trajectory(ts, xs)
