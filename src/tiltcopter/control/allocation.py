"""Wrench allocation: a desired body force and torque become rotor tilt angles and speeds.

Every allocator has one interface, ``allocator.allocate(F_B, M_B, alpha, beta, omega, *,
active=None, up_B=None) -> Allocation``: desired force ``F_B`` (N) and torque ``M_B``
(N m) in body axes, shape ``(..., 3)``; the current actuator state ``alpha``, ``beta``
(rad) and ``omega`` (rad/s), shape ``(..., N)``; ``active`` (N,) booleans switch rotors off
(speed 0, angles held); ``up_B`` (..., 3) is the world's up in body axes, used by the
constrained allocator's priority (default body z).

The force-vector form.  Rotor i's force in its arm frame B'i is
``f_i = T_i d_i`` with ``d(a, b) = (-cos b, cos a sin b, sin a sin b)`` and ``T = k w|w|``.
In body axes ``F_i = R_BA_i f_i`` and the moment about the centre of mass is
``M_i = r_i x F_i + spin_i (b_i/k_i) F_i`` (Eq. 15-17: drag torque ``spin b w|w| d``), with
``r_i = offset_i + R_BA_i (R_X(a - pi/2) L_i + R_X(a - pi/2) R_Y(b - pi) l_i)``.  Splitting
``l = l_x e_x + l_perp`` gives ``R_X R_Y l_x e_x = l_x d``, parallel to ``F_i``, so it drops
from the moment; the *lever*

    rho_i(a, b) = offset_i + R_BA_i R_X(a - pi/2) (L_i + R_Y(b - pi) l_perp_i)

gives ``M_i = (rho_i x + c_i I) F_i`` with ``c_i = spin_i b_i / k_i``.  When ``rho_i`` is
constant (``L`` along x or alpha fixed, and ``l`` along x or both joints fixed: every
preset) the wrench is exactly linear in the twelve components; otherwise the exact
allocator iterates ``angles -> rho -> solve -> angles`` to a fixed point.

Each rotor's force lies in a subspace of B'i fixed by its joints (columns ``E_i``,
orthonormal): both joints: ``I``; alpha only (beta fixed at +-90 deg): ``(e_y, e_z)``;
beta only (alpha fixed at a0): ``(e_x, (0, cos a0, sin a0))``; none: ``d(a0, b0)``.  An
alpha-only joint with beta fixed elsewhere gives a cone, not a subspace; the exact and
paper allocators refuse it, the constrained one handles it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..model.rotations import R_X, R_Y
from .config import AllocationConfig, AllocationMethod
from ..validation import FLAG, POSITIVE, ROTORS, VEC3, VEHICLE, Arg, checked

__all__ = [
    "Allocation", "RotorGeometry", "PaperAllocator", "ExactAllocator", "ConstrainedAllocator",
    "make_allocator", "recover_rotor", "KIND_FIXED", "KIND_ALPHA", "KIND_BETA", "KIND_BOTH",
]

KIND_FIXED, KIND_ALPHA, KIND_BETA, KIND_BOTH = 0, 1, 2, 3
TWO_PI = 2.0 * math.pi
INV_TWO_PI = 1.0 / TWO_PI     # wraps counted by a product (a division costs the compiled twin's vector loop more)
HALF_PI = 0.5 * math.pi
ANGLE_TOL = 1e-9
"""rad: an angle this far outside its limits still counts as inside (round-off)."""
AXIS_TOL = 1e-12
"""Relative size of a force component below which a direction is taken as degenerate."""


@dataclass(frozen=True)
class Allocation:
    """Rotor inputs that an allocator chose, shape ``(..., N)``, and what they produce.

    ``force_B`` (N) and ``moment_B`` (N m), ``(..., 3)``, are the wrench these inputs give
    through the model (``rotor_wrench`` without gyroscopic terms).  ``within_limits`` is
    whether every angle, speed and thrust sign respects the vehicle's limits.
    """

    alpha: np.ndarray
    beta: np.ndarray
    omega: np.ndarray
    thrust: np.ndarray
    """Signed thrust ``k w|w|`` per rotor, N."""
    force_B: np.ndarray
    moment_B: np.ndarray
    within_limits: np.ndarray | bool


class RotorGeometry:
    """Per-vehicle arrays the allocators use, built once (shapes ``(N, ...)``)."""

    def __init__(self, vehicle):
        A = vehicle.arrays
        self.vehicle = vehicle
        self.n = vehicle.n_arms
        self.R_BA = np.array(A.R_BA)
        self.offset = np.array(A.offset)
        self.L = np.array(A.L)
        self.l_perp = np.array(A.l)
        self.l_perp[:, 0] = 0.0
        self.l = np.array(A.l)
        self.alpha_tilt = np.array(A.alpha_tilt, dtype=bool)
        self.beta_tilt = np.array(A.beta_tilt, dtype=bool)
        self.alpha_fixed = np.array(A.alpha_fixed)
        self.beta_fixed = np.array(A.beta_fixed)
        self.alpha_min, self.alpha_max = np.array(A.alpha_min), np.array(A.alpha_max)
        self.beta_min, self.beta_max = np.array(A.beta_min), np.array(A.beta_max)
        self.k = np.array(A.k)
        self.c = np.array(A.spin) * np.array(A.b) / np.array(A.k)
        self.bidirectional = np.array(A.bidirectional, dtype=bool)
        self.max_speed = np.array(A.max_speed)
        self.thrust_max = self.k * self.max_speed**2
        self.thrust_min = np.where(self.bidirectional, -self.thrust_max, 0.0)
        self.kind = np.where(self.alpha_tilt, np.where(self.beta_tilt, KIND_BOTH, KIND_ALPHA),
                             np.where(self.beta_tilt, KIND_BETA, KIND_FIXED))
        self.planar = np.ones(self.n, dtype=bool)
        self.basis = []
        for i in range(self.n):
            a0, b0 = self.alpha_fixed[i], self.beta_fixed[i]
            kind = self.kind[i]
            if kind == KIND_BOTH:
                E = np.eye(3)
            elif kind == KIND_ALPHA:
                E = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
                self.planar[i] = abs(math.cos(b0)) <= 1e-12
            elif kind == KIND_BETA:
                E = np.array([[1.0, 0.0], [0.0, math.cos(a0)], [0.0, math.sin(a0)]])
            else:
                E = _direction(a0, b0)[:, None]
            self.basis.append(E)
        self.lever_constant = bool(np.all(
            (~self.alpha_tilt | (np.abs(self.L[:, 1:]).max(axis=1) == 0.0))
            & ((~self.alpha_tilt & ~self.beta_tilt) | (np.abs(self.l_perp).max(axis=1) == 0.0))))
        # plain Python scalars per rotor: the per-rotor recovery runs on them
        self.scalars = [
            (int(self.kind[i]), bool(self.alpha_tilt[i]), bool(self.beta_tilt[i]), float(self.alpha_fixed[i]),
             float(self.beta_fixed[i]), float(self.alpha_min[i]), float(self.alpha_max[i]), float(self.beta_min[i]),
             float(self.beta_max[i]), bool(self.bidirectional[i]), [float(x) for x in self.basis[i].T.ravel()])
            for i in range(self.n)]
        rest = self.levers(self.alpha_fixed, self.beta_fixed)
        self.l_ref = max(float(np.mean(np.linalg.norm(rest, axis=1))), 1e-3)
        """Typical lever, m: moments are divided by it to weigh them against forces."""
        self.row_scale = np.array([1.0, 1.0, 1.0] + [1.0 / self.l_ref] * 3)
        self.weight = vehicle.weight

    # ---- model pieces -----------------------------------------------------------------
    def angles(self, alpha, beta) -> tuple[np.ndarray, np.ndarray]:
        """Angles actually taken (fixed angle for an absent joint), (N,)."""
        return (np.where(self.alpha_tilt, alpha, self.alpha_fixed),
                np.where(self.beta_tilt, beta, self.beta_fixed))

    def levers(self, alpha, beta) -> np.ndarray:
        """``rho_i`` (module docstring) in body axes, m, (N, 3)."""
        a, b = self.angles(alpha, beta)
        RX = R_X(a - HALF_PI)
        in_arm = np.einsum("nij,nj->ni", RX, self.L + np.einsum("nij,nj->ni", R_Y(b - math.pi), self.l_perp))
        return self.offset + np.einsum("nij,nj->ni", self.R_BA, in_arm)

    def wrench(self, alpha, beta, thrust) -> tuple[np.ndarray, np.ndarray]:
        """Body force (N) and moment (N m) of signed thrusts ``thrust`` (N) at the angles, (3,) each."""
        a, b = self.angles(alpha, beta)
        F = np.einsum("nij,nj->ni", self.R_BA, _direction(a, b)) * thrust[:, None]
        M = _cross(self.levers(a, b), F) + self.c[:, None] * F
        return F.sum(axis=0), M.sum(axis=0)

    def jacobian(self, x) -> np.ndarray:
        """``dw/dx`` (6 x 3N) of the stacked wrench in ``x = (alpha, beta, T)``, exact."""
        g = self
        n = g.n
        a, b = g.angles(x[:n], x[n:2 * n])
        T = x[2 * n:]
        ca, sa, cb, sb = np.cos(a), np.sin(a), np.cos(b), np.sin(b)
        d = np.stack([-cb, ca * sb, sa * sb], axis=-1)
        dd_a = np.stack([np.zeros(n), -sa * sb, ca * sb], axis=-1)
        dd_b = np.stack([sb, ca * cb, sa * cb], axis=-1)
        RX, RY = R_X(a - HALF_PI), R_Y(b - math.pi)
        ex, ey = np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
        # d/dθ R_X(θ) = R_X(θ)[e_x]x and likewise for R_Y; the full lever r (with l) is used here
        inner = g.L + np.einsum("nij,nj->ni", RY, g.l)
        rot = lambda M, v: np.einsum("nij,nj->ni", M, v)  # noqa: E731
        r = g.offset + rot(g.R_BA, rot(RX, inner))
        dr_a = rot(g.R_BA, rot(RX, _cross(ex, inner)))
        dr_b = rot(g.R_BA, rot(RX, rot(RY, _cross(ey, g.l))))
        dB, dB_a, dB_b = rot(g.R_BA, d), rot(g.R_BA, dd_a), rot(g.R_BA, dd_b)
        F = dB * T[:, None]
        J = np.zeros((6, 3 * n))
        tilt_a, tilt_b = g.alpha_tilt.astype(float)[:, None], g.beta_tilt.astype(float)[:, None]
        dF_a, dF_b = tilt_a * T[:, None] * dB_a, tilt_b * T[:, None] * dB_b
        J[:3, :n], J[:3, n:2 * n], J[:3, 2 * n:] = dF_a.T, dF_b.T, dB.T
        c = g.c[:, None]
        J[3:, :n] = (tilt_a * _cross(dr_a, F) + _cross(r, dF_a) + c * dF_a).T
        J[3:, n:2 * n] = (tilt_b * _cross(dr_b, F) + _cross(r, dF_b) + c * dF_b).T
        J[3:, 2 * n:] = (_cross(r, dB) + c * dB).T
        return J

    def within_limits(self, alpha, beta, omega, active) -> bool:
        a_ok = ~self.alpha_tilt | ((alpha >= self.alpha_min - ANGLE_TOL) & (alpha <= self.alpha_max + ANGLE_TOL))
        b_ok = ~self.beta_tilt | ((beta >= self.beta_min - ANGLE_TOL) & (beta <= self.beta_max + ANGLE_TOL))
        w_ok = (np.abs(omega) <= self.max_speed * (1 + 1e-12)) & (self.bidirectional | (omega >= 0))
        off_ok = active | (omega == 0)
        return bool(np.all(a_ok & b_ok & w_ok & off_ok))

    def speed(self, thrust) -> np.ndarray:
        """``w = sign(T) sqrt(|T| / k)``, rad/s: the inverse of ``T = k w|w|``."""
        return np.sign(thrust) * np.sqrt(np.abs(thrust) / self.k)


def _lsq_linear(*args, **kwargs):
    # scipy.optimize takes ~0.4 s to import: only the constrained allocator pays for it, when it runs
    from scipy.optimize import lsq_linear

    return lsq_linear(*args, **kwargs)


def _cross(u, v) -> np.ndarray:
    """``u x v`` over the last axis (3); ``np.cross`` costs more at these sizes."""
    u, v = np.asarray(u, dtype=float), np.asarray(v, dtype=float)
    return np.stack([u[..., 1] * v[..., 2] - u[..., 2] * v[..., 1],
                     u[..., 2] * v[..., 0] - u[..., 0] * v[..., 2],
                     u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]], axis=-1)


def _direction(a, b) -> np.ndarray:
    """``d = (-cos b, cos a sin b, sin a sin b)``, thrust direction in the arm frame."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    sb = np.sin(b)
    return np.stack([-np.cos(b), np.cos(a) * sb, np.sin(a) * sb], axis=-1)


