"""The plant: aerodynamic tables, each rotor's wrench with servo and motor dynamics
(``_rotor``), the aerodynamic moments, the moving mass distribution, the derivative, RK4 and the
projection after a step."""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .compiler import _LEAF, _OPT, _at, _fma, _lanes, _plug, _st
from .layout import (
    M_CV,
    M_DYN,
    M_INVJ,
    M_INVL,
    M_INVR,
    M_INVTDN,
    M_INVTUP,
    M_KE,
    M_KIND,
    M_KT,
    M_R,
    M_TC,
    M_WMAX,
    M_WMIN,
    M_WS,
    NV,
    NWR,
    R_B,
    R_IA,
    R_IB,
    R_IP,
    R_K,
    R_L,
    R_LP,
    R_OFF,
    R_PAC,
    R_PAI,
    R_PAM,
    R_PBC,
    R_PBI,
    R_PBM,
    R_RBA,
    R_SA,
    R_SB,
    R_SPIN,
    V_CP,
    V_G,
    V_INVM,
    V_J,
    V_JINV,
    V_JPR,
    V_PDRAG,
    V_PFF,
    V_RDRAG,
    V_RROLL,
    V_S0,
    V_TAB,
)
from .mathlib import SMALL_TURN, _clip, _rot, _sincos_small, sincos

__all__ = ["MM_SUMS", "MODE_AERO", "MODE_COULOMB", "MODE_GYRO", "MODE_LEAN", "MODE_MASS", "MODE_NEAR",
           "MODE_REACT", "MODE_TABLES", "TAB_HEAD", "_a2p", "_ax", "_cr", "_derivative", "_fr_kept",
           "_fr_stage", "_geometry", "_joint_motion", "_mm_rotor", "_p2a", "_rotor", "_trig", "aero_add",
           "chunk_mode", "derivative", "fr_fields", "fw_fields", "mm_fields", "moving_mass", "project",
           "rk4_step", "table_add", "table_lookup", "table_lookup_rows", "tables_add"]


# ---- aerodynamic tables ----------------------------------------------------------------
# A table at offset o of TAB: TAB[o] = d (3 to 5 axes), TAB[o + 1 + m] = n_m (nodes of axis m,
# m < 5), TAB[o + 6 + m] = which configuration coordinate axis 3 + m reads (0 dx, 1 dy), then
# the d grids one after the other, then the values (n_0, ..., n_{d-1}, 6) in C order.
TAB_HEAD = 8


@nb.njit(**_LEAF)
def table_lookup(TAB, o, x, out, S):
    """``out`` (6,) = the table at offset ``o`` at coordinates ``x`` (d,): twin of
    ``plant.aero.interpolate_table`` (clamped multilinear).  ``S`` (15,) is scratch: each
    axis's cell, weight and stride."""
    d = int(TAB[o])
    jj = S[0:5]
    tt = S[5:10]
    stride = S[10:15]
    g = o + TAB_HEAD
    for m in range(d):
        n = int(TAB[o + 1 + m])
        xc = min(max(x[m], TAB[g]), TAB[g + n - 1])
        lo, hi = 0, n            # searchsorted(grid, xc, 'right'): the nodes <= xc
        while lo < hi:
            mid = (lo + hi) // 2
            if TAB[g + mid] <= xc:
                lo = mid + 1
            else:
                hi = mid
        j = min(max(lo - 1, 0), n - 2)
        jj[m] = float(j)
        tt[m] = (xc - TAB[g + j]) / (TAB[g + j + 1] - TAB[g + j])
        g += n
    stride[d - 1] = 6.0
    for m in range(d - 2, -1, -1):
        stride[m] = stride[m + 1] * TAB[o + 2 + m]
    for f in range(6):
        out[f] = 0.0
    for corner in range(1 << d):
        weight = 1.0
        idx = g
        for m in range(d):
            bit = (corner >> m) & 1
            weight = weight * (tt[m] if bit else 1.0 - tt[m])
            idx += int(jj[m] + bit) * int(stride[m])
        for f in range(6):
            out[f] += weight * TAB[idx + f]


@nb.njit(**_OPT)
def table_lookup_rows(TAB, o, X, out):
    """``table_lookup`` per row of ``X`` (n, d) into ``out`` (n, 6) (for tests)."""
    S = np.empty(15)
    for r in range(X.shape[0]):
        table_lookup(TAB, o, X[r], out[r], S)


@nb.njit(**_LEAF)
def table_add(tag, b, Z, P, U, TAB, WR, S):
    """Add vehicle ``b``'s table wrench at its airspeed ``v_B - R^T wind_W`` and configuration
    (``plant.aero.aero_configuration``: body x, y of the rotors' mean thrust direction) to ``WR``.
    ``S`` (26,) is scratch."""
    C = len(tag[0])
    N = len(tag[1])
    NA = tag[2]
    o = int(P[V_TAB * C + b])
    qx, qy, qz, qw = Z[3 * C + b], Z[4 * C + b], Z[5 * C + b], Z[6 * C + b]
    R00, R01, R02, R10, R11, R12, R20, R21, R22 = _rot(qx, qy, qz, qw)
    ux, uy, uz = U[(4 * N) * C + b], U[(4 * N + 1) * C + b], U[(4 * N + 2) * C + b]
    x = S[15:20]
    x[0] = Z[7 * C + b] - (R00 * ux + R10 * uy + R20 * uz)
    x[1] = Z[8 * C + b] - (R01 * ux + R11 * uy + R21 * uz)
    x[2] = Z[9 * C + b] - (R02 * ux + R12 * uy + R22 * uz)
    d = int(TAB[o])
    if d > 3:
        sx = 0.0
        sy = 0.0
        for i in range(NA):
            Zi, Pi = _at(Z, i * C), _at(P, i * C)  # views at the rotor's slot (``_rotor``)
            def p(f):
                return Pi[(NV + f * N) * C + b]
            sa, ca = sincos(Zi[(13) * C + b])
            sb, cb = sincos(Zi[(13 + 2 * N) * C + b])
            sx += p(R_RBA) * -cb + p(R_RBA + 1) * (ca * sb) + p(R_RBA + 2) * (sa * sb)
            sy += p(R_RBA + 3) * -cb + p(R_RBA + 4) * (ca * sb) + p(R_RBA + 5) * (sa * sb)
        for m in range(d - 3):
            x[3 + m] = sx / NA if TAB[o + 6 + m] == 0.0 else sy / NA
    out = S[20:26]
    table_lookup(TAB, o, x, out, S)
    for f in range(6):
        WR[f * C + b] += out[f]


@nb.njit(**_LEAF)
def tables_add(tag, Z, P, U, TAB, WR, S):
    """``table_add`` for the chunk's vehicles that have a table; ``S`` (26) is scratch."""
    C = len(tag[0])
    for b in range(C):
        if P[V_TAB * C + b] >= 0.0:
            table_add(tag, b, Z, P, U, TAB, WR, S)


# ---- plant ---------------------------------------------------------------------------
MODE_GYRO, MODE_REACT, MODE_LEAN, MODE_COULOMB, MODE_TABLES, MODE_NEAR = 1, 2, 4, 8, 16, 32


MODE_AERO = 64     # a vehicle with rotor drag, rolling moment or a centre of pressure off the centre of mass


MODE_MASS = 128    # the moving mass distribution (``moving_mass``, a plug-in); set by ``run_chunk``, clears MODE_REACT


@nb.njit(forceinline=True, cache=True)
def fr_fields(N, C):
    """Fields of ``derivative``'s scratch ``FR``: the motors' Coulomb friction (N C), the tables'
    scratch (26), then twice the servo angles' sines and cosines (4 N C each: sin alpha, cos
    alpha, sin beta, cos beta): at the step's state, kept for the later RK4 stages, and at a
    stage too far from it (``rk4_step``)."""
    return 9 * N * C + 26


