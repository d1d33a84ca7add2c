"""The built-in controller (twin of ``Controller.step``): six PIDs, the wrench with its
feed-forward terms and the disturbance observer, the allocation of a chunk, the failure allocation and
the paper's (plug-ins), and the E block (``esc``: speed to voltage)."""

from __future__ import annotations

import math

import numba as nb

from ..random import sin_tail_nb
from .allocation import (
    _present,
    _recover_both,
    allocate_exact,
    allocate_paper,
    sw_fields,
)
from .compiler import _LEAF, _OPT, _at, _by_address, _plug, _st
from .faults import reaction_feedforward
from .layout import (
    ANGLE_TOL,
    KIND_BOTH,
    M_CV,
    M_KE,
    M_KIND,
    M_KP,
    M_KT,
    M_R,
    M_TC,
    M_VMIN,
    M_VS,
    M_WMAX,
    M_WMIN,
    M_WS,
    NV,
    PAPER,
    R_AK,
    R_AMAX,
    R_AMIN,
    R_ATILT,
    R_B,
    R_BIDIR,
    R_BMAX,
    R_BMIN,
    R_BTILT,
    R_K,
    R_L,
    R_LP,
    R_OFF,
    R_RBA,
    R_SA,
    R_SB,
    R_SPIN,
    R_TMAX,
    R_WCOL,
    R_Y,
    RUNNING,
    V_DFF,
    V_DOB,
    V_DOBA,
    V_DOBF,
    V_DOBM,
    V_DRAG,
    V_FMD,
    V_FMDON,
    V_FPRES,
    V_FRFF,
    V_IMAX,
    V_J,
    V_KD,
    V_KI,
    V_KP,
    V_LEAD,
    V_MASS,
    V_RDRAG,
    V_TAU,
    V_WEIGHT,
    Y_EBA,
)
from .mathlib import _clip, _rot, sincos

__all__ = ["_esc", "_gather", "_hold", "_lead_apply", "_lead_coeffs", "_pid", "_rotor_torque",
           "_via_allocate_chunk", "allocate_chunk", "control_update", "esc", "faults_update", "paper_update",
           "rotor_torques"]


@nb.njit(forceinline=True, **_OPT)
def _lead_coeffs(u0, u1, u2):
    """``(s, c)`` of ``_lead_apply`` for the rotation vector ``u``: ``sin th / th`` and
    ``2 sin^2(th / 2) / th^2``, finite at ``th = 0`` (where the rotation leaves ``f`` as it is);
    below 1 rad by their series in ``th^2`` (truncation below 1e-17; a vehicle's branch taken
    alike alone and in a chunk, whose loop computes both sides: one vehicle skips two sines)."""
    y = u0 * u0 + u1 * u1 + u2 * u2
    if y <= 1.0:
        sh = 1.0 + 0.25 * y * sin_tail_nb(0.25 * y)      # sin(th / 2) / (th / 2)
        return 1.0 + y * sin_tail_nb(y), 0.5 * sh * sh
    th = math.sqrt(y)
    ths = 1.0 if th == 0.0 else th
    sh, _ = sincos(0.5 * ths)
    st, _ = sincos(ths)
    return st / ths, 2.0 * sh * sh / (ths * ths)


@nb.njit(forceinline=True, **_OPT)
def _lead_apply(s, c, f0, f1, f2, u0, u1, u2):
    """``expm([u]x)^T f`` by Rodrigues from ``_lead_coeffs`` (twin of ``control.controller.lead_rotate``)."""
    a0, a1, a2 = u1 * f2 - u2 * f1, u2 * f0 - u0 * f2, u0 * f1 - u1 * f0
    b0, b1, b2 = u1 * a2 - u2 * a1, u2 * a0 - u0 * a2, u0 * a1 - u1 * a0
    return f0 - s * a0 + c * b0, f1 - s * a1 + c * b1, f2 - s * a2 + c * b2


@nb.njit(forceinline=True, **_LEAF)
def _pid(j, b, C, P, S, e, rate, dt, run):
    """PID axis ``j`` of vehicle ``b`` (``control.pid``): the output; the state is kept where ``run`` is false."""
    imax = P[(V_IMAX + j) * C + b]
    integral = min(max(S[j * C + b] + e * dt, -imax), imax)
    tau = P[(V_TAU + j) * C + b]
    a = tau / (tau + dt)
    deriv = a * S[(12 + j) * C + b] + (1.0 - a) * rate
    out = P[(V_KP + j) * C + b] * e + P[(V_KI + j) * C + b] * integral + P[(V_KD + j) * C + b] * deriv
    S[j * C + b] = integral if run else S[j * C + b]
    S[(6 + j) * C + b] = e if run else S[(6 + j) * C + b]
    S[(12 + j) * C + b] = deriv if run else S[(12 + j) * C + b]
    return out


