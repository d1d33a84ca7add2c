"""Hover efficiency per architecture (paper Sec. 2.4, Fig. 5).

Two views of the same question:

* the paper's closed form for a single-tilt quadrotor hovering at roll ``phi`` with two
  rotors tilted by ``beta`` (Eq. 25, with Eq. 26's missing parentheses restored):
  ``2 F1 sin(phi + beta) + 2 F2 cos(phi) = m g`` and ``2 F1 cos(phi + beta) - 2 F2 sin(phi) = 0``,
  whose solution is ``F1 = m g sin(phi) / (2 cos beta)``, ``F2 = m g cos(phi + beta) / (2 cos beta)``;
* the exact least-power hover of any vehicle at any attitude, from ``tiltcopter.trim``, which
  also honours torque balance, drag torques and joint limits.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import InputError

__all__ = ["SingleTiltHover", "single_tilt_hover", "hover_cost", "momentum_power", "fig5_data", "hover_map",
           "opposed_force"]


@dataclass(frozen=True)
class SingleTiltHover:
    """Eq. (25)-(26) solved; arrays broadcast over ``phi`` and ``beta``."""

    F_T1: np.ndarray
    """Thrust of each tilted rotor, N (negative: the rotor would have to push the other way)."""
    F_T2: np.ndarray
    """Thrust of each rotor fixed to the body, N."""
    F_H: np.ndarray
    """``2 |F_T1| cos(phi + beta)``: the horizontal force the rotors spend against each other, N."""
    F_T: np.ndarray
    """``2 |F_T1| + 2 |F_T2|``: total thrust, N."""


def single_tilt_hover(phi, beta, mass: float = 1.0, gravity: float = 9.81) -> SingleTiltHover:
    """Solve Eq. (25) for roll ``phi`` and tilt ``beta`` (rad), for a ``mass`` kg vehicle.

    ``beta`` is the tilted rotors' angle from the body's x-y plane, so ``phi + beta = pi/2``
    points them straight up.  Raises ``ValueError`` where ``cos(beta) = 0`` (tilted rotors along
    the body z axis: Eq. 25 has no hover unless ``phi = 0``).
    """
    phi, beta = np.broadcast_arrays(np.asarray(phi, dtype=float), np.asarray(beta, dtype=float))
    cb = np.cos(beta)
    if np.any(np.abs(cb) < 1e-12):
        raise InputError("beta = +-90 deg leaves Eq. (25) without a solution at non-zero roll; choose another tilt")
    w = mass * gravity
    F1 = w * np.sin(phi) / (2 * cb)
    F2 = w * np.cos(phi + beta) / (2 * cb)
    FH = 2 * np.abs(F1) * np.cos(phi + beta)
    FT = 2 * np.abs(F1) + 2 * np.abs(F2)
    return SingleTiltHover(F1, F2, FH, FT)


def hover_cost(vehicles, roll_deg, pitch_deg=0.0) -> list[dict]:
    """Least-power hover of each vehicle at each roll (deg): one record per pair with
    ``vehicle``, ``architecture``, ``roll_deg``, ``feasible``, ``total_thrust_N``,
    ``thrust_to_weight`` and ``power_W`` (momentum theory)."""
    from .control.trim import trim

    try:
        rolls = np.asarray(roll_deg, dtype=float).ravel()
        pitch_deg = float(pitch_deg)
    except (TypeError, ValueError):
        raise InputError(f"roll_deg and pitch_deg must be numbers of degrees, got {roll_deg!r}, {pitch_deg!r}") from None
    out = []
    for v in vehicles:
        for r in rolls:
            t = trim(v, float(np.radians(r)), float(np.radians(pitch_deg)), 0.0)
            out.append({
                "vehicle": v.name, "architecture": v.architecture, "roll_deg": float(r),
                "feasible": bool(t.feasible), "total_thrust_N": float(t.total_thrust),
                "thrust_to_weight": float(t.total_thrust / v.weight), "power_W": float(t.power),
            })
    return out


def momentum_power(thrust, diameter, air_density: float = 1.225) -> np.ndarray:
    """Momentum-theory power ``|T|^1.5 / sqrt(2 rho pi d^2 / 4)`` of rotors of thrust ``T`` (N)
    and diameter ``d`` (m), summed over the last axis, W (the measure ``trim`` minimises)."""
    T = np.abs(np.asarray(thrust, dtype=float))
    return np.sum(T**1.5 / np.sqrt(2 * air_density * np.pi * np.asarray(diameter, dtype=float) ** 2 / 4), axis=-1)


def opposed_force(vehicle, roll, pitch, yaw, alpha, beta, thrust) -> float:
    """The paper's ``F_H`` for any hover: half the sum of the rotors' horizontal thrust
    components (N), i.e. the horizontal force the rotors spend against each other.  In Eq. (25)'s
    configuration it is ``2 |F_T1| cos(phi + beta)`` (Eq. 26)."""
    from .model.kinematics import thrust_direction
    from .model.rotations import euler_to_quat, quat_to_rot

    R_WB = quat_to_rot(euler_to_quat(roll, pitch, yaw))
    f_W = (np.asarray(thrust, dtype=float)[:, None] * thrust_direction(vehicle, alpha, beta)) @ R_WB.T
    return float(0.5 * np.sum(np.hypot(f_W[:, 0], f_W[:, 1])))


def fig5_data(vehicle=None, roll_deg=np.arange(0.0, 61.0, 2.5), tilt_deg=(0.0, 15.0, 30.0, 45.0, 60.0, 75.0),
              mass: float = 1.0, gravity: float = 9.81) -> dict:
    """The data of Fig. 5: Eq. (25)'s ``F_H`` and ``F_T`` (N, shape (tilts, rolls)) of a ``mass``
    kg single-tilt quadrotor, the double-tilt line (``F_H = 0``, ``F_T = m g``), and, for the
    single-tilt ``vehicle`` (default the ``single-tilt`` preset), the exact least-power trim at
    each roll (``trim_F_T``, ``trim_F_H``, ``trim_power_W``; NaN where it cannot hover) beside
    Eq. (25)'s least power over the tilt (``eq25_best_power_W``, ``eq25_best_tilt_deg``), both by
    momentum theory with the vehicle's rotors.  Eq. (25) is solved at the vehicle's own mass
    for the trim comparison (``eq25_*``) and at ``mass`` for the curves."""
    from .control.trim import trim
    from .vehicle import Vehicle

    v = Vehicle.from_preset("single-tilt") if vehicle is None else vehicle
    roll_deg = np.asarray(roll_deg, dtype=float)
    tilt_deg = np.asarray(tilt_deg, dtype=float)
    if roll_deg.ndim != 1 or tilt_deg.ndim != 1 or not (np.all(np.isfinite(roll_deg)) and np.all(np.isfinite(tilt_deg))):
        raise InputError("roll_deg and tilt_deg must be finite 1-D sequences of angles in deg")
    phi, beta = np.meshgrid(np.radians(roll_deg), np.radians(tilt_deg))
    h = single_tilt_hover(phi, beta, mass=mass, gravity=gravity)
    d = v.arms[0].rotor.diameter
    # Eq. (25)'s least power over the tilt, on a fine grid short of the singular 90 deg
    fine = np.radians(np.linspace(0.0, 89.9, 1800))
    hv = single_tilt_hover(np.radians(roll_deg)[None, :], fine[:, None], mass=v.mass, gravity=v.gravity)
    P25 = momentum_power(np.stack([hv.F_T1, hv.F_T1, hv.F_T2, hv.F_T2], -1), d)
    best = np.argmin(P25, axis=0)
    out = {"roll_deg": roll_deg, "tilt_deg": tilt_deg, "mass": mass, "weight_N": mass * gravity, "F_H": h.F_H,
           "F_T": h.F_T, "double_F_H": np.zeros_like(roll_deg), "double_F_T": np.full_like(roll_deg, mass * gravity),
           "vehicle": v.name, "vehicle_weight_N": v.weight,
           "eq25_best_power_W": P25[best, np.arange(roll_deg.size)], "eq25_best_tilt_deg": np.degrees(fine[best])}
    cols = {k: np.full(roll_deg.size, np.nan) for k in ("trim_F_T", "trim_F_H", "trim_power_W")}
    for j, r in enumerate(np.radians(roll_deg)):
        t = trim(v, float(r), 0.0, 0.0)
        if t.feasible:
            cols["trim_F_T"][j] = t.total_thrust
            cols["trim_F_H"][j] = opposed_force(v, float(r), 0.0, 0.0, t.alpha, t.beta, t.thrust)
            cols["trim_power_W"][j] = t.power
    out.update(cols)
    return out


def hover_map(vehicle, roll_deg, pitch_deg, yaw_deg: float = 0.0) -> dict:
    """Least hover thrust and power over a roll x pitch grid (deg): ``feasible`` (R, P) bool,
    ``thrust_to_weight`` and ``power_W`` (R, P), NaN where the vehicle cannot hover there."""
    from .control.trim import trim

    roll_deg = np.asarray(roll_deg, dtype=float)
    pitch_deg = np.asarray(pitch_deg, dtype=float)
    if roll_deg.ndim != 1 or pitch_deg.ndim != 1 or not (np.all(np.isfinite(roll_deg)) and np.all(np.isfinite(pitch_deg))):
        raise InputError("roll_deg and pitch_deg must be finite 1-D sequences of angles in deg")
    shape = (roll_deg.size, pitch_deg.size)
    ok = np.zeros(shape, dtype=bool)
    tw, pw = np.full(shape, np.nan), np.full(shape, np.nan)
    for i, r in enumerate(np.radians(roll_deg)):
        for j, p in enumerate(np.radians(pitch_deg)):
            t = trim(vehicle, float(r), float(p), float(np.radians(yaw_deg)))
            if t.feasible:
                ok[i, j], tw[i, j], pw[i, j] = True, t.total_thrust / vehicle.weight, t.power
    return {"vehicle": vehicle.name, "architecture": vehicle.architecture, "roll_deg": roll_deg,
            "pitch_deg": pitch_deg, "feasible": ok, "thrust_to_weight": tw, "power_W": pw}
