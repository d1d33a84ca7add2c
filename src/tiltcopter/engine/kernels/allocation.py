"""The allocators: the rotor recovery, the allocation within the servos' travel and
the speed cap (``limits``, ``control.allocation``'s own functions compiled), the exact and the paper's
allocators, the present-state allocation."""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ...control import allocation as _alloc
from ...control.allocation import (
    LG_AFIX,
    LG_AMAX,
    LG_AMIN,
    LG_ATILT,
    LG_BFIX,
    LG_BMAX,
    LG_BMIN,
    LG_BTILT,
    LG_C,
    LG_E,
    LG_NE,
    LG_RBA,
    LG_RHO,
    LG_TMAX,
    LG_TMIN,
    NLG,
)
from .compiler import _LEAF, _OPT
from .layout import (
    ANGLE_TOL,
    AXIS_TOL,
    INV_TWO_PI,
    KIND_ALPHA,
    KIND_BOTH,
    KIND_FIXED,
    NV,
    R_AFIX,
    R_AK,
    R_AMAX,
    R_AMIN,
    R_ATILT,
    R_BFIX,
    R_BIDIR,
    R_BMAX,
    R_BMIN,
    R_BTILT,
    R_C,
    R_E,
    R_K,
    R_PROJ,
    R_RBA,
    R_RHO,
    R_TMAX,
    R_WCOL,
    R_Y,
    TWO_PI,
    V_FOVER,
    V_FPW,
    V_FRAMP,
    V_FRAMPW,
    V_FSDR,
    V_FTURN,
    V_SCALE,
)
from .mathlib import atan2v, sincos

__all__ = ["_coast_wrench", "_limit_axis", "_limit_check", "_limit_clip", "_limit_column", "_limit_fill",
           "_limit_residual", "_limit_solve", "_limit_start", "_limit_violation", "_present",
           "_present_axis", "_present_fit", "_present_overdrive", "_present_solve", "_recover_both", "_rotor_force",
           "_solve6", "_twin", "_wrap_near", "allocate_exact", "allocate_paper", "cw_fields", "limits", "recover", "sw_fields"]


# ---- allocation: twins of control.allocation.recover_rotor and the allocators ----------
@nb.njit(forceinline=True, **_OPT)
def _wrap_near(x, ref, lo, hi):
    """Twin of ``allocation._wrap_near`` (closed form, branch-free): ``(y, violation)``."""
    k0 = np.rint((ref - x) * INV_TWO_PI)
    k_lo = np.ceil((lo - ANGLE_TOL - x) * INV_TWO_PI)      # -inf / +inf for infinite limits
    k_hi = np.floor((hi + ANGLE_TOL - x) * INV_TWO_PI)
    y_up = x + TWO_PI * k_lo
    y_dn = x + TWO_PI * k_hi
    v_up = y_up - hi
    v_dn = lo - y_dn
    dn = (v_dn < v_up) | ((v_dn == v_up) & (abs(y_dn - ref) <= abs(y_up - ref)))
    k = min(max(k0, k_lo), k_hi) if k_lo <= k_hi else (k_hi if dn else k_lo)
    y = x + TWO_PI * k
    viol = max(lo - y, 0.0, y - hi)
    return y, (0.0 if viol <= ANGLE_TOL else viol)


