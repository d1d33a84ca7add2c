"""Obstacles and the vehicle's exact geometry against them (paper Sec. 3, flown).

Obstacles are boxes at any position and orientation; a rectangular tunnel is its four walls
and a window a wall with a rectangular hole (four boxes around it), each in a local frame
``R_Z(yaw) R_Y(pitch) R_X(roll)`` placed at ``center`` (world, m): a tunnel runs along its
local x, its width along local y and its height along local z (``roll`` turns it about its
axis); a window's wall is normal to local x, its hole ``width`` along y and ``height`` along z.

The vehicle is the union of convex parts (``passage`` module): the hull box, each arm (the
segment from its joint to the motor joint and the link to the propeller, zero thickness),
and each rotor's cone at its actual tilt.  The distance between every part and every box is
computed exactly by GJK on support functions, compiled with Numba: ``clearance`` along a
flight gives the least distance per sample with the part and box that realise it, zero on
contact (overlap).  ``check_flight`` turns the first contact into an exit status (the
obstacles exert no force, so stopping the flight there is exactly truncating its log).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Sequence

import numba as nb
import numpy as np

from .errors import InputError
from .model.kinematics import arm_joint_rotation, joint_angles, rotor_position, thrust_direction
from .model.rotations import euler_to_quat, quat_to_rot

__all__ = ["Box", "Tunnel", "Window", "Scene", "Clearance", "Contact", "vehicle_parts", "part_name", "clearance",
           "check_flight", "point_box_distance", "part_distances"]

BOX, SEGMENT, CONE = 0, 1, 2
_W = 15         # floats per shape row


def _vec3(x, name):
    a = np.asarray(x, dtype=float)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise InputError(f"{name} must be 3 finite numbers, got {x!r}")
    return a


def _positive(x, name):
    if not (isinstance(x, (int, float)) and math.isfinite(x) and x > 0):
        raise InputError(f"{name} must be a positive length in m, got {x!r}")


def _rotation(rpy) -> np.ndarray:
    r = _vec3(rpy, "rpy")
    return quat_to_rot(euler_to_quat(*r))


def _box_row(c, R, half) -> np.ndarray:
    return np.concatenate([c, np.asarray(R).reshape(9), half])


@dataclass(frozen=True)
class Box:
    """A solid box: ``size`` (m, local x, y, z) centred at ``center`` (m), turned by ``rpy`` (rad)."""

    center: tuple[float, float, float]
    size: tuple[float, float, float]
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    name: str = "box"

    def __post_init__(self):
        _vec3(self.center, "Box.center")
        s = _vec3(self.size, "Box.size")
        if np.any(s <= 0):
            raise InputError(f"Box.size must be positive lengths in m, got {self.size!r}")
        _vec3(self.rpy, "Box.rpy")

    def boxes(self) -> np.ndarray:
        return _box_row(np.asarray(self.center, float), _rotation(self.rpy), 0.5 * np.asarray(self.size, float))[None]


@dataclass(frozen=True)
class Tunnel:
    """A rectangular tunnel, inside ``width`` x ``height`` (m), ``length`` m along its axis, walls
    ``wall`` m thick; its axis is local x through ``center``, turned by ``rpy`` (rad)."""

    center: tuple[float, float, float]
    length: float
    width: float
    height: float
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    wall: float = 0.02
    name: str = "tunnel"

    def __post_init__(self):
        _vec3(self.center, "Tunnel.center")
        for n in ("length", "width", "height", "wall"):
            _positive(getattr(self, n), f"Tunnel.{n}")
        _vec3(self.rpy, "Tunnel.rpy")

    @property
    def R_WT(self) -> np.ndarray:
        """Tunnel axes in the world: columns axis, width, height directions."""
        return _rotation(self.rpy)

    def boxes(self) -> np.ndarray:
        R, c = self.R_WT, np.asarray(self.center, float)
        w, h, t, half_len = self.width / 2, self.height / 2, self.wall, self.length / 2
        rows = []
        for off, half in (((0, w + t / 2, 0), (half_len, t / 2, h + t)), ((0, -w - t / 2, 0), (half_len, t / 2, h + t)),
                          ((0, 0, h + t / 2), (half_len, w + t, t / 2)), ((0, 0, -h - t / 2), (half_len, w + t, t / 2))):
            rows.append(_box_row(c + R @ np.asarray(off, float), R, np.asarray(half, float)))
        return np.array(rows)


@dataclass(frozen=True)
class Window:
    """A wall ``thickness`` m thick and ``frame`` m square, normal to local x at ``center``, with a
    hole ``width`` (local y) x ``height`` (local z) m in its middle; turned by ``rpy`` (rad)."""

    center: tuple[float, float, float]
    width: float
    height: float
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    thickness: float = 0.02
    frame: float = 2.0
    name: str = "window"

    def __post_init__(self):
        _vec3(self.center, "Window.center")
        for n in ("width", "height", "thickness", "frame"):
            _positive(getattr(self, n), f"Window.{n}")
        if self.frame <= max(self.width, self.height):
            raise InputError(f"Window.frame ({self.frame} m) must exceed the hole ({self.width} x {self.height} m)")
        _vec3(self.rpy, "Window.rpy")

    def boxes(self) -> np.ndarray:
        R, c = _rotation(self.rpy), np.asarray(self.center, float)
        F, w, h, t = self.frame / 2, self.width / 2, self.height / 2, self.thickness / 2
        side = (F - w) / 2
        rows = []
        for off, half in (((0, w + side, 0), (t, side, F)), ((0, -w - side, 0), (t, side, F)),
                          ((0, 0, h + (F - h) / 2), (t, w, (F - h) / 2)), ((0, 0, -h - (F - h) / 2), (t, w, (F - h) / 2))):
            rows.append(_box_row(c + R @ np.asarray(off, float), R, np.asarray(half, float)))
        return np.array(rows)


@dataclass(frozen=True)
class Scene:
    """The obstacles of a scenario; ``boxes`` rows (K, 15) and ``owner`` (K,) the obstacle of each."""

    obstacles: tuple = ()
    boxes: np.ndarray = field(init=False, repr=False, compare=False)
    owner: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        obs = tuple(self.obstacles)
        if not all(isinstance(o, (Box, Tunnel, Window)) for o in obs):
            raise InputError("Scene.obstacles must be Box, Tunnel or Window objects")
        object.__setattr__(self, "obstacles", obs)
        rows = [o.boxes() for o in obs]
        object.__setattr__(self, "boxes", np.vstack(rows) if rows else np.zeros((0, _W)))
        object.__setattr__(self, "owner", np.concatenate([np.full(len(r), j) for j, r in enumerate(rows)])
                           .astype(np.int64) if rows else np.zeros(0, np.int64))

    def name_of(self, j: int) -> str:
        return f"{self.obstacles[j].name} {j}"


# ---- the vehicle's parts ---------------------------------------------------------------

def part_name(part: int, n_arms: int) -> str:
    """``hull``, ``arm i`` or ``rotor i`` for a part index of ``vehicle_parts``."""
    if part == 0:
        return "hull"
    if part <= n_arms:
        return f"arm {part - 1}"
    return f"rotor {part - 1 - n_arms}"


def vehicle_parts(vehicle, p_W, q_WB, alpha, beta) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The vehicle's convex parts in the world at ``T`` poses: ``(kinds (P,), rows (T, P, 15),
    part (P,))`` with ``p_W`` (T, 3) m, ``q_WB`` (T, 4), ``alpha``, ``beta`` (T, N) rad.

    Parts: the hull box, two segments per arm (joint to motor joint, motor joint to
    propeller), one cone per rotor; ``part`` maps each to 0 (hull), 1..N (arm i), N+1..2N (rotor i).
    """
    p = np.atleast_2d(np.asarray(p_W, dtype=float))
    q = np.atleast_2d(np.asarray(q_WB, dtype=float))
    T, N = p.shape[0], vehicle.n_arms
    a, b = joint_angles(vehicle, np.broadcast_to(alpha, (T, N)), np.broadcast_to(beta, (T, N)))
    R = quat_to_rot(q)                                              # (T, 3, 3)
    A = vehicle.arrays
    base = rotor_position(vehicle, a, b)                            # (T, N, 3) body
    axis = thrust_direction(vehicle, a, b)
    motor = A.offset + np.einsum("nij,tnj->tni", A.R_BA, np.einsum("tnij,nj->tni", arm_joint_rotation(a), A.L))
    to_W = lambda x: p[:, None, :] + np.einsum("tij,tnj->tni", R, x)    # noqa: E731
    radius = np.array([r.rotor.diameter / 2 for r in vehicle.arms])
    height = np.array([r.l[0] + r.rotor.clearance for r in vehicle.arms])
    P = 1 + 3 * N
    rows = np.zeros((T, P, _W))
    rows[:, 0, 0:3] = p
    rows[:, 0, 3:12] = R.reshape(T, 9)
    rows[:, 0, 12:15] = 0.5 * np.asarray(vehicle.body.size, dtype=float)
    j0 = to_W(np.broadcast_to(A.offset, (T, N, 3)))
    mW, bW = to_W(motor), to_W(base)
    rows[:, 1:1 + 2 * N:2, 0:3], rows[:, 1:1 + 2 * N:2, 3:6] = j0, mW
    rows[:, 2:2 + 2 * N:2, 0:3], rows[:, 2:2 + 2 * N:2, 3:6] = mW, bW
    rows[:, 1 + 2 * N:, 0:3] = bW
    rows[:, 1 + 2 * N:, 3:6] = np.einsum("tij,tnj->tni", R, axis)
    rows[:, 1 + 2 * N:, 6] = radius
    rows[:, 1 + 2 * N:, 7] = height
    kinds = np.array([BOX] + [SEGMENT] * (2 * N) + [CONE] * N, dtype=np.int64)
    part = np.array([0] + [1 + i for i in range(N) for _ in range(2)] + [1 + N + i for i in range(N)], dtype=np.int64)
    return kinds, rows, part