@nb.njit(forceinline=True, cache=True)
def fw_fields(N, C):
    """Fields of ``derivative``'s scratch ``FW``: each rotor's wrench (6 N C), thrust direction and
    hub position (6 N C, for ``aero_add``), a vehicle's airspeed (3 C); once those are used, the
    moving mass distribution's scratch (``mm_fields``)."""
    return max(12 * N * C + 3 * C, 3 * C + MM_SUMS * (N if C == 1 else C))


@nb.njit(forceinline=True, cache=True)
def _fr_kept(N, C):
    """Offset in ``FR`` of the step's sines and cosines (``fr_fields``)."""
    return N * C + 26


@nb.njit(forceinline=True, cache=True)
def _fr_stage(N, C):
    """Offset in ``FR`` of a far stage's sines and cosines (``fr_fields``)."""
    return 5 * N * C + 26


@nb.njit(forceinline=True, **_LEAF)
def _trig(tag, NA, Z, FR, o):
    """The servo angles' sines and cosines of ``Z`` into ``FR`` from offset ``o`` (``fr_fields``).
    It takes the ``tag``, so that it compiles as a chunk's kernel (``compiler._Compiler``) with
    ``C`` a constant: compiled with ``C`` an argument, alone, LLVM had vectorised it across the
    rotors (4-wide gathers), and that code stayed so inlined (``derivative`` 41 -> 31 ns per
    vehicle-step at C = 8); the bound through ``_opaque`` keeps the loop across the chunk whole
    for the loop vectoriser (34 ns unrolled)."""
    C = len(tag[0])
    N = len(tag[1])
    nc = _lanes(C, C)
    for i in range(NA):
        Zi, f0 = _at(Z, i * C), o + i * C  # the rotor's slot (``_rotor``)
        for b in range(nc):
            sa, ca = sincos(Zi[(13) * C + b])
            sb, cb = sincos(Zi[(13 + 2 * N) * C + b])
            _st(FR, f0 + b, sa)
            _st(FR, f0 + (N) * C + b, ca)
            _st(FR, f0 + (2 * N) * C + b, sb)
            _st(FR, f0 + (3 * N) * C + b, cb)


@nb.njit(**_LEAF)
def chunk_mode(tag, P, gyro_on, react_on, dt):
    """The ``mode`` bits of ``derivative`` and ``rk4_step`` for a chunk, found once per run: the
    gyroscopic and servo-reaction terms on; the lean rotor loop (every servo first order, every
    motor a DC motor with quasi-static current); a motor with Coulomb friction; a vehicle with a
    table; a vehicle with aerodynamic moments (rotor drag, rolling moment, centre of pressure); every servo's rate limit so low that no RK4 stage moves an angle by half of
    ``SMALL_TURN`` (a joint's rate is within its limit in every servo model)."""
    C = len(tag[0])
    N = len(tag[1])
    NA = tag[2]
    lean = True
    coulomb = False
    near = True
    for j in range(NA * C):
        lean &= ((P[(NV + R_SA * N) * C + j] == 1.0) & (P[(NV + R_SB * N) * C + j] == 1.0)
                 & (P[(NV + M_KIND * N) * C + j] == 1.0) & (P[(NV + M_DYN * N) * C + j] < 0.5))
        coulomb |= P[(NV + M_TC * N) * C + j] != 0.0
        for base in (R_SA, R_SB):
            near &= (P[(NV + base * N) * C + j] == 0.0) | (dt * P[(NV + (base + 4) * N) * C + j] <= 0.5 * SMALL_TURN)
    tabled = False
    aero = False
    for b in range(C):
        tabled |= P[V_TAB * C + b] >= 0.0
        for f in range(V_RDRAG, V_CP + 3):
            aero |= P[f * C + b] != 0.0
    return ((MODE_GYRO if gyro_on else 0) | (MODE_REACT if react_on else 0) | (MODE_LEAN if lean else 0)
            | (MODE_COULOMB if coulomb else 0) | (MODE_TABLES if tabled else 0) | (MODE_NEAR if near else 0)
            | (MODE_AERO if aero else 0))


@nb.njit(forceinline=True, **_LEAF)
def _geometry(Pq, j, N, C, sa, ca, sb, cb):
    """A rotor's geometry at its servo angles' sines and cosines, from its parameters at
    ``Pq[(NV + f N) C + j]`` (``_rotor``'s view and vehicle, or the whole ``P`` and slot ``j``):
    ``R_BA``'s first column ``e0``, ``g = ca e1 + sa e2``, ``h = sa e1 - ca e2`` (the servo
    reaction's beta axis), the thrust direction ``R_BA (-cb, ca sb, sa sb) = sb g - cb e0`` and the
    hub's position ``off + R_BA a = off + ax e0 + m2 g + m1 h``: Eqs. 7-9 regrouped, a third fewer
    operations."""
    def p(f):
        return Pq[(NV + f * N) * C + j]
    r00, r10, r20 = p(R_RBA), p(R_RBA + 3), p(R_RBA + 6)
    r01, r11, r21 = p(R_RBA + 1), p(R_RBA + 4), p(R_RBA + 7)
    r02, r12, r22 = p(R_RBA + 2), p(R_RBA + 5), p(R_RBA + 8)
    gx, gy, gz = _fma(ca, r01, sa * r02), _fma(ca, r11, sa * r12), _fma(ca, r21, sa * r22)
    hx, hy, hz = _fma(sa, r01, -(ca * r02)), _fma(sa, r11, -(ca * r12)), _fma(sa, r21, -(ca * r22))
    Dx, Dy, Dz = _fma(sb, gx, -(cb * r00)), _fma(sb, gy, -(cb * r10)), _fma(sb, gz, -(cb * r20))
    l0, l2 = p(R_LP), p(R_LP + 2)
    ax = p(R_L) - _fma(cb, l0, sb * l2)
    m1 = p(R_L + 1) + p(R_LP + 1)
    m2 = p(R_L + 2) + _fma(sb, l0, -(cb * l2))
    rx = p(R_OFF) + _fma(ax, r00, _fma(m2, gx, m1 * hx))
    ry = p(R_OFF + 1) + _fma(ax, r10, _fma(m2, gy, m1 * hy))
    rz = p(R_OFF + 2) + _fma(ax, r20, _fma(m2, gz, m1 * hz))
    return r00, r10, r20, gx, gy, gz, hx, hy, hz, Dx, Dy, Dz, rx, ry, rz