# ---- recovering angles and speed from a force vector ----------------------------------
def _wrap_near(x: float, ref: float, lo: float, hi: float) -> tuple[float, float]:
    """The ``x + 2 pi k`` inside ``[lo, hi]`` (to ``ANGLE_TOL``) nearest ``ref``; with none inside,
    the one of least violation (ties: the nearer ``ref``, then the lower); and its violation.

    The wraps inside are ``k_lo <= k <= k_hi``; the distance to ``ref`` is convex in ``k``, so
    the nearest is ``k0 = round((ref - x) / 2 pi)`` clipped to them (counts taken as products by
    ``1 / 2 pi``).  With none inside (``k_hi = k_lo - 1``) the least violation is at ``k_lo``
    (above ``hi``) or ``k_hi`` (below ``lo``).
    """
    k0 = float(round((ref - x) * INV_TWO_PI))
    k_lo = float(math.ceil((lo - ANGLE_TOL - x) * INV_TWO_PI)) if math.isfinite(lo) else -math.inf
    k_hi = float(math.floor((hi + ANGLE_TOL - x) * INV_TWO_PI)) if math.isfinite(hi) else math.inf
    if k_lo <= k_hi:
        k = min(max(k0, k_lo), k_hi)
    else:
        y_up, y_dn = x + TWO_PI * k_lo, x + TWO_PI * k_hi
        v_up, v_dn = y_up - hi, lo - y_dn
        k = k_hi if (v_dn < v_up or (v_dn == v_up and abs(y_dn - ref) <= abs(y_up - ref))) else k_lo
    y = x + TWO_PI * k
    viol = max(lo - y, 0.0, y - hi)
    return y, (0.0 if viol <= ANGLE_TOL else viol)


def recover_rotor(geo: RotorGeometry, i: int, f, alpha0: float, beta0: float) -> tuple[float, float, float]:
    """Angles (rad) and signed thrust (N) of rotor ``i`` that give force ``f`` (3,) in its arm frame.

    ``f`` must lie in the rotor's subspace (``E_i``).  Candidates, for ``T = |f| > 0``:
    both joints: ``a = atan2(f_z, f_y)`` (kept at ``alpha0`` when ``f_y = f_z = 0``: thrust
    along the arm axis), ``b = atan2(f_y cos a + f_z sin a, -f_x)`` (``= atan2(hypot(f_y, f_z), -f_x)``
    for the atan2 angle), and the equivalent
    ``(a + pi, -b, T)``; alpha only: ``a = atan2(f_z sin b0, f_y sin b0)``; beta only:
    ``b = atan2(f . u0, -f_x)``, ``u0 = (0, cos a0, sin a0)``.  Bidirectional motors add
    ``(a + pi, pi - b, -T)`` and ``(a, b - pi, -T)`` (their one-joint analogues).  Each angle
    takes the ``2 pi`` wrap inside its limits nearest the current angle; the candidate with the
    least limit violation (angles, then thrust sign) wins, ties by the smallest
    ``|a - alpha0| + |b - beta0|``, then by order.  ``f = 0`` keeps the current angles.
    """
    fx, fy, fz = float(f[0]), float(f[1]), float(f[2])
    T = math.sqrt(fx * fx + fy * fy + fz * fz)
    kind, a_tilt, b_tilt, a_fix, b_fix, a_min, a_max, b_min, b_max, bidir, E = geo.scalars[i]
    a0 = float(alpha0) if a_tilt else a_fix
    b0 = float(beta0) if b_tilt else b_fix
    if kind == KIND_FIXED:
        return a0, b0, fx * E[0] + fy * E[1] + fz * E[2]
    if T == 0.0:
        return a0, b0, 0.0
    if kind == KIND_BOTH:
        h = math.hypot(fy, fz)
        if h <= AXIS_TOL * T:
            a = a0
            b = math.atan2(fy * math.cos(a) + fz * math.sin(a), -fx)
        else:
            a = math.atan2(fz, fy)
            b = math.atan2(h, -fx)      # f_y cos a + f_z sin a = h
        cands = [(a, b, T), (a + math.pi, -b, T)]
        if bidir:
            cands += [(a + math.pi, math.pi - b, -T), (a, b - math.pi, -T)]
    elif kind == KIND_ALPHA:
        sb = math.sin(b0)
        a = math.atan2(fz * sb, fy * sb)
        cands = [(a, b0, T)]
        if bidir:
            cands.append((a + math.pi, b0, -T))
    else:
        # E = (e_x, u0) flattened column by column: u0 = E[3:6]
        b = math.atan2(fy * E[4] + fz * E[5], -fx)
        cands = [(a0, b, T)]
        if bidir:
            cands.append((a0, b - math.pi, -T))
    best = None
    for a, b, t in cands:
        va = vb = 0.0
        if a_tilt:
            a, va = _wrap_near(a, a0, a_min, a_max)
        if b_tilt:
            b, vb = _wrap_near(b, b0, b_min, b_max)
        sign_viol = 1.0 if (t < 0 and not bidir) else 0.0
        key = (va + vb + sign_viol, abs(a - a0) + abs(b - b0))
        if best is None or key < best[0]:
            best = (key, (a, b, t))
    return best[1]