# ---- compiled geometry -----------------------------------------------------------------

@nb.njit(cache=True, inline="always")
def _support(kind, s, dx, dy, dz, out):
    """The point of shape ``s`` farthest along ``d``, into ``out`` (3,)."""
    if kind == BOX:
        out[0], out[1], out[2] = s[0], s[1], s[2]
        for i in range(3):
            # R is row-major in s[3:12]: box axis i is the column (s[3 + i], s[6 + i], s[9 + i])
            li = s[3 + i] * dx + s[6 + i] * dy + s[9 + i] * dz
            sg = s[12 + i] if li >= 0.0 else -s[12 + i]
            out[0] += sg * s[3 + i]
            out[1] += sg * s[6 + i]
            out[2] += sg * s[9 + i]
    elif kind == SEGMENT:
        if s[0] * dx + s[1] * dy + s[2] * dz >= s[3] * dx + s[4] * dy + s[5] * dz:
            out[0], out[1], out[2] = s[0], s[1], s[2]
        else:
            out[0], out[1], out[2] = s[3], s[4], s[5]
    else:
        ax, ay, az, r, h = s[3], s[4], s[5], s[6], s[7]
        na = dx * ax + dy * ay + dz * az
        px, py, pz = dx - na * ax, dy - na * ay, dz - na * az
        pn = math.sqrt(px * px + py * py + pz * pz)
        rx, ry, rz = s[0], s[1], s[2]
        if pn > 1e-300:
            rx += r * px / pn
            ry += r * py / pn
            rz += r * pz / pn
        apx, apy, apz = s[0] - h * ax, s[1] - h * ay, s[2] - h * az
        if rx * dx + ry * dy + rz * dz >= apx * dx + apy * dy + apz * dz:
            out[0], out[1], out[2] = rx, ry, rz
        else:
            out[0], out[1], out[2] = apx, apy, apz


