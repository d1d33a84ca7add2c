"""Rotor motors: a DC motor driven by voltage through an ESC, or a first-order speed lag.

State per rotor, arrays of shape ``(..., N)``: ``omega`` (rad/s, signed as in
``tiltcopter.model.kinematics``: positive gives thrust along +x_P) and ``current`` (A).
Parameters: a :class:`MotorParams` of ``(N,)`` arrays (from :func:`motor_params`).
``enabled`` (bool, ``(..., N)``) switches a rotor off.

DC motor (kind 1), with ``V`` the applied voltage (:func:`esc_voltage`: clipped to
``[V_min, V_s]``, ``V_min = -V_s`` for a bidirectional ESC and 0 otherwise) and the
propeller load ``tau_load = b w|w|`` (:func:`propeller_load`)::

    L di/dt      = V - R i - K_e w
    J dw/dt      = K_t i - tau_f(w) - tau_load,    J = I_p + I_m (propeller and motor rotor)
    tau_f(w)     = tau_c tanh(w / w_s) + c_v w

A negative voltage on a bidirectional ESC reverses the spin, and with it the thrust
``k w|w|``.  A rotor switched off is an open circuit: ``i = 0``; it spins down under
friction and drag.  Electrical power ``V i`` (W); the ESC's supply current ``V i / V_s`` (A).

Stiffness (why the current is quasi-static by default).  The electrical time constant
``tau_e = L/R`` of a small outrunner is a fraction of a millisecond (0.27 ms in the default
preset), and RK4 on ``di/dt = -i/tau_e + ...`` is unstable for ``dt > 2.785 tau_e``: a 1 kHz
step would blow up.  The current settles ``dt/tau_e`` times faster than a step, so it is
replaced by its singular-perturbation limit ``i = (V - K_e w)/R`` (:func:`quasi_static_current`)
and the motor state reduces to ``w`` with
``J dw/dt = K_t (V - K_e w)/R - tau_f(w) - tau_load`` (:func:`speed_derivative`).  Its error
in a speed transient is of the order ``tau_e / tau_m`` (0.3 ms / 13 ms, about 2 %, in the
default preset) and vanishes at steady state.  ``current="dynamic"`` keeps ``i`` as a state
(:func:`motor_derivative`) for steps below ``2.785 tau_e`` (:func:`check_step` refuses larger).

Linearised about ``w0 > 0``, the quasi-static speed time constant is
``tau_m = J / (K_t K_e / R + c_v + tau_c sech^2(w0/w_s) / w_s + 2 b |w0|)``
(:func:`speed_time_constant`); the full model's two poles are the roots of
``tau_e J s^2 + (J + tau_e D) s + (D + K_t K_e / R) = 0`` with ``D = c_v + 2 b |w0|`` (+ the
Coulomb slope).

Speed lag (kind 2), the simpler model of RotorS and others: ``dw/dt = (w_c - w) / tau``,
``w_c`` the clipped reference, ``tau = tau_up`` while ``|w_c| > |w|`` and ``tau_down`` otherwise;
off: ``w_c = 0``.  Ideal (kind 0): ``w`` equals the clipped reference (:func:`motor_project`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..validation import FLAG, POSITIVE, ROTORS, VEHICLE, Arg, checked

__all__ = [
    "MotorParams", "motor_params", "IDEAL", "DC", "LAG", "propeller_load", "friction_torque",
    "esc_voltage", "quasi_static_current", "motor_derivative", "speed_derivative",
    "speed_lag_derivative", "motor_project", "reference_limits", "steady_state_voltage",
    "speed_time_constant", "electrical_time_constant", "electrical_power", "supply_current",
    "check_step", "RK4_STABILITY",
]

IDEAL, DC, LAG = 0, 1, 2
RK4_STABILITY = 2.785293563405282
"""Where RK4's stability region meets the negative real axis: stable for ``-lambda dt`` below it."""


