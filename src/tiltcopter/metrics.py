"""Tracking metrics per phase (paper Figs. 15-16): RMS and maximum errors, settling, actuators."""

from __future__ import annotations

import numpy as np

from .model.rotations import quat_mul, quat_to_euler
from .scenario import Reference

__all__ = ["attitude_error_angle", "tracking_errors", "phase_metrics", "unit_of", "json_record", "RECORD_UNITS", "NESTED",
           "CONTACT_UNITS", "point_unit"]


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def attitude_error_angle(q_WB, q_ref) -> np.ndarray:
    """Angle of the rotation from the reference to the actual attitude, rad, in [0, pi]."""
    q_ref = np.asarray(q_ref, dtype=float)
    conj = q_ref * np.array([-1.0, -1.0, -1.0, 1.0])
    e = quat_mul(conj, q_WB)
    return 2 * np.arctan2(np.linalg.norm(e[..., :3], axis=-1), np.abs(e[..., 3]))


def tracking_errors(p_W, q_WB, ref: Reference) -> dict[str, np.ndarray]:
    """Errors over time: ``x, y, z`` (m, world axes), ``roll, pitch, yaw`` (rad, wrapped),
    ``position`` (m, norm) and ``attitude`` (rad, geodesic angle). Arrays of shape ``(T,)``."""
    dp = np.asarray(p_W) - ref.p_W
    drpy = _wrap(quat_to_euler(q_WB) - ref.rpy)
    return {
        "x": dp[:, 0], "y": dp[:, 1], "z": dp[:, 2],
        "roll": drpy[:, 0], "pitch": drpy[:, 1], "yaw": drpy[:, 2],
        "position": np.linalg.norm(dp, axis=-1),
        "attitude": attitude_error_angle(q_WB, ref.q_WB),
    }


def _settling_time(t, err, band, start):
    """First time after ``start`` from which |err| stays within ``band``; ``inf`` if never."""
    outside = np.flatnonzero(np.abs(err) > band)
    if outside.size == 0:
        return 0.0
    last = outside[-1]
    if last + 1 >= len(t):
        return float("inf")
    return float(max(t[last + 1] - start, 0.0))


def phase_metrics(t, p_W, q_WB, ref: Reference, *, omega=None, alpha=None, beta=None,
                  thrust=None, power=None, settle_band=(0.01, 0.02)) -> dict[str, dict[str, float]]:
    """Metrics per phase of ``ref`` (keys are the phase names, plus ``all``).

    Parameters: ``t`` (T,) s; ``p_W`` (T, 3) m; ``q_WB`` (T, 4); optional per rotor ``omega``
    (T, N) rad/s, ``alpha``/``beta`` (T, N) rad, ``thrust`` (T, N) N, ``power`` (T,) W drawn
    from the supply; ``settle_band`` (m, rad) for the settling times.
    Each phase gets ``rms_<e>`` and ``max_<e>`` for e in x, y, z, roll, pitch, yaw, position,
    attitude; settling times; and peaks of the actuator series given.
    """
    t = np.asarray(t, dtype=float)
    err = tracking_errors(p_W, q_WB, ref)
    out: dict[str, dict[str, float]] = {}
    masks = {name: ref.phase == i for i, name in enumerate(ref.phases)}
    masks["all"] = np.ones_like(ref.phase, dtype=bool)
    dt = np.diff(t, prepend=t[0])
    for name, m in masks.items():
        r: dict[str, float] = {}
        for key, e in err.items():
            r[f"rms_{key}"] = float(np.sqrt(np.mean(e[m] ** 2)))
            r[f"max_{key}"] = float(np.max(np.abs(e[m])))
        start = float(t[m][0])
        r["settling_time_position"] = _settling_time(t[m], err["position"][m], settle_band[0], start)
        r["settling_time_attitude"] = _settling_time(t[m], err["attitude"][m], settle_band[1], start)
        if omega is not None:
            r["peak_rotor_speed"] = float(np.max(np.abs(np.asarray(omega)[m])))
        for label, ang in (("alpha", alpha), ("beta", beta)):
            if ang is not None:
                a = np.asarray(ang)
                rate = np.gradient(a, t, axis=0)
                r[f"min_{label}"] = float(np.min(a[m]))
                r[f"max_{label}"] = float(np.max(a[m]))
                r[f"peak_{label}_rate"] = float(np.max(np.abs(rate[m])))
        if thrust is not None:
            total = np.sum(np.abs(np.asarray(thrust)), axis=-1)
            r["mean_total_thrust"] = float(np.mean(total[m]))
            r["peak_total_thrust"] = float(np.max(total[m]))
        if power is not None:
            r["energy"] = float(np.sum(np.asarray(power)[m] * dt[m]))
        out[name] = r
    return out


# ---- records as JSON: units and non-finite values ---------------------------------------
_ERROR_UNITS = {"x": "m", "y": "m", "z": "m", "position": "m", "roll": "rad", "pitch": "rad", "yaw": "rad",
                "attitude": "rad", "alpha": "rad", "beta": "rad"}
_PHASE_UNITS = {"settling_time_position": "s", "settling_time_attitude": "s", "peak_rotor_speed": "rad/s",
                "min_alpha": "rad", "min_beta": "rad", "peak_alpha_rate": "rad/s", "peak_beta_rate": "rad/s",
                "mean_total_thrust": "N", "peak_total_thrust": "N", "energy": "J"}
