"""Flying through tunnels and windows (paper Sec. 3): the exact space a vehicle occupies.

Each rotor is a cone (Sec. 3.1): its base is the propeller disk (diameter ``d``, centred at
``r_Pi``, normal ``x_Pi``) and its apex lies ``l_x + lambda`` behind it along ``-x_Pi``, so that
Eq. (27)'s ``h_c = (l_x + lambda, 0, -d/2)`` is the cone's slant.  The hull is the body's box.
The vehicle is the union of these convex pieces, so its extent along any direction is the
largest support value of the pieces; a rectangular tunnel (or window) with sides along two
world axes is passed iff the extents along both fit.  The paper's closed forms (Eqs. 28-33)
are approximations to hold against this computation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import InputError
from .model.kinematics import as_rotor_array, rotor_position, thrust_direction
from .model.rotations import R_X, euler_to_quat, quat_mul, quat_to_euler, quat_to_rot

__all__ = ["Cones", "rotor_cones", "cone_support", "extent", "tunnel_clearance", "paper_width_bound",
           "paper_window_width", "paper_min_cone_height", "cone_slant", "tunnel_attitude", "tunnel_section",
           "section_outline", "cone_profile", "lowest_profile", "window_figure_data"]


@dataclass(frozen=True)
class Cones:
    """Rotor cones in body axes, per rotor ``(N, ...)``."""

    base_B: np.ndarray
    """Propeller centres, m, (N, 3)."""
    axis_B: np.ndarray
    """Unit thrust directions x_P, (N, 3); the apex is at ``base - height * axis``."""
    radius: np.ndarray
    """Propeller radii ``d/2``, m, (N,)."""
    height: np.ndarray
    """``l_x + lambda``, m, (N,)."""

    @property
    def apex_B(self) -> np.ndarray:
        return self.base_B - self.height[:, None] * self.axis_B


def cone_slant(vehicle) -> np.ndarray:
    """``|h_c|`` of Eq. (27) per rotor, m."""
    c = _cone_sizes(vehicle)
    return np.hypot(c[1], c[0])


def _cone_sizes(vehicle):
    radius = np.array([a.rotor.diameter / 2 for a in vehicle.arms])
    height = np.array([a.l[0] + a.rotor.clearance for a in vehicle.arms])
    return radius, height


def rotor_cones(vehicle, alpha, beta) -> Cones:
    """The rotors' cones at joint angles ``alpha``, ``beta`` (rad, (N,))."""
    radius, height = _cone_sizes(vehicle)
    return Cones(rotor_position(vehicle, alpha, beta), thrust_direction(vehicle, alpha, beta), radius, height)


def cone_support(cones: Cones, n_B) -> np.ndarray:
    """``max over each cone of n . p`` for unit directions ``n_B`` (..., 3) in body axes: (..., N).

    A cone is the convex hull of its apex and base disk, so the maximum is at the apex or on
    the disk's rim, where it is ``n . c + r sqrt(1 - (n . a)^2)``.
    """
    n = np.asarray(n_B, dtype=float)[..., None, :]
    na = np.sum(n * cones.axis_B, axis=-1)
    rim = np.sum(n * cones.base_B, axis=-1) + cones.radius * np.sqrt(np.clip(1 - na**2, 0.0, None))
    apex = np.sum(n * cones.apex_B, axis=-1)
    return np.maximum(rim, apex)


def _box_support(size, n_B):
    half = 0.5 * np.asarray(size, dtype=float)
    return np.sum(np.abs(np.asarray(n_B, dtype=float)) * half, axis=-1)