# ---- limits: clip and re-solve ---------------------------------------------------------
# Plain scalar code on flat arrays: the engine compiles these very functions (engine.kernels),
# so the NumPy allocators and the compiled ones take the same steps in the same order.
# Per rotor, ``NLG`` fields of ``g``: the joints' tilt flags and travel, the thrust range (N),
# drag-to-thrust ratio ``c``, the fixed angles, the number of subspace columns, ``R_BA``
# (row-major), the lever ``rho`` and the subspace's columns ``E`` (arm frame, one after another).
LG_ATILT, LG_BTILT, LG_AMIN, LG_AMAX, LG_BMIN, LG_BMAX, LG_TMIN, LG_TMAX, LG_C, LG_AFIX, LG_BFIX, LG_NE = range(12)
LG_RBA, LG_RHO, LG_E = 12, 21, 24
NLG = 33
LIMIT_TOL = 1e-12
"""A pivot of the re-solve's 6 x 6 system below this, relative to its largest diagonal entry, is rank lost."""


def limit_violation(g, i, a, b, T) -> int:
    """How rotor ``i``'s ``(a, b, T)`` leaves its limits: 0 not (to ``ANGLE_TOL`` and 1e-12 of the
    thrust range), 2 only alpha's travel while beta tilts (its force can stay in the plane of the
    nearest alpha), 1 otherwise (thrust, or beta's travel)."""
    o = i * NLG
    bad = T > g[o + LG_TMAX] * (1.0 + 1e-12) or T < g[o + LG_TMIN] * (1.0 + 1e-12)
    if g[o + LG_BTILT] > 0.5 and (b < g[o + LG_BMIN] - ANGLE_TOL or b > g[o + LG_BMAX] + ANGLE_TOL):
        bad = True
    if bad:
        return 1
    if g[o + LG_ATILT] > 0.5 and (a < g[o + LG_AMIN] - ANGLE_TOL or a > g[o + LG_AMAX] + ANGLE_TOL):
        return 2 if g[o + LG_BTILT] > 0.5 else 1
    return 0


def limit_clip(g, i, fx, fy, fz, a, b):
    """Rotor ``i`` saturated: its angles clipped into their travel and the thrust along that direction
    nearest the desired force ``f`` (arm frame, N), clipped to the thrust range: ``(a, b, T)``."""
    o = i * NLG
    ac = min(max(a, g[o + LG_AMIN]), g[o + LG_AMAX]) if g[o + LG_ATILT] > 0.5 else g[o + LG_AFIX]
    bc = min(max(b, g[o + LG_BMIN]), g[o + LG_BMAX]) if g[o + LG_BTILT] > 0.5 else g[o + LG_BFIX]
    sb = math.sin(bc)
    t = -math.cos(bc) * fx + math.cos(ac) * sb * fy + math.sin(ac) * sb * fz
    return ac, bc, min(max(t, g[o + LG_TMIN]), g[o + LG_TMAX])


def rotor_force(g, o, a, b, T):
    """The body-frame force ``T R_BA d(a, b)`` (N) of the rotor whose geometry starts at ``g[o]``,
    at angles ``a, b`` and thrust ``T``."""
    sb = math.sin(b)
    dx, dy, dz = -math.cos(b), math.cos(a) * sb, math.sin(a) * sb
    return (T * (g[o + LG_RBA] * dx + g[o + LG_RBA + 1] * dy + g[o + LG_RBA + 2] * dz),
            T * (g[o + LG_RBA + 3] * dx + g[o + LG_RBA + 4] * dy + g[o + LG_RBA + 5] * dz),
            T * (g[o + LG_RBA + 6] * dx + g[o + LG_RBA + 7] * dy + g[o + LG_RBA + 8] * dz))


def limit_residual(g, n, fixed, a, b, T, w, s, r) -> None:
    """``r`` (6) = the scaled wrench ``S w`` less what the fixed rotors give (moments times ``s = 1/l_ref``)."""
    for j in range(6):
        r[j] = w[j] if j < 3 else s * w[j]
    for i in range(n):
        if fixed[i] != 1.0:
            continue
        o = i * NLG
        Fx, Fy, Fz = rotor_force(g, o, a[i], b[i], T[i])
        rx, ry, rz, c = g[o + LG_RHO], g[o + LG_RHO + 1], g[o + LG_RHO + 2], g[o + LG_C]
        r[0] -= Fx
        r[1] -= Fy
        r[2] -= Fz
        r[3] -= s * (ry * Fz - rz * Fy + c * Fx)
        r[4] -= s * (rz * Fx - rx * Fz + c * Fy)
        r[5] -= s * (rx * Fy - ry * Fx + c * Fz)


def _limit_axis(g, o, k, fixed, pin):
    """Column ``k`` (arm frame) of a rotor's force subspace: ``E``'s, or for a rotor pinned at the
    alpha ``pin`` (``fixed`` 2) ``e_x`` and ``(0, cos pin, sin pin)``."""
    if fixed == 2.0:
        if k == 0:
            return 1.0, 0.0, 0.0
        return 0.0, math.cos(pin), math.sin(pin)
    return g[o + LG_E + 3 * k], g[o + LG_E + 3 * k + 1], g[o + LG_E + 3 * k + 2]


def _limit_column(g, o, ex, ey, ez, s, v, j) -> None:
    """``v[j:j + 6]`` = a rotor's scaled wrench of a unit force ``e`` (arm frame): ``(R_BA e, s (rho x + c) R_BA e)``."""
    Bx = g[o + LG_RBA] * ex + g[o + LG_RBA + 1] * ey + g[o + LG_RBA + 2] * ez
    By = g[o + LG_RBA + 3] * ex + g[o + LG_RBA + 4] * ey + g[o + LG_RBA + 5] * ez
    Bz = g[o + LG_RBA + 6] * ex + g[o + LG_RBA + 7] * ey + g[o + LG_RBA + 8] * ez
    rx, ry, rz, c = g[o + LG_RHO], g[o + LG_RHO + 1], g[o + LG_RHO + 2], g[o + LG_C]
    v[j], v[j + 1], v[j + 2] = Bx, By, Bz
    v[j + 3] = s * (ry * Bz - rz * By + c * Bx)
    v[j + 4] = s * (rz * Bx - rx * Bz + c * By)
    v[j + 5] = s * (rx * By - ry * Bx + c * Bz)


def _solve6(W, r, tol) -> None:
    """``y = M^-1 r`` into ``W[36:42]`` for the symmetric 6x6 ``M`` in ``W``'s lower triangle
    (rows of 6), by Cholesky in place; a pivot at or below ``tol`` (round-off: that direction out
    of the rotors' reach, the rank lost) gives ``y``'s entry 0."""
    for j in range(6):
        d = W[7 * j]
        for k in range(j):
            d -= W[6 * j + k] * W[6 * j + k]
        d = math.sqrt(d) if d > tol else 0.0
        W[7 * j] = d
        for p in range(j + 1, 6):
            x = W[6 * p + j]
            for k in range(j):
                x -= W[6 * p + k] * W[6 * j + k]
            W[6 * p + j] = x / d if d > 0.0 else 0.0
    for j in range(6):
        x = r[j]
        for k in range(j):
            x -= W[6 * j + k] * W[36 + k]
        W[36 + j] = x / W[7 * j] if W[7 * j] > 0.0 else 0.0
    for j in range(5, -1, -1):
        x = W[36 + j]
        for k in range(j + 1, 6):
            x -= W[6 * k + j] * W[36 + k]
        W[36 + j] = x / W[7 * j] if W[7 * j] > 0.0 else 0.0