@nb.njit(cache=True)
def _closest(S, n, lam_out, lam, idx, M):
    """Closest point to the origin of the hull of ``S[:n]`` (n <= 4): its barycentric weights in
    ``lam_out`` and the support set's size, the set moved to the front of ``S``.  Brute force over
    the faces: a face's affine projection with all weights positive; the least of those is the
    hull's closest point.  ``lam``, ``idx``, ``M`` are scratch (4,), (4,), (3, 4)."""
    best = np.inf
    best_mask = 0
    for mask in range(1, 1 << n):
        m = 0
        for i in range(n):
            if mask & (1 << i):
                idx[m] = i
                m += 1
        i0 = idx[0]
        ok = True
        lam[0] = 1.0
        k = m - 1
        if k > 0:
            # Gram system of the edges from p0: G mu = -E p0, by elimination with partial pivoting
            scale = 0.0
            for a in range(k):
                ia = idx[a + 1]
                r = 0.0
                for q in range(3):
                    r -= (S[ia, q] - S[i0, q]) * S[i0, q]
                M[a, 3] = r
                for c in range(k):
                    ic = idx[c + 1]
                    g = 0.0
                    for q in range(3):
                        g += (S[ia, q] - S[i0, q]) * (S[ic, q] - S[i0, q])
                    M[a, c] = g
                scale = max(scale, abs(M[a, a]))
            for col in range(k):
                piv = col
                for a in range(col + 1, k):
                    if abs(M[a, col]) > abs(M[piv, col]):
                        piv = a
                if not abs(M[piv, col]) > 1e-13 * scale:
                    ok = False
                    break
                if piv != col:
                    for c in range(4):
                        tmp = M[col, c]
                        M[col, c] = M[piv, c]
                        M[piv, c] = tmp
                for a in range(col + 1, k):
                    f = M[a, col] / M[col, col]
                    for c in range(col, 4):
                        M[a, c] -= f * M[col, c]
            if not ok:
                continue
            for a in range(k - 1, -1, -1):
                acc = M[a, 3]
                for c in range(a + 1, k):
                    acc -= M[a, c] * lam[c + 1]
                lam[a + 1] = acc / M[a, a]
                lam[0] -= lam[a + 1]
        for a in range(m):
            if lam[a] < -1e-12:
                ok = False
        if not ok:
            continue
        x0 = x1 = x2 = 0.0
        for a in range(m):
            w = max(lam[a], 0.0)
            x0 += w * S[idx[a], 0]
            x1 += w * S[idx[a], 1]
            x2 += w * S[idx[a], 2]
        d = x0 * x0 + x1 * x1 + x2 * x2
        if d < best:
            best = d
            best_mask = mask
            for a in range(4):
                lam_out[a] = 0.0
            for a in range(m):
                lam_out[idx[a]] = max(lam[a], 0.0)
    m = 0
    for i in range(n):
        if best_mask & (1 << i):
            for q in range(3):
                S[m, q] = S[i, q]
            lam_out[m] = lam_out[i]
            m += 1
    return m