@nb.njit(**_LEAF)
def _rotor_torque(N, NA, C, b, X, fa, fb, fw, P):
    """Vehicle ``b``'s rotors' torque ``r x T n + spin b w|w| n`` (``model.kinematics.rotor_moments``
    summed; no gyroscopic, reaction or motor-acceleration term) at the angles and speeds in ``X``'s
    fields ``fa + i``, ``fb + i``, ``fw + i`` (the plant's ``Z``: 13, 13 + 2N, 13 + 4N; the held
    commands ``U``: 0, N, 2N); ``_rotor``'s geometry."""
    mx = 0.0
    my = 0.0
    mz = 0.0
    for i in range(NA):
        def p(f):
            return P[(NV + f * N) * C + i * C + b]
        sa, ca = sincos(X[(fa + i) * C + b])
        sb, cb = sincos(X[(fb + i) * C + b])
        w = X[(fw + i) * C + b]
        r00, r10, r20 = p(R_RBA), p(R_RBA + 3), p(R_RBA + 6)
        gx, gy, gz = ca * p(R_RBA + 1) + sa * p(R_RBA + 2), ca * p(R_RBA + 4) + sa * p(R_RBA + 5), ca * p(R_RBA + 7) + sa * p(R_RBA + 8)
        hx, hy, hz = sa * p(R_RBA + 1) - ca * p(R_RBA + 2), sa * p(R_RBA + 4) - ca * p(R_RBA + 5), sa * p(R_RBA + 7) - ca * p(R_RBA + 8)
        Dx, Dy, Dz = sb * gx - cb * r00, sb * gy - cb * r10, sb * gz - cb * r20
        l0, l2 = p(R_LP), p(R_LP + 2)
        ax = p(R_L) - (cb * l0 + sb * l2)
        m1 = p(R_L + 1) + p(R_LP + 1)
        m2 = p(R_L + 2) + (sb * l0 - cb * l2)
        rx = p(R_OFF) + ax * r00 + m2 * gx + m1 * hx
        ry = p(R_OFF + 1) + ax * r10 + m2 * gy + m1 * hy
        rz = p(R_OFF + 2) + ax * r20 + m2 * gz + m1 * hz
        ww = w * abs(w)
        T = p(R_K) * ww
        Q = p(R_SPIN) * p(R_B) * ww
        mx += (ry * Dz - rz * Dy) * T + Q * Dx
        my += (rz * Dx - rx * Dz) * T + Q * Dy
        mz += (rx * Dy - ry * Dx) * T + Q * Dz
    return mx, my, mz


@nb.njit(**_LEAF)
def rotor_torques(tag, Z, P, U, TQ):
    """``TQ`` (6 C) for ``control_update``'s torque estimate and actuators' shortfall: every vehicle's
    rotors' torque at the plant's servo angles and motor speeds, then at the last allocation's held
    commands (``_rotor_torque``); a plug-in (``TAB[3]``), before each control update of a flight
    with either."""
    C = len(tag[0])
    N = len(tag[1])
    NA = tag[2]
    for b in range(C):
        TQ[b], TQ[C + b], TQ[2 * C + b] = _rotor_torque(N, NA, C, b, Z, 13, 13 + 2 * N, 13 + 4 * N, P)
        if P[V_FMDON * C + b] > 0.5:
            # a rotor out: against the torque the present-state allocation was asked for (faults_update),
            # which counts the out rotor's coasting share; its commands (speed 0, angles it cannot reach
            # at once) would count that share a second time
            TQ[3 * C + b], TQ[4 * C + b], TQ[5 * C + b] = P[V_FMD * C + b], P[(V_FMD + 1) * C + b], P[(V_FMD + 2) * C + b]
        else:
            TQ[3 * C + b], TQ[4 * C + b], TQ[5 * C + b] = _rotor_torque(N, NA, C, b, U, 0, N, 2 * N, P)


