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
from .model.rotations import euler_to_quat, quat_to_rot

__all__ = ["Cones", "rotor_cones", "cone_support", "extent", "tunnel_clearance", "paper_width_bound",
           "paper_window_width", "paper_min_cone_height", "cone_slant"]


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