@nb.njit(cache=True)
def _distance(kA, A, kB, B, tol, S, lam, scratch, idx, M, pa, pb, v):
    """Euclidean distance between convex shapes ``A`` and ``B`` (0 if they overlap), by GJK,
    accurate to ``tol`` m; the rest are scratch arrays (``_clearance_kernel``)."""
    _support(kA, A, 1.0, 0.0, 0.0, pa)
    _support(kB, B, -1.0, 0.0, 0.0, pb)
    for q in range(3):
        v[q] = pa[q] - pb[q]
    n = 0
    for _ in range(200):
        vv = v[0] * v[0] + v[1] * v[1] + v[2] * v[2]
        if vv <= tol * tol * 1e-6:
            return 0.0
        _support(kA, A, -v[0], -v[1], -v[2], pa)
        _support(kB, B, v[0], v[1], v[2], pb)
        w0, w1, w2 = pa[0] - pb[0], pa[1] - pb[1], pa[2] - pb[2]
        nv = math.sqrt(vv)
        if nv - (v[0] * w0 + v[1] * w1 + v[2] * w2) / nv <= tol:   # |v| bounds the distance above, v.w/|v| below
            return nv
        for i in range(n):
            if abs(S[i, 0] - w0) + abs(S[i, 1] - w1) + abs(S[i, 2] - w2) <= 1e-15:
                return nv
        S[n, 0], S[n, 1], S[n, 2] = w0, w1, w2
        n = _closest(S, n + 1, lam, scratch, idx, M)
        if n == 4:
            return 0.0
        v[0] = v[1] = v[2] = 0.0
        for i in range(n):
            for q in range(3):
                v[q] += lam[i] * S[i, q]
    return math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