@nb.njit(**_LEAF)
def allocate_chunk(tag, Z, P, U, status, CW, W6, FAST, SAT):
    """``control_update``'s exact allocation of the chunk's wrenches ``W6`` into the held commands,
    then the E block: a kernel of its own, as the two in one function took LLVM more than twice
    as long to compile as each alone (the first flight compiles it in the helper process, beside
    ``control_update``)."""
    C = len(tag[0])
    N = len(tag[1])
    NA = tag[2]
    w6, am, bm = CW[0:6], CW[6:6 + N], CW[6 + N:6 + 2 * N]
    oa, ob, oT = CW[6 + 2 * N:6 + 3 * N], CW[6 + 3 * N:6 + 4 * N], CW[6 + 4 * N:6 + 5 * N]
    SW = CW[6 + 5 * N + 6 * C:6 + 5 * N + 6 * C + sw_fields(N)]
    # a vehicle whose rotors all have two tilting joints and a one-way motor is allocated in the
    # loop across rotors and vehicles (``_recover_both``), any other by ``allocate_exact``: decided
    # per vehicle, so that its allocation does not depend on the other vehicles of its chunk
    for j in range(NA * C):
        SAT[j] = 0.0
    n_fast = 0
    for b in range(C):
        ok = 1.0
        for i in range(NA):
            j = i * C + b
            ok = ok if (P[(NV + R_AK * N) * C + j] == KIND_BOTH and P[(NV + R_BIDIR * N) * C + j] < 0.5
                      and P[(NV + R_ATILT * N) * C + j] > 0.5 and P[(NV + R_BTILT * N) * C + j] > 0.5) else 0.0
        FAST[b] = ok
        n_fast += 1 if ok > 0.5 else 0
    if n_fast > 0:
        for i in range(NA):
            Zi, Pi, Ui, i0 = _at(Z, i * C), _at(P, i * C), _at(U, i * C), i * C  # the rotor's slot (``_rotor``)
            for b in range(C):
                def p(f):
                    return Pi[(NV + f * N) * C + b]
                f0 = 0.0
                f1 = 0.0
                f2 = 0.0
                for j in range(6):
                    f0 += p(R_Y + j) * W6[j * C + b]
                    f1 += p(R_Y + 6 + j) * W6[j * C + b]
                    f2 += p(R_Y + 12 + j) * W6[j * C + b]
                a, bb, T = _recover_both(Zi[(13) * C + b], Zi[(13 + 2 * N) * C + b], f0, f1, f2,
                                         p(R_AMIN), p(R_AMAX), p(R_BMIN), p(R_BMAX))
                omega = (1.0 if T > 0 else 0.0) * math.sqrt(T / p(R_K))
                # outside the travel or the cap, or switched off: the vehicle takes ``allocate_exact``'s limits
                out = ((a < p(R_AMIN) - ANGLE_TOL) | (a > p(R_AMAX) + ANGLE_TOL) | (bb < p(R_BMIN) - ANGLE_TOL)
                       | (bb > p(R_BMAX) + ANGLE_TOL) | (T > p(R_TMAX) * (1.0 + 1e-12)) | (p(R_WCOL) == 0.0))
                _st(SAT, i0 + b, 1.0 if out else 0.0)
                run = (status[b] == RUNNING) & (FAST[b] > 0.5)
                _st(U, i0 + b, a if run else Ui[b])
                _st(U, i0 + (N) * C + b, bb if run else Ui[(N) * C + b])
                _st(U, i0 + (2 * N) * C + b, omega if run else Ui[(2 * N) * C + b])
    n_sat = 0
    for b in range(C):
        for i in range(1, NA):
            SAT[b] = max(SAT[b], SAT[i * C + b])
        n_sat += 1 if SAT[b] > 0.5 else 0
    if n_fast < C or n_sat > 0:
        for b in range(C):
            if status[b] != RUNNING or (FAST[b] > 0.5 and SAT[b] < 0.5):
                continue
            out = False
            for i in range(NA):
                out = out or P[(NV + R_WCOL * N) * C + i * C + b] == 0.0
            if out and P[V_FPRES * C + b] > 0.5:
                # a rotor out: the present-state allocation's plug-in allocates (faults_update)
                for j in range(6):
                    CW[6 + 5 * N + j * C + b] = W6[j * C + b]
                continue
            _gather(N, NA, C, b, Z, W6, w6, am, bm)
            allocate_exact(P, N, NA, C, b, w6, am, bm, oa, ob, oT, SW)
            _hold(N, NA, C, b, P, U, oa, ob, oT)
    esc(tag, Z, P, U)


_via_allocate_chunk = _by_address(allocate_chunk)