def extent(vehicle, alpha, beta, direction_W, *, roll=0.0, pitch=0.0, yaw=0.0, rotors=None) -> np.ndarray:
    """``(low, high)`` of the vehicle along a world direction (m, relative to the centre of mass).

    ``direction_W`` (3,) need not be unit; attitude in rad; ``rotors`` (N,) bool chooses which
    rotor cones count (default all), e.g. to leave out one that is already through a window.
    """
    d = np.asarray(direction_W, dtype=float)
    norm = np.linalg.norm(d)
    if not np.isfinite(norm) or norm == 0:
        raise InputError(f"direction_W must be a non-zero finite vector, got {direction_W!r}")
    R_WB = quat_to_rot(euler_to_quat(roll, pitch, yaw))
    n_B = R_WB.T @ (d / norm)
    cones = rotor_cones(vehicle, alpha, beta)
    mask = np.ones(vehicle.n_arms, dtype=bool) if rotors is None else np.asarray(rotors, dtype=bool)
    hi = max(np.max(cone_support(cones, n_B)[mask], initial=-np.inf), _box_support(vehicle.body.size, n_B))
    lo = -max(np.max(cone_support(cones, -n_B)[mask], initial=-np.inf), _box_support(vehicle.body.size, n_B))
    return np.array([lo, hi])


def tunnel_clearance(vehicle, alpha, beta, width: float, height: float, *, axis_W=(1.0, 0.0, 0.0),
                     up_W=(0.0, 0.0, 1.0), roll=0.0, pitch=0.0, yaw=0.0) -> dict[str, float]:
    """How a vehicle at an attitude fits a rectangular tunnel of ``width`` x ``height`` (m) whose
    axis is ``axis_W`` and whose height is along ``up_W`` (made orthogonal to the axis).

    Returns the vehicle's ``width`` and ``height`` occupancy across the tunnel (m), the margins
    (tunnel minus vehicle, m) and ``fits``.
    """
    for name, x in (("width", width), ("height", height)):
        if not (isinstance(x, (int, float, np.integer, np.floating)) and not isinstance(x, bool) and np.isfinite(x)
                and x > 0):
            raise InputError(f"{name} must be a positive finite size in m, got {x!r}")
    try:
        a, u = np.asarray(axis_W, dtype=float), np.asarray(up_W, dtype=float)
    except (TypeError, ValueError):
        raise InputError("axis_W and up_W must be 3 numbers each") from None
    if a.shape != (3,) or u.shape != (3,) or not (np.all(np.isfinite(a)) and np.all(np.isfinite(u))) \
            or np.linalg.norm(a) == 0:
        raise InputError(f"axis_W and up_W must be finite 3-vectors, axis_W not zero; got {axis_W!r}, {up_W!r}")
    alpha, beta = as_rotor_array(alpha, vehicle.n_arms, "alpha"), as_rotor_array(beta, vehicle.n_arms, "beta")
    a = a / np.linalg.norm(a)
    u = u - (u @ a) * a
    if np.linalg.norm(u) < 1e-12:
        raise InputError("up_W is parallel to the tunnel axis; give a height direction across the tunnel")
    u /= np.linalg.norm(u)
    side = np.cross(u, a)
    kw = dict(roll=roll, pitch=pitch, yaw=yaw)
    w_occ = float(np.ptp(extent(vehicle, alpha, beta, side, **kw)))
    h_occ = float(np.ptp(extent(vehicle, alpha, beta, u, **kw)))
    return {"width": w_occ, "height": h_occ, "width_margin": width - w_occ, "height_margin": height - h_occ,
            "fits": bool(w_occ <= width and h_occ <= height)}


def paper_width_bound(L_x: float, l_x: float, d: float, lam: float) -> float:
    """Eq. (31): ``sqrt(2) L_x + 2 max(sqrt(l_x^2 + d^2/4), lambda)``, m."""
    return float(np.sqrt(2) * L_x + 2 * max(np.sqrt(l_x**2 + d**2 / 4), lam))


def paper_min_cone_height(l_x: float, d: float, lam: float) -> float:
    """Eq. (32): ``min(l_x + lambda, d^2 / (2 |h_c|))``, m."""
    hc = np.hypot(l_x + lam, d / 2)
    return float(min(l_x + lam, d**2 / (2 * hc)))


def paper_window_width(L_x: float, L_b: float, l_x: float, d: float, lam: float) -> float:
    """Eq. (33): ``sqrt(L_x^2 + L_b^2) + d lambda / |h_c|``, m."""
    hc = np.hypot(l_x + lam, d / 2)
    return float(np.hypot(L_x, L_b) + d * lam / hc)