def limit_solve(g, n, fixed, pin, wc2, s, r, W, F) -> None:
    """Weighted minimum-norm forces ``F`` (3 n, arm frame) of the rotors not fixed (``fixed`` 0, or 2:
    in the plane of their pinned alpha ``pin``) for the scaled residual ``r``: ``z_i = wc2_i A_i^T y``
    with ``(sum_i wc2_i A_i A_i^T) y = r`` by Cholesky, a pivot below ``LIMIT_TOL`` times the largest
    diagonal entry dropped (its entry of ``y`` 0: a direction the rotors cannot reach); ``W`` (48) is
    scratch: the factor, ``y``, a column."""
    for j in range(48):
        W[j] = 0.0
    for i in range(n):
        if fixed[i] == 1.0 or wc2[i] == 0.0:
            continue
        o = i * NLG
        for k in range(2 if fixed[i] == 2.0 else int(g[o + LG_NE])):
            ex, ey, ez = _limit_axis(g, o, k, fixed[i], pin[i])
            _limit_column(g, o, ex, ey, ez, s, W, 42)
            for p in range(6):
                for q in range(p + 1):
                    W[6 * p + q] += wc2[i] * (W[42 + p] * W[42 + q])
    big = 0.0
    for j in range(6):
        big = max(big, W[7 * j])
    for i in range(n):
        if fixed[i] != 1.0:
            F[3 * i], F[3 * i + 1], F[3 * i + 2] = 0.0, 0.0, 0.0
    if not big > 0.0:
        return
    _solve6(W, r, LIMIT_TOL * big)
    for i in range(n):
        if fixed[i] == 1.0 or wc2[i] == 0.0:
            continue
        o = i * NLG
        for k in range(2 if fixed[i] == 2.0 else int(g[o + LG_NE])):
            ex, ey, ez = _limit_axis(g, o, k, fixed[i], pin[i])
            _limit_column(g, o, ex, ey, ez, s, W, 42)
            z = 0.0
            for p in range(6):
                z += W[42 + p] * W[36 + p]
            z *= wc2[i]
            F[3 * i] += z * ex
            F[3 * i + 1] += z * ey
            F[3 * i + 2] += z * ez


def limit_check(g, n, F, a, b, T, fixed, pin) -> bool:
    """After an allocation or a re-solve and its recovery: each rotor not fixed that leaves its
    limits is fixed: pinned at the nearest alpha (``fixed`` 2, ``pin``) when only alpha's travel is
    left and it is not pinned yet, else saturated (``limit_clip``, ``fixed`` 1).  Returns whether
    any was (then ``limit_solve`` solves for the rest again)."""
    any_fixed = False
    for i in range(n):
        if fixed[i] == 1.0:
            continue
        v = limit_violation(g, i, a[i], b[i], T[i])
        if v == 0:
            continue
        if v == 2 and fixed[i] == 0.0:
            o = i * NLG
            pin[i] = min(max(a[i], g[o + LG_AMIN]), g[o + LG_AMAX])
            fixed[i] = 2.0
        else:
            a[i], b[i], T[i] = limit_clip(g, i, F[3 * i], F[3 * i + 1], F[3 * i + 2], a[i], b[i])
            fixed[i] = 1.0
        any_fixed = True
    return any_fixed


def limit_start(g, n, wc2, a0, b0, F, a, b, T, fixed, pin, resolve_off) -> bool:
    """The first pass of the limits on an allocation ``(a, b, T)`` made for the desired forces ``F``
    (3 n, arm frame) from the angles ``a0, b0``: a rotor switched off (``wc2 = 0``) is fixed at zero
    thrust and its angles; with one off and ``resolve_off`` (an allocation that counted it), the
    rest must be solved again; else ``limit_check``.  Returns whether the others must be solved
    again (``limit_solve``)."""
    off = False
    for i in range(n):
        fixed[i] = 0.0
        pin[i] = 0.0
        if wc2[i] == 0.0:
            a[i], b[i], T[i] = a0[i], b0[i], 0.0
            fixed[i] = 1.0
            off = True
    if off and resolve_off:
        return True
    return limit_check(g, n, F, a, b, T, fixed, pin)


# ---- after a rotor is out: allocation from the actuators' present state ------------------
# Plain scalar code as the limits above (the engine compiles these very functions).  A rotor
# switched off (``wc2`` 0) still spins down and pushes: its wrench at the present angles and speed
# is taken from the demand; the others' thrusts are fitted along their present directions, since
# the servos reach the allocated angles only after their lag and rate limit (a thrust meant for the
# new direction acts along the old one meanwhile).
PF_EPS = 1e-9
"""Tikhonov term of the present-state fit, relative to its largest diagonal entry (two parallel
rotors share a demand equally instead of by round-off)."""


def pf_fields(n) -> int:
    """Scratch of ``present_fit`` for ``n`` rotors."""
    return 6 * n + n * n + 3 * n + 6


def coast_wrench(g, n, wc2, a, b, T, w) -> None:
    """``w`` (6, N and N m) less, in place, the wrench of every rotor switched off (``wc2`` 0) at its
    present angles ``a, b`` and thrust ``T`` (N): the force ``F = T R_BA d(a, b)`` and its moment
    ``rho x F``; no drag torque (a coasting rotor's aerodynamic torque decelerates the rotor, the
    motor's bridge open passes none to the body)."""
    for i in range(n):
        if wc2[i] != 0.0 or T[i] == 0.0:
            continue
        o = i * NLG
        Fx, Fy, Fz = rotor_force(g, o, a[i], b[i], T[i])
        rx, ry, rz = g[o + LG_RHO], g[o + LG_RHO + 1], g[o + LG_RHO + 2]
        w[0] -= Fx
        w[1] -= Fy
        w[2] -= Fz
        w[3] -= ry * Fz - rz * Fy
        w[4] -= rz * Fx - rx * Fz
        w[5] -= rx * Fy - ry * Fx


def _present_axis(g, o, k, a, b):
    """Axis ``k`` (arm frame) of a rotor's force in ``present_solve``: for two tilting joints the
    present direction ``d(a, b)``, then ``dd/db`` and ``(dd/da) / sin b`` (an orthonormal frame);
    else ``E``'s columns."""
    if g[o + LG_NE] != 3.0:
        return g[o + LG_E + 3 * k], g[o + LG_E + 3 * k + 1], g[o + LG_E + 3 * k + 2]
    sa, ca, sb, cb = math.sin(a), math.cos(a), math.sin(b), math.cos(b)
    if k == 0:
        return -cb, ca * sb, sa * sb
    if k == 1:
        return sb, ca * cb, sa * cb
    return 0.0, -sa, ca


def present_solve(g, n, wc2, a, b, turn, s, r, W, F) -> None:
    """``limit_solve``'s weighted minimum-norm forces ``F`` (3 n, arm frame) for the scaled wrench
    ``r``, each rotor's force measured in its present frame (``_present_axis``): the part across
    its present direction costs ``turn`` times the part along it (the servos must travel for it),
    ``min sum_i wc2_i^-1 (|f_i . d_i|^2 + turn |f_i x d_i|^2)``; a rotor switched off (``wc2`` 0)
    gets none.  ``W`` (48) scratch as ``limit_solve``'s."""
    for j in range(48):
        W[j] = 0.0
    for i in range(n):
        F[3 * i], F[3 * i + 1], F[3 * i + 2] = 0.0, 0.0, 0.0
        if wc2[i] == 0.0:
            continue
        o = i * NLG
        for k in range(int(g[o + LG_NE])):
            ex, ey, ez = _present_axis(g, o, k, a[i], b[i])
            wk = wc2[i] if k == 0 or g[o + LG_NE] != 3.0 else wc2[i] / turn
            _limit_column(g, o, ex, ey, ez, s, W, 42)
            for p in range(6):
                for q in range(p + 1):
                    W[6 * p + q] += wk * (W[42 + p] * W[42 + q])
    big = 0.0
    for j in range(6):
        big = max(big, W[7 * j])
    if not big > 0.0:
        return
    _solve6(W, r, LIMIT_TOL * big)
    for i in range(n):
        if wc2[i] == 0.0:
            continue
        o = i * NLG
        for k in range(int(g[o + LG_NE])):
            ex, ey, ez = _present_axis(g, o, k, a[i], b[i])
            wk = wc2[i] if k == 0 or g[o + LG_NE] != 3.0 else wc2[i] / turn
            _limit_column(g, o, ex, ey, ez, s, W, 42)
            z = 0.0
            for p in range(6):
                z += W[42 + p] * W[36 + p]
            z *= wk
            F[3 * i] += z * ex
            F[3 * i + 1] += z * ey
            F[3 * i + 2] += z * ez


def present_overdrive(g, i, wc2, a, b, at, bt, k):
    """Rotor ``i``'s joint commands for the targets ``at, bt`` from its present angles ``a, b``:
    each tilting joint ``k`` times as far from its present angle, clipped to its travel (a
    first-order servo then runs at its rate limit instead of slowing along its lag as it nears the
    target); a rotor switched off (``wc2`` 0) or a fixed joint keeps its target."""
    if wc2 == 0.0:
        return at, bt
    o = i * NLG
    if g[o + LG_ATILT] > 0.5:
        at = min(max(a + k * (at - a), g[o + LG_AMIN]), g[o + LG_AMAX])
    if g[o + LG_BTILT] > 0.5:
        bt = min(max(b + k * (bt - b), g[o + LG_BMIN]), g[o + LG_BMAX])
    return at, bt


