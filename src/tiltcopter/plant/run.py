"""Integrate plant components on their own (fixed-step RK4, inputs held over each step).

These helpers exist to test and inspect one component at a time (a servo under a sine, a
motor under a voltage step); the closed loop lives in the engine.  Every step is
``x <- project(rk4_step(f, t, x, dt), u)``, the same order the engine must use (the engine also
sets ideal parts to a new command at the step that issues it; these helpers record the state
before each step's input, so an ideal part shows its command one sample later here).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..errors import ResourceError
from ..integrate import rk4_step, step_count
from .motor import (DC, IDEAL, LAG, MotorParams, check_step, esc_voltage, motor_derivative, motor_project,
                    propeller_load, speed_derivative, speed_lag_derivative)
from .servo import ServoParams, servo_derivative, servo_project
from ..validation import CALLABLE, POSITIVE, ROTORS, Arg, checked

__all__ = ["run_component", "ComponentRun", "simulate_servo", "ServoRun", "simulate_motor", "MotorRun",
           "MAX_COMPONENT_STEPS"]

MAX_COMPONENT_STEPS = 100_000
"""Most steps of one component run: they step in Python (tens to hundreds of microseconds a
step); longer flights belong to the compiled engine (``tiltcopter.simulate``)."""


@dataclass(frozen=True)
class ComponentRun:
    t: np.ndarray
    """(K+1,) s."""
    x: np.ndarray
    """(K+1, ...) states after each step's projection."""
    u: np.ndarray
    """(K, ...) the input held over each step."""


@checked(derivative=CALLABLE, project=CALLABLE(optional=True), x0=Arg(), inputs=Arg(or_callable=True, broadcast=False), t_final=POSITIVE, dt=POSITIVE)
def run_component(derivative: Callable, project: Callable | None, x0, inputs, t_final: float, dt: float
                  ) -> ComponentRun:
    """Integrate ``dx/dt = derivative(x, u)`` from ``x0`` with RK4 at step ``dt`` (s).

    ``inputs``: a fixed array, or a callable ``(t, x) -> u`` evaluated at the start of each
    step and held over it.  ``project(x, u) -> x`` (optional) runs after every step.
    """
    n = step_count(t_final, dt)
    if n > MAX_COMPONENT_STEPS:
        raise ResourceError(f"t_final={t_final:g} s at dt={dt:g} s is {n} steps; a component run takes at most "
                            f"{MAX_COMPONENT_STEPS} (use a larger dt or tiltcopter.simulate)")
    x = np.asarray(x0, dtype=float)
    ts = np.arange(n + 1) * dt
    xs = np.empty((n + 1,) + x.shape)
    us = []
    xs[0] = x
    for k in range(n):
        u = np.asarray(inputs(ts[k], x) if callable(inputs) else inputs, dtype=float)
        x = rk4_step(lambda t, y: derivative(y, u), ts[k], x, dt)
        if project is not None:
            x = project(x, u)
        xs[k + 1] = x
        us.append(u)
    return ComponentRun(ts, xs, np.array(us) if us else np.empty((0,)))


@dataclass(frozen=True)
class ServoRun:
    t: np.ndarray
    """(K+1,) s."""
    theta: np.ndarray
    """(K+1, ..., N) rad."""
    theta_dot: np.ndarray
    """(K+1, ..., N) rad/s."""
    command: np.ndarray
    """(K, ..., N) rad, held over each step."""


@checked("params", params=Arg("type", types=(ServoParams,)), command=ROTORS(or_callable=True), t_final=POSITIVE, dt=POSITIVE,
         theta0=ROTORS(optional=True), theta_dot0=ROTORS)
def simulate_servo(params: ServoParams, command, t_final: float, dt: float, theta0=None, theta_dot0=0.0) -> ServoRun:
    """Servos alone under ``command`` (array ``(..., N)`` rad, or callable ``t -> command``).

    ``theta0`` defaults to the first command (projected into the limits).
    """
    cmd = command if callable(command) else (lambda t, c=np.asarray(command, dtype=float): c)
    c0 = np.asarray(cmd(0.0), dtype=float)
    th0 = c0 if theta0 is None else np.asarray(theta0, dtype=float)
    th0, td0 = np.broadcast_arrays(th0, np.asarray(theta_dot0, dtype=float))
    th0, td0 = servo_project(th0, td0, c0, params) if theta0 is None else (th0, td0)

    def f(x, u):
        return np.stack(servo_derivative(x[..., 0], x[..., 1], u, params), axis=-1)

    def proj(x, u):
        return np.stack(servo_project(x[..., 0], x[..., 1], u, params), axis=-1)

    run = run_component(f, proj, np.stack([th0, td0], axis=-1), lambda t, x: cmd(t), t_final, dt)
    return ServoRun(run.t, run.x[..., 0], run.x[..., 1], run.u)


@dataclass(frozen=True)
class MotorRun:
    t: np.ndarray
    """(K+1,) s."""
    omega: np.ndarray
    """(K+1, ..., N) rad/s."""
    current: np.ndarray
    """(K+1, ..., N) A (0 where not modelled)."""
    u: np.ndarray
    """(K, ..., N) input held over each step: applied voltage (V) for DC motors, speed reference (rad/s) otherwise."""


@checked("params", params=Arg("type", types=(MotorParams,)), inputs=ROTORS(or_callable=True), t_final=POSITIVE, dt=POSITIVE,
         omega0=ROTORS, current0=ROTORS)
def simulate_motor(params: MotorParams, inputs, t_final: float, dt: float, omega0=0.0, current0=0.0,
                   enabled=True) -> MotorRun:
    """Motors alone, each loaded by its propeller ``b w|w|``.

    ``inputs``: array ``(..., N)`` or callable ``(t, omega) -> array``; for DC motors it is
    the voltage command (clipped by the ESC before it is held), for speed-lag and ideal
    motors the speed reference.  ``enabled`` (bool ``(..., N)``) switches rotors off.
    """
    check_step(params, dt)
    p = params
    fn = inputs if callable(inputs) else (lambda t, w, u=np.asarray(inputs, dtype=float): u)
    is_dc, is_lag = p.kind == DC, p.kind == LAG

    def applied(t, x):
        u = np.asarray(fn(t, x[..., 0]), dtype=float)
        return np.where(is_dc, esc_voltage(u, p, enabled), u)

    def f(x, u):
        w, i = x[..., 0], x[..., 1]
        load = propeller_load(w, p.b)
        dw_dyn, di_dyn = motor_derivative(w, i, u, load, p, enabled)
        dw_qs = speed_derivative(w, u, load, p, enabled)
        dw_lag = speed_lag_derivative(w, u, p, enabled)
        dw = np.where(is_dc, np.where(p.dynamic, dw_dyn, dw_qs), np.where(is_lag, dw_lag, 0.0))
        di = np.where(is_dc & p.dynamic, di_dyn, 0.0)
        return np.stack([dw, di], axis=-1)

    def proj(x, u):
        return np.stack(motor_project(x[..., 0], x[..., 1], u, u, p, enabled), axis=-1)

    w0, i0 = np.broadcast_arrays(np.asarray(omega0, dtype=float) + 0.0 * p.R, np.asarray(current0, dtype=float))
    x0 = np.stack([w0, i0], axis=-1)
    if np.any(p.kind == IDEAL) or np.any(is_dc & ~p.dynamic):
        x0 = proj(x0, applied(0.0, x0))
    run = run_component(f, proj, x0, applied, t_final, dt)
    return MotorRun(run.t, run.x[..., 0], run.x[..., 1], run.u)