_TEXT = ("setup", "allocator", "status", "vehicle")
RECORD_UNITS = {"roll_deg": "deg", "exit_time_s": "s", "max_position_error_m": "m", "max_attitude_error_rad": "rad",
                "stable": "bool", "time_s": "s", "least_clearance_m": "m", "final_error_m": "m", "passed": "bool"}
"""The schema of a sweep record's keys (``sweep.roll_sweep``), with ``unit_of`` for the per-phase ones:
``rms_<phase>_<e>`` and ``max_<phase>_<e>`` are m for e in x, y, z, position and rad for roll,
pitch, yaw, attitude, alpha, beta; ``<phase>_settling_time_position|attitude`` s,
``<phase>_peak_rotor_speed`` rad/s, ``<phase>_min_alpha|beta`` rad, ``<phase>_peak_alpha|beta_rate``
rad/s, ``<phase>_mean|peak_total_thrust`` N, ``<phase>_energy`` J; ``setup``, ``allocator``,
``status`` and ``vehicle`` are text.  A scenario-file flight (``flight``) adds ``time_s`` (when it
stopped), ``least_clearance_m``, ``final_error_m`` and ``passed``.  The keys holding objects are
``NESTED``'s: ``units``, ``null_reasons``, ``contact`` (``CONTACT_UNITS``) and a scenario sweep's
``point`` (``point_unit``).  ``tables.write_records`` flattens them to dotted columns
(``contact.time_s``, ``point.reference.roll_deg``), which ``unit_of`` knows too."""

NESTED = {
    "units": "the unit of each numeric key of the record (this schema's, ``unit_of``)",
    "null_reasons": "why each key whose value is null has none",
    "contact": "null, or the flight's first contact with an obstacle (keys and units: CONTACT_UNITS)",
    "point": "a scenario sweep's point: the value of each axis, keyed by the scenario field it sets, in that "
             "field's unit (point_unit)",
}
"""The record keys whose values are objects, and what they hold."""

CONTACT_UNITS = {"time_s": "s", "part": "text", "obstacle": "text"}
"""``contact``: when (s), which part of the vehicle (``hull`` or a rotor) and which obstacle (its name)."""

_SUFFIX_UNITS = {"_deg": "deg", "_rad": "rad", "_m": "m", "_s": "s", "_hz": "Hz", "_mps": "m/s", "_kg": "kg"}
_TEXT_FIELDS = ("setup", "allocator", "preset", "file", "kind", "attitude", "turbulence", "name", "method", "current")


def point_unit(path: str) -> str:
    """The unit of a scenario sweep axis, from the scenario field it names (``reference.roll_deg``
    deg, ``controller.setup`` text, ``vehicle.overrides.body.mass`` kg); ``KeyError`` for a field
    whose unit its name does not give."""
    from .vehicle import LIMITS

    leaf = path.rsplit(".", 1)[-1]
    for suffix, unit in _SUFFIX_UNITS.items():
        if leaf.endswith(suffix):
            return unit
    if leaf in _TEXT_FIELDS:
        return "text"
    if leaf == "seed":
        return "1"
    units = {u for (_, f), (_, _, u) in LIMITS.items() if f == leaf}
    if len(units) == 1:
        return units.pop()
    raise KeyError(f"{path!r}: a sweep axis whose unit the schema does not know")


def unit_of(key: str) -> str:
    """The unit of a sweep record's key (see ``RECORD_UNITS``); ``KeyError`` for a key not in the schema."""
    if key in RECORD_UNITS:
        return RECORD_UNITS[key]
    if key in _TEXT:
        return "text"
    if key in NESTED:
        return "object"
    head, dot, rest = key.partition(".")
    if dot and head == "contact" and rest in CONTACT_UNITS:
        return CONTACT_UNITS[rest]
    if dot and head == "point":
        return point_unit(rest)
    head, _, rest = key.partition("_")
    if head in ("rms", "max") and "_" in rest:
        e = rest.split("_", 1)[1]
        if e in _ERROR_UNITS:
            return _ERROR_UNITS[e]
    for tail, unit in _PHASE_UNITS.items():
        if key.endswith("_" + tail) and key[: -len(tail) - 1]:
            return unit
    raise KeyError(f"{key!r} is not a key of the sweep record schema")


def json_record(rec: dict) -> dict:
    """``rec`` ready for strict JSON: every non-finite number becomes ``null``, and
    ``null_reasons`` says why per key (the flight stopped early, a phase never settled, ...)."""
    out, reasons = {}, {}
    stopped = rec.get("status") not in (None, "finished")
    for key, val in rec.items():
        if isinstance(val, float) and not np.isfinite(val):
            if stopped:
                t = rec.get("exit_time_s")
                at = f" at t = {t:g} s" if isinstance(t, float) and np.isfinite(t) else ""
                reasons[key] = f"no value: the flight stopped early ({rec['status']}{at})"
            elif "settling_time" in key:
                reasons[key] = "never settled inside the band before the phase ended"
            else:
                reasons[key] = f"not a finite number ({val})"
            val = None
        elif isinstance(val, np.generic):
            val = val.item()
        out[key] = val
    if reasons:
        out["null_reasons"] = reasons
    return out