def present_fit(g, n, wc2, a, b, ux, uy, uz, pw, s, w, T, W) -> None:
    """Thrusts ``T`` (N) of the rotors switched on along their present directions ``d(a_i, b_i)``
    for the wrench ``w`` (6; moments times ``s = 1/l_ref``): weighted least squares in which the
    torque and the force along the world's up ``u`` (unit, body axes) weigh ``pw`` and the force
    across ``u`` 1 (the attitude and the height first, the horizontal force given up first),
    ``min |Q (A T - S w)|^2 + eps |T|^2`` (``eps = PF_EPS`` times the largest diagonal entry), by
    Cholesky of the normal equations (a pivot below ``LIMIT_TOL`` dropped); a thrust outside its
    range is fixed at the nearest end and the rest fitted again (at most ``n`` passes).  A rotor
    switched off gets 0.  ``W`` (``pf_fields(n)``) is scratch: the columns, the normal matrix, the
    right side, the fixed flags, the solution, the residual."""
    oc, om, orh, ofx, oy, orr = 0, 6 * n, 6 * n + n * n, 7 * n + n * n, 8 * n + n * n, 9 * n + n * n
    p2 = pw * pw
    for i in range(n):
        T[i] = 0.0
        W[ofx + i] = 0.0 if wc2[i] != 0.0 else 1.0
        o = i * NLG
        sb = math.sin(b[i])
        _limit_column(g, o, -math.cos(b[i]), math.cos(a[i]) * sb, math.sin(a[i]) * sb, s, W, oc + 6 * i)
    for _ in range(n + 1):
        for j in range(6):
            W[orr + j] = w[j] if j < 3 else s * w[j]
        for i in range(n):
            if W[ofx + i] == 1.0 and T[i] != 0.0:
                for j in range(6):
                    W[orr + j] -= T[i] * W[oc + 6 * i + j]
        big = 0.0
        for p in range(n):
            cp = oc + 6 * p
            up = ux * W[cp] + uy * W[cp + 1] + uz * W[cp + 2]
            ur = ux * W[orr] + uy * W[orr + 1] + uz * W[orr + 2]
            x = W[cp] * W[orr] + W[cp + 1] * W[orr + 1] + W[cp + 2] * W[orr + 2] + (p2 - 1.0) * up * ur
            for j in range(3, 6):
                x += p2 * W[cp + j] * W[orr + j]
            W[orh + p] = x if W[ofx + p] == 0.0 else 0.0
            for q in range(p + 1):
                cq = oc + 6 * q
                uq = ux * W[cq] + uy * W[cq + 1] + uz * W[cq + 2]
                x = W[cp] * W[cq] + W[cp + 1] * W[cq + 1] + W[cp + 2] * W[cq + 2] + (p2 - 1.0) * up * uq
                for j in range(3, 6):
                    x += p2 * W[cp + j] * W[cq + j]
                x = x if (W[ofx + p] == 0.0 and W[ofx + q] == 0.0) else 0.0
                W[om + n * p + q] = x
            big = max(big, W[om + n * p + p])
        if not big > 0.0:
            return
        for p in range(n):
            W[om + n * p + p] += PF_EPS * big if W[ofx + p] == 0.0 else 0.0
        tol = LIMIT_TOL * big
        for j in range(n):
            d = W[om + n * j + j]
            for k in range(j):
                d -= W[om + n * j + k] * W[om + n * j + k]
            d = math.sqrt(d) if d > tol else 0.0
            W[om + n * j + j] = d
            for p in range(j + 1, n):
                x = W[om + n * p + j]
                for k in range(j):
                    x -= W[om + n * p + k] * W[om + n * j + k]
                W[om + n * p + j] = x / d if d > 0.0 else 0.0
        for j in range(n):
            x = W[orh + j]
            for k in range(j):
                x -= W[om + n * j + k] * W[oy + k]
            W[oy + j] = x / W[om + n * j + j] if W[om + n * j + j] > 0.0 else 0.0
        for j in range(n - 1, -1, -1):
            x = W[oy + j]
            for k in range(j + 1, n):
                x -= W[om + n * k + j] * W[oy + k]
            W[oy + j] = x / W[om + n * j + j] if W[om + n * j + j] > 0.0 else 0.0
        clipped = False
        for i in range(n):
            if W[ofx + i] != 0.0:
                continue
            o = i * NLG
            t = W[oy + i]
            if t > g[o + LG_TMAX] or t < g[o + LG_TMIN]:
                T[i] = min(max(t, g[o + LG_TMIN]), g[o + LG_TMAX])
                W[ofx + i] = 1.0
                clipped = True
            else:
                T[i] = t
        if not clipped:
            return


def limit_geometry(geo: RotorGeometry, lever) -> np.ndarray:
    """The ``NLG`` fields per rotor of the limits (``lever``: ``rho``, (N, 3)), flat ``(N NLG,)``."""
    g = np.zeros((geo.n, NLG))
    g[:, LG_ATILT], g[:, LG_BTILT] = geo.alpha_tilt, geo.beta_tilt
    g[:, LG_AMIN], g[:, LG_AMAX], g[:, LG_BMIN], g[:, LG_BMAX] = geo.alpha_min, geo.alpha_max, geo.beta_min, geo.beta_max
    g[:, LG_TMIN], g[:, LG_TMAX] = geo.thrust_min, geo.thrust_max
    g[:, LG_C], g[:, LG_AFIX], g[:, LG_BFIX] = geo.c, geo.alpha_fixed, geo.beta_fixed
    g[:, LG_RBA:LG_RBA + 9] = geo.R_BA.reshape(geo.n, 9)
    g[:, LG_RHO:LG_RHO + 3] = lever
    for i, E in enumerate(geo.basis):
        g[i, LG_NE] = E.shape[1]
        g[i, LG_E:LG_E + 3 * E.shape[1]] = E.T.ravel()
    return g.ravel()


# ---- the allocators -------------------------------------------------------------------
# an infinite wrench is a request to saturate: the constrained allocator serves it, the others refuse it
_ALLOCATE = dict(F_B=VEC3(finite=False), M_B=VEC3(finite=False), alpha=ROTORS, beta=ROTORS, omega=ROTORS(optional=True), active=FLAG(optional=True),
                 up_B=VEC3(optional=True))


