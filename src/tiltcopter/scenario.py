"""Reference manoeuvres: the paper's Sec. 5 experiment, way-point flights at any attitude and the
rolled-tunnel passage of Sec. 3.1, as sampled reference trajectories.

A reference is a set of arrays over time (shape ``(T, ...)``), sampled on a fixed grid: the
position ``p_W`` with its velocity and acceleration, the attitude ``q_WB`` with its body rate
and acceleration, and the phase each sample belongs to.  Shapes are smooth (minimum-jerk,
quintic) so that a reference has continuous acceleration and angular acceleration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import InputError
from .model.rotations import euler_to_quat, quat_mul, quat_to_euler, quat_to_rot

__all__ = ["Reference", "PaperManoeuvre", "minimum_jerk", "Waypoint", "WaypointScenario", "RolledTunnel"]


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
    domega_B: np.ndarray | None = None
    """rad/s^2, body axes, (T, 3); ``None``: ``simulate`` differentiates ``omega_B``."""

    def every(self, step: int, count: int | None = None) -> Reference:
        """Every ``step``-th sample (e.g. on a log grid), the first ``count`` of them."""
        sl = slice(0, None if count is None else count * step, step)
        return Reference(self.t[sl], self.p_W[sl], self.v_W[sl], self.a_W[sl], self.q_WB[sl], self.omega_B[sl],
                         self.rpy[sl], self.phase[sl], self.phases,
                         None if self.domega_B is None else self.domega_B[sl])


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


def _quat_log(q) -> np.ndarray:
    """Rotation vector (rad) of a unit quaternion, the short way round."""
    q = np.asarray(q, dtype=float)
    if q[3] < 0:
        q = -q
    s = np.linalg.norm(q[:3])
    return np.zeros(3) if s < 1e-15 else 2 * np.arctan2(s, q[3]) * q[:3] / s


def _quat_exp(r) -> np.ndarray:
    """Unit quaternions of rotation vectors ``r`` (..., 3), rad."""
    r = np.asarray(r, dtype=float)
    th = np.linalg.norm(r, axis=-1, keepdims=True)
    k = np.where(th > 1e-15, np.sin(th / 2) / np.where(th > 1e-15, th, 1.0), 0.5)
    return np.concatenate([k * r, np.cos(th / 2)], axis=-1)


@dataclass(frozen=True)
class Waypoint:
    """A pose to reach: position ``p_W`` (m) and attitude, as ``rpy`` (roll, pitch, yaw; rad,
    ``R_Z(yaw) R_Y(pitch) R_X(roll)``) or ``q_WB`` (scalar-last; wins if given), in ``duration`` s
    from the previous way-point (``None``: the least minimum-jerk time within the scenario's
    limits).  ``phase`` names the segment that ends here."""

    p_W: tuple[float, float, float]
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    duration: float | None = None
    phase: str = "move"
    q_WB: tuple[float, float, float, float] | None = None

    def __post_init__(self):
        for name, n in (("p_W", 3), ("rpy", 3)):
            a = np.asarray(getattr(self, name), dtype=float)
            if a.shape != (n,) or not np.all(np.isfinite(a)):
                raise InputError(f"Waypoint.{name} must be {n} finite numbers, got {getattr(self, name)!r}")
        if self.q_WB is not None:
            q = np.asarray(self.q_WB, dtype=float)
            if q.shape != (4,) or not np.all(np.isfinite(q)) or abs(np.linalg.norm(q) - 1) > 1e-9:
                raise InputError(f"Waypoint.q_WB must be a unit quaternion (x, y, z, w), got {self.q_WB!r}")
        if self.duration is not None and not (np.isfinite(self.duration) and self.duration > 0):
            raise InputError(f"Waypoint.duration must be a positive time in s or None, got {self.duration!r}")

    @property
    def quaternion(self) -> np.ndarray:
        return np.asarray(self.q_WB, dtype=float) if self.q_WB is not None else euler_to_quat(*self.rpy)


# minimum-jerk peaks per unit distance: velocity 15/8 / T, acceleration 10 / sqrt(3) / T^2
_MJ_V, _MJ_A = 15.0 / 8.0, 10.0 / np.sqrt(3.0)


@dataclass(frozen=True)
class WaypointScenario:
    """A flight through way-points: from the first (at rest, t = 0) to each next in its
    ``duration``, position and attitude each shaped by one minimum-jerk profile per segment
    (the attitude along the geodesic: a fixed body axis), so velocity, acceleration, body rate
    and angular acceleration are continuous and zero at every way-point.

    A segment without a duration takes the least time in which its minimum-jerk peaks stay
    within ``max_speed`` (m/s), ``max_accel`` (m/s^2), ``max_rate`` (rad/s) and
    ``max_angular_accel`` (rad/s^2), and at least ``min_duration`` s.  ``obstacles``
    (``tiltcopter.obstacles`` objects) are part of the scenario.

    ``tilt_with_acceleration``: for an underactuated (traditional) vehicle, which can only
    accelerate by tilting its thrust, the way-points' attitude is turned by the least rotation
    that takes z_W to ``a_W + g z_W`` (differential flatness); its body rate and angular
    acceleration are then differentiated numerically on the sample grid.
    """

    waypoints: tuple[Waypoint, ...]
    max_speed: float = 0.5
    max_accel: float = 1.0
    max_rate: float = 1.0
    max_angular_accel: float = 2.0
    min_duration: float = 0.5
    obstacles: tuple = ()
    tilt_with_acceleration: bool = False
    gravity: float = 9.81
    """m/s^2, for ``tilt_with_acceleration``."""

    def __post_init__(self):
        wps = tuple(self.waypoints)
        if len(wps) < 2 or not all(isinstance(w, Waypoint) for w in wps):
            raise InputError("WaypointScenario.waypoints must be two or more Waypoint objects")
        object.__setattr__(self, "waypoints", wps)
        object.__setattr__(self, "obstacles", tuple(self.obstacles))
        for name in ("max_speed", "max_accel", "max_rate", "max_angular_accel", "min_duration"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise InputError(f"WaypointScenario.{name} must be positive, got {v!r}")

    def durations(self) -> np.ndarray:
        """Duration of each segment, s, (K - 1,)."""
        out = []
        for a, b in zip(self.waypoints[:-1], self.waypoints[1:]):
            if b.duration is not None:
                out.append(b.duration)
                continue
            dp = float(np.linalg.norm(np.subtract(b.p_W, a.p_W)))
            th = float(np.linalg.norm(_quat_log(quat_mul(a.quaternion * [-1, -1, -1, 1], b.quaternion))))
            out.append(max(self.min_duration, _MJ_V * dp / self.max_speed, np.sqrt(_MJ_A * dp / self.max_accel),
                           _MJ_V * th / self.max_rate, np.sqrt(_MJ_A * th / self.max_angular_accel)))
        return np.array(out)

    @property
    def duration(self) -> float:
        return float(np.sum(self.durations()))

    def times(self) -> np.ndarray:
        """Arrival time at each way-point, s, (K,)."""
        return np.concatenate([[0.0], np.cumsum(self.durations())])

    @property
    def initial_state(self) -> np.ndarray:
        """``x0`` (13,): at rest at the first way-point."""
        w = self.waypoints[0]
        return np.concatenate([np.asarray(w.p_W, float), w.quaternion, np.zeros(6)])

    def sample(self, dt: float) -> Reference:
        """The reference on the grid ``0, dt, ..., duration`` (s); each segment's samples are in
        the phase of the way-point it ends at (phases in order of first appearance)."""
        if not (np.isfinite(dt) and dt > 0):
            raise InputError(f"dt must be a positive step in s, got {dt!r}")
        tk = self.times()
        n = int(round(tk[-1] / dt))
        t = np.arange(n + 1) * dt
        seg = np.clip(np.searchsorted(tk, t, side="right") - 1, 0, len(tk) - 2)
        names = []
        for w in self.waypoints[1:]:
            if w.phase not in names:
                names.append(w.phase)
        T = t.size
        p, v, a = np.zeros((T, 3)), np.zeros((T, 3)), np.zeros((T, 3))
        q, w_B, dw_B = np.zeros((T, 4)), np.zeros((T, 3)), np.zeros((T, 3))
        phase = np.zeros(T, dtype=np.int64)
        for k in range(len(tk) - 1):
            m = seg == k
            A, B = self.waypoints[k], self.waypoints[k + 1]
            s, ds, dds = minimum_jerk(t[m], tk[k], tk[k + 1] - tk[k])
            dp = np.subtract(B.p_W, A.p_W)
            p[m] = np.asarray(A.p_W, float) + s[:, None] * dp
            v[m], a[m] = ds[:, None] * dp, dds[:, None] * dp
            qa = A.quaternion
            r = _quat_log(quat_mul(qa * [-1, -1, -1, 1], B.quaternion))     # body-fixed axis times angle
            q[m] = quat_mul(qa, _quat_exp(s[:, None] * r))
            w_B[m], dw_B[m] = ds[:, None] * r, dds[:, None] * r
            phase[m] = names.index(B.phase)
        if self.tilt_with_acceleration:
            f = a + np.array([0.0, 0.0, self.gravity])
            f /= np.linalg.norm(f, axis=1, keepdims=True)
            axis = np.cross([0.0, 0.0, 1.0], f)
            sn = np.linalg.norm(axis, axis=1, keepdims=True)
            ang = np.arctan2(sn, f[:, 2:3])
            q = quat_mul(_quat_exp(np.where(sn > 1e-15, axis / np.where(sn > 1e-15, sn, 1.0), 0.0) * ang), q)
            dq = np.gradient(q, t, axis=0)
            w_B = 2 * quat_mul(q * [-1, -1, -1, 1], dq)[:, :3]
            dw_B = np.gradient(w_B, t, axis=0)
        return Reference(t, p, v, a, q, w_B, quat_to_euler(q), phase, tuple(names), dw_B)


@dataclass(frozen=True)
class RolledTunnel:
    """Sec. 3.1 flown: a tunnel along x_W rolled by ``tunnel_roll`` (rad) about its axis, with
    a wall around its mouth (so a vehicle off the tunnel's line hits it), ``width`` x ``height`` x
    ``length`` m, entrance at ``x = 0`` and centre line at ``height_W`` m above the origin.

    The vehicle starts at rest, level, ``approach`` m before the entrance on the centre line
    (moved by ``offset``: m along the tunnel's side and up axes), at ``yaw`` (rad) about z_B
    (Sec. 3.1's 45 deg); turns in place to ``attitude`` (``"parallel"``: the body parallel to
    the walls, ``R_X(tunnel_roll) R_Z(yaw)``; ``"level"``: ``R_Z(yaw)``, tilted with the
    acceleration as a traditional quadrotor must fly); holds; flies along the axis to
    ``beyond`` m past the exit; holds.  Phases ``turn``, ``hold``, ``pass``, ``settle``.
    ``centred_for(vehicle)`` sets ``offset`` so that the vehicle's hover cross-section, which
    need not be symmetric about its centre of mass, is centred in the tunnel.
    """

    width: float
    height: float
    tunnel_roll: float = np.pi / 4
    length: float = 1.0
    yaw: float = np.pi / 4
    attitude: str = "parallel"
    approach: float = 0.6
    beyond: float = 0.6
    height_W: float = 1.0
    turn_time: float = 2.5
    hold_time: float = 1.0
    pass_time: float = 6.0
    settle_time: float = 1.0
    offset: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self):
        if not (len(self.offset) == 2 and np.all(np.isfinite(self.offset))):
            raise InputError(f"RolledTunnel.offset must be two finite lengths in m, got {self.offset!r}")
        if self.attitude not in ("parallel", "level"):
            raise InputError(f"RolledTunnel.attitude must be 'parallel' or 'level', got {self.attitude!r}")
        for name in ("width", "height", "length", "approach", "beyond", "turn_time", "hold_time", "pass_time",
                     "settle_time"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise InputError(f"RolledTunnel.{name} must be positive, got {v!r}")

    @property
    def q_WB(self) -> np.ndarray:
        """The attitude held through the tunnel."""
        yaw_q = euler_to_quat(0.0, 0.0, self.yaw)
        return quat_mul(euler_to_quat(self.tunnel_roll, 0.0, 0.0), yaw_q) if self.attitude == "parallel" else yaw_q

    @property
    def axes_W(self) -> tuple[np.ndarray, np.ndarray]:
        """The tunnel's side and up directions in the world."""
        g = self.tunnel_roll
        return np.array([0.0, np.cos(g), np.sin(g)]), np.array([0.0, -np.sin(g), np.cos(g)])

    def centred_for(self, vehicle) -> RolledTunnel:
        """This tunnel flown with the vehicle's hover cross-section (least-power trim at the held
        attitude; unchanged where the vehicle cannot hover there) centred between the walls."""
        from dataclasses import replace

        from .control.trim import trim
        from .passage import extent

        rpy = quat_to_euler(self.q_WB)
        t = trim(vehicle, *rpy)
        if not t.feasible:
            return replace(self, offset=(0.0, 0.0))
        kw = dict(roll=rpy[0], pitch=rpy[1], yaw=rpy[2])
        side, up = self.axes_W
        return replace(self, offset=tuple(-float(np.mean(extent(vehicle, t.alpha, t.beta, d, **kw))) for d in (side, up)))

    def obstacles(self):
        from .obstacles import Tunnel, Window

        c = (self.length / 2, 0.0, self.height_W)
        rpy = (self.tunnel_roll, 0.0, 0.0)
        return (Tunnel(c, self.length, self.width, self.height, rpy, name="tunnel"),
                Window((-0.011, 0.0, self.height_W), self.width, self.height, rpy, thickness=0.02,
                       frame=max(2.0, 2 * (self.width + self.height)), name="mouth"))

    def scenario(self) -> WaypointScenario:
        side, up = self.axes_W
        c = np.array([0.0, 0.0, self.height_W]) + self.offset[0] * side + self.offset[1] * up
        q0, q1 = euler_to_quat(0.0, 0.0, self.yaw), self.q_WB
        start, end = tuple(c + [-self.approach, 0, 0]), tuple(c + [self.length + self.beyond, 0, 0])
        return WaypointScenario((Waypoint(start, q_WB=tuple(q0)),
                                 Waypoint(start, q_WB=tuple(q1), duration=self.turn_time, phase="turn"),
                                 Waypoint(start, q_WB=tuple(q1), duration=self.hold_time, phase="hold"),
                                 Waypoint(end, q_WB=tuple(q1), duration=self.pass_time, phase="pass"),
                                 Waypoint(end, q_WB=tuple(q1), duration=self.settle_time, phase="settle")),
                                obstacles=self.obstacles(), tilt_with_acceleration=self.attitude == "level")