@nb.njit(**_LEAF)
def control_update(tag, k, Z, P, REFT, ref_row, S, Y, U, dt, sensors, method, status, CW, W6, DA, FAST, SAT, TQ,
                   mass_plug, alloc):
    """The built-in controller (twin of ``Controller.step`` with every feed-forward term, then
    the E block ``plant.esc.speed_to_voltage``), from the measurement (or the true state).
    ``CW`` (``cw_fields(N, C)``) is scratch, allocated by the caller once per run, and so are the
    chunk's wrenches ``W6`` (6 C), rotor-drag matrices ``DA`` (6 C) and allocation flags ``FAST``
    (C) and ``SAT`` (N C, per rotor: one flag per vehicle written by every rotor would be carried
    across one vehicle's loop over rotors and keep it scalar), and it reads the rotors' torques ``TQ``
    (6 C: at the plant's actuators, at the held commands; ``rotor_torques``, 0 without a torque estimate):
    arrays of their own, not slices of one, so that LLVM knows the loops
    across a chunk's vehicles free of overlaps (a loop of a few iterations that would need a run-time
    overlap check stays scalar: the fast allocation across 8 vehicles cost 7 times more).  Every
    vehicle's wrench first, in a branch-free loop across the chunk (it vectorises; a vehicle
    that stopped keeps its PID state), then the allocation: across rotors and vehicles at once
    when every rotor of the chunk has two tilting joints and a one-way motor
    (``_recover_both``), else vehicle by vehicle (``allocate_exact``).  ``mass_plug``: the moving
    mass distribution's plug-in (``moving_mass``, 0: none), whose feed-forward of the moving parts
    the wrench of a vehicle with ``V_PFF`` takes before the allocation; ``alloc`` the address of
    ``allocate_chunk``."""
    C = len(tag[0])
    N = len(tag[1])
    NA = tag[2]
    # CW: one vehicle's wrench (6), its servo angles and its allocated angles and thrusts (N each),
    # the chunk's wrenches for the paper allocator (6 C), the limits' scratch (sw_fields(N)); sliced
    # in each kernel, as a helper compiled without reference counting must not return arrays to one
    # that counts them
    SW = CW[6 + 5 * N + 6 * C:6 + 5 * N + 6 * C + sw_fields(N)]
    # at the plant's servo angles and motor speeds, for a chunk with a disturbance observer or
    # rotor drag only (two sines and cosines a rotor): the rotors' force (``model.kinematics.rotor_forces``
    # summed; W6 is its scratch until the vehicle's wrench is written) and the matrix
    # sum_i lambda_1 |w_i| (1 - n_i n_i^T) of the rotors' in-plane drag, whose product with the
    # velocity the drag feed-forward adds (a loop over rotors in the loop below would keep that
    # loop from vectorising across a chunk)
    used = False
    for b in range(C):
        used |= (P[V_DOB * C + b] > 0.5) | (P[V_RDRAG * C + b] != 0.0)
    for j in range(6):
        for b in range(C):
            W6[j * C + b] = 0.0
            DA[j * C + b] = 0.0
    if used:
        for i in range(NA):
            Zi, Pi = _at(Z, i * C), _at(P, i * C)  # the rotor's slot (``_rotor``)
            for b in range(C):
                def pr(f):
                    return Pi[(NV + f * N) * C + b]
                sa, ca = sincos(Zi[(13) * C + b])
                sb, cb = sincos(Zi[(13 + 2 * N) * C + b])
                w = Zi[(13 + 4 * N) * C + b]
                T = pr(R_K) * w * abs(w)
                nx = sb * (ca * pr(R_RBA + 1) + sa * pr(R_RBA + 2)) - cb * pr(R_RBA)
                ny = sb * (ca * pr(R_RBA + 4) + sa * pr(R_RBA + 5)) - cb * pr(R_RBA + 3)
                nz = sb * (ca * pr(R_RBA + 7) + sa * pr(R_RBA + 8)) - cb * pr(R_RBA + 6)
                W6[b] += T * nx
                W6[C + b] += T * ny
                W6[2 * C + b] += T * nz
                aw = P[V_RDRAG * C + b] * abs(w)
                DA[b] += aw * (1.0 - nx * nx)
                DA[C + b] += aw * (1.0 - ny * ny)
                DA[2 * C + b] += aw * (1.0 - nz * nz)
                DA[3 * C + b] -= aw * (nx * ny)
                DA[4 * C + b] -= aw * (nx * nz)
                DA[5 * C + b] -= aw * (ny * nz)
    if k == 0:
        for j in range(6):
            for b in range(C):
                run = status[b] == RUNNING
                S[j * C + b] = 0.0 if run else S[j * C + b]
                S[(12 + j) * C + b] = 0.0 if run else S[(12 + j) * C + b]
                S[(18 + j) * C + b] = 0.0 if run else S[(18 + j) * C + b]
        for j in range(6):
            for b in range(C):
                S[(30 + j) * C + b] = 0.0 if status[b] == RUNNING else S[(30 + j) * C + b]
    for b in range(C):
        run = status[b] == RUNNING
        def ref(f):
            return REFT[ref_row, f * C + b]
        px = Y[b] if sensors else Z[b]
        py = Y[C + b] if sensors else Z[C + b]
        pz = Y[2 * C + b] if sensors else Z[2 * C + b]
        qx = Y[3 * C + b] if sensors else Z[3 * C + b]
        qy = Y[4 * C + b] if sensors else Z[4 * C + b]
        qz = Y[5 * C + b] if sensors else Z[5 * C + b]
        qw = Y[6 * C + b] if sensors else Z[6 * C + b]
        wx = Y[7 * C + b] if sensors else Z[10 * C + b]
        wy = Y[8 * C + b] if sensors else Z[11 * C + b]
        wz = Y[9 * C + b] if sensors else Z[12 * C + b]
        R00, R01, R02, R10, R11, R12, R20, R21, R22 = _rot(qx, qy, qz, qw)
        vx, vy, vz = Z[7 * C + b], Z[8 * C + b], Z[9 * C + b]
        vWx = Y[13 * C + b] if sensors else R00 * vx + R01 * vy + R02 * vz
        vWy = Y[14 * C + b] if sensors else R10 * vx + R11 * vy + R12 * vz
        vWz = Y[15 * C + b] if sensors else R20 * vx + R21 * vy + R22 * vz
        rx, ry, rz, rw = ref(9), ref(10), ref(11), ref(12)
        cx, cy, cz, cw = -qx, -qy, -qz, qw
        ex = cw * rx + cx * rw + cy * rz - cz * ry
        ey = cw * ry - cx * rz + cy * rw + cz * rx
        ez = cw * rz + cx * ry - cy * rx + cz * rw
        ew = cw * rw - cx * rx - cy * ry - cz * rz
        sgn = -1.0 if ew < 0 else 1.0
        u0 = _pid(0, b, C, P, S, ref(0) - px, ref(3) - vWx, dt, run)
        u1 = _pid(1, b, C, P, S, ref(1) - py, ref(4) - vWy, dt, run)
        u2 = _pid(2, b, C, P, S, ref(2) - pz, ref(5) - vWz, dt, run)
        u3 = _pid(3, b, C, P, S, 2.0 * sgn * ex, ref(13) - wx, dt, run)
        u4 = _pid(4, b, C, P, S, 2.0 * sgn * ey, ref(14) - wy, dt, run)
        u5 = _pid(5, b, C, P, S, 2.0 * sgn * ez, ref(15) - wz, dt, run)
        m = P[V_MASS * C + b]
        J = V_J * C + b
        d0, d1, d2 = ref(16), ref(17), ref(18)
        Jwx = P[J] * wx + P[J + C] * wy + P[J + 2 * C] * wz
        Jwy = P[J + 3 * C] * wx + P[J + 4 * C] * wy + P[J + 5 * C] * wz
        Jwz = P[J + 6 * C] * wx + P[J + 7 * C] * wy + P[J + 8 * C] * wz
        lead = P[V_LEAD * C + b]
        l0, l1, l2 = lead * wx, lead * wy, lead * wz
        ls, lc = _lead_coeffs(l0, l1, l2)
        vr0, vr1, vr2 = ref(3), ref(4), ref(5)
        g0, g1, g2 = _lead_apply(ls, lc, R00 * vr0 + R10 * vr1 + R20 * vr2, R01 * vr0 + R11 * vr1 + R21 * vr2,
                                 R02 * vr0 + R12 * vr1 + R22 * vr2, l0, l1, l2)
        dff = P[V_DFF * C + b] > 0.5
        # the drag fed forward: D g and every rotor's in-plane drag lambda_1 |w| (g - (g . n) n) at the
        # plant's servo angles and motor speeds (Controller.drag_feedforward), DA g
        ff0 = P[V_DRAG * C + b] * g0 + (DA[b] * g0 + DA[3 * C + b] * g1 + DA[4 * C + b] * g2)
        ff1 = P[(V_DRAG + 1) * C + b] * g1 + (DA[3 * C + b] * g0 + DA[C + b] * g1 + DA[5 * C + b] * g2)
        ff2 = P[(V_DRAG + 2) * C + b] * g2 + (DA[4 * C + b] * g0 + DA[5 * C + b] * g1 + DA[2 * C + b] * g2)
        # disturbance observer (control.controller): the accelerometer (less the estimator's bias)
        # against the rotors' force and the drag fed forward, the body rate's change against the
        # last update's torque
        dob = P[V_DOB * C + b] > 0.5
        upd = dob & (k > 0) & run
        aF, aM = P[V_DOBF * C + b], P[V_DOBM * C + b]
        sx = m * (Y[10 * C + b] - Y[Y_EBA * C + b]) - W6[b]
        sy = m * (Y[11 * C + b] - Y[(Y_EBA + 1) * C + b]) - W6[C + b]
        sz = m * (Y[12 * C + b] - Y[(Y_EBA + 2) * C + b]) - W6[2 * C + b]
        sx, sy, sz = (sx + ff0, sy + ff1, sz + ff2) if dff else (sx, sy, sz)
        dWx = aF * S[18 * C + b] + (1.0 - aF) * (R00 * sx + R01 * sy + R02 * sz)
        dWy = aF * S[19 * C + b] + (1.0 - aF) * (R10 * sx + R11 * sy + R12 * sz)
        dWz = aF * S[20 * C + b] + (1.0 - aF) * (R20 * sx + R21 * sy + R22 * sz)
        # the torque: the gyro's difference against the rotors' torque averaged over the step, through
        # two equal first-order stages (m_1 in S[30..32]); the rotors' torque 0 without a torque estimate
        Mrx, Mry, Mrz = TQ[b], TQ[C + b], TQ[2 * C + b]
        Max, May, Maz = TQ[3 * C + b], TQ[4 * C + b], TQ[5 * C + b]
        ax, ay, az = (wx - S[24 * C + b]) / dt, (wy - S[25 * C + b]) / dt, (wz - S[26 * C + b]) / dt
        tx = (P[J] * ax + P[J + C] * ay + P[J + 2 * C] * az + (wy * Jwz - wz * Jwy)) - 0.5 * (Mrx + S[27 * C + b])
        ty = (P[J + 3 * C] * ax + P[J + 4 * C] * ay + P[J + 5 * C] * az + (wz * Jwx - wx * Jwz)) - 0.5 * (Mry + S[28 * C + b])
        tz = (P[J + 6 * C] * ax + P[J + 7 * C] * ay + P[J + 8 * C] * az + (wx * Jwy - wy * Jwx)) - 0.5 * (Mrz + S[29 * C + b])
        m1x = aM * S[30 * C + b] + (1.0 - aM) * tx
        m1y = aM * S[31 * C + b] + (1.0 - aM) * ty
        m1z = aM * S[32 * C + b] + (1.0 - aM) * tz
        dMx = aM * S[21 * C + b] + (1.0 - aM) * m1x
        dMy = aM * S[22 * C + b] + (1.0 - aM) * m1y
        dMz = aM * S[23 * C + b] + (1.0 - aM) * m1z
        # the actuators' shortfall: their torque against the one last commanded, first order (S[33..35])
        aA = P[V_DOBA * C + b]
        sax = aA * S[33 * C + b] + (1.0 - aA) * (Mrx - Max)
        say = aA * S[34 * C + b] + (1.0 - aA) * (Mry - May)
        saz = aA * S[35 * C + b] + (1.0 - aA) * (Mrz - Maz)
        sax, say, saz = (sax, say, saz) if upd else (S[33 * C + b], S[34 * C + b], S[35 * C + b])
        dWx, dWy, dWz = (dWx, dWy, dWz) if upd else (S[18 * C + b], S[19 * C + b], S[20 * C + b])
        dMx, dMy, dMz = (dMx, dMy, dMz) if upd else (S[21 * C + b], S[22 * C + b], S[23 * C + b])
        FWx = (u0 + 0.0) + m * ref(6)
        FWy = (u1 + 0.0) + m * ref(7)
        FWz = (u2 + P[V_WEIGHT * C + b]) + m * ref(8)
        FWx, FWy, FWz = (FWx - dWx, FWy - dWy, FWz - dWz) if dob else (FWx, FWy, FWz)
        f0, f1, f2 = _lead_apply(ls, lc, R00 * FWx + R10 * FWy + R20 * FWz, R01 * FWx + R11 * FWy + R21 * FWz,
                                 R02 * FWx + R12 * FWy + R22 * FWz, l0, l1, l2)
        W6[b] = f0 + ff0 if dff else f0
        W6[C + b] = f1 + ff1 if dff else f1
        W6[2 * C + b] = f2 + ff2 if dff else f2
        W6[3 * C + b] = (u3 + (P[J] * d0 + P[J + C] * d1 + P[J + 2 * C] * d2)) + (wy * Jwz - wz * Jwy)
        W6[4 * C + b] = (u4 + (P[J + 3 * C] * d0 + P[J + 4 * C] * d1 + P[J + 5 * C] * d2)) + (wz * Jwx - wx * Jwz)
        W6[5 * C + b] = (u5 + (P[J + 6 * C] * d0 + P[J + 7 * C] * d1 + P[J + 8 * C] * d2)) + (wx * Jwy - wy * Jwx)
        W6[3 * C + b] = W6[3 * C + b] - (dMx + sax) if dob else W6[3 * C + b]
        W6[4 * C + b] = W6[4 * C + b] - (dMy + say) if dob else W6[4 * C + b]
        W6[5 * C + b] = W6[5 * C + b] - (dMz + saz) if dob else W6[5 * C + b]
        keep = run & dob
        S[18 * C + b] = dWx if keep else S[18 * C + b]
        S[19 * C + b] = dWy if keep else S[19 * C + b]
        S[20 * C + b] = dWz if keep else S[20 * C + b]
        S[21 * C + b] = dMx if keep else S[21 * C + b]
        S[22 * C + b] = dMy if keep else S[22 * C + b]
        S[23 * C + b] = dMz if keep else S[23 * C + b]
        S[24 * C + b] = wx if keep else S[24 * C + b]
        S[25 * C + b] = wy if keep else S[25 * C + b]
        S[26 * C + b] = wz if keep else S[26 * C + b]
        S[27 * C + b] = Mrx if keep else S[27 * C + b]
        S[28 * C + b] = Mry if keep else S[28 * C + b]
        S[29 * C + b] = Mrz if keep else S[29 * C + b]
        S[30 * C + b] = m1x if upd else S[30 * C + b]
        S[31 * C + b] = m1y if upd else S[31 * C + b]
        S[32 * C + b] = m1z if upd else S[32 * C + b]
        S[33 * C + b] = sax if keep else S[33 * C + b]
        S[34 * C + b] = say if keep else S[34 * C + b]
        S[35 * C + b] = saz if keep else S[35 * C + b]

    if mass_plug != 0:
        # the moving parts' feed-forward (the limits' scratch free until the allocation): the body rate it sees
        for b in range(C):
            SW[b] = Y[7 * C + b] if sensors else Z[10 * C + b]
            SW[C + b] = Y[8 * C + b] if sensors else Z[11 * C + b]
            SW[2 * C + b] = Y[9 * C + b] if sensors else Z[12 * C + b]
        _plug(mass_plug, -NA, Z, P, U, Z, W6, SW)                    # moving_mass (the controller's)
    if method == PAPER:
        for j in range(6 * C):
            CW[6 + 5 * N + j] = W6[j]
        return      # paper_update allocates (it cannot run without reference counting)
    _via_allocate_chunk(alloc, tag, Z, P, U, status, CW, W6, FAST, SAT)