class _Allocator:
    """Common interface and batching; subclasses implement ``_one``."""

    method: AllocationMethod

    def __init__(self, vehicle, config: AllocationConfig | None = None):
        self.config = config if config is not None else AllocationConfig()
        self.geo = RotorGeometry(vehicle)
        n = self.geo.n
        w = self.config.rotor_weights
        if w is not None and len(w) != n:
            raise InputError(f"rotor_weights lists {len(w)} weights for a vehicle of {n} rotors; give one per rotor")
        self.rotor_weights = np.ones(n) if w is None else np.asarray(w, dtype=float)

    def set_rotor_weights(self, weights) -> None:
        """Change the per-rotor weights of the minimum-norm solutions (``AllocationConfig.rotor_weights``),
        e.g. to hand one rotor's share to the others gradually before it is switched off."""
        w = np.asarray(weights, dtype=float)
        if w.shape != (self.geo.n,) or not np.all(np.isfinite(w)) or np.any(w <= 0):
            raise InputError(f"rotor weights must be {self.geo.n} positive finite numbers, got {weights!r}")
        self.rotor_weights = w
        getattr(self, "_cache", {}).clear()      # solvers cached per rotor subset hold the old weights

    @checked("self.geo", **_ALLOCATE)
    def allocate(self, F_B, M_B, alpha, beta, omega=None, *, active=None, up_B=None) -> Allocation:
        """Rotor inputs for the desired wrench; see the module docstring for the arguments."""
        g = self.geo
        F_B, M_B = np.asarray(F_B, dtype=float), np.asarray(M_B, dtype=float)
        alpha, beta = np.asarray(alpha, dtype=float), np.asarray(beta, dtype=float)
        omega = np.zeros(alpha.shape) if omega is None else np.asarray(omega, dtype=float)
        if F_B.shape[-1:] != (3,) or M_B.shape[-1:] != (3,):
            raise InputError(f"F_B and M_B must end in an axis of 3, got shapes {F_B.shape} and {M_B.shape}")
        for name, v in (("alpha", alpha), ("beta", beta), ("omega", omega)):
            if v.shape[-1:] != (g.n,):
                raise InputError(f"{name} must end in an axis of {g.n} (one per rotor), got shape {v.shape}")
            if not np.all(np.isfinite(v)):
                raise InputError(f"{name} (current actuator state) holds NaN or inf; give finite values")
        if np.any(np.isnan(F_B)) or np.any(np.isnan(M_B)):
            raise InputError("the desired wrench holds NaN; give finite (or infinite, for the constrained allocator) values")
        act = np.ones(g.n, dtype=bool) if active is None else np.asarray(active, dtype=bool)
        if act.shape != (g.n,):
            raise InputError(f"active must hold {g.n} booleans (one per rotor), got shape {act.shape}")
        up = np.array([0.0, 0.0, 1.0]) if up_B is None else np.asarray(up_B, dtype=float)
        lead = np.broadcast_shapes(F_B.shape[:-1], M_B.shape[:-1], alpha.shape[:-1], beta.shape[:-1],
                                   omega.shape[:-1], up.shape[:-1])
        if lead == ():
            return self._one(F_B, M_B, alpha, beta, omega, act, up)
        F_B, M_B, up = (np.broadcast_to(v, lead + (3,)) for v in (F_B, M_B, up))
        alpha, beta, omega = (np.broadcast_to(v, lead + (g.n,)) for v in (alpha, beta, omega))
        out = {k: np.empty(lead + s) for k, s in (("alpha", (g.n,)), ("beta", (g.n,)), ("omega", (g.n,)),
                                                   ("thrust", (g.n,)), ("force_B", (3,)), ("moment_B", (3,)),
                                                   ("within_limits", ()))}
        for idx in np.ndindex(*lead):
            r = self._one(F_B[idx], M_B[idx], alpha[idx], beta[idx], omega[idx], act, up[idx])
            for k in out:
                out[k][idx] = getattr(r, k)
        out["within_limits"] = out["within_limits"].astype(bool)
        return Allocation(**out)

    def _limits(self, w, a0, b0, F, a, b, T, active, lever, alpha0, beta0, resolve_off) -> list:
        """Keep every rotor within its travel and thrust range, in place on ``a, b, T`` (N,):
        ``limit_start``, then up to 2 N passes of ``limit_solve`` for the rotors not fixed,
        ``recover_rotor`` and ``limit_check`` (the engine's allocators take the same steps).
        ``F`` (N, 3): the desired forces in the arm frames; ``a0, b0``: the angles held.
        Returns the fixed flags (1.0: saturated or off, 2.0: alpha pinned)."""
        g = self.geo
        n = g.n
        geo = self._limit_geo(lever)
        wcol = self.rotor_weights ** -0.5
        wc2 = [float(wcol[i] * wcol[i]) if active[i] else 0.0 for i in range(n)]
        fixed, pin = [0.0] * n, [0.0] * n
        Fl = [float(x) for x in np.ravel(F)]
        if not limit_start(geo, n, wc2, [float(x) for x in a0], [float(x) for x in b0], Fl, a, b, T, fixed, pin,
                           resolve_off):
            return fixed
        r, W = [0.0] * 6, [0.0] * 48
        s = 1.0 / g.l_ref
        wl = [float(x) for x in w]
        for _ in range(2 * n):
            limit_residual(geo, n, fixed, a, b, T, wl, s, r)
            limit_solve(geo, n, fixed, pin, wc2, s, r, W, Fl)
            for i in range(n):
                if fixed[i] != 1.0:
                    a[i], b[i], T[i] = recover_rotor(g, i, Fl[3 * i:3 * i + 3], alpha0[i], beta0[i])
            if not limit_check(geo, n, Fl, a, b, T, fixed, pin):
                break
        return fixed

    def _limit_geo(self, lever) -> list:
        cache = self.__dict__.setdefault("_limit_cache", {})
        key = np.asarray(lever, dtype=float).tobytes()
        if key not in cache:
            if len(cache) > 64:
                cache.clear()
            cache[key] = limit_geometry(self.geo, lever).tolist()
        return cache[key]

    def _result(self, alpha, beta, thrust, active) -> Allocation:
        g = self.geo
        a, b = g.angles(alpha, beta)
        omega = g.speed(thrust)
        F, M = g.wrench(a, b, thrust)
        return Allocation(a, b, omega, thrust, F, M, g.within_limits(a, b, omega, active))

    def _require_finite(self, F_B, M_B):
        if not (np.all(np.isfinite(F_B)) and np.all(np.isfinite(M_B))):
            raise InputError(f"the {self.method.value} allocator needs a finite wrench; "
                             "use the constrained allocator for demands it must saturate")

    def _require_planar(self):
        bad = np.flatnonzero(~self.geo.planar)
        if bad.size:
            raise InputError(f"rotor {bad[0]}: alpha tilts with beta fixed at {math.degrees(self.geo.beta_fixed[bad[0]]):g}"
                             " deg (not +-90), so its forces form a cone, not a plane; use the constrained allocator")