@dataclass(frozen=True)
class MotorParams:
    """Motor parameters per rotor, each an array of shape ``(N,)``.

    Entries that do not apply to a rotor's kind hold harmless values (1 for divisors).
    """

    kind: np.ndarray
    """0 ideal, 1 DC motor, 2 speed lag (int)."""
    R: np.ndarray
    """Resistance, ohm."""
    L: np.ndarray
    """Inductance, H."""
    K_t: np.ndarray
    """Torque constant, N m/A."""
    K_e: np.ndarray
    """Back-EMF constant, V s/rad."""
    tau_c: np.ndarray
    """Coulomb friction, N m."""
    c_v: np.ndarray
    """Viscous friction, N m s/rad."""
    w_s: np.ndarray
    """Coulomb regularisation speed, rad/s."""
    J: np.ndarray
    """Spinning inertia ``I_p + I_m`` of a DC motor (``Rotor.spinning_inertia``, which the body's reaction and gyroscopic torques use too), kg m^2."""
    V_s: np.ndarray
    """Supply voltage, V."""
    V_min: np.ndarray
    """Lowest applied voltage: ``-V_s`` if bidirectional, else 0, V."""
    K_p: np.ndarray
    """Speed feedback gain of the speed-to-voltage block, V/(rad/s)."""
    dynamic: np.ndarray
    """Whether the current is a state (bool)."""
    tau_up: np.ndarray
    """Speed-lag time constant, rising, s."""
    tau_down: np.ndarray
    """Speed-lag time constant, falling, s."""
    b: np.ndarray
    """Propeller drag-torque constant, N m/(rad/s)^2."""
    max_speed: np.ndarray
    """rad/s."""
    bidirectional: np.ndarray
    """bool."""

    @property
    def omega_min(self) -> np.ndarray:
        """Lowest speed reference: ``-max_speed`` if bidirectional, else 0, rad/s."""
        return np.where(self.bidirectional, -self.max_speed, 0.0)


MOTOR = Arg("type", types=(MotorParams,))


@checked(vehicle=VEHICLE)
def motor_params(vehicle) -> MotorParams:
    """Pack every rotor's motor, ``(N,)`` arrays; a rotor without ``motor`` is ideal."""
    from ..vehicle import DCMotor, SpeedLag

    cols: dict[str, list] = {k: [] for k in MotorParams.__dataclass_fields__}
    for arm in vehicle.arms:
        r, m = arm.rotor, arm.rotor.motor
        dc = m if isinstance(m, DCMotor) else None
        lag = m if isinstance(m, SpeedLag) else None
        cols["kind"].append(DC if dc else LAG if lag else IDEAL)
        cols["R"].append(dc.resistance if dc else 1.0)
        cols["L"].append(dc.inductance if dc else 1.0)
        cols["K_t"].append(dc.torque_constant if dc else 1.0)
        cols["K_e"].append(dc.back_emf_constant if dc else 1.0)
        cols["tau_c"].append(dc.friction_torque if dc else 0.0)
        cols["c_v"].append(dc.viscous_friction if dc else 0.0)
        cols["w_s"].append(dc.friction_speed if dc else 1.0)
        cols["J"].append(r.spinning_inertia if dc else 1.0)
        v_s = dc.supply_voltage if dc else 1.0
        cols["V_s"].append(v_s)
        cols["V_min"].append(-v_s if r.bidirectional else 0.0)
        cols["K_p"].append(dc.speed_gain if dc else 0.0)
        cols["dynamic"].append(bool(dc and dc.current == "dynamic"))
        up = lag.time_constant_up if lag else 1.0
        cols["tau_up"].append(up)
        cols["tau_down"].append(lag.time_constant_down or up if lag else 1.0)
        cols["b"].append(r.b)
        cols["max_speed"].append(r.max_speed)
        cols["bidirectional"].append(r.bidirectional)
    if any(k == DC and j <= 0 for k, j in zip(cols["kind"], cols["J"])):
        raise InputError("a DC motor needs a spinning inertia: give rotor.inertia or motor.rotor_inertia > 0 (kg m^2)")
    out = {}
    for k, v in cols.items():
        dtype = int if k == "kind" else bool if k in ("dynamic", "bidirectional") else float
        out[k] = np.array(v, dtype=dtype)
    return MotorParams(**out)