@nb.njit(forceinline=True, **_LEAF)
def _rotor(i, b, C, N, Z, P, U, K, FR, FW, WR, gyro_on, react_on, lean, Z0, o):
    """One rotor's servo, motor and wrench terms of ``derivative``; ``lean`` (a constant): every
    servo first order and every motor a DC motor with quasi-static current, the terms of the
    other models left out.  The servo angles' sines and cosines by angle addition
    (``_sincos_small``, a third of the instructions of the full ones) from those of ``Z0``'s in
    ``FR`` from ``o`` (``_trig``), whose angles are within ``SMALL_TURN`` of ``Z``'s (``Z0 = Z``
    adds sin 0 = 0 and cos 0 = 1: the kept values exactly)."""
    # loads from views at the rotor's slot, stores at ``i0`` plus a constant plus ``b`` through
    # ``_st``: every address affine, without Numba's wraparound of negative indices, so that both
    # the loop across a chunk's vehicles and one vehicle's loop across rotors vectorise
    Zi, Z0i, Ui, Pi = _at(Z, i * C), _at(Z0, i * C), _at(U, i * C), _at(P, i * C)
    FRi, FRo, i0 = _at(FR, i * C), _at(FR, o + i * C), i * C
    def p(f):
        return Pi[(NV + f * N) * C + b]
    # servos, alpha then beta; dd_a, dd_b: joint accelerations for the reaction torque; rt_a,
    # rt_b: joint rates for the gyroscopic tilt-rate part
    dd_a = 0.0
    dd_b = 0.0
    rt_a = 0.0
    rt_b = 0.0
    for s in range(2):
        base = R_SA if s == 0 else R_SB
        th = Zi[(13 + 2 * s * N) * C + b]
        td = Zi[(13 + (2 * s + 1) * N) * C + b]
        kind = p(base)
        r = p(base + 4)
        c = _clip(Ui[(s * N) * C + b], p(base + 5), p(base + 6))
        d1 = _clip(p(base + 1) * (c - th), -r, r)
        wn = p(base + 2)
        acc = 0.0
        d2 = 0.0
        if not lean:
            acc = wn ** 2 * (c - th) - 2.0 * p(base + 3) * wn * td
            if (td >= r and acc > 0) or (td <= -r and acc < 0):
                acc = 0.0
            d2 = _clip(td, -r, r)
        if lean:
            dth = d1
            acc = 0.0
        else:
            dth = d1 if kind == 1.0 else (d2 if kind == 2.0 else 0.0)
        _st(K, i0 + (13 + 2 * s * N) * C + b, dth)
        _st(K, i0 + (13 + (2 * s + 1) * N) * C + b, acc if kind == 2.0 else 0.0)
        if react_on:
            # servo_acceleration: first order -w_c v while the rate is not saturated
            v1 = p(base + 1) * (c - th)
            a1 = -p(base + 1) * v1 if abs(v1) < r else 0.0
            dd = a1 if kind == 1.0 else (acc if kind == 2.0 else 0.0)
            if s == 0:
                dd_a = dd
            else:
                dd_b = dd
        if s == 0:
            rt_a = dth
        else:
            rt_b = dth
    # motor
    w = Zi[(13 + 4 * N) * C + b]
    cur = Zi[(13 + 5 * N) * C + b]
    volt = Ui[(3 * N) * C + b]
    mk = p(M_KIND)
    load = p(R_B) * w * abs(w)
    fric = _fma(p(M_CV), w, FRi[b])
    dyn = p(M_DYN) > 0.5
    if lean:
        dw = _fma(p(M_KT), _fma(-p(M_KE), w, volt) * p(M_INVR), -(fric + load)) * p(M_INVJ)
        di = 0.0
    else:
        # the lean path's operations, so that a vehicle gives the same bits in a chunk on either path
        ic = cur if dyn else _fma(-p(M_KE), w, volt) * p(M_INVR)
        dw_dc = _fma(p(M_KT), ic, -(fric + load)) * p(M_INVJ)
        di = (volt - p(M_R) * cur - p(M_KE) * w) * p(M_INVL)
        wc = _clip(Ui[(2 * N) * C + b], p(M_WMIN), p(M_WMAX))
        itau = p(M_INVTUP) if abs(wc) > abs(w) else p(M_INVTDN)
        dw = dw_dc if mk == 1.0 else ((wc - w) * itau if mk == 2.0 else 0.0)
        di = di if (mk == 1.0 and dyn) else 0.0
    _st(K, i0 + (13 + 4 * N) * C + b, dw)
    _st(K, i0 + (13 + 5 * N) * C + b, di)
    # rotor wrench (Eqs. 7-17) at the servo angles and motor speed
    a = Zi[(13) * C + b]
    be = Zi[(13 + 2 * N) * C + b]
    sda, cda = _sincos_small(a - Z0i[(13) * C + b])
    sdb, cdb = _sincos_small(be - Z0i[(13 + 2 * N) * C + b])
    sa0, ca0 = FRo[b], FRo[(N) * C + b]
    sb0, cb0 = FRo[(2 * N) * C + b], FRo[(3 * N) * C + b]
    sa, ca = _fma(sa0, cda, ca0 * sda), _fma(ca0, cda, -(sa0 * sda))
    sb, cb = _fma(sb0, cdb, cb0 * sdb), _fma(cb0, cdb, -(sb0 * sdb))
    r00, r10, r20, gx, gy, gz, hx, hy, hz, Dx, Dy, Dz, rx, ry, rz = _geometry(Pi, b, N, C, sa, ca, sb, cb)
    # kept for the aerodynamic moments' plug-in (``aero_add``): a few stores, where a branch for
    # them here would cost every flight the plug-in's arithmetic
    _st(FW, i0 + (6 * N) * C + b, Dx)
    _st(FW, i0 + (7 * N) * C + b, Dy)
    _st(FW, i0 + (8 * N) * C + b, Dz)
    _st(FW, i0 + (9 * N) * C + b, rx)
    _st(FW, i0 + (10 * N) * C + b, ry)
    _st(FW, i0 + (11 * N) * C + b, rz)
    ww = w * abs(w)
    T = p(R_K) * ww
    Fx, Fy, Fz = Dx * T, Dy * T, Dz * T
    Q = p(R_SPIN) * _fma(p(R_B), ww, p(R_IP) * dw)
    Mx = _fma(Dx, Q, _fma(ry, Fz, -(rz * Fy)))
    My = _fma(Dy, Q, _fma(rz, Fx, -(rx * Fz)))
    Mz = _fma(Dz, Q, _fma(rx, Fy, -(ry * Fx)))
    if gyro_on:
        h = p(R_SPIN) * p(R_IP) * w
        wx, wy, wz = Z[10 * C + b], Z[11 * C + b], Z[12 * C + b]
        Mx = _fma(h, _fma(wy, Dz, -(wz * Dy)), Mx)
        My = _fma(h, _fma(wz, Dx, -(wx * Dz)), My)
        Mz = _fma(h, _fma(wx, Dy, -(wy * Dx)), Mz)
        # the tilt-rate part h dD/dt: dg/dt = -alpha_dot h_, so dD/dt = beta_dot (cb g + sb e0) - alpha_dot sb h_
        ua, ub = rt_a * sb, rt_b
        Mx = _fma(h, _fma(ub, _fma(cb, gx, sb * r00), -(ua * hx)), Mx)
        My = _fma(h, _fma(ub, _fma(cb, gy, sb * r10), -(ua * hy)), My)
        Mz = _fma(h, _fma(ub, _fma(cb, gz, sb * r20), -(ua * hz)), Mz)
    if react_on:
        # -I_a dd_a R_BA e_x - I_b dd_b R_BA (0, sin alpha, -cos alpha)
        ta = p(R_IA) * dd_a
        tb = p(R_IB) * dd_b
        Mx -= _fma(ta, r00, tb * hx)
        My -= _fma(ta, r10, tb * hy)
        Mz -= _fma(ta, r20, tb * hz)
        # the driven parts' momentum H = I_a rt_a e0 + I_b rt_b h_, its beta axis turned by alpha
        # (dh_/dt = rt_a g) and all of it by the body: -I_b rt_a rt_b g - omega x H
        tc = p(R_IB) * (rt_a * rt_b)
        ha, hb = p(R_IA) * rt_a, p(R_IB) * rt_b
        Hx, Hy, Hz = _fma(ha, r00, hb * hx), _fma(ha, r10, hb * hy), _fma(ha, r20, hb * hz)
        ox, oy, oz = Z[10 * C + b], Z[11 * C + b], Z[12 * C + b]
        Mx -= _fma(tc, gx, _fma(oy, Hz, -(oz * Hy)))
        My -= _fma(tc, gy, _fma(oz, Hx, -(ox * Hz)))
        Mz -= _fma(tc, gz, _fma(ox, Hy, -(oy * Hx)))
    if C == 1:
        # stored per rotor and summed after the loop: a sum across rotors here is a reduction
        # that keeps the one-vehicle loop (across rotors) from vectorising
        _st(FW, i0 + b, Fx)
        _st(FW, i0 + (N) * C + b, Fy)
        _st(FW, i0 + (2 * N) * C + b, Fz)
        _st(FW, i0 + (3 * N) * C + b, Mx)
        _st(FW, i0 + (4 * N) * C + b, My)
        _st(FW, i0 + (5 * N) * C + b, Mz)
    else:
        # summed here, rotor after rotor across the chunk (the same order): summed after the
        # loop, the rotors' terms get gathered (32 gathers a stage)
        WR[b] += Fx
        WR[C + b] += Fy
        WR[2 * C + b] += Fz
        WR[3 * C + b] += Mx
        WR[4 * C + b] += My
        WR[5 * C + b] += Mz