class ExactAllocator(_Allocator):
    """Weighted minimum-norm force vectors, angles and speeds recovered from them.

    With ``z`` the stacked subspace coordinates of the active rotors (``f_i = E_i z_i``),
    ``A`` (6 x n) has for rotor i the columns ``[R_BA_i E_i ; (rho_i x + c_i I) R_BA_i E_i]``,
    ``S = diag(1, 1, 1, 1/l_ref, 1/l_ref, 1/l_ref)`` and ``W^(-1/2) = diag(w_i^(-1/2))``::

        z = W^(-1/2) pinv(S A W^(-1/2), rcond=1e-10) S w      (minimum norm, least squares)

    which is ``argmin sum w_i |f_i|^2`` subject to ``A z = w`` whenever ``w`` is reachable.
    Angles and speeds follow from ``recover_rotor`` with continuity to the current angles.
    Limits are not enforced: ``within_limits`` reports them.  For a non-constant lever the
    solve repeats with ``rho`` at the recovered angles until ``rho`` changes by < 1e-15 m;
    if 12 passes do not settle it, Gauss-Newton steps on ``(alpha, beta, T)`` finish it.
    """

    method = AllocationMethod.EXACT

    def __init__(self, vehicle, config: AllocationConfig | None = None):
        super().__init__(vehicle, config)
        self._require_planar()
        self._cache: dict[bytes, np.ndarray] = {}
        self._rest_lever = self.geo.levers(self.geo.alpha_fixed, self.geo.beta_fixed)

    def _one(self, F_B, M_B, alpha, beta, omega, active, up):
        self._require_finite(F_B, M_B)
        a, b, T = self.solve(np.concatenate([F_B, M_B]), alpha, beta, active)
        return self._result(a, b, T, active)

    def allocate_present(self, F_B, M_B, alpha, beta, omega, active, up_B, priority_weight: float,
                         turn_weight: float, overdrive: float = 1.0, spin_down=None) -> Allocation:
        """With rotors out (``active`` False), from the actuators' present state: the servos' angles
        ``alpha, beta`` and the measured speeds ``omega`` (rad/s), (N,) each.  The out rotors' wrench
        there (``coast_wrench``) is taken from the demand; the angles are those of ``present_solve``'s
        forces for the rest (turning a rotor's force costs ``turn_weight``), kept within the limits
        (``_limits``): their targets, each tilting joint commanded ``overdrive`` times as far from its
        present angle and clipped to its travel (``present_overdrive``); the thrusts are ``present_fit``'s
        along the present directions, with the torque and the force along ``up_B`` weighing ``priority_weight``;
        ``spin_down`` ``(i, omega, step)``: rotor ``i``, out, is commanded ``max(omega - step, 0)`` (rad/s;
        its last command less a step), not 0 (the engine's twin:
        ``kernels.control_update``'s path for a vehicle with a rotor out)."""
        g = self.geo
        n = g.n
        self._require_finite(F_B, M_B)
        act = np.asarray(active, dtype=bool)
        geo = self._limit_geo(self._rest_lever)
        wcol = self.rotor_weights ** -0.5
        wc2 = [float(wcol[i] * wcol[i]) if act[i] else 0.0 for i in range(n)]
        a, b = g.angles(np.asarray(alpha, dtype=float), np.asarray(beta, dtype=float))
        omega = np.asarray(omega, dtype=float)
        al, bl = [float(x) for x in a], [float(x) for x in b]
        w = [float(x) for x in np.concatenate([F_B, M_B])]
        coast_wrench(geo, n, wc2, al, bl, [float(x) for x in g.k * omega * np.abs(omega)], w)
        s = 1.0 / g.l_ref
        r, W6, F = [w[j] if j < 3 else s * w[j] for j in range(6)], [0.0] * 48, [0.0] * (3 * n)
        present_solve(geo, n, wc2, al, bl, float(turn_weight), s, r, W6, F)
        a_t, b_t, T_t = np.array(a), np.array(b), np.zeros(n)
        for i in range(n):
            if wc2[i] != 0.0:
                a_t[i], b_t[i], T_t[i] = recover_rotor(g, i, F[3 * i:3 * i + 3], al[i], bl[i])
        self._limits(np.array(w), a, b, np.array(F).reshape(n, 3), a_t, b_t, T_t, act, self._rest_lever, a, b, False)
        for i in range(n):
            a_t[i], b_t[i] = present_overdrive(geo, i, wc2[i], al[i], bl[i], float(a_t[i]), float(b_t[i]),
                                               float(overdrive))
        up = np.asarray(up_B, dtype=float)
        nu = math.sqrt(float(up[0] * up[0] + up[1] * up[1] + up[2] * up[2]))
        T, W = [0.0] * n, [0.0] * pf_fields(n)
        present_fit(geo, n, wc2, al, bl, float(up[0]) / nu, float(up[1]) / nu, float(up[2]) / nu,
                    float(priority_weight), s, w, T, W)
        if spin_down is not None:
            i, w_i, step = spin_down
            v = max(float(w_i) - float(step), 0.0)
            T[i] = float(g.k[i]) * v * v
        return self._result(a_t, b_t, np.array(T), act)

    def solve(self, w, alpha0, beta0, active) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(alpha, beta, thrust)`` (N,) for the stacked wrench ``w = (F_B, M_B)`` (6,)."""
        g = self.geo
        a, b = g.angles(alpha0, beta0)
        if g.lever_constant:
            # every rotor from the one cached solve; the limits take rotors switched off out (re-solving the rest)
            every = np.ones(g.n, dtype=bool)
            z = self._solver(self._rest_lever, every, np.arange(g.n)) @ w
            a_new, b_new = np.array(a), np.array(b)
            T = np.zeros(g.n)
            F = np.zeros((g.n, 3))
            j = 0
            for i in range(g.n):
                E = g.basis[i]
                n = E.shape[1]
                F[i] = E @ z[j:j + n]
                a_new[i], b_new[i], T[i] = recover_rotor(g, i, F[i], alpha0[i], beta0[i])
                j += n
            self._limits(w, a, b, F, a_new, b_new, T, active, self._rest_lever, alpha0, beta0, True)
            return a_new, b_new, T
        idx = np.flatnonzero(active)
        for _ in range(12):
            lever = self._rest_lever if g.lever_constant else g.levers(a, b)
            z = self._solver(lever, active, idx) @ w
            a_new, b_new = np.array(a), np.array(b)
            T = np.zeros(g.n)
            j = 0
            for i in idx:
                E = g.basis[i]
                n = E.shape[1]
                a_new[i], b_new[i], T[i] = recover_rotor(g, i, E @ z[j:j + n], alpha0[i], beta0[i])
                j += n
            if np.max(np.abs(g.levers(a_new, b_new) - lever)) < 1e-15:
                return self._limited(w, alpha0, beta0, a_new, b_new, T, active)
            a, b = a_new, b_new
        return self._limited(w, alpha0, beta0, *self._newton(w, a_new, b_new, T, active), active)

    def _limited(self, w, alpha0, beta0, a, b, T, active):
        """An angle-dependent lever's allocation kept within the limits (levers frozen at its angles)."""
        g = self.geo
        if g.within_limits(a, b, g.speed(T), active):
            return a, b, T
        F = T[:, None] * _direction(a, b)
        a0, b0 = g.angles(alpha0, beta0)
        start = (np.array(a), np.array(b), np.array(T))
        lever = g.levers(a, b)
        for _ in range(12):       # the levers at the limited angles, to a fixed point
            a, b, T = (np.array(x) for x in start)
            fixed = self._limits(w, a0, b0, F, a, b, T, active, lever, alpha0, beta0, False)
            moved = np.max(np.abs(g.levers(a, b) - lever))
            lever = g.levers(a, b)
            if moved < 1e-15:
                break
        # Gauss-Newton on the rotors not fixed finishes what the frozen levers left
        return self._newton(w, a, b, T, active & (np.asarray(fixed) == 0.0))

    def _newton(self, w, a, b, T, active):
        """Gauss-Newton on ``(alpha, beta, T)`` (minimum-norm steps) from a fixed point that stalled."""
        g = self.geo
        n = g.n
        x = np.concatenate([a, b, T])
        free = np.concatenate([g.alpha_tilt & active, g.beta_tilt & active, active])
        for _ in range(30):
            r = g.row_scale * (w - np.concatenate(g.wrench(x[:n], x[n:2 * n], x[2 * n:])))
            if np.max(np.abs(r)) < 1e-14 * g.weight:
                break
            J = (g.row_scale[:, None] * g.jacobian(x))[:, free]
            x[free] += np.linalg.pinv(J, rcond=1e-10) @ r
        return x[:n], x[n:2 * n], x[2 * n:]

    def _solver(self, lever, active, idx) -> np.ndarray:
        """``z = X w``: ``X = W^(-1/2) (S A W^(-1/2))^+ S`` (pinv with rcond 1e-10); cached for a constant lever."""
        g = self.geo
        key = active.tobytes()
        if g.lever_constant and key in self._cache:
            return self._cache[key]
        sizes = [g.basis[i].shape[1] for i in idx]
        A = np.empty((6, sum(sizes)))
        wcol = np.empty(sum(sizes))
        j = 0
        for i, n in zip(idx, sizes):
            cols = g.R_BA[i] @ g.basis[i]
            A[:3, j:j + n] = cols
            A[3:, j:j + n] = _cross(lever[i], cols.T).T + g.c[i] * cols
            wcol[j:j + n] = self.rotor_weights[i] ** -0.5
            j += n
        X = wcol[:, None] * np.linalg.pinv(g.row_scale[:, None] * A * wcol, rcond=1e-10) * g.row_scale
        if g.lever_constant:
            self._cache[key] = X
        return X


class PaperAllocator(_Allocator):
    """The paper's wrench generation (Sec. 5, Fig. 12 block W): rotors along the desired force.

    ``u = F_B / |F_B|``; each active rotor points along the direction of its subspace nearest
    ``u``: ``d_i = E_i E_i^T R_BA_i^T u``, normalised (for the double-tilt rotor ``d_i`` is ``u``
    itself; a zero projection or ``F_B = 0`` keeps the current direction).  Its angles are
    ``recover_rotor(d_i)``; then the signed thrusts solve the six wrench equations by least
    squares, ``T = W^(-1/2) pinv(S A_d W^(-1/2), rcond=1e-10) S w`` with columns
    ``A_d[:, i] = [R_BA_i d_i ; (rho_i x + c_i I) R_BA_i d_i]`` (for parallel double-tilt rotors:
    total thrust ``|F_B|``, the two torques across ``u`` from the levers, the torque along ``u``
    from the drag).  Limits are not enforced: ``within_limits`` reports them.
    """

    method = AllocationMethod.PAPER

    def __init__(self, vehicle, config: AllocationConfig | None = None):
        super().__init__(vehicle, config)
        self._require_planar()

    def _one(self, F_B, M_B, alpha, beta, omega, active, up):
        self._require_finite(F_B, M_B)
        g = self.geo
        a, b = g.angles(alpha, beta)
        a, b = np.array(a), np.array(b)
        nF = float(np.linalg.norm(F_B))
        idx = np.flatnonzero(active)
        for i in idx:
            if nF > 0.0:
                E = g.basis[i]
                t = E @ (E.T @ (g.R_BA[i].T @ (F_B / nF)))
                nt = float(np.linalg.norm(t))
                if nt > AXIS_TOL:
                    a[i], b[i], _ = recover_rotor(g, i, t / nt, a[i], b[i])
        d_B = np.einsum("nij,nj->ni", g.R_BA, _direction(a, b))
        lever = g.levers(a, b)
        A = np.empty((6, idx.size))
        A[:3] = d_B[idx].T
        A[3:] = (_cross(lever[idx], d_B[idx]) + g.c[idx, None] * d_B[idx]).T
        wcol = self.rotor_weights[idx] ** -0.5
        w = np.concatenate([F_B, M_B])
        Ts = wcol * (np.linalg.pinv(g.row_scale[:, None] * A * wcol, rcond=1e-10) @ (g.row_scale * w))
        T = np.zeros(g.n)
        F = np.zeros((g.n, 3))
        held_a, held_b = np.array(a), np.array(b)
        for i, t in zip(idx, Ts):
            F[i] = t * _direction(a[i], b[i])
            a[i], b[i], T[i] = recover_rotor(g, i, F[i], a[i], b[i])
        a0, b0 = g.angles(alpha, beta)
        self._limits(np.concatenate([F_B, M_B]), a0, b0, F, a, b, T, active, lever, held_a, held_b, False)
        return self._result(a, b, T, active)