@checked(omega=Arg(), b=Arg(lo=0.0))
def propeller_load(omega, b) -> np.ndarray:
    """Propeller drag torque on the motor ``b w|w|``, N m (paper Eq. 17 without inertia)."""
    w = np.asarray(omega, dtype=float)
    return b * w * np.abs(w)


@checked("params", omega=ROTORS, params=MOTOR)
def friction_torque(omega, params: MotorParams) -> np.ndarray:
    """``tau_c tanh(w / w_s) + c_v w``, N m."""
    w = np.asarray(omega, dtype=float)
    return params.tau_c * np.tanh(w / params.w_s) + params.c_v * w


@checked("params", voltage=ROTORS, params=MOTOR, enabled=FLAG)
def esc_voltage(voltage, params: MotorParams, enabled=True) -> np.ndarray:
    """The voltage the ESC applies: ``clip(voltage, V_min, V_s)``, 0 when off, V."""
    v = np.minimum(np.maximum(np.asarray(voltage, dtype=float), params.V_min), params.V_s)
    return np.where(enabled, v, 0.0)


@checked("params", omega=ROTORS, voltage=ROTORS, params=MOTOR, enabled=FLAG)
def quasi_static_current(omega, voltage, params: MotorParams, enabled=True) -> np.ndarray:
    """``i = (V - K_e w) / R`` (``V`` already applied by the ESC), 0 when off, A."""
    i = (np.asarray(voltage, dtype=float) - params.K_e * np.asarray(omega, dtype=float)) / params.R
    return np.where(enabled, i, 0.0)