@nb.njit(**_LEAF)
def recover(P, i, N, C, b, fx, fy, fz, alpha0, beta0):
    """Twin of ``allocation.recover_rotor`` for rotor ``i`` of vehicle ``b``: ``(alpha, beta, T)``."""
    def p(f):
        return P[(NV + f * N) * C + i * C + b]
    kind = int(p(R_AK))
    a_tilt, b_tilt = p(R_ATILT) > 0.5, p(R_BTILT) > 0.5
    bidir = p(R_BIDIR) > 0.5
    a0 = alpha0 if a_tilt else p(R_AFIX)
    b0 = beta0 if b_tilt else p(R_BFIX)
    T = math.sqrt(fx * fx + fy * fy + fz * fz)
    if kind == KIND_FIXED:
        return a0, b0, fx * p(R_E) + fy * p(R_E + 1) + fz * p(R_E + 2)
    if T == 0.0:
        return a0, b0, 0.0
    # the candidates as scalars (j-th of the reference's list): no arrays on this per-rotor path
    if kind == KIND_BOTH:
        h = math.hypot(fy, fz)
        if h <= AXIS_TOL * T:
            a = a0
            bb = math.atan2(fy * math.cos(a) + fz * math.sin(a), -fx)
        else:
            a = math.atan2(fz, fy)
            bb = math.atan2(h, -fx)
        nc = 4 if bidir else 2
    elif kind == KIND_ALPHA:
        sb = math.sin(b0)
        a = math.atan2(fz * sb, fy * sb)
        bb = b0
        nc = 2 if bidir else 1
    else:
        a = a0
        bb = math.atan2(fy * p(R_E + 4) + fz * p(R_E + 5), -fx)
        nc = 2 if bidir else 1
    best_k = math.inf
    best_d = math.inf
    ra, rb, rt = a0, b0, 0.0
    for j in range(nc):
        if j == 0:
            ja, jb, t = a, bb, T
        elif kind == KIND_BOTH:
            if j == 1:
                ja, jb, t = a + math.pi, -bb, T
            elif j == 2:
                ja, jb, t = a + math.pi, math.pi - bb, -T
            else:
                ja, jb, t = a, bb - math.pi, -T
        elif kind == KIND_ALPHA:
            ja, jb, t = a + math.pi, b0, -T
        else:
            ja, jb, t = a0, bb - math.pi, -T
        va = 0.0
        vb = 0.0
        if a_tilt:
            ja, va = _wrap_near(ja, a0, p(R_AMIN), p(R_AMAX))
        if b_tilt:
            jb, vb = _wrap_near(jb, b0, p(R_BMIN), p(R_BMAX))
        sv = 1.0 if (t < 0 and not bidir) else 0.0
        key = va + vb + sv
        d = abs(ja - a0) + abs(jb - b0)
        if key < best_k or (key == best_k and d < best_d):
            best_k, best_d = key, d
            ra, rb, rt = ja, jb, t
    return ra, rb, rt


@nb.njit(forceinline=True, **_OPT)
def _recover_both(a0, b0, fx, fy, fz, a_min, a_max, b_min, b_max):
    """``recover`` for a rotor whose two joints tilt and whose motor turns one way (the candidates
    ``(a, b, T)`` and ``(a + pi, -b, T)``), branch-free so that it vectorises: ``(alpha, beta, T)``."""
    T = math.sqrt(fx * fx + fy * fy + fz * fz)
    h = math.sqrt(fy * fy + fz * fz)
    along = h <= AXIS_TOL * T
    sa0, ca0 = sincos(a0)
    a = a0 if along else atan2v(fz, fy)
    bb = atan2v(fy * ca0 + fz * sa0 if along else h, -fx)
    ja1, va1 = _wrap_near(a, a0, a_min, a_max)
    jb1, vb1 = _wrap_near(bb, b0, b_min, b_max)
    ja2, va2 = _wrap_near(a + math.pi, a0, a_min, a_max)
    jb2, vb2 = _wrap_near(-bb, b0, b_min, b_max)
    k1 = va1 + vb1
    k2 = va2 + vb2
    d1 = abs(ja1 - a0) + abs(jb1 - b0)
    d2 = abs(ja2 - a0) + abs(jb2 - b0)
    second = (k2 < k1) | ((k2 == k1) & (d2 < d1))
    ra = ja2 if second else ja1
    rb = jb2 if second else jb1
    zero = T == 0.0
    return (a0 if zero else ra), (b0 if zero else rb), T


# the limits' steps: control.allocation's own functions compiled (each calling the compiled others)
def _twin(fn, **callees):
    g = dict(fn.__globals__)
    g.update(callees)
    return nb.njit(**_LEAF)(type(fn)(fn.__code__, g, fn.__name__, fn.__defaults__, fn.__closure__))


_limit_violation = _twin(_alloc.limit_violation)


_limit_clip = _twin(_alloc.limit_clip)


_limit_axis = _twin(_alloc._limit_axis)


_limit_column = _twin(_alloc._limit_column)


_rotor_force = _twin(_alloc.rotor_force)


_limit_residual = _twin(_alloc.limit_residual, rotor_force=_rotor_force)


_solve6 = _twin(_alloc._solve6)


_limit_solve = _twin(_alloc.limit_solve, _limit_axis=_limit_axis, _limit_column=_limit_column, _solve6=_solve6)


_limit_check = _twin(_alloc.limit_check, limit_violation=_limit_violation, limit_clip=_limit_clip)


_limit_start = _twin(_alloc.limit_start, limit_check=_limit_check)


_coast_wrench = _twin(_alloc.coast_wrench, rotor_force=_rotor_force)


_present_fit = _twin(_alloc.present_fit, _limit_column=_limit_column)


_present_axis = _twin(_alloc._present_axis)


_present_overdrive = _twin(_alloc.present_overdrive)