class ConstrainedAllocator(_Allocator):
    """Allocation within thrust, angle and servo-rate limits, by iterated bounded least squares.

    Variables ``x``: per active rotor its free angles and signed thrust ``T`` (N).  Bounds:
    ``T`` in ``[0, k w_max^2]`` (``[-k w_max^2, k w_max^2]`` if bidirectional); each angle in
    its limits intersected with ``current +- servo_rate * period`` (the current angle clipped
    into the limits first).  Each pass linearises the wrench ``w(x)`` and solves::

        min_dx |P (J dx - (w_d - w(x)))|^2 + mu^2 |D dx|^2,   lo - x <= dx <= hi - x

    with ``scipy.optimize.lsq_linear`` (BVLS), ``D = diag(1/rad, 1/T_ref)``, and ``mu``
    Levenberg-Marquardt damping (a pass that does not lower the cost is rejected and ``mu``
    grows).  Starts, clipped into the bounds and tried in order of cost until one meets the
    tolerance: the current state, the exact allocation, the rest angles at hover thrust.
    First ``P`` is plain (moments divided by ``l_ref``).  If no start reaches the wrench, the
    priority decides: ``P`` weighs the torque and the force along the world's up ``up_B`` by
    ``priority_weight`` against the two horizontal force components, and the descent goes on
    from the best point found, so an unreachable wrench gives up horizontal force first.
    Non-finite demands are clipped to twice what all rotors together can give.  The result
    never leaves the bounds and is never NaN.
    """

    method = AllocationMethod.CONSTRAINED

    def __init__(self, vehicle, config: AllocationConfig | None = None, *, period: float = 1.0 / 250.0):
        super().__init__(vehicle, config)
        if not (period > 0 and math.isfinite(period)):
            raise InputError(f"period must be a positive finite control period in s, got {period!r}")
        self.period = period
        g = self.geo
        self._exact = ExactAllocator(vehicle, config) if bool(np.all(g.planar)) else None
        self.force_cap = 2.0 * float(np.sum(g.thrust_max))
        lever_max = float(np.max(np.linalg.norm(g.offset, axis=1) + np.linalg.norm(g.L, axis=1)
                                 + np.linalg.norm(g.l, axis=1)))
        self.moment_cap = self.force_cap * (lever_max + float(np.max(np.abs(g.c))))

    def bounds(self, alpha, beta, active, servo_rate=None, period=None):
        """Absolute bounds ``(lo, hi)`` of ``alpha``, ``beta`` (rad) and ``T`` (N), each (N,)."""
        g = self.geo
        rate = self.config.servo_rate if servo_rate is None else servo_rate
        dt = self.period if period is None else period
        step = rate * dt if math.isfinite(rate) else math.inf
        out = []
        for x, lo, hi, tilt in ((alpha, g.alpha_min, g.alpha_max, g.alpha_tilt),
                                (beta, g.beta_min, g.beta_max, g.beta_tilt)):
            x0 = np.clip(x, lo, hi)
            lo_x = np.where(tilt & active, np.maximum(lo, x0 - step), x0)
            hi_x = np.where(tilt & active, np.minimum(hi, x0 + step), x0)
            out += [lo_x, hi_x]
        out += [np.where(active, g.thrust_min, 0.0), np.where(active, g.thrust_max, 0.0)]
        return out

    @checked("self.geo", **_ALLOCATE)
    def allocate(self, F_B, M_B, alpha, beta, omega=None, *, active=None, up_B=None,
                 servo_rate: float | None = None, period: float | None = None) -> Allocation:
        """As the other allocators; ``servo_rate`` (rad/s) and ``period`` (s) override the config."""
        if servo_rate is not None and not servo_rate > 0:
            raise InputError(f"servo_rate must be positive in rad/s (inf for none), got {servo_rate!r}")
        if period is not None and not (period > 0 and math.isfinite(period)):
            raise InputError(f"period must be a positive finite time in s, got {period!r}")
        self._override = (servo_rate, period)
        try:
            return super().allocate(F_B, M_B, alpha, beta, omega, active=active, up_B=up_B)
        finally:
            self._override = (None, None)

    _override = (None, None)

    def _one(self, F_B, M_B, alpha, beta, omega, active, up):
        g = self.geo
        w_d = np.concatenate([np.clip(F_B, -self.force_cap, self.force_cap),
                              np.clip(M_B, -self.moment_cap, self.moment_cap)])
        a_lo, a_hi, b_lo, b_hi, t_lo, t_hi = self.bounds(alpha, beta, active, *self._override)
        lo = np.concatenate([a_lo, b_lo, t_lo])
        hi = np.concatenate([a_hi, b_hi, t_hi])
        free = hi - lo > 1e-14
        n = g.n
        t_ref = max(g.weight / max(int(active.sum()), 1), 1e-9)
        D = np.concatenate([np.ones(2 * n), np.full(n, 1.0 / t_ref)])
        tol2 = self.config.tolerance**2

        def make_cost(P):
            def cost_of(x):
                F, M = g.wrench(x[:n], x[n:2 * n], x[2 * n:])
                r = P @ (w_d - np.concatenate([F, M])) / g.weight
                return float(r @ r), r
            return cost_of

        a0, b0 = g.angles(alpha, beta)
        starts = [np.concatenate([a0, b0, np.where(active, g.k * omega * np.abs(omega), 0.0)])]
        if self._exact is not None:
            starts.append(np.concatenate(self._exact.solve(w_d, a0, b0, active)))
        starts.append(np.concatenate([g.alpha_fixed, g.beta_fixed, np.full(n, t_ref)]))
        starts = [np.clip(x, lo, hi) for x in starts]
        # first the plain residual (well conditioned: fast to an exact answer when there is one)
        plain = make_cost(self._priority(up, 1.0))
        found = []
        for _, _, x0 in sorted((plain(x)[0], k, x) for k, x in enumerate(starts)):
            found.append(self._descend(x0, plain, lo, hi, free, self._priority(up, 1.0), D))
            if found[-1][1] <= tol2:
                x = found[-1][0]
                return self._result(x[:n], x[n:2 * n], x[2 * n:], active)
        # unreachable: the priority decides what to give up
        P = self._priority(up, self.config.priority_weight)
        ranked = make_cost(P)
        x0 = min((x for x, _ in found), key=lambda x: ranked(x)[0])
        x, _ = self._descend(x0, ranked, lo, hi, free, P, D)
        return self._result(x[:n], x[n:2 * n], x[2 * n:], active)

    def _descend(self, x, cost_of, lo, hi, free, P, D):
        """Levenberg-Marquardt passes of bounded least squares from ``x``; returns ``(x, cost)``."""
        g = self.geo
        cost, r = cost_of(x)
        tol2 = self.config.tolerance**2
        mu = 1e-3
        for _ in range(self.config.max_iterations):
            if cost <= tol2 or not free.any():
                break
            J = g.jacobian(x) / g.weight
            Jf = (P @ J)[:, free]
            A = np.vstack([Jf, np.diag(mu * D[free])])
            rhs = np.concatenate([r, np.zeros(int(free.sum()))])
            sol = _lsq_linear(A, rhs, bounds=(lo[free] - x[free], hi[free] - x[free]), method="bvls")
            x_new = x.copy()
            x_new[free] = np.clip(x[free] + sol.x, lo[free], hi[free])
            c_new, r_new = cost_of(x_new)
            if np.max(np.abs(x_new - x) * D) < 1e-13:
                break
            if c_new < cost:
                x, cost, r = x_new, c_new, r_new
                mu = max(mu * 0.1, 1e-9)
            else:
                mu *= 10.0
                if mu > 1e3:
                    break
        return x, cost

    def _priority(self, up, p: float) -> np.ndarray:
        """``P`` (6 x 6): rows (horizontal force 2, up force 1, torque / l_ref 3), the last four times ``p``."""
        g = self.geo
        nu = float(np.linalg.norm(up))
        u = np.array([0.0, 0.0, 1.0]) if not (nu > 0 and math.isfinite(nu)) else up / nu
        e1 = _cross(u, [1.0, 0.0, 0.0])
        if np.linalg.norm(e1) < 0.5:
            e1 = _cross(u, [0.0, 1.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = _cross(u, e1)
        P = np.zeros((6, 6))
        P[0, :3], P[1, :3], P[2, :3] = e1, e2, p * u
        P[3:, 3:] = (p / g.l_ref) * np.eye(3)
        return P

@checked(vehicle=VEHICLE, config=Arg("type", types=(AllocationConfig,), optional=True), period=POSITIVE)
def make_allocator(vehicle, config: AllocationConfig | None = None, *, period: float = 1.0 / 250.0):
    """The allocator that ``config.method`` names, built for ``vehicle``."""
    config = config if config is not None else AllocationConfig()
    if config.method == AllocationMethod.PAPER:
        return PaperAllocator(vehicle, config)
    if config.method == AllocationMethod.EXACT:
        return ExactAllocator(vehicle, config)
    return ConstrainedAllocator(vehicle, config, period=period)
