"""The attitude envelope: over roll x pitch, where trim has margin and where the closed loop holds.

``envelope_map`` trims every grid point (``control.trim``: feasible, and feasible *with margin*,
``TrimResult.has_margin``) and flies every point in one batched ``simulate`` call: from level
hover the built-in controller tilts to the attitude along a minimum-jerk profile in
``tilt_time`` s and holds it for ``hold_time`` s.  A point *holds* when its flight finishes
inside the envelope and its largest position and attitude errors over the whole flight stay
below ``HOLD_LIMITS``.

Where trim has no margin the attitude is *refused*: the map's ``status`` is ``refused`` with
trim's reason (a joint near its stop, a rotor near its thrust limit, no hover at all) whatever
the flight did, and ``check_attitude`` raises ``InputError`` with that reason, for a caller
that must not command such an attitude.  Those points are flown anyway, so that the map shows
what the refusal avoids (``held``).  ``status`` is ``held`` where trim has margin and the
flight held, and ``lost`` where trim has margin and the flight did not: the claim "stable
wherever trim has margin" fails exactly at the ``lost`` points.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from .control.trim import SERVO_MARGIN_MIN, THRUST_MARGIN_MIN, trim
from .errors import InputError

__all__ = ["envelope_angles_deg", "envelope_map", "check_attitude", "HOLD_LIMITS", "MAX_POINTS"]

HOLD_LIMITS = {"max_position_error_m": 0.1, "max_attitude_error_rad": 0.1}
"""A hold is *held* when its largest errors over the whole flight (tilt and hold) stay below
these (m, rad).  Inside the envelope the built-in controller holds to millimetres and a few
mrad; a vehicle that tumbles or drifts away is far beyond them."""
MAX_POINTS = 2000
"""Most grid points one map flies (one batch)."""
GROUND_BELOW_START = 1.0
"""m below the start: a vehicle that falls to it stops as ``hit_ground`` (as ``sweep``)."""


def envelope_angles_deg(step_deg: float = 15.0, edge_deg: float = 75.0, edge_step_deg: float = 5.0) -> np.ndarray:
    """The grid of one axis, deg: multiples of ``step_deg`` over -90..90, and finer, multiples of
    ``edge_step_deg``, beyond ``+-edge_deg``, where the servos near their stops; both ends included."""
    for name, x in (("step_deg", step_deg), ("edge_step_deg", edge_step_deg)):
        if not (isinstance(x, (int, float)) and math.isfinite(x) and 0 < x <= 180):
            raise InputError(f"{name} must be a step in deg above 0 to 180, got {x!r}")
    if not (isinstance(edge_deg, (int, float)) and 0 <= edge_deg <= 90):
        raise InputError(f"edge_deg must be from 0 to 90 deg, got {edge_deg!r}")
    coarse = np.arange(0.0, 90.0 + 1e-9, step_deg)
    fine = np.arange(0.0, 90.0 + 1e-9, edge_step_deg)
    half = np.union1d(np.union1d(coarse, fine[fine >= edge_deg - 1e-9]), [90.0])
    return np.round(np.union1d(-half, half), 9) + 0.0       # + 0.0: no -0.0 in tables


def check_attitude(vehicle, roll: float, pitch: float, yaw: float = 0.0, *, servo_margin: float = SERVO_MARGIN_MIN,
                   thrust_margin: float = THRUST_MARGIN_MIN):
    """The trim at ``(roll, pitch, yaw)`` (rad) if it has margin; else ``InputError`` with the reason."""
    t = trim(vehicle, roll, pitch, yaw)
    if not t.has_margin(servo_margin, thrust_margin):
        raise InputError(f"attitude roll {math.degrees(roll):g} deg, pitch {math.degrees(pitch):g} deg refused for "
                         f"{vehicle.name!r}: {t.margin_reason(servo_margin, thrust_margin)}")
    return t


def _attitude_error(q, q_ref) -> np.ndarray:
    """Rotation angle between two (..., 4) quaternions, rad."""
    d = np.abs(np.sum(q * q_ref, axis=-1))
    return 2.0 * np.arccos(np.clip(d, 0.0, 1.0))


def envelope_map(vehicle=None, roll_deg: Sequence[float] | None = None, pitch_deg: Sequence[float] | None = None, *,
                 tilt_time: float = 2.0, hold_time: float = 2.0, servo_margin: float = SERVO_MARGIN_MIN,
                 thrust_margin: float = THRUST_MARGIN_MIN, sensors: bool = True, noise: bool = True, seed: int = 0,
                 dt: float = 1e-3, log_rate: float = 100.0) -> dict:
    """Trim margins and a closed-loop hold at every roll x pitch (deg; default ``envelope_angles_deg()``).

    Returns ``{"vehicle", "roll_deg", "pitch_deg", "thresholds", "hold_limits", "points"}``,
    ``points`` one dict per (roll, pitch), roll-major: ``roll_deg``, ``pitch_deg``,
    ``trim_feasible``, ``has_margin``, ``servo_margin_deg``, ``thrust_margin_N``,
    ``total_thrust_margin_N``, ``servo_rate_margin_rad_s``, ``held``, ``flight_status``,
    ``max_position_error_m``, ``max_attitude_error_rad``, ``status`` (``held``, ``lost`` or
    ``refused``) and ``reason`` (empty unless refused).  Every point flies in one ``simulate``
    batch with seed ``seed + index``.  The module docstring gives the criteria.
    """
    from .engine import simulate
    from .scenario import Waypoint, WaypointScenario
    from .vehicle import Vehicle

    vehicle = Vehicle.from_preset("double-tilt") if vehicle is None else vehicle
    rolls = envelope_angles_deg() if roll_deg is None else np.asarray(roll_deg, dtype=float).ravel()
    pitches = envelope_angles_deg() if pitch_deg is None else np.asarray(pitch_deg, dtype=float).ravel()
    for name, a in (("roll_deg", rolls), ("pitch_deg", pitches)):
        if a.size == 0 or not np.all(np.isfinite(a)) or np.any(np.abs(a) > 90.0):
            raise InputError(f"{name} must be one or more finite angles from -90 to 90 deg")
    n = rolls.size * pitches.size
    if n > MAX_POINTS:
        raise InputError(f"{rolls.size} rolls x {pitches.size} pitches is {n} points; a map flies at most "
                         f"{MAX_POINTS} (a larger step)")
    for name, x in (("tilt_time", tilt_time), ("hold_time", hold_time)):
        if not (isinstance(x, (int, float)) and math.isfinite(x) and x > 0):
            raise InputError(f"{name} must be a positive time in s, got {x!r}")
    grid = [(float(r), float(p)) for r in rolls for p in pitches]
    trims = [trim(vehicle, math.radians(r), math.radians(p)) for r, p in grid]
    start = (0.0, 0.0, 0.0)
    scen = [WaypointScenario((Waypoint(start), Waypoint(start, (math.radians(r), math.radians(p), 0.0), tilt_time, "tilt"),
                              Waypoint(start, (math.radians(r), math.radians(p), 0.0), hold_time, "hold")))
            for r, p in grid]
    refs = [s.sample(dt) for s in scen]
    res = simulate([vehicle] * n, scen[0].duration, dt=dt, x0=np.array([s.initial_state for s in scen]),
                   reference=refs, sensors=sensors, noise=noise, seeds=seed + np.arange(n), log_rate=log_rate,
                   bound=10.0, max_rate=50.0, ground_z=start[2] - GROUND_BELOW_START)
    every = int(round(1.0 / (log_rate * dt)))
    points = []
    for b, ((r, p), t) in enumerate(zip(grid, trims)):
        st = res.state[b]
        ref = refs[b].every(every, st.shape[0])
        T = len(ref.t)
        status, _ = res.exit_status(b)
        finished = status.name == "FINISHED"
        if finished:
            e_p = float(np.max(np.linalg.norm(st[:T, :3] - ref.p_W, axis=1)))
            e_q = float(np.max(_attitude_error(st[:T, 3:7], ref.q_WB)))
        else:
            e_p = e_q = math.inf
        held = bool(finished and e_p < HOLD_LIMITS["max_position_error_m"]
                    and e_q < HOLD_LIMITS["max_attitude_error_rad"])
        margin = t.has_margin(servo_margin, thrust_margin)
        points.append({"roll_deg": r, "pitch_deg": p, "trim_feasible": t.feasible, "has_margin": margin,
                       "servo_margin_deg": math.degrees(t.servo_margin), "thrust_margin_N": t.thrust_margin,
                       "total_thrust_margin_N": t.total_thrust_margin,
                       "servo_rate_margin_rad_s": t.servo_rate_margin,
                       "held": held, "flight_status": status.name.lower(),
                       "max_position_error_m": e_p, "max_attitude_error_rad": e_q,
                       "status": ("held" if held else "lost") if margin else "refused",
                       "reason": "" if margin else t.margin_reason(servo_margin, thrust_margin)})
    return {"vehicle": vehicle.name, "roll_deg": rolls.tolist(), "pitch_deg": pitches.tolist(),
            "thresholds": {"servo_margin_deg": math.degrees(servo_margin), "thrust_margin_per_rotor_weight": thrust_margin},
            "hold_limits": dict(HOLD_LIMITS), "tilt_time_s": float(tilt_time), "hold_time_s": float(hold_time),
            "points": points}