_present_solve = _twin(_alloc.present_solve, _present_axis=_present_axis, _limit_column=_limit_column,
                       _solve6=_solve6)


@nb.njit(forceinline=True, cache=True)
def sw_fields(N):
    """Scratch of the limits (``limits``) for ``N`` rotor slots, then of the present-state
    allocation (``_present``: the measured thrusts, ``present_fit``'s)."""
    return N * (NLG + 8) + 54 + N + 6 * N + N * N + 3 * N + 6


@nb.njit(forceinline=True, cache=True)
def cw_fields(N, C):
    """Fields of ``control_update``'s scratch ``CW`` (its comment gives the layout)."""
    return 6 + 5 * N + 6 * C + sw_fields(N)


@nb.njit(**_LEAF)
def limits(P, N, NA, C, b, w6, a_meas, b_meas, ra, rb, out_a, out_b, out_T, SW, resolve_off):
    """Twin of ``_Allocator._limits`` for vehicle ``b``: every rotor kept within its joints' travel
    and thrust cap, clipping and re-solving the rest (``control.allocation``'s limit functions).
    ``SW`` (``sw_fields(N)``): the geometry, then the desired forces ``F`` (3 N, arm frame; the
    caller's), fixed flags, weights, the held angles, the pinned alphas, the residual and the 6 x 6 system;
    ``ra, rb``: the angles ``recover`` keeps near; a rotor whose ``R_WCOL`` is 0 is switched off."""
    G = SW[0:N * NLG]
    F = SW[N * NLG:N * (NLG + 3)]
    fixed = SW[N * (NLG + 3):N * (NLG + 4)]
    wc2 = SW[N * (NLG + 4):N * (NLG + 5)]
    a0 = SW[N * (NLG + 5):N * (NLG + 6)]
    b0 = SW[N * (NLG + 6):N * (NLG + 7)]
    pin = SW[N * (NLG + 7):N * (NLG + 8)]
    r = SW[N * (NLG + 8):N * (NLG + 8) + 6]
    W = SW[N * (NLG + 8) + 6:N * (NLG + 8) + 54]
    _limit_fill(P, N, NA, C, b, a_meas, b_meas, G, wc2, a0, b0)
    if not _limit_start(G, NA, wc2, a0, b0, F, out_a, out_b, out_T, fixed, pin, resolve_off):
        return
    s = P[V_SCALE * C + b]
    for _ in range(2 * NA):
        _limit_residual(G, NA, fixed, out_a, out_b, out_T, w6, s, r)
        _limit_solve(G, NA, fixed, pin, wc2, s, r, W, F)
        for i in range(NA):
            if fixed[i] != 1.0:
                out_a[i], out_b[i], out_T[i] = recover(P, i, N, C, b, F[3 * i], F[3 * i + 1], F[3 * i + 2],
                                                       ra[i], rb[i])
        if not _limit_check(G, NA, F, out_a, out_b, out_T, fixed, pin):
            break


@nb.njit(forceinline=True, **_LEAF)
def _limit_fill(P, N, NA, C, b, a_meas, b_meas, G, wc2, a0, b0):
    """The limits' geometry ``G`` (``NLG`` per rotor), weights ``wc2`` and held angles of vehicle ``b``."""
    for i in range(NA):
        def p(f):
            return P[(NV + f * N) * C + i * C + b]
        o = i * NLG
        wc = p(R_WCOL)
        wc2[i] = wc * wc
        at, bt = p(R_ATILT) > 0.5, p(R_BTILT) > 0.5
        a0[i] = a_meas[i] if at else p(R_AFIX)
        b0[i] = b_meas[i] if bt else p(R_BFIX)
        G[o + LG_ATILT], G[o + LG_BTILT] = p(R_ATILT), p(R_BTILT)
        G[o + LG_AMIN], G[o + LG_AMAX], G[o + LG_BMIN], G[o + LG_BMAX] = p(R_AMIN), p(R_AMAX), p(R_BMIN), p(R_BMAX)
        G[o + LG_TMAX] = p(R_TMAX)
        G[o + LG_TMIN] = -p(R_TMAX) if p(R_BIDIR) > 0.5 else 0.0
        G[o + LG_C], G[o + LG_AFIX], G[o + LG_BFIX] = p(R_C), p(R_AFIX), p(R_BFIX)
        for j in range(9):
            G[o + LG_RBA + j] = p(R_RBA + j)
            G[o + LG_E + j] = 0.0
        for j in range(3):
            G[o + LG_RHO + j] = p(R_RHO + j)
        kind = p(R_AK)
        if kind == KIND_BOTH:
            G[o + LG_NE] = 3.0
            G[o + LG_E], G[o + LG_E + 4], G[o + LG_E + 8] = 1.0, 1.0, 1.0
        else:
            ne = 1 if kind == KIND_FIXED else 2
            G[o + LG_NE] = float(ne)
            for j in range(3 * ne):
                G[o + LG_E + j] = p(R_E + j)