@nb.njit(cache=True)
def _bound(kind, s, c):
    """A centre (into ``c``) and radius of a sphere around shape ``s``."""
    if kind == BOX:
        c[0], c[1], c[2] = s[0], s[1], s[2]
        return math.sqrt(s[12] ** 2 + s[13] ** 2 + s[14] ** 2)
    if kind == SEGMENT:
        for k in range(3):
            c[k] = 0.5 * (s[k] + s[3 + k])
        return 0.5 * math.sqrt((s[3] - s[0]) ** 2 + (s[4] - s[1]) ** 2 + (s[5] - s[2]) ** 2)
    h = s[7]
    for k in range(3):
        c[k] = s[k] - 0.5 * h * s[3 + k]
    return math.sqrt(s[6] ** 2 + 0.25 * h * h)


@nb.njit(cache=True)
def _clearance_kernel(kinds, rows, boxes, tol, dist, which_part, which_box):
    """Per sample the least part-box distance and the pair realising it (bounding spheres
    skip pairs that cannot beat the best so far)."""
    T, P = rows.shape[0], rows.shape[1]
    K = boxes.shape[0]
    cp, cb = np.zeros(3), np.zeros(3)
    S, M = np.zeros((4, 3)), np.zeros((3, 4))
    lam, scratch, idx = np.zeros(4), np.zeros(4), np.zeros(4, np.int64)
    pa, pb, v = np.zeros(3), np.zeros(3), np.zeros(3)
    rb = np.zeros(K)
    cbs = np.zeros((K, 3))
    for j in range(K):
        rb[j] = _bound(BOX, boxes[j], cb)
        cbs[j] = cb
    for t in range(T):
        best = np.inf
        bp, bk = -1, -1
        for p in range(P):
            rp = _bound(kinds[p], rows[t, p], cp)
            for j in range(K):
                lower = math.sqrt((cp[0] - cbs[j, 0]) ** 2 + (cp[1] - cbs[j, 1]) ** 2 + (cp[2] - cbs[j, 2]) ** 2) \
                    - rp - rb[j]
                if lower >= best:
                    continue
                d = _distance(kinds[p], rows[t, p], BOX, boxes[j], tol, S, lam, scratch, idx, M, pa, pb, v)
                if d < best:
                    best, bp, bk = d, p, j
        dist[t], which_part[t], which_box[t] = best, bp, bk


@nb.njit(cache=True)
def _pairs_kernel(kinds, rows, boxes, tol, out):
    """Every part-box distance at every sample, (T, P, K): no culling (the reference for tests)."""
    S, M = np.zeros((4, 3)), np.zeros((3, 4))
    lam, scratch, idx = np.zeros(4), np.zeros(4), np.zeros(4, np.int64)
    pa, pb, v = np.zeros(3), np.zeros(3), np.zeros(3)
    for t in range(rows.shape[0]):
        for p in range(rows.shape[1]):
            for j in range(boxes.shape[0]):
                out[t, p, j] = _distance(kinds[p], rows[t, p], BOX, boxes[j], tol, S, lam, scratch, idx, M, pa, pb, v)


def part_distances(vehicle, scene, p_W, q_WB, alpha, beta, *, tol: float = 1e-9) -> np.ndarray:
    """Distance (m) of every part (``vehicle_parts``) to every box of ``scene`` at ``T`` poses,
    (T, P, K); 0 for overlapping pairs."""
    if not isinstance(scene, Scene):
        scene = Scene(tuple(scene))
    kinds, rows, _ = vehicle_parts(vehicle, p_W, q_WB, alpha, beta)
    out = np.zeros(rows.shape[:2] + (len(scene.boxes),))
    _pairs_kernel(kinds, np.ascontiguousarray(rows), np.ascontiguousarray(scene.boxes), tol, out)
    return out


@dataclass(frozen=True)
class Clearance:
    """Least distance per sample between the vehicle and the obstacles."""

    distance: np.ndarray
    """m, (T,); 0 where a part overlaps an obstacle; inf without obstacles."""
    part: np.ndarray
    """(T,) part index (``part_name``) of the closest pair, -1 without obstacles."""
    obstacle: np.ndarray
    """(T,) obstacle index in the scene, -1 without obstacles."""


