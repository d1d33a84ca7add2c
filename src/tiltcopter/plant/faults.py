"""In-flight faults of a rotor: a motor that fails (coasting or braking) or a servo that sticks.

A :class:`Fault` takes effect at its time ``time`` (s; the first plant step at or after it) and
lasts to the end of the flight:

* ``"coast"``: the ESC switches off, its bridge open: no current flows, so the motor makes no
  torque and the back-EMF brakes nothing; the rotor spins down on its own friction and the
  propeller's drag, ``J dw/dt = -tau_f(w) - b w|w|`` (``plant.motor``'s ``enabled=False``).
  A speed-lag or ideal motor's reference becomes 0.
* ``"brake"``: 0 V across the windings (shorted phases): the back-EMF drives a braking current
  ``-K_e w / R``; a speed-lag or ideal motor as ``"coast"``.
* ``"stuck-alpha"``, ``"stuck-beta"``: the joint's servo holds the angle it has at ``time``
  (travel and rate 0 from then on).

``told_after`` (s, or None): the controller is told the rotor is out that long after the fault;
None: never told (the controller's own detector, ``control.config.FaultConfig.speed_deficit``,
may take it out).  Once out, the built-in controller holds the vehicle on the others
(``FaultConfig``: the allocation from the present state, the attitude gains slowed).  A stuck
servo is not told (the allocator keeps commanding it; the angle it gets is the stuck one).

The compiled engine and the reference loop apply the same events (``fault_events``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError

__all__ = ["Fault", "FAULT_KINDS", "fault_events", "fault_lists"]

FAULT_KINDS = {"coast": 1, "brake": 2, "stuck-alpha": 3, "stuck-beta": 4}
TOLD = 5
"""Event code: the allocator told that the rotor is out."""


@dataclass(frozen=True)
class Fault:
    """Rotor ``rotor`` (0-based) fails at ``time`` (s) as ``kind``; see the module docstring."""

    rotor: int
    time: float
    kind: str = "coast"
    told_after: float | None = None

    def __post_init__(self):
        if self.kind not in FAULT_KINDS:
            raise InputError(f"fault kind {self.kind!r} is not one of {', '.join(FAULT_KINDS)}")
        if not (isinstance(self.rotor, (int, np.integer)) and not isinstance(self.rotor, bool) and self.rotor >= 0):
            raise InputError(f"fault rotor must be a rotor index 0, 1, ..., got {self.rotor!r}")
        if not (isinstance(self.time, (int, float, np.floating)) and math.isfinite(self.time) and self.time >= 0):
            raise InputError(f"fault time must be a finite time >= 0 in s, got {self.time!r}")
        if self.told_after is not None and not (isinstance(self.told_after, (int, float, np.floating))
                                                and math.isfinite(self.told_after) and self.told_after >= 0):
            raise InputError(f"fault told_after must be a delay >= 0 in s or None (never told), got {self.told_after!r}")
        if self.told_after is not None and self.kind.startswith("stuck"):
            raise InputError("a stuck servo is not told to the allocator; leave told_after None")


def fault_lists(faults, B: int) -> list[list[Fault]]:
    """``faults`` as one list per vehicle: None, a Fault, a list of Faults (every vehicle's), or a
    list of B lists (each vehicle its own)."""
    if faults is None:
        return [[] for _ in range(B)]
    if isinstance(faults, Fault):
        return [[faults] for _ in range(B)]
    fs = list(faults)
    if all(isinstance(f, Fault) for f in fs):
        return [fs for _ in range(B)]
    if len(fs) == B and all(isinstance(f, (list, tuple)) and all(isinstance(x, Fault) for x in f) for f in fs):
        return [list(f) for f in fs]
    raise InputError(f"faults must be a Fault, a list of Faults (every vehicle's) or a list of {B} lists of "
                     "Faults (one per vehicle)")


def fault_events(faults: list[Fault], n_rotors: int, dt: float) -> np.ndarray:
    """One vehicle's events ``(n, 3)``: step (the first at or after the time), rotor, code (the
    kinds' codes, and ``TOLD``), ordered by step."""
    rows = []
    for f in faults:
        if f.rotor >= n_rotors:
            raise InputError(f"fault rotor {f.rotor} does not exist: the vehicle has rotors 0..{n_rotors - 1}")
        rows.append((math.ceil(f.time / dt - 1e-9), f.rotor, FAULT_KINDS[f.kind]))
        if f.told_after is not None:
            rows.append((math.ceil((f.time + f.told_after) / dt - 1e-9), f.rotor, TOLD))
    rows.sort(key=lambda r: r[0])
    return np.array(rows, dtype=float).reshape(-1, 3)
