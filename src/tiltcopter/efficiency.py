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

__all__ = ["SingleTiltHover", "single_tilt_hover", "hover_cost"]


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