def clearance(vehicle, scene: Scene, p_W, q_WB, alpha, beta, *, tol: float = 1e-9) -> Clearance:
    """The vehicle's least distance to ``scene`` at ``T`` poses (``vehicle_parts`` for the
    arguments), exact to ``tol`` m."""
    if not isinstance(scene, Scene):
        scene = Scene(tuple(scene))
    kinds, rows, part = vehicle_parts(vehicle, p_W, q_WB, alpha, beta)
    if not np.all(np.isfinite(rows)):
        raise InputError("the poses and joint angles must be finite (cut a log at its exit before checking it)")
    T = rows.shape[0]
    dist = np.full(T, np.inf)
    wp, wb = np.full(T, -1, np.int64), np.full(T, -1, np.int64)
    if len(scene.boxes):
        _clearance_kernel(kinds, np.ascontiguousarray(rows), np.ascontiguousarray(scene.boxes), tol, dist, wp, wb)
    if not len(scene.boxes):                 # nothing to index the owners with
        return Clearance(dist, wp, wb)
    return Clearance(dist, np.where(wp >= 0, part[np.maximum(wp, 0)], -1),
                     np.where(wb >= 0, scene.owner[np.maximum(wb, 0)], -1))


def point_box_distance(points, box: Box) -> np.ndarray:
    """Exact distance (m) from points (..., 3) to a solid ``Box``: the brute-force reference."""
    R = _rotation(box.rpy)
    local = (np.asarray(points, dtype=float) - np.asarray(box.center, float)) @ R
    out = np.maximum(np.abs(local) - 0.5 * np.asarray(box.size, float), 0.0)
    return np.linalg.norm(out, axis=-1)


@dataclass(frozen=True)
class Contact:
    """A vehicle's first touch of an obstacle."""

    time: float
    """s."""
    part: str
    """``hull``, ``arm i`` or ``rotor i``."""
    obstacle: str
    """The obstacle's name and index in the scene."""


def check_flight(result, vehicles, scene):
    """Check a ``SimulationResult``'s logged flights against ``scene`` (one ``Scene`` or obstacle
    sequence for all, or a list of one ``Scene`` per vehicle): ``(result', contacts,
    least_clearance)``.  A vehicle that touched gets exit status ``CONTACT`` at the first logged
    sample with zero clearance, its later samples NaN; ``contacts`` lists a ``Contact`` or None
    per vehicle, ``least_clearance`` (B,) m over each flight (0 on contact).  Contacts are found
    at the log's samples: log at the plant rate for the finest check."""
    from .engine.simulate import ExitStatus
    from .vehicle import Vehicle

    B = result.n_vehicles
    if isinstance(scene, (list, tuple)) and scene and all(isinstance(s, Scene) for s in scene):
        scenes = list(scene)
    else:
        scenes = [scene if isinstance(scene, Scene) else Scene(tuple(scene))] * B
    vs = [vehicles] * B if isinstance(vehicles, Vehicle) else list(vehicles)
    if len(vs) != B or len(scenes) != B:
        raise InputError(f"give one vehicle and one scene, or {B} of each; got {len(vs)} and {len(scenes)}")
    status, exit_time = result.status.copy(), result.exit_time.copy()
    arrays = {k: getattr(result, k).copy() for k in ("state", "servo", "motor", "commands", "measurement", "reference",
                                                    "wrench")}
    contacts, least = [], np.full(result.n_vehicles, np.inf)
    for b, (v, scene) in enumerate(zip(vs, scenes)):
        N = v.n_arms
        st, sv = result.state[b], result.servo[b]
        ok = np.all(np.isfinite(st), axis=1) & np.all(np.isfinite(sv), axis=1)
        idx = np.flatnonzero(ok)
        if idx.size == 0:
            contacts.append(None)
            continue
        c = clearance(v, scene, st[idx, 0:3], st[idx, 3:7], sv[idx, :N], sv[idx, 2 * N:3 * N])
        hit = np.flatnonzero(c.distance <= 0.0)
        if hit.size == 0:
            contacts.append(None)
            least[b] = float(np.min(c.distance))
            continue
        j = hit[0]
        least[b] = 0.0
        t_hit = float(result.t[idx[j]])
        contacts.append(Contact(t_hit, part_name(int(c.part[j]), N), scene.name_of(int(c.obstacle[j]))))
        status[b], exit_time[b] = int(ExitStatus.CONTACT), t_hit
        late = result.t > t_hit + 1e-12
        for a in arrays.values():
            a[b, late] = np.nan
    return replace(result, status=status, exit_time=exit_time, **arrays), contacts, least