@nb.njit(**_LEAF)
def aero_add(tag, Z, P, U, WR, FW):
    """The aerodynamic moments' terms of ``derivative`` (``MODE_AERO``; a plug-in, ``TAB[2]``),
    added to the wrench ``WR`` after the rotors': each rotor's drag ``-lambda_1 |w| v_perp`` at its
    hub and rolling moment ``-mu_1 |w| v_perp``, ``v_perp`` the part of the hub's airspeed
    ``v_B + omega x r - R^T wind_W`` in the rotor's plane (``plant.aero.rotor_drag_wrench``), then
    the hull drag's share of its centre of pressure ``r_cp``: the drag of ``omega x r_cp`` and the
    moment ``r_cp x F`` of the whole hull drag (``derivative`` adds the drag of ``v_B - R^T wind_W``).
    The rotors' thrust directions and hub positions are those ``_rotor`` left in ``FW``."""
    C = len(tag[0])
    N = len(tag[1])
    NA = tag[2]
    va = 12 * N * C
    for b in range(C):
        R00, R01, R02, R10, R11, R12, R20, R21, R22 = _rot(Z[3 * C + b], Z[4 * C + b], Z[5 * C + b], Z[6 * C + b])
        ux, uy, uz = U[(4 * N) * C + b], U[(4 * N + 1) * C + b], U[(4 * N + 2) * C + b]
        FW[va + b] = Z[7 * C + b] - (R00 * ux + R10 * uy + R20 * uz)
        FW[va + C + b] = Z[8 * C + b] - (R01 * ux + R11 * uy + R21 * uz)
        FW[va + 2 * C + b] = Z[9 * C + b] - (R02 * ux + R12 * uy + R22 * uz)
    for i in range(NA):
        for b in range(C):
            j = i * C + b
            Dx, Dy, Dz = FW[(6 * N) * C + j], FW[(7 * N) * C + j], FW[(8 * N) * C + j]
            rx, ry, rz = FW[(9 * N) * C + j], FW[(10 * N) * C + j], FW[(11 * N) * C + j]
            w = Z[(13 + 4 * N) * C + j]
            ox, oy, oz = Z[10 * C + b], Z[11 * C + b], Z[12 * C + b]
            vx = FW[va + b] + (oy * rz - oz * ry)
            vy = FW[va + C + b] + (oz * rx - ox * rz)
            vz = FW[va + 2 * C + b] + (ox * ry - oy * rx)
            vn = vx * Dx + vy * Dy + vz * Dz
            px, py, pz = vx - vn * Dx, vy - vn * Dy, vz - vn * Dz
            cd = -P[V_RDRAG * C + b] * abs(w)
            cr = -P[V_RROLL * C + b] * abs(w)
            dFx, dFy, dFz = cd * px, cd * py, cd * pz
            WR[b] += dFx
            WR[C + b] += dFy
            WR[2 * C + b] += dFz
            WR[3 * C + b] += (ry * dFz - rz * dFy) + cr * px
            WR[4 * C + b] += (rz * dFx - rx * dFz) + cr * py
            WR[5 * C + b] += (rx * dFy - ry * dFx) + cr * pz
    for b in range(C):
        wx, wy, wz = Z[10 * C + b], Z[11 * C + b], Z[12 * C + b]
        cx, cy, cz = P[V_CP * C + b], P[(V_CP + 1) * C + b], P[(V_CP + 2) * C + b]
        ex, ey, ez = wy * cz - wz * cy, wz * cx - wx * cz, wx * cy - wy * cx
        d0, d1, d2 = -P[V_PDRAG * C + b], -P[(V_PDRAG + 1) * C + b], -P[(V_PDRAG + 2) * C + b]
        fx = d0 * (FW[va + b] + ex)
        fy = d1 * (FW[va + C + b] + ey)
        fz = d2 * (FW[va + 2 * C + b] + ez)
        WR[b] += d0 * ex
        WR[C + b] += d1 * ey
        WR[2 * C + b] += d2 * ez
        WR[3 * C + b] += cy * fz - cz * fy
        WR[4 * C + b] += cz * fx - cx * fz
        WR[5 * C + b] += cx * fy - cy * fx