@nb.njit(**_LEAF)
def _present(P, N, NA, C, b, Z, w6, am, bm, oa, ob, oT, SW, ux, uy, uz):
    """Twin of ``ExactAllocator.allocate_present`` for vehicle ``b`` with a rotor out (``R_WCOL`` 0):
    the out rotors' wrench at the servos' angles ``am, bm`` and the measured speeds (``Z``) taken
    from ``w6`` (in place), the angles of the rest from ``present_solve`` within the ``limits``,
    the joints overdriven (``present_overdrive``, ``V_FOVER``), then the thrusts fitted along the
    present directions (``present_fit``; ``u`` the world's up in body axes); a rotor out for a
    joint's angle deficit (``V_FRAMP``) commanded its last speed (``V_FRAMPW``) less ``V_FSDR``."""
    G = SW[0:N * NLG]
    wc2 = SW[N * (NLG + 4):N * (NLG + 5)]
    a0 = SW[N * (NLG + 5):N * (NLG + 6)]
    b0 = SW[N * (NLG + 6):N * (NLG + 7)]
    o = N * (NLG + 8) + 54
    Tm = SW[o:o + N]
    PW = SW[o + N:o + N + 6 * N + N * N + 3 * N + 6]
    _limit_fill(P, N, NA, C, b, am, bm, G, wc2, a0, b0)
    for i in range(NA):
        w = Z[(13 + 4 * N) * C + i * C + b]
        Tm[i] = P[(NV + R_K * N) * C + i * C + b] * w * abs(w)
    _coast_wrench(G, NA, wc2, a0, b0, Tm, w6)
    F = SW[N * NLG:N * (NLG + 3)]
    r = SW[N * (NLG + 8):N * (NLG + 8) + 6]
    W = SW[N * (NLG + 8) + 6:N * (NLG + 8) + 54]
    s = P[V_SCALE * C + b]
    for j in range(6):
        r[j] = w6[j] if j < 3 else s * w6[j]
    _present_solve(G, NA, wc2, a0, b0, P[V_FTURN * C + b], s, r, W, F)
    for i in range(NA):
        oa[i], ob[i], oT[i] = a0[i], b0[i], 0.0
        if wc2[i] != 0.0:
            oa[i], ob[i], oT[i] = recover(P, i, N, C, b, F[3 * i], F[3 * i + 1], F[3 * i + 2], am[i], bm[i])
    limits(P, N, NA, C, b, w6, am, bm, am, bm, oa, ob, oT, SW, False)
    _limit_fill(P, N, NA, C, b, am, bm, G, wc2, a0, b0)
    k = P[V_FOVER * C + b]
    for i in range(NA):
        oa[i], ob[i] = _present_overdrive(G, i, wc2[i], a0[i], b0[i], oa[i], ob[i], k)
    nu = math.sqrt(ux * ux + uy * uy + uz * uz)
    _present_fit(G, NA, wc2, a0, b0, ux / nu, uy / nu, uz / nu, P[V_FPW * C + b], P[V_SCALE * C + b], w6, oT, PW)
    j = int(P[V_FRAMP * C + b]) - 1
    if j >= 0:
        # out for a joint's angle deficit: spun down from its last command, not braked at once
        # (the speed kept as the held command's, _hold's)
        kk = P[(NV + R_K * N) * C + j * C + b]
        v = max(P[V_FRAMPW * C + b] - P[V_FSDR * C + b], 0.0)
        oT[j] = kk * v * v
        P[V_FRAMPW * C + b] = math.sqrt(abs(oT[j]) / kk)


@nb.njit(**_LEAF)
def allocate_exact(P, N, NA, C, b, w6, a_meas, b_meas, out_a, out_b, out_T, SW):
    """Twin of ``ExactAllocator.solve`` for a constant lever (``f_i = Y_i w``, then ``limits``) for
    vehicle ``b``; ``SW`` scratch (``sw_fields(N)``)."""
    def p(i, f):
        return P[(NV + f * N) * C + i * C + b]
    F = SW[N * NLG:N * (NLG + 3)]
    for i in range(NA):
        f0 = 0.0
        f1 = 0.0
        f2 = 0.0
        for j in range(6):
            f0 += p(i, R_Y + j) * w6[j]
            f1 += p(i, R_Y + 6 + j) * w6[j]
            f2 += p(i, R_Y + 12 + j) * w6[j]
        F[3 * i], F[3 * i + 1], F[3 * i + 2] = f0, f1, f2
        out_a[i], out_b[i], out_T[i] = recover(P, i, N, C, b, f0, f1, f2, a_meas[i], b_meas[i])
    limits(P, N, NA, C, b, w6, a_meas, b_meas, a_meas, b_meas, out_a, out_b, out_T, SW, True)