@checked("params", omega=ROTORS, current=ROTORS, voltage=ROTORS, load=ROTORS, params=MOTOR, enabled=FLAG)
def motor_derivative(omega, current, voltage, load, params: MotorParams, enabled=True
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Full DC motor: ``(dw/dt, di/dt)`` in rad/s^2 and A/s, shapes ``(..., N)``.

    ``voltage`` is the applied voltage (after :func:`esc_voltage`), ``load`` the load torque
    (N m, usually :func:`propeller_load`).  Off: the current is held at 0.
    """
    w = np.asarray(omega, dtype=float)
    i = np.where(enabled, np.asarray(current, dtype=float), 0.0)
    di = np.where(enabled, (np.asarray(voltage, dtype=float) - params.R * i - params.K_e * w) / params.L, 0.0)
    dw = (params.K_t * i - friction_torque(w, params) - load) / params.J
    return dw, di


@checked("params", omega=ROTORS, voltage=ROTORS, load=ROTORS, params=MOTOR, enabled=FLAG)
def speed_derivative(omega, voltage, load, params: MotorParams, enabled=True) -> np.ndarray:
    """Quasi-static DC motor: ``dw/dt``, rad/s^2, ``(..., N)``; see the module doc."""
    i = quasi_static_current(omega, voltage, params, enabled)
    return (params.K_t * i - friction_torque(omega, params) - load) / params.J


@checked("params", omega_ref=ROTORS, params=MOTOR)
def reference_limits(omega_ref, params: MotorParams) -> np.ndarray:
    """Clip a speed reference to ``[omega_min, max_speed]``, rad/s."""
    return np.minimum(np.maximum(np.asarray(omega_ref, dtype=float), params.omega_min), params.max_speed)


@checked("params", omega=ROTORS, omega_ref=ROTORS, params=MOTOR, enabled=FLAG)
def speed_lag_derivative(omega, omega_ref, params: MotorParams, enabled=True) -> np.ndarray:
    """First-order speed lag: ``dw/dt = (w_c - w) / tau``, rad/s^2, ``(..., N)``."""
    w = np.asarray(omega, dtype=float)
    wc = np.where(enabled, reference_limits(omega_ref, params), 0.0)
    tau = np.where(np.abs(wc) > np.abs(w), params.tau_up, params.tau_down)
    return (wc - w) / tau


@checked("params", omega=ROTORS, current=ROTORS, voltage=ROTORS, omega_ref=ROTORS, params=MOTOR, enabled=FLAG)
def motor_project(omega, current, voltage, omega_ref, params: MotorParams, enabled=True
                  ) -> tuple[np.ndarray, np.ndarray]:
    """After a step: the recorded current and the speed of ideal motors; ``(omega, current)``.

    DC quasi-static: ``current = quasi_static_current(omega, voltage)``; DC dynamic: the
    state, 0 when off; speed lag and ideal: current 0 (not modelled), and an ideal motor's
    speed is the clipped reference (0 when off).
    """
    p = params
    w = np.asarray(omega, dtype=float)
    w = np.where(p.kind == IDEAL, np.where(enabled, reference_limits(omega_ref, p), 0.0), w)
    i_qs = quasi_static_current(w, voltage, p, enabled)
    i_dyn = np.where(enabled, np.asarray(current, dtype=float), 0.0)
    i = np.where(p.kind == DC, np.where(p.dynamic, i_dyn, i_qs), 0.0)
    return w, i


@checked("params", omega=ROTORS, params=MOTOR)
def steady_state_voltage(omega, params: MotorParams) -> np.ndarray:
    """Voltage that holds speed ``w`` against friction and propeller load, V (not clipped).

    ``V = K_e w + R (tau_f(w) + b w|w|) / K_t``: the inverse of the motor at ``dw/dt = 0``.
    """
    w = np.asarray(omega, dtype=float)
    return params.K_e * w + params.R * (friction_torque(w, params) + propeller_load(w, params.b)) / params.K_t


@checked("params", omega0=ROTORS, params=MOTOR)
def speed_time_constant(omega0, params: MotorParams) -> np.ndarray:
    """Small-signal speed time constant of the quasi-static DC motor at ``w0``, s (formula in the module doc)."""
    w0 = np.asarray(omega0, dtype=float)
    p = params
    coulomb_slope = p.tau_c / p.w_s * (1.0 - np.tanh(w0 / p.w_s) ** 2)
    return p.J / (p.K_t * p.K_e / p.R + p.c_v + coulomb_slope + 2.0 * p.b * np.abs(w0))


@checked(params=MOTOR)
def electrical_time_constant(params: MotorParams) -> np.ndarray:
    """``L / R``, s."""
    return params.L / params.R


@checked(voltage=Arg(), current=Arg())
def electrical_power(voltage, current) -> np.ndarray:
    """``V i``, W (negative when the motor regenerates)."""
    return np.asarray(voltage, dtype=float) * np.asarray(current, dtype=float)


@checked("params", voltage=ROTORS, current=ROTORS, params=MOTOR)
def supply_current(voltage, current, params: MotorParams) -> np.ndarray:
    """Current drawn from the supply through a lossless ESC, ``V i / V_s``, A."""
    return electrical_power(voltage, current) / params.V_s


@checked(params=MOTOR, dt=POSITIVE)
def check_step(params: MotorParams, dt: float) -> None:
    """Refuse a step at which RK4 on a dynamic current would be unstable (ValueError)."""
    bad = (params.kind == DC) & params.dynamic & (dt * params.R / params.L >= RK4_STABILITY)
    if np.any(bad):
        lim = float(np.min(RK4_STABILITY * params.L[bad] / params.R[bad]))
        raise InputError(f"dt={dt} s is too large for a dynamic motor current (L/R too small): use dt < {lim:.3g} s "
                         f"or current='quasi-static'")