@nb.njit(**_OPT)
def faults_update(tag, Z, P, U, status, CW, Q):
    """The allocation from the present state (``_present``) of every running vehicle with a rotor
    out and ``V_FPRES`` set, from the wrench ``control_update`` left in ``CW`` (its per-vehicle
    allocation skipped them), the world's up from the attitude in ``Q`` (the measurement, or the
    state without sensors), then the E block again (a plug-in: off the first flight's compile);
    with ``V_FRFF`` the out rotors' motor torque taken from that wrench first (``reaction_feedforward``,
    whose spin momenta every such vehicle keeps, out or not)."""
    C = len(tag[0])
    N = len(tag[1])
    NA = tag[2]
    w6, am, bm = CW[0:6], CW[6:6 + N], CW[6 + N:6 + 2 * N]
    oa, ob, oT = CW[6 + 2 * N:6 + 3 * N], CW[6 + 3 * N:6 + 4 * N], CW[6 + 4 * N:6 + 5 * N]
    W6 = CW[6 + 5 * N:6 + 5 * N + 6 * C]
    SW = CW[6 + 5 * N + 6 * C:6 + 5 * N + 6 * C + sw_fields(N)]
    done = False
    for b in range(C):
        if status[b] != RUNNING or P[V_FPRES * C + b] < 0.5:
            continue
        out = False
        for i in range(NA):
            out = out or P[(NV + R_WCOL * N) * C + i * C + b] == 0.0
        _gather(N, NA, C, b, Z, W6, w6, am, bm)
        if P[V_FRFF * C + b] != 0.0:
            reaction_feedforward(P, N, NA, C, b, Z, w6, out)
        if not out:
            continue
        for j in range(3):      # the actuators' shortfall compares against it from the next update on
            P[(V_FMD + j) * C + b] = w6[3 + j]
        P[V_FMDON * C + b] = 1.0
        _, _, _, _, _, _, R20, R21, R22 = _rot(Q[3 * C + b], Q[4 * C + b], Q[5 * C + b], Q[6 * C + b])
        _present(P, N, NA, C, b, Z, w6, am, bm, oa, ob, oT, SW, R20, R21, R22)
        _hold(N, NA, C, b, P, U, oa, ob, oT)
        done = True
    if done:
        esc(tag, Z, P, U)