@nb.njit(**_OPT)
def allocate_paper(P, N, NA, C, b, w6, a_meas, b_meas, out_a, out_b, out_T, SW):
    """Twin of ``PaperAllocator._one`` for vehicle ``b``, then ``limits`` (it allocates, so it is
    kept apart from the kernels compiled without reference counting); ``SW`` scratch (``sw_fields(N)``)."""
    def p(i, f):
        return P[(NV + f * N) * C + i * C + b]
    nF = math.sqrt(w6[0] ** 2 + w6[1] ** 2 + w6[2] ** 2)
    A = np.empty((6, NA))
    dirs = np.empty((NA, 3))
    for i in range(NA):
        a = a_meas[i] if p(i, R_ATILT) > 0.5 else p(i, R_AFIX)
        bb = b_meas[i] if p(i, R_BTILT) > 0.5 else p(i, R_BFIX)
        if nF > 0.0:
            u0, u1, u2 = w6[0] / nF, w6[1] / nF, w6[2] / nF
            v = np.empty(3)
            for r in range(3):   # R_BA^T u
                v[r] = p(i, R_RBA + r) * u0 + p(i, R_RBA + 3 + r) * u1 + p(i, R_RBA + 6 + r) * u2
            t = np.empty(3)
            for r in range(3):
                t[r] = p(i, R_PROJ + 3 * r) * v[0] + p(i, R_PROJ + 3 * r + 1) * v[1] + p(i, R_PROJ + 3 * r + 2) * v[2]
            nt = math.sqrt(t[0] ** 2 + t[1] ** 2 + t[2] ** 2)
            if nt > AXIS_TOL:
                a, bb, _ = recover(P, i, N, C, b, t[0] / nt, t[1] / nt, t[2] / nt, a, bb)
        out_a[i], out_b[i] = a, bb
        d0, d1, d2 = -math.cos(bb), math.cos(a) * math.sin(bb), math.sin(a) * math.sin(bb)
        dirs[i, 0], dirs[i, 1], dirs[i, 2] = d0, d1, d2
        D = np.empty(3)
        for r in range(3):
            D[r] = p(i, R_RBA + 3 * r) * d0 + p(i, R_RBA + 3 * r + 1) * d1 + p(i, R_RBA + 3 * r + 2) * d2
        rho0, rho1, rho2 = p(i, R_RHO), p(i, R_RHO + 1), p(i, R_RHO + 2)
        c = p(i, R_C)
        sc = P[V_SCALE * C + b]
        wc = p(i, R_WCOL)
        A[0, i], A[1, i], A[2, i] = D[0] * wc, D[1] * wc, D[2] * wc
        A[3, i] = sc * (rho1 * D[2] - rho2 * D[1] + c * D[0]) * wc
        A[4, i] = sc * (rho2 * D[0] - rho0 * D[2] + c * D[1]) * wc
        A[5, i] = sc * (rho0 * D[1] - rho1 * D[0] + c * D[2]) * wc
    Ap = np.linalg.pinv(A, rcond=1e-10)
    sw = np.empty(6)
    sc = P[V_SCALE * C + b]
    for j in range(6):
        sw[j] = w6[j] if j < 3 else sc * w6[j]
    F = SW[N * NLG:N * (NLG + 3)]
    ra, rb = np.empty(NA), np.empty(NA)
    for i in range(NA):
        s = 0.0
        for j in range(6):
            s += Ap[i, j] * sw[j]
        t = p(i, R_WCOL) * s
        F[3 * i], F[3 * i + 1], F[3 * i + 2] = t * dirs[i, 0], t * dirs[i, 1], t * dirs[i, 2]
        ra[i], rb[i] = out_a[i], out_b[i]
        out_a[i], out_b[i], out_T[i] = recover(P, i, N, C, b, t * dirs[i, 0], t * dirs[i, 1], t * dirs[i, 2],
                                               out_a[i], out_b[i])
    limits(P, N, NA, C, b, w6, a_meas, b_meas, ra, rb, out_a, out_b, out_T, SW, False)