def tunnel_attitude(tunnel_roll: float, yaw: float = np.pi / 4) -> np.ndarray:
    """Euler angles (roll, pitch, yaw; rad) of the body parallel to the walls of a tunnel along
    x_W rolled by ``tunnel_roll`` about its axis, turned by ``yaw`` about its own z_B (Sec. 3.1's
    45 deg): ``R_WB = R_X(tunnel_roll) R_Z(yaw)``."""
    return quat_to_euler(quat_mul(euler_to_quat(tunnel_roll, 0.0, 0.0), euler_to_quat(0.0, 0.0, yaw)))


def tunnel_section(vehicle, tunnel_roll_deg, yaw_deg: float = 45.0) -> dict:
    """Fig. 8's data: the cross-section the hovering vehicle occupies in a tunnel along x_W
    rolled by each ``tunnel_roll_deg`` about its axis.

    The vehicle hovers parallel to the walls (``tunnel_attitude``) where its least-power trim
    can hold that attitude, else level at ``yaw_deg`` (a traditional quadrotor: Sec. 3.1).  Per
    roll: ``parallel`` (bool), the attitude ``rpy`` (rad, (K, 3)), the joint angles, and the
    ``width`` and ``height`` occupied across the tunnel's side and up axes (m).
    """
    from .control.trim import trim

    g = np.radians(np.atleast_1d(np.asarray(tunnel_roll_deg, dtype=float)))
    if g.ndim != 1 or not np.all(np.isfinite(g)):
        raise InputError("tunnel_roll_deg must be finite angles in deg")
    yaw = float(np.radians(yaw_deg))
    K, N = g.size, vehicle.n_arms
    out = {"vehicle": vehicle.name, "architecture": vehicle.architecture, "tunnel_roll_deg": np.degrees(g),
           "parallel": np.zeros(K, dtype=bool), "rpy": np.zeros((K, 3)), "alpha": np.zeros((K, N)),
           "beta": np.zeros((K, N)), "width": np.zeros(K), "height": np.zeros(K)}
    for j, gj in enumerate(g):
        rpy = tunnel_attitude(gj, yaw)
        t = trim(vehicle, *rpy)
        if not t.feasible:
            rpy = np.array([0.0, 0.0, yaw])
            t = trim(vehicle, *rpy)
        side, up = np.array([0.0, np.cos(gj), np.sin(gj)]), np.array([0.0, -np.sin(gj), np.cos(gj)])
        kw = dict(roll=rpy[0], pitch=rpy[1], yaw=rpy[2])
        out["parallel"][j] = not np.allclose(rpy, [0.0, 0.0, yaw]) or abs(gj) < 1e-12
        out["rpy"][j], out["alpha"][j], out["beta"][j] = rpy, t.alpha, t.beta
        out["width"][j] = np.ptp(extent(vehicle, t.alpha, t.beta, side, **kw))
        out["height"][j] = np.ptp(extent(vehicle, t.alpha, t.beta, up, **kw))
    return out


def section_outline(vehicle, alpha, beta, rpy, side_W, up_W, n: int = 64) -> list[np.ndarray]:
    """The vehicle's pieces (hull, then each rotor cone) projected on the plane spanned by
    ``side_W`` and ``up_W`` (unit, orthogonal; m from the centre of mass): one closed polygon
    (K, 2) per piece, the boundary of its convex projection, for drawing Figs. 8 and 11."""
    R_WB = quat_to_rot(euler_to_quat(*rpy))
    P = np.stack([np.asarray(side_W, dtype=float), np.asarray(up_W, dtype=float)]) @ R_WB  # world plane in body axes
    th = np.linspace(0, 2 * np.pi, n, endpoint=False)
    half = 0.5 * np.asarray(vehicle.body.size, dtype=float)
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
    pieces = [_hull2(corners @ P.T)]
    c = rotor_cones(vehicle, alpha, beta)
    for i in range(vehicle.n_arms):
        a = c.axis_B[i]
        u = np.cross(a, [0.3, 0.5, 0.8])
        u /= np.linalg.norm(u)
        w = np.cross(a, u)
        rim = c.base_B[i] + c.radius[i] * (np.outer(np.cos(th), u) + np.outer(np.sin(th), w))
        pieces.append(_hull2(np.vstack([rim, c.apex_B[i]]) @ P.T))
    return pieces