@nb.njit(forceinline=True, **_LEAF)
def _gather(N, NA, C, b, Z, W6, w6, am, bm):
    """Vehicle ``b``'s desired wrench and servo angles out of the chunk, for a per-vehicle allocator."""
    for j in range(6):
        w6[j] = W6[j * C + b]
    for i in range(NA):
        am[i] = Z[(13) * C + i * C + b]
        bm[i] = Z[(13 + 2 * N) * C + i * C + b]


@nb.njit(forceinline=True, **_LEAF)
def _hold(N, NA, C, b, P, U, oa, ob, oT):
    """Vehicle ``b``'s allocation into the held commands (speeds from the thrusts)."""
    for i in range(NA):
        kk = P[(NV + R_K * N) * C + i * C + b]
        T = oT[i]
        omega = (1.0 if T > 0 else (-1.0 if T < 0 else 0.0)) * math.sqrt(abs(T) / kk)
        U[i * C + b] = oa[i]
        U[(N) * C + i * C + b] = ob[i]
        U[(2 * N) * C + i * C + b] = omega


@nb.njit(**_OPT)
def paper_update(tag, Z, P, U, status, CW):
    """The paper allocation of every running vehicle from the wrench ``control_update`` left in
    ``CW``, then the E block."""
    C = len(tag[0])
    N = len(tag[1])
    NA = tag[2]
    # CW: as ``control_update``'s, the chunk's wrenches after the vehicle's scratch
    W6, w6, am, bm = CW[6 + 5 * N:6 + 5 * N + 6 * C], CW[0:6], CW[6:6 + N], CW[6 + N:6 + 2 * N]
    oa, ob, oT = CW[6 + 2 * N:6 + 3 * N], CW[6 + 3 * N:6 + 4 * N], CW[6 + 4 * N:6 + 5 * N]
    SW = CW[6 + 5 * N + 6 * C:6 + 5 * N + 6 * C + sw_fields(N)]
    for b in range(C):
        if status[b] != RUNNING:
            continue
        _gather(N, NA, C, b, Z, W6, w6, am, bm)
        allocate_paper(P, N, NA, C, b, w6, am, bm, oa, ob, oT, SW)
        _hold(N, NA, C, b, P, U, oa, ob, oT)
    esc(tag, Z, P, U)


