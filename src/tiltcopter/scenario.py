"""Reference manoeuvres: the paper's Sec. 5 experiment as sampled reference trajectories.

A reference is a set of arrays over time (shape ``(T, ...)``), sampled on a fixed grid: the
position ``p_W`` with its velocity and acceleration, the attitude ``q_WB`` with its body rate
and acceleration, and the phase each sample belongs to.  Shapes are smooth (minimum-jerk,
quintic) so that a reference has continuous acceleration and angular acceleration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import InputError
from .model.rotations import euler_to_quat, quat_to_rot

__all__ = ["Reference", "PaperManoeuvre", "minimum_jerk"]


def minimum_jerk(t, t0: float, duration: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quintic 0 -> 1 over ``[t0, t0 + duration]``: value, first and second derivative (1/s, 1/s^2)."""
    s = np.clip((np.asarray(t, dtype=float) - t0) / duration, 0.0, 1.0)
    inside = (s > 0) & (s < 1)
    y = s**3 * (10 - 15 * s + 6 * s**2)
    dy = np.where(inside, 30 * s**2 * (1 - s) ** 2 / duration, 0.0)
    ddy = np.where(inside, 60 * s * (1 - s) * (1 - 2 * s) / duration**2, 0.0)
    return y, dy, ddy


@dataclass(frozen=True)
class Reference:
    """A sampled reference trajectory for one vehicle (arrays share the leading time axis)."""

    t: np.ndarray
    """s, (T,)."""
    p_W: np.ndarray
    """m, (T, 3)."""
    v_W: np.ndarray
    """m/s, (T, 3)."""
    a_W: np.ndarray
    """m/s^2, (T, 3)."""
    q_WB: np.ndarray
    """scalar-last, (T, 4)."""
    omega_B: np.ndarray
    """rad/s, body axes, (T, 3)."""
    rpy: np.ndarray
    """rad, (T, 3): roll, pitch, yaw of ``q_WB``."""
    phase: np.ndarray
    """int, (T,): index into ``phases``."""
    phases: tuple[str, ...]

    def every(self, step: int, count: int | None = None) -> Reference:
        """Every ``step``-th sample (e.g. on a log grid), the first ``count`` of them."""
        sl = slice(0, None if count is None else count * step, step)
        return Reference(self.t[sl], self.p_W[sl], self.v_W[sl], self.a_W[sl], self.q_WB[sl], self.omega_B[sl],
                         self.rpy[sl], self.phase[sl], self.phases)


@dataclass(frozen=True)
class PaperManoeuvre:
    """The paper's Sec. 5 manoeuvre: from rest and level, roll to ``roll`` (rad), hold, then
    fly ``distance`` m along a line in the body x-y plane at ``heading`` (rad) about z_B,
    holding the attitude, then hold the end point.

    Phase ``roll`` covers the roll shaping and its hold; phase ``translate`` the line and the
    final hold, as the paper's two phases (Figs. 15-16).
    """

    roll: float
    """Roll set-point, rad."""
    roll_time: float = 2.0
    """Duration of the roll shaping, s."""
    hold_time: float = 1.0
    """Hold after the roll, s."""
    move_time: float = 4.0
    """Duration of the line, s."""
    settle_time: float = 2.0
    """Hold at the end of the line, s."""
    distance: float = 1.0
    """Length of the line, m (paper: 1 m)."""
    heading: float = np.pi / 4
    """Direction of the line about z_B, rad (paper: 45 deg)."""
    start_W: tuple[float, float, float] = (0.0, 0.0, 1.0)
    """Initial position, m."""

    def __post_init__(self):
        def number(name, lo, hi, unit):
            val = getattr(self, name)
            ok = isinstance(val, (int, float, np.integer, np.floating)) and not isinstance(val, bool)
            if not (ok and np.isfinite(val) and lo <= val <= hi):
                raise InputError(f"PaperManoeuvre.{name} must be a number from {lo:g} to {hi:g} {unit}, got {val!r}")
        for name in ("roll_time", "hold_time", "move_time", "settle_time"):
            number(name, 1e-3, 3600.0, "s")
        number("roll", -np.pi / 2 - 1e-12, np.pi / 2 + 1e-12, "rad")
        number("distance", -1e3, 1e3, "m")
        number("heading", -2 * np.pi, 2 * np.pi, "rad")
        try:
            start = np.asarray(self.start_W, dtype=float)
        except (TypeError, ValueError):
            start = np.full(1, np.nan)
        if start.shape != (3,) or not np.all(np.abs(start) <= 1e4):
            raise InputError(f"PaperManoeuvre.start_W must be 3 finite coordinates within 10 km, m, got {self.start_W!r}")

    @property
    def duration(self) -> float:
        return self.roll_time + self.hold_time + self.move_time + self.settle_time

    @property
    def move_start(self) -> float:
        return self.roll_time + self.hold_time

    def direction_W(self) -> np.ndarray:
        """Unit direction of the line in the world: ``R_WB(roll) (cos h, sin h, 0)``."""
        R = quat_to_rot(euler_to_quat(self.roll, 0.0, 0.0))
        return R @ np.array([np.cos(self.heading), np.sin(self.heading), 0.0])

    def sample(self, dt: float) -> Reference:
        """The reference on the grid ``0, dt, ..., duration`` (s)."""
        ok = isinstance(dt, (int, float, np.integer, np.floating)) and not isinstance(dt, bool)
        if not (ok and np.isfinite(dt) and dt > 0):
            raise InputError(f"dt must be a positive step in s, got {dt!r}")
        from .memory import check_memory

        check_memory(8.0 * 30 * (self.duration / dt + 1), f"a reference of {self.duration / dt + 1:.3g} samples",
                     "give a larger dt")
        n = int(round(self.duration / dt))
        t = np.arange(n + 1) * dt
        r, dr, ddr = minimum_jerk(t, 0.0, self.roll_time)
        roll = self.roll * r
        zeros = np.zeros_like(t)
        q = euler_to_quat(roll, zeros, zeros)
        omega = np.stack([self.roll * dr, zeros, zeros], -1)
        s, ds, dds = minimum_jerk(t, self.move_start, self.move_time)
        u = self.direction_W() * self.distance
        p = np.asarray(self.start_W, dtype=float) + s[:, None] * u
        v = ds[:, None] * u
        a = dds[:, None] * u
        phase = (t >= self.move_start).astype(np.int64)
        rpy = np.stack([roll, zeros, zeros], -1)
        return Reference(t, p, v, a, q, omega, rpy, phase, ("roll", "translate"))