def _hull2(pts) -> np.ndarray:
    """Convex hull of 2-D points (monotone chain), counter-clockwise."""
    pts = np.unique(np.round(np.asarray(pts, dtype=float), 12), axis=0)
    if len(pts) < 3:
        return pts

    def half(points):
        h = []
        for q in points:
            while len(h) >= 2 and _cross2(h[-1] - h[-2], q - h[-2]) <= 0:
                h.pop()
            h.append(q)
        return h
    lower, upper = half(pts), half(pts[::-1])
    return np.array(lower[:-1] + upper[:-1])


def _cross2(a, b) -> float:
    return float(a[0] * b[1] - a[1] * b[0])


def cone_profile(vehicle, angle, rotor: int = 0) -> np.ndarray:
    """Fig. 11's curve: rotor ``rotor``'s cone extent (m) along a direction at ``angle`` (rad,
    array) from its axis, exactly from the support function: ``support(n) + support(-n)`` with ``n`` in a plane through the
    axis (a cone is symmetric about its axis, so one plane covers every direction)."""
    radius, height = _cone_sizes(vehicle)
    r, h = float(radius[rotor]), float(height[rotor])
    angle = np.asarray(angle, dtype=float)
    c = Cones(np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0]]), np.array([r]), np.array([h]))
    n = np.stack([np.sin(angle), np.zeros_like(angle), np.cos(angle)], -1)
    return cone_support(c, n)[..., 0] + cone_support(c, -n)[..., 0]


def lowest_profile(vehicle, rotor: int = 0) -> tuple[float, float]:
    """``(angle, extent)``: the angle (rad, from the cone's axis) of the direction along which
    rotor ``rotor``'s cone is thinnest, and that extent (m): Eq. (32)'s bound, attained (Sec. 3.2's
    lowest-profile orientation turns this direction across the window)."""
    th = np.linspace(0.0, np.pi / 2, 20001)
    prof = cone_profile(vehicle, th, rotor)
    j = int(np.argmin(prof))
    return float(th[j]), float(prof[j])


def window_figure_data(vehicle, rotor: int = 0) -> dict:
    """Fig. 11's data: rotor ``rotor``'s cone profile (``angle`` rad, ``profile`` m), its lowest
    profile beside Eq. (32), and the level vehicle seen from above flying along x_W with that
    rotor folded so its axis lies across the window (its thinnest direction, ``lowest_profile``),
    with Eqs. (31) and (33)'s window widths (m) from the vehicle's own sizes."""
    r = vehicle.arms[rotor]
    lx, d, lam, Lx, Lb = r.l[0], r.rotor.diameter, r.rotor.clearance, float(np.linalg.norm(r.L)), vehicle.body.size[1]
    angle = np.linspace(0.0, np.pi, 361)
    low_a, low_e = lowest_profile(vehicle, rotor)
    A = vehicle.arrays
    alpha, beta = A.alpha_fixed.copy(), A.beta_fixed.copy()
    # the rotor's axis turned to the body's y axis of its arm (alpha = 0, beta = 90 deg): across the window
    alpha[rotor], beta[rotor] = 0.0, np.pi / 2
    top = section_outline(vehicle, alpha, beta, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 1.0, 0.0))
    joints = A.offset + np.einsum("nij,nj->ni", A.R_BA, np.einsum("nij,nj->ni", R_X(alpha - np.pi / 2), A.L))
    arms = [np.stack([A.offset[i, :2], joints[i, :2]]) for i in range(vehicle.n_arms)]
    return {"rotor": rotor, "angle": angle, "profile": cone_profile(vehicle, angle, rotor), "eq32":
            paper_min_cone_height(lx, d, lam), "lowest_angle": low_a, "lowest_extent": low_e, "top_view": top,
            "arms": arms, "eq31": paper_width_bound(Lx, lx, d, lam), "eq33": paper_window_width(Lx, Lb, lx, d, lam),
            "window_centre": 0.0, "alpha": alpha, "beta": beta}