@nb.njit(forceinline=True, **_OPT)
def _cr(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@nb.njit(forceinline=True, **_OPT)
def _ax(a, s, b):
    """``a + s b`` of 3-tuples."""
    return (a[0] + s * b[0], a[1] + s * b[1], a[2] + s * b[2])


@nb.njit(forceinline=True, **_OPT)
def _joint_motion(kind, c, th, td, w_c, wn, zeta, r, lean):
    """A joint's rate and acceleration at angle ``th``, rate state ``td`` and the held command
    ``c`` (clipped to its travel): ``servo_derivative``'s rate and ``servo_acceleration``."""
    v1 = w_c * (c - th)
    if lean:
        return _clip(v1, -r, r), (-w_c * v1 if abs(v1) < r else 0.0)
    acc = wn ** 2 * (c - th) - 2.0 * zeta * wn * td
    if (td >= r and acc > 0) or (td <= -r and acc < 0):
        acc = 0.0
    rate = _clip(v1, -r, r) if kind == 1.0 else (_clip(td, -r, r) if kind == 2.0 else 0.0)
    return rate, ((-w_c * v1 if abs(v1) < r else 0.0) if kind == 1.0 else (acc if kind == 2.0 else 0.0))


MM_SUMS = 15       # moving_mass's sums per vehicle: S (3), J_O's parts (6), Q_F's (3), Q_M's (3)


@nb.njit(forceinline=True, cache=True)
def mm_fields(N, C):
    """Fields of ``moving_mass``'s scratch: the body rate (3 C), then its sums (``MM_SUMS``: per
    rotor for one vehicle, summed after the loop, per vehicle for a chunk)."""
    return 3 * C + MM_SUMS * (N if C == 1 else C)


@nb.njit(forceinline=True, **_OPT)
def _a2p(v0, v1, v2, sb, cb):
    """The alpha link's frame ``[e0, h, g]`` to the propeller's ``[D, h, E]`` (``D = sb g - cb e0``,
    ``E = -sb e0 - cb g``): a vector's coordinates."""
    return -cb * v0 + sb * v2, v1, -sb * v0 - cb * v2


@nb.njit(forceinline=True, **_OPT)
def _p2a(v0, v1, v2, sb, cb):
    """The inverse of ``_a2p``."""
    return -cb * v0 - sb * v2, v1, sb * v0 - cb * v2


@nb.njit(forceinline=True, **_OPT)
def _mm_rotor(i, b, C, N, Z, P, U, X, lean, w1):
    """Rotor ``i``'s two parts of ``moving_mass``'s sums for vehicle ``b`` (``model.mass``): the
    joints' rates and accelerations of the servo model at ``Z``'s state and the held commands.
    The parts' motion in their links' frames, the alpha link's ``A = [e0, h, g]`` and the
    propeller's ``[D, h, E]`` (right-handed; their joint axes and rates are coordinates there),
    the sums turned into B once.  ``w1``: one vehicle's body rate, read before the loop."""
    Zi, Ui, Pi, i0 = _at(Z, i * C), _at(U, i * C), _at(P, i * C), i * C  # the rotor's slot (``_rotor``)
    def p(f):
        return Pi[(NV + f * N) * C + b]
    w = w1 if C == 1 else (X[b], X[C + b], X[2 * C + b])
    ang_a, ang_b = Zi[(13) * C + b], Zi[(13 + 2 * N) * C + b]
    rt_a, dd_a = _joint_motion(p(R_SA), _clip(Ui[b], p(R_SA + 5), p(R_SA + 6)), ang_a, Zi[(13 + N) * C + b],
                               p(R_SA + 1), p(R_SA + 2), p(R_SA + 3), p(R_SA + 4), lean)
    rt_b, dd_b = _joint_motion(p(R_SB), _clip(Ui[(N) * C + b], p(R_SB + 5), p(R_SB + 6)), ang_b,
                               Zi[(13 + 3 * N) * C + b], p(R_SB + 1), p(R_SB + 2), p(R_SB + 3), p(R_SB + 4), lean)
    sa, ca = sincos(ang_a)
    sb, cb = sincos(ang_b)
    e0 = (p(R_RBA), p(R_RBA + 3), p(R_RBA + 6))
    e1 = (p(R_RBA + 1), p(R_RBA + 4), p(R_RBA + 7))
    e2 = (p(R_RBA + 2), p(R_RBA + 5), p(R_RBA + 8))
    g = (ca * e1[0] + sa * e2[0], ca * e1[1] + sa * e2[1], ca * e1[2] + sa * e2[2])
    h = (sa * e1[0] - ca * e2[0], sa * e1[1] - ca * e2[1], sa * e1[2] - ca * e2[2])
    D = (sb * g[0] - cb * e0[0], sb * g[1] - cb * e0[1], sb * g[2] - cb * e0[2])
    E = (-sb * e0[0] - cb * g[0], -sb * e0[1] - cb * g[1], -sb * e0[2] - cb * g[2])
    def dots(v):     # coordinates in A
        return (v[0] * e0[0] + v[1] * e0[1] + v[2] * e0[2], v[0] * h[0] + v[1] * h[1] + v[2] * h[2],
                v[0] * g[0] + v[1] * g[1] + v[2] * g[2])
    def toB(v):      # from A
        return (v[0] * e0[0] + v[1] * h[0] + v[2] * g[0], v[0] * e0[1] + v[1] * h[1] + v[2] * g[1],
                v[0] * e0[2] + v[1] * h[2] + v[2] * g[2])
    wA = dots(w)
    jA = dots((p(R_OFF), p(R_OFF + 1), p(R_OFF + 2)))
    # alpha's part: rho = rt_a e0, drho = dd_a e0; e0 x (its centre from the joint) and e0 x that
    pa = (p(R_PAC), p(R_PAC + 1), p(R_PAC + 2))
    cA = (jA[0] + pa[0], jA[1] + pa[1], jA[2] + pa[2])
    r2 = rt_a * rt_a
    dcA = (0.0, -rt_a * pa[2], rt_a * pa[1])
    ddcA = (0.0, -dd_a * pa[2] - r2 * pa[1], dd_a * pa[1] - r2 * pa[2])
    relA = _ax(ddcA, 2.0, _cr(wA, dcA))
    ma = p(R_PAM)
    I0, I1, I2 = p(R_PAI), p(R_PAI + 1), p(R_PAI + 2)
    tA = _cr(cA, relA)
    # I psi + w x I rho + rho x I w (rho x I rho = 0)
    qmA = (ma * tA[0] + I0 * dd_a, ma * tA[1] + rt_a * wA[2] * (I0 + I1 - I2), ma * tA[2] - rt_a * wA[1] * (I0 + I2 - I1))
    # beta's part, in the propeller's frame: rho = rt_a e0 + rt_b h, drho = dd_a e0 + dd_b h + rt_a rt_b g
    wP = _a2p(wA[0], wA[1], wA[2], sb, cb)
    r = _a2p(rt_a, rt_b, 0.0, sb, cb)
    q = _a2p(dd_a, dd_b, rt_a * rt_b, sb, cb)
    L0, L1, L2 = p(R_L), p(R_L + 1), p(R_L + 2)
    dP = (p(R_LP) + p(R_PBC), p(R_LP + 1) + p(R_PBC + 1), p(R_LP + 2) + p(R_PBC + 2))
    jbP = _a2p(jA[0] + L0, jA[1] + L1, jA[2] + L2, sb, cb)
    cP = (jbP[0] + dP[0], jbP[1] + dP[1], jbP[2] + dP[2])
    deP = _a2p(0.0, -rt_a * L2, rt_a * L1, sb, cb)
    ddeP = _a2p(0.0, -dd_a * L2 - r2 * L1, dd_a * L1 - r2 * L2, sb, cb)
    dl = _cr(r, dP)
    dcP = _ax(deP, 1.0, dl)
    ddcP = _ax(_ax(ddeP, 1.0, _cr(q, dP)), 1.0, _cr(r, dl))
    relP = _ax(ddcP, 2.0, _cr(wP, dcP))
    mb = p(R_PBM)
    J0, J1, J2 = p(R_PBI), p(R_PBI + 1), p(R_PBI + 2)
    psi = _ax(q, 1.0, _cr(wP, r))
    Ir = (J0 * r[0], J1 * r[1], J2 * r[2])
    a1, a2, a3 = _cr(wP, Ir), _cr(r, (J0 * wP[0], J1 * wP[1], J2 * wP[2])), _cr(r, Ir)
    tP = _cr(cP, relP)
    qmP = (mb * tP[0] + J0 * psi[0] + a1[0] + a2[0] + a3[0], mb * tP[1] + J1 * psi[1] + a1[1] + a2[1] + a3[1],
           mb * tP[2] + J2 * psi[2] + a1[2] + a2[2] + a3[2])
    # both in A, then in B
    qm = _ax(qmA, 1.0, _p2a(qmP[0], qmP[1], qmP[2], sb, cb))
    rb = _p2a(relP[0], relP[1], relP[2], sb, cb)
    QF = toB((ma * relA[0] + mb * rb[0], ma * relA[1] + mb * rb[1], ma * relA[2] + mb * rb[2]))
    QM = toB(qm)
    c1 = toB(cA)
    c2 = toB(_p2a(cP[0], cP[1], cP[2], sb, cb))
    S = (ma * c1[0] + mb * c2[0], ma * c1[1] + mb * c2[1], ma * c1[2] + mb * c2[2])
    # inertia about O: the principal moments along the frames' axes (h shared) and m (|c|^2 E - c c^T)
    Ih = I1 + J1
    k1 = ma * (c1[0] * c1[0] + c1[1] * c1[1] + c1[2] * c1[2])
    k2 = mb * (c2[0] * c2[0] + c2[1] * c2[1] + c2[2] * c2[2])
    def jo(x, y):
        return (I0 * e0[x] * e0[y] + Ih * h[x] * h[y] + I2 * g[x] * g[y] + J0 * D[x] * D[y] + J2 * E[x] * E[y]
                - ma * c1[x] * c1[y] - mb * c2[x] * c2[y])
    kk = k1 + k2
    j00, j11, j22 = jo(0, 0) + kk, jo(1, 1) + kk, jo(2, 2) + kk
    j01, j02, j12 = jo(0, 1), jo(0, 2), jo(1, 2)
    # written out field by field: a tuple indexed in a loop is not a vector's lanes
    if C == 1:
        # stored per rotor and summed after the loop (``_rotor``: a sum here keeps the loop across
        # rotors from vectorising)
        _st(X, 3 + i0 + 0 * N + b, S[0])
        _st(X, 3 + i0 + 1 * N + b, S[1])
        _st(X, 3 + i0 + 2 * N + b, S[2])
        _st(X, 3 + i0 + 3 * N + b, j00)
        _st(X, 3 + i0 + 4 * N + b, j11)
        _st(X, 3 + i0 + 5 * N + b, j22)
        _st(X, 3 + i0 + 6 * N + b, j01)
        _st(X, 3 + i0 + 7 * N + b, j02)
        _st(X, 3 + i0 + 8 * N + b, j12)
        _st(X, 3 + i0 + 9 * N + b, QF[0])
        _st(X, 3 + i0 + 10 * N + b, QF[1])
        _st(X, 3 + i0 + 11 * N + b, QF[2])
        _st(X, 3 + i0 + 12 * N + b, QM[0])
        _st(X, 3 + i0 + 13 * N + b, QM[1])
        _st(X, 3 + i0 + 14 * N + b, QM[2])
    else:
        X[3 * C + b] += S[0]
        X[4 * C + b] += S[1]
        X[5 * C + b] += S[2]
        X[6 * C + b] += j00
        X[7 * C + b] += j11
        X[8 * C + b] += j22
        X[9 * C + b] += j01
        X[10 * C + b] += j02
        X[11 * C + b] += j12
        X[12 * C + b] += QF[0]
        X[13 * C + b] += QF[1]
        X[14 * C + b] += QF[2]
        X[15 * C + b] += QM[0]
        X[16 * C + b] += QM[1]
        X[17 * C + b] += QM[2]


@nb.njit(**_LEAF)
def moving_mass(tag, Z, P, U, K, WR, X, ctl):
    """The moving mass distribution (``MODE_MASS``, twin of ``model.mass``), one of two jobs:

    * the plant (``ctl`` false): the body's accelerations, twin of
      ``model.mass.moving_state_derivative``: ``K``'s velocity and body-rate rows rewritten from the
      wrench ``WR`` (no servo reaction in it), the joints' angles and the rates and accelerations of
      the servo model at ``Z``'s state and the held commands ``U`` (``servo_derivative``,
      ``servo_acceleration``);
    * the controller's feed-forward (``ctl``, twin of ``Controller.moving_parts_wrench``): the
      desired wrench ``WR`` (``control_update``'s, 6 C) of the rigid body made the moving one's
      that gives the same accelerations of O and the body, with the body rate in ``X[0:3C]``
      (the controller's) and the parts' motion as for the plant.

    Vectorised: the loop across a chunk's vehicles innermost (one vehicle's across rotors).
    ``X`` (``mm_fields``) is scratch; a plug-in, so that the default loop's code does not hold it."""
    C = len(tag[0])
    N = len(tag[1])
    NA = tag[2]
    FS = N if C == 1 else C
    if not ctl:
        for f in range(3):
            for b in range(C):
                X[f * C + b] = Z[(10 + f) * C + b]
    lean = True
    for j in range(NA * C):
        lean &= (P[(NV + R_SA * N) * C + j] == 1.0) & (P[(NV + R_SB * N) * C + j] == 1.0)
    if C > 1:
        for j in range(MM_SUMS * C):
            X[3 * C + j] = 0.0
    # one vehicle's body rate read once, before the loop: read from X in it (where the loop
    # stores the rotors' terms), it kept the loop across rotors from vectorising (2.7x slower)
    w1 = (X[0], X[1], X[2])
    if lean:
        for i in range(NA):
            for b in range(C):
                _mm_rotor(i, b, C, N, Z, P, U, X, True, w1)
    else:
        for i in range(NA):
            for b in range(C):
                _mm_rotor(i, b, C, N, Z, P, U, X, False, w1)
    if C == 1:
        for f in range(MM_SUMS):
            s = 0.0
            for i in range(NA):
                s += X[3 + f * N + i]
            X[3 + f * N] = s
    for b in range(C):
        def q(f):
            return X[3 * C + f * FS + b]
        w = (X[b], X[C + b], X[2 * C + b])
        S = (P[V_S0 * C + b] + q(0), P[(V_S0 + 1) * C + b] + q(1), P[(V_S0 + 2) * C + b] + q(2))
        # J_O = J - (the parts' at rest) + (the parts' now)
        d00, d11, d22 = q(3) - P[V_JPR * C + b], q(4) - P[(V_JPR + 1) * C + b], q(5) - P[(V_JPR + 2) * C + b]
        d01, d02, d12 = q(6) - P[(V_JPR + 3) * C + b], q(7) - P[(V_JPR + 4) * C + b], q(8) - P[(V_JPR + 5) * C + b]
        j00, j11, j22 = P[V_J * C + b] + d00, P[(V_J + 4) * C + b] + d11, P[(V_J + 8) * C + b] + d22
        j01, j02, j12 = P[(V_J + 1) * C + b] + d01, P[(V_J + 2) * C + b] + d02, P[(V_J + 5) * C + b] + d12
        wwS = _cr(w, _cr(w, S))
        QF = (q(9) + wwS[0], q(10) + wwS[1], q(11) + wwS[2])
        QM = (q(12), q(13), q(14))
        im = P[V_INVM * C + b]
        Jw = (j00 * w[0] + j01 * w[1] + j02 * w[2], j01 * w[0] + j11 * w[1] + j12 * w[2],
              j02 * w[0] + j12 * w[1] + j22 * w[2])
        t1 = _cr(w, Jw)
        # J_c = J_O - (|S|^2 E - S S^T) / M
        ss = S[0] * S[0] + S[1] * S[1] + S[2] * S[2]
        a00, a11, a22 = j00 - (ss - S[0] * S[0]) * im, j11 - (ss - S[1] * S[1]) * im, j22 - (ss - S[2] * S[2]) * im
        a01, a02, a12 = j01 + S[0] * S[1] * im, j02 + S[0] * S[2] * im, j12 + S[1] * S[2] * im
        if ctl and P[V_PFF * C + b] > 0.5:
            # the rigid body's accelerations of the desired wrench: a_O - g = F / M, J domega = M_B - w x J w
            J = V_J * C + b
            Ji = V_JINV * C + b
            Jw0 = (P[J] * w[0] + P[J + C] * w[1] + P[J + 2 * C] * w[2],
                   P[J + 3 * C] * w[0] + P[J + 4 * C] * w[1] + P[J + 5 * C] * w[2],
                   P[J + 6 * C] * w[0] + P[J + 7 * C] * w[1] + P[J + 8 * C] * w[2])
            t0 = _cr(w, Jw0)
            e = (WR[3 * C + b] - t0[0], WR[4 * C + b] - t0[1], WR[5 * C + b] - t0[2])
            dw = (P[Ji] * e[0] + P[Ji + C] * e[1] + P[Ji + 2 * C] * e[2],
                  P[Ji + 3 * C] * e[0] + P[Ji + 4 * C] * e[1] + P[Ji + 5 * C] * e[2],
                  P[Ji + 6 * C] * e[0] + P[Ji + 7 * C] * e[1] + P[Ji + 8 * C] * e[2])
            # F - Q_F = F_rigid + domega x S; M_O = J_c domega + w x J_O w + Q_M + S x (F - Q_F) / M
            wS = _cr(dw, S)
            Fr = (WR[b] + wS[0], WR[C + b] + wS[1], WR[2 * C + b] + wS[2])
            sF = _cr(S, Fr)
            WR[b] = Fr[0] + QF[0]
            WR[C + b] = Fr[1] + QF[1]
            WR[2 * C + b] = Fr[2] + QF[2]
            WR[3 * C + b] = (a00 * dw[0] + a01 * dw[1] + a02 * dw[2]) + t1[0] + QM[0] + sF[0] * im
            WR[4 * C + b] = (a01 * dw[0] + a11 * dw[1] + a12 * dw[2]) + t1[1] + QM[1] + sF[1] * im
            WR[5 * C + b] = (a02 * dw[0] + a12 * dw[1] + a22 * dw[2]) + t1[2] + QM[2] + sF[2] * im
        if ctl:
            continue
        Fr = (WR[b] - QF[0], WR[C + b] - QF[1], WR[2 * C + b] - QF[2])
        t2 = _cr(S, Fr)
        r0 = WR[3 * C + b] - t1[0] - QM[0] - t2[0] * im
        r1 = WR[4 * C + b] - t1[1] - QM[1] - t2[1] * im
        r2 = WR[5 * C + b] - t1[2] - QM[2] - t2[2] * im
        # solved by J_c's adjugate
        c00, c01, c02 = a11 * a22 - a12 * a12, a02 * a12 - a01 * a22, a01 * a12 - a02 * a11
        c11, c12, c22 = a00 * a22 - a02 * a02, a01 * a02 - a00 * a12, a00 * a11 - a01 * a01
        idet = 1.0 / (a00 * c00 + a01 * c01 + a02 * c02)
        dw = ((c00 * r0 + c01 * r1 + c02 * r2) * idet, (c01 * r0 + c11 * r1 + c12 * r2) * idet,
              (c02 * r0 + c12 * r1 + c22 * r2) * idet)
        wS = _cr(dw, S)
        qx, qy, qz, qw = Z[3 * C + b], Z[4 * C + b], Z[5 * C + b], Z[6 * C + b]
        R00, R01, R02, R10, R11, R12, R20, R21, R22 = _rot(qx, qy, qz, qw)
        gr = P[V_G * C + b]
        v = (Z[7 * C + b], Z[8 * C + b], Z[9 * C + b])
        wv = _cr(w, v)
        K[7 * C + b] = -gr * R20 + (Fr[0] - wS[0]) * im - wv[0]
        K[8 * C + b] = -gr * R21 + (Fr[1] - wS[1]) * im - wv[1]
        K[9 * C + b] = -gr * R22 + (Fr[2] - wS[2]) * im - wv[2]
        K[10 * C + b] = dw[0]
        K[11 * C + b] = dw[1]
        K[12 * C + b] = dw[2]


@nb.njit(**_LEAF)
def derivative(tag, Z, P, U, K, WR, FR, FW, mode, TAB):
    """``K = dZ/dt`` and ``WR`` = total (rotors + aero + servo reaction) ``F_B`` (N), ``M_B``
    (N m): twin of the reference loop's ``f`` (servo_derivative, speed_derivative /
    motor_derivative / speed_lag_derivative, rotor_wrench with omega_dot, aero_wrench (linear
    or the vehicle's table in ``TAB``), with ``react_on`` servo_reaction_torque of
    servo_acceleration, state_derivative); ``mode`` from ``chunk_mode``.  ``FR``
    (``fr_fields``) and ``FW`` (``fw_fields``) are scratch (separate arrays: views of one keep the
    loops from vectorising): the motors' Coulomb friction, the tables' scratch and the servo
    angles' sines and cosines, kept for ``rk4_step``; each rotor's wrench (one vehicle; a chunk
    sums the rotors' wrenches into ``WR`` in the rotor loop), thrust direction and hub position."""
    C = len(tag[0])
    N = len(tag[1])
    NA = tag[2]
    _trig(tag, NA, Z, FR, _fr_kept(N, C))
    _derivative(tag, Z, P, U, K, WR, FR, FW, mode, TAB, Z, _fr_kept(N, C))


@nb.njit(forceinline=True, **_LEAF)
def _derivative(tag, Z, P, U, K, WR, FR, FW, mode, TAB, Z0, o):
    """``derivative`` with ``_rotor``'s ``Z0`` and ``o``; inlined in ``rk4_step`` (a call
    costs a one-vehicle step the pushing of 70 arguments)."""
    C = len(tag[0])
    N = len(tag[1])
    NA = tag[2]
    gyro_on = (mode & MODE_GYRO) != 0
    react_on = (mode & MODE_REACT) != 0
    # Coulomb friction (tanh) in its own loop, only when a motor has it: a call in the rotor
    # loop would keep that loop from vectorising (FR must not be a view of WR, or it does not either)
    for j in range(NA * C):
        FR[j] = 0.0
    if mode & MODE_COULOMB:
        for i in range(NA):
            Zi, Pi = _at(Z, i * C), _at(P, i * C)  # views at the rotor's slot (``_rotor``)
            for b in range(C):
                tc = Pi[(NV + M_TC * N) * C + b]
                if tc != 0.0:
                    _st(FR, i * C + b, tc * math.tanh(Zi[(13 + 4 * N) * C + b] / Pi[(NV + M_WS * N) * C + b]))
    if C > 1:
        for j in range(NWR * C):
            WR[j] = 0.0
    if mode & MODE_LEAN:
        for i in range(NA):
            for b in range(C):
                _rotor(i, b, C, N, Z, P, U, K, FR, FW, WR, gyro_on, react_on, True, Z0, o)
    else:
        for i in range(NA):
            for b in range(C):
                _rotor(i, b, C, N, Z, P, U, K, FR, FW, WR, gyro_on, react_on, False, Z0, o)
    if C == 1:
        for f in range(NWR):
            s = 0.0
            for i in range(NA):
                s += FW[f * N + i]
            WR[f] = s
    # the aerodynamic moments and tables, each a plug-in (the loops above and below vectorise,
    # and in them a branch for either cost every flight a quarter of a chunk's step)
    if mode & MODE_AERO:
        _plug(int(TAB[2]), NA, Z, P, U, WR, FW, WR)                 # aero_add
    if mode & MODE_TABLES:
        _plug(int(TAB[0]), NA, Z, P, U, TAB, WR, FR[N * C:])        # tables_add
    for b in range(C):
        qx, qy, qz, qw = Z[3 * C + b], Z[4 * C + b], Z[5 * C + b], Z[6 * C + b]
        vx, vy, vz = Z[7 * C + b], Z[8 * C + b], Z[9 * C + b]
        wx, wy, wz = Z[10 * C + b], Z[11 * C + b], Z[12 * C + b]
        R00, R01, R02, R10, R11, R12, R20, R21, R22 = _rot(qx, qy, qz, qw)
        # the plant's linear drag of the airspeed v_B - R^T wind_W (at a centre of pressure off the
        # centre of mass, ``aero_add`` adds the rest)
        ux, uy, uz = U[(4 * N) * C + b], U[(4 * N + 1) * C + b], U[(4 * N + 2) * C + b]
        WR[b] += -P[V_PDRAG * C + b] * (vx - (R00 * ux + R10 * uy + R20 * uz))
        WR[C + b] += -P[(V_PDRAG + 1) * C + b] * (vy - (R01 * ux + R11 * uy + R21 * uz))
        WR[2 * C + b] += -P[(V_PDRAG + 2) * C + b] * (vz - (R02 * ux + R12 * uy + R22 * uz))
        K[b] = _fma(R00, vx, _fma(R01, vy, R02 * vz))
        K[C + b] = _fma(R10, vx, _fma(R11, vy, R12 * vz))
        K[2 * C + b] = _fma(R20, vx, _fma(R21, vy, R22 * vz))
        K[3 * C + b] = 0.5 * _fma(qw, wx, _fma(qy, wz, -(qz * wy)))
        K[4 * C + b] = 0.5 * _fma(qw, wy, _fma(qz, wx, -(qx * wz)))
        K[5 * C + b] = 0.5 * _fma(qw, wz, _fma(qx, wy, -(qy * wx)))
        K[6 * C + b] = -0.5 * _fma(qx, wx, _fma(qy, wy, qz * wz))
        g = P[V_G * C + b]
        im = P[V_INVM * C + b]
        K[7 * C + b] = _fma(-g, R20, WR[b] * im) - _fma(wy, vz, -(wz * vy))
        K[8 * C + b] = _fma(-g, R21, WR[C + b] * im) - _fma(wz, vx, -(wx * vz))
        K[9 * C + b] = _fma(-g, R22, WR[2 * C + b] * im) - _fma(wx, vy, -(wy * vx))
        J = V_J * C + b
        Jwx = _fma(P[J], wx, _fma(P[J + C], wy, P[J + 2 * C] * wz))
        Jwy = _fma(P[J + 3 * C], wx, _fma(P[J + 4 * C], wy, P[J + 5 * C] * wz))
        Jwz = _fma(P[J + 6 * C], wx, _fma(P[J + 7 * C], wy, P[J + 8 * C] * wz))
        ex = WR[3 * C + b] - _fma(wy, Jwz, -(wz * Jwy))
        ey = WR[4 * C + b] - _fma(wz, Jwx, -(wx * Jwz))
        ez = WR[5 * C + b] - _fma(wx, Jwy, -(wy * Jwx))
        Ji = V_JINV * C + b
        K[10 * C + b] = _fma(P[Ji], ex, _fma(P[Ji + C], ey, P[Ji + 2 * C] * ez))
        K[11 * C + b] = _fma(P[Ji + 3 * C], ex, _fma(P[Ji + 4 * C], ey, P[Ji + 5 * C] * ez))
        K[12 * C + b] = _fma(P[Ji + 6 * C], ex, _fma(P[Ji + 7 * C], ey, P[Ji + 8 * C] * ez))
    if mode & MODE_MASS:
        _plug(int(TAB[1]), NA, Z, P, U, K, WR, FW)                  # moving_mass (the plant's)


@nb.njit(**_LEAF)
def project(tag, Z, P, U):
    """After a step: normalise ``q_WB``; ``servo_project``; ``motor_project``."""
    C = len(tag[0])
    N = len(tag[1])
    NA = tag[2]
    for b in range(C):
        qx, qy, qz, qw = Z[3 * C + b], Z[4 * C + b], Z[5 * C + b], Z[6 * C + b]
        iq = 1.0 / math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
        Z[3 * C + b] = qx * iq
        Z[4 * C + b] = qy * iq
        Z[5 * C + b] = qz * iq
        Z[6 * C + b] = qw * iq
    for i in range(NA):
        Zi, Pi, Ui, i0 = _at(Z, i * C), _at(P, i * C), _at(U, i * C), i * C  # the rotor's slot (``_rotor``)
        for b in range(C):
            def p(f):
                return Pi[(NV + f * N) * C + b]
            for s in range(2):
                base = R_SA if s == 0 else R_SB
                kind = p(base)
                lo, hi, r = p(base + 5), p(base + 6), p(base + 4)
                c = _clip(Ui[(s * N) * C + b], lo, hi)
                th = _clip(Zi[(13 + 2 * s * N) * C + b], lo, hi)
                if kind == 0.0:
                    th = c
                td2 = _clip(Zi[(13 + (2 * s + 1) * N) * C + b], -r, r)
                if (th >= hi and td2 > 0) or (th <= lo and td2 < 0):
                    td2 = 0.0
                td1 = _clip(p(base + 1) * (c - th), -r, r)
                _st(Z, i0 + (13 + 2 * s * N) * C + b, th)
                _st(Z, i0 + (13 + (2 * s + 1) * N) * C + b, td1 if kind == 1.0 else (td2 if kind == 2.0 else 0.0))
            mk = p(M_KIND)
            w = Zi[(13 + 4 * N) * C + b]
            if mk == 0.0:
                w = _clip(Ui[(2 * N) * C + b], p(M_WMIN), p(M_WMAX))
            volt = Ui[(3 * N) * C + b]
            iq = (volt - p(M_KE) * w) / p(M_R)
            cur = Zi[(13 + 5 * N) * C + b]
            _st(Z, i0 + (13 + 4 * N) * C + b, w)
            _st(Z, i0 + (13 + 5 * N) * C + b, (cur if p(M_DYN) > 0.5 else iq) if mk == 1.0 else 0.0)


@nb.njit(**_LEAF)
def rk4_step(tag, Z, P, U, dt, ZS, ZB, K1, K2, K3, K4, WR, FR, FW, mode, TAB):
    """RK4 of ``derivative`` with ``U`` held, ``K1`` given (already evaluated at ``Z``, with the
    servo angles' sines and cosines kept in ``FR``), then ``project``.  A stage takes a servo
    angle's sine and cosine by angle addition from the step's when the angle is within
    ``SMALL_TURN`` of ``Z``'s, else in full: decided angle by angle, so that a vehicle's result
    does not depend on the other vehicles of its chunk (``MODE_NEAR``: no angle can be far).
    ``ZB`` (as ``Z``) is scratch: the angles the additions start from, at a stage with a far angle."""
    C = len(tag[0])
    N = len(tag[1])
    NA = tag[2]
    # a chunk's stage sums over the body's and the live rotors' fields only (NA of the N slots
    # in each of a rotor's 6 fields; a multiple of 8, so no scalar remainder): 10 ns of a
    # vehicle-step at NA = 4; one vehicle's over all (61 fields: one loop beats six of NA)
    nb = 13 * C if C > 1 else (13 + 6 * N) * C
    nl = _lanes(NA * C, C)
    h = dt / 2
    ok = _fr_kept(N, C)
    os_ = _fr_stage(N, C)
    for st in range(3):
        Kp = K1 if st == 0 else (K2 if st == 1 else K3)
        Kn = K2 if st == 0 else (K3 if st == 1 else K4)
        c = h if st < 2 else dt
        for j in range(nb):
            ZS[j] = _fma(c, Kp[j], Z[j])
        if C > 1:
            for f in range(6):
                f0 = (13 + f * N) * C
                Zf, Kf = _at(Z, f0), _at(Kp, f0)
                for j in range(nl):
                    _st(ZS, f0 + j, _fma(c, Kf[j], Zf[j]))
        far = 0     # a count (a max would not vectorise); NaN counts as near and stays NaN
        if not mode & MODE_NEAR:
            # the live alpha and beta angles, through views (an index from a run-time start took
            # Numba's wraparound of negative indices, and the loop gathers)
            for f0 in (13 * C, (13 + 2 * N) * C):
                ZSf, Zf = _at(ZS, f0), _at(Z, f0)
                for j in range(NA * C):
                    far += 1 if abs(ZSf[j] - Zf[j]) > SMALL_TURN else 0
        if far == 0:
            _derivative(tag, ZS, P, U, Kn, WR, FR, FW, mode, TAB, Z, ok)
            continue
        # the far angles in full at the stage (the addition from their own angles adds sin 0 = 0
        # and cos 0 = 1 exactly), the near ones from the step's, as with no far angle at all
        for s in range(2):
            for i in range(NA):
                for b in range(C):
                    j = (13 + 2 * s * N + i) * C + b
                    fs = os_ + (2 * s * N + i) * C + b
                    fk = ok + (2 * s * N + i) * C + b
                    if abs(ZS[j] - Z[j]) > SMALL_TURN:
                        ZB[j] = ZS[j]
                        FR[fs], FR[fs + N * C] = sincos(ZS[j])
                    else:
                        ZB[j] = Z[j]
                        FR[fs], FR[fs + N * C] = FR[fk], FR[fk + N * C]
        _derivative(tag, ZS, P, U, Kn, WR, FR, FW, mode, TAB, ZB, os_)
    s = dt / 6
    for j in range(nb):
        Z[j] = _fma(s, K1[j] + 2.0 * (K2[j] + K3[j]) + K4[j], Z[j])
    if C > 1:
        for f in range(6):
            f0 = (13 + f * N) * C
            Zf, A1, A2, A3, A4 = _at(Z, f0), _at(K1, f0), _at(K2, f0), _at(K3, f0), _at(K4, f0)
            for j in range(nl):
                _st(Z, f0 + j, _fma(s, A1[j] + 2.0 * (A2[j] + A3[j]) + A4[j], Zf[j]))
    project(tag, Z, P, U)