@nb.njit(**_LEAF)
def esc(tag, Z, P, U):
    """The E block (twin of ``plant.esc.speed_to_voltage``): ``U`` voltage from ``U`` omega_ref and the motor speed;
    run once per control update, after the commands are held, so ideal joints and motors take them here
    (``servo_project`` and ``motor_project`` of an ideal part: the command from its step on)."""
    C = len(tag[0])
    N = len(tag[1])
    NA = tag[2]
    # the loop across a chunk computes both sides of a branch: with the Coulomb term in it, every
    # lane's tanh is called (32 calls a chunk's update) whether its motor has the term or not
    coulomb = False
    for j in range(NA * C):
        coulomb |= P[(NV + M_TC * N) * C + j] != 0.0
    if coulomb:
        for i in range(NA):
            for b in range(C):
                _esc(i, b, C, N, Z, P, U, True)
    else:
        for i in range(NA):
            for b in range(C):
                _esc(i, b, C, N, Z, P, U, False)


@nb.njit(forceinline=True, **_LEAF)
def _esc(i, b, C, N, Z, P, U, coulomb):
    """``esc`` for rotor ``i`` of vehicle ``b``; ``coulomb`` (a constant): some motor of the
    chunk has Coulomb friction."""
    Zi, Pi, Ui = _at(Z, i * C), _at(P, i * C), _at(U, i * C)  # views at the rotor's slot (``_rotor``)
    def p(f):
        return Pi[(NV + f * N) * C + b]
    wr = _clip(Ui[(2 * N) * C + b], p(M_WMIN), p(M_WMAX))
    fric = p(M_CV) * wr
    if coulomb and p(M_TC) != 0.0:
        fric = p(M_TC) * math.tanh(wr / p(M_WS)) + fric
    vss = p(M_KE) * wr + p(M_R) * (fric + p(R_B) * wr * abs(wr)) / p(M_KT)
    v = vss + p(M_KP) * (wr - Zi[(13 + 4 * N) * C + b])
    v = min(max(v, p(M_VMIN)), p(M_VS))
    _st(U, i * C + (3 * N) * C + b, v if p(M_KIND) == 1.0 else 0.0)
    for s in range(2):      # selects, not branches: the loop across a chunk stays vectorised
        base = R_SA if s == 0 else R_SB
        ideal = p(base) == 0.0
        j = (13 + 2 * s * N) * C + b
        _st(Z, i * C + j, _clip(Ui[(s * N) * C + b], p(base + 5), p(base + 6)) if ideal else Zi[j])
        _st(Z, i * C + j + N * C, 0.0 if ideal else Zi[j + N * C])
    ideal = p(M_KIND) == 0.0
    _st(Z, i * C + (13 + 4 * N) * C + b, wr if ideal else Zi[(13 + 4 * N) * C + b])
    _st(Z, i * C + (13 + 5 * N) * C + b, 0.0 if ideal else Zi[(13 + 5 * N) * C + b])
