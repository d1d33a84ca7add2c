"""The state estimator (twin of ``control.estimator``): propagation on the IMU and
correction on the delayed pose."""

from __future__ import annotations

import math

import numba as nb

from ..random import cos_tail_nb, sin_tail_nb
from .compiler import _LEAF, _OPT, _at, _lanes, _st
from .layout import (
    V_EST,
    V_G,
    V_KBA,
    V_KBAS,
    V_KBAT,
    V_KBG,
    V_KPOS,
    V_KQ,
    V_KVEL,
    Y_EBA,
    Y_EBG,
    Y_EK,
    Y_EP,
    Y_EQ,
    Y_ERING,
    Y_EV,
    Y_EW,
)
from .mathlib import _rot, atan2v, sincos

__all__ = ["_correct_biases", "_correct_chunk", "_propagate", "_qmul", "_rotvec_exp", "estimate"]


@nb.njit(forceinline=True, **_OPT)
def _qmul(px, py, pz, pw, qx, qy, qz, qw):
    return (pw * qx + px * qw + py * qz - pz * qy, pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw, pw * qw - px * qx - py * qy - pz * qz)


@nb.njit(forceinline=True, **_OPT)
def _rotvec_exp(r0, r1, r2, series=False):
    """The unit quaternion of the rotation vector ``r`` (twin of ``estimator.rotvec_exp``); below
    2 rad by the series of ``sin(th / 2) / th`` and ``cos(th / 2)`` in ``th^2`` (truncation below
    1e-17; per vehicle, as ``_lead_coeffs``: a step's rotation is a milliradian).  ``series`` (a
    constant): the caller knows ``|r| <= 2``, so a loop across a chunk computes the series alone,
    not both forms and a blend."""
    y = r0 * r0 + r1 * r1 + r2 * r2
    if series or y <= 4.0:
        z = 0.25 * y
        s = 0.5 + 0.5 * z * sin_tail_nb(z)
        return s * r0, s * r1, s * r2, 1.0 + z * cos_tail_nb(z)
    th = math.sqrt(y)
    sh, ch = sincos(0.5 * th)
    s = sh / th
    return s * r0, s * r1, s * r2, ch


@nb.njit(forceinline=True, **_LEAF)
def _mean_rate(Y, b, C):
    """The rate ``_propagate`` turns the attitude by: the mean of the gyro's last two samples,
    less the bias estimate."""
    return ((Y[Y_EW * C + b] + Y[7 * C + b]) / 2 - Y[Y_EBG * C + b],
            (Y[(Y_EW + 1) * C + b] + Y[8 * C + b]) / 2 - Y[(Y_EBG + 1) * C + b],
            (Y[(Y_EW + 2) * C + b] + Y[9 * C + b]) / 2 - Y[(Y_EBG + 2) * C + b])


@nb.njit(forceinline=True, **_LEAF)
def _propagate(Y, P, b, C, dt, ES, series):
    """``estimate``'s step between samples for vehicle ``b`` into ``ES`` fields 18..27 (p, q,
    v_W): attitude by the mean gyro, velocity and position by the accelerometer; the gyro kept
    for the next step.  ``series``: as ``_rotvec_exp``'s, the step's rotation known within 2 rad."""
    def y(f):
        return Y[f * C + b]
    gx, gy, gz = y(7), y(8), y(9)
    w0, w1, w2 = _mean_rate(Y, b, C)
    qx, qy, qz, qw = y(Y_EQ), y(Y_EQ + 1), y(Y_EQ + 2), y(Y_EQ + 3)
    f0, f1, f2 = y(10) - y(Y_EBA), y(11) - y(Y_EBA + 1), y(12) - y(Y_EBA + 2)
    aW0 = (1 - 2 * (qy * qy + qz * qz)) * f0 + 2 * (qx * qy - qz * qw) * f1 + 2 * (qx * qz + qy * qw) * f2
    aW1 = 2 * (qx * qy + qz * qw) * f0 + (1 - 2 * (qx * qx + qz * qz)) * f1 + 2 * (qy * qz - qx * qw) * f2
    aW2 = (2 * (qx * qz - qy * qw) * f0 + 2 * (qy * qz + qx * qw) * f1 + (1 - 2 * (qx * qx + qy * qy)) * f2
           - P[V_G * C + b])
    ex, ey, ez, ew = _rotvec_exp(w0 * dt, w1 * dt, w2 * dt, series)
    qx, qy, qz, qw = _qmul(qx, qy, qz, qw, ex, ey, ez, ew)
    iq = 1.0 / math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
    v0, v1, v2 = y(Y_EV), y(Y_EV + 1), y(Y_EV + 2)
    n0, n1, n2 = v0 + aW0 * dt, v1 + aW1 * dt, v2 + aW2 * dt
    ES[18 * C + b] = y(Y_EP) + (v0 + n0) * dt / 2
    ES[19 * C + b] = y(Y_EP + 1) + (v1 + n1) * dt / 2
    ES[20 * C + b] = y(Y_EP + 2) + (v2 + n2) * dt / 2
    ES[21 * C + b] = qx * iq
    ES[22 * C + b] = qy * iq
    ES[23 * C + b] = qz * iq
    ES[24 * C + b] = qw * iq
    ES[25 * C + b] = n0
    ES[26 * C + b] = n1
    ES[27 * C + b] = n2
    Y[Y_EW * C + b], Y[(Y_EW + 1) * C + b], Y[(Y_EW + 2) * C + b] = gx, gy, gz


@nb.njit(forceinline=True, **_LEAF)
def _correct_chunk(tag, k, P, Y, D, T, dt, cs, ES, b0, b1, pose_every):
    """``estimate``'s correction at a pose step for vehicles ``b0 <= b < b1`` of the chunk (``Y``
    p, q the raw sample, the ring updated to step ``k``): the errors against the ring's entry of
    the sample's step ``cs``, then the entries of the steps since that are read again, in loops
    across vehicles.  ``ES`` fields 18..33 keep ``kp e_p``, ``kv e_p``, ``dq``, ``e_th`` and
    ``e_p`` for the biases.

    The reference corrects every entry from the sample's step ``c = k - D`` to ``k``; an entry
    is read again only as a later sample's ``c`` (at ``k + pose_every`` the first) or as the
    estimate (``k``), and the ring overwrites the others first, so the steps before
    ``min(k, k + pose_every - D)`` are left out: the same results, and with the preset's
    ``pose_every = D`` one entry instead of ``D + 1``.  It takes the ``tag`` (as
    ``plant._trig``): compiled with C an integer, alone, its loops had 256-bit vectors and a
    remainder."""
    C = len(tag[0])
    n = D + 1
    c = max(k - D, 0)
    live = min(k, max(c, k + pose_every - D))
    # the ring's entries at run-time slots through offsets known non-negative (``_at`` to read,
    # ``_st`` to write): indexed, Numba's wraparound of negative indices made them gathers
    Rc = _at(Y, (Y_ERING + 10 * cs) * C)
    for b in range(b0, b1):
        ep0 = Y[b] - Rc[b]
        ep1 = Y[C + b] - Rc[C + b]
        ep2 = Y[2 * C + b] - Rc[2 * C + b]
        ex, ey, ez, ew = _qmul(Y[3 * C + b], Y[4 * C + b], Y[5 * C + b], Y[6 * C + b], -Rc[3 * C + b],
                               -Rc[4 * C + b], -Rc[5 * C + b], Rc[6 * C + b])
        nv = math.sqrt(ex * ex + ey * ey + ez * ez)
        sg = -1.0 if ew < 0 else 1.0
        fac = 2.0 * atan2v(nv, abs(ew)) / (1.0 if nv == 0.0 else nv) * sg     # 0 where nv = 0
        t0, t1, t2 = fac * ex, fac * ey, fac * ez
        kq = P[V_KQ * C + b]
        dx, dy, dz, dw = _rotvec_exp(kq * t0, kq * t1, kq * t2)
        kp = P[V_KPOS * C + b]
        kv = P[V_KVEL * C + b] / T
        ES[18 * C + b], ES[19 * C + b], ES[20 * C + b] = kp * ep0, kp * ep1, kp * ep2
        ES[21 * C + b], ES[22 * C + b], ES[23 * C + b] = kv * ep0, kv * ep1, kv * ep2
        ES[24 * C + b], ES[25 * C + b], ES[26 * C + b], ES[27 * C + b] = dx, dy, dz, dw
        ES[28 * C + b], ES[29 * C + b], ES[30 * C + b] = t0, t1, t2
        ES[31 * C + b], ES[32 * C + b], ES[33 * C + b] = ep0, ep1, ep2
    rs = live % n
    for s in range(live, k + 1):
        ts = (s - c) * dt
        r0 = (Y_ERING + 10 * rs) * C
        Rs = _at(Y, r0)
        for f in range(3):
            for b in range(b0, b1):
                _st(Y, r0 + f * C + b, Rs[f * C + b] + ES[(18 + f) * C + b] + ES[(21 + f) * C + b] * ts)
                _st(Y, r0 + (7 + f) * C + b, Rs[(7 + f) * C + b] + ES[(21 + f) * C + b])
        for b in range(b0, b1):
            rx, ry, rz, rw = _qmul(ES[24 * C + b], ES[25 * C + b], ES[26 * C + b], ES[27 * C + b], Rs[3 * C + b],
                                   Rs[4 * C + b], Rs[5 * C + b], Rs[6 * C + b])
            _st(Y, r0 + 3 * C + b, rx)
            _st(Y, r0 + 4 * C + b, ry)
            _st(Y, r0 + 5 * C + b, rz)
            _st(Y, r0 + 6 * C + b, rw)
        rs = rs + 1 if rs + 1 < n else 0


@nb.njit(forceinline=True, **_LEAF)
def _correct_biases(tag, P, Y, T, ES, b0, b1, t):
    """The bias step of ``estimate``'s correction for vehicles ``b0 <= b < b1``, from
    ``_correct_chunk``'s ``e_th`` and ``e_p`` and the corrected attitude, at time ``t`` (s)."""
    C = len(tag[0])
    for b in range(b0, b1):
        t0, t1, t2 = ES[28 * C + b], ES[29 * C + b], ES[30 * C + b]
        ep0, ep1, ep2 = ES[31 * C + b], ES[32 * C + b], ES[33 * C + b]
        kg = P[V_KBG * C + b] / T
        ks = P[V_KBAS * C + b]
        ka = (ks + (P[V_KBA * C + b] - ks) * math.exp(-t / P[V_KBAT * C + b])) / (T * T)
        R00, R01, R02, R10, R11, R12, R20, R21, R22 = _rot(Y[Y_EQ * C + b], Y[(Y_EQ + 1) * C + b],
                                                           Y[(Y_EQ + 2) * C + b], Y[(Y_EQ + 3) * C + b])
        Y[Y_EBG * C + b] -= kg * (R00 * t0 + R10 * t1 + R20 * t2)
        Y[(Y_EBG + 1) * C + b] -= kg * (R01 * t0 + R11 * t1 + R21 * t2)
        Y[(Y_EBG + 2) * C + b] -= kg * (R02 * t0 + R12 * t1 + R22 * t2)
        Y[Y_EBA * C + b] -= ka * (R00 * ep0 + R10 * ep1 + R20 * ep2)
        Y[(Y_EBA + 1) * C + b] -= ka * (R01 * ep0 + R11 * ep1 + R21 * ep2)
        Y[(Y_EBA + 2) * C + b] -= ka * (R02 * ep0 + R12 * ep1 + R22 * ep2)


@nb.njit(**_LEAF)
def estimate(tag, k, P, Y, D, pose_every, dt, ES):
    """The delay-compensating filter at step ``k`` (twin of ``control.estimator.DelayEstimator.update``)
    for vehicles with ``V_EST``, after ``sense``: from the raw pose (``Y`` p, q at a pose step), the
    gyro and the previous accelerometer sample; writes the estimate over ``Y``'s p, q and v_hat_W.
    ``ES`` (``BIAS``) fields 18..33 are scratch for the propagation (18..27) and a chunk's pose
    correction (free once ``sense`` has drawn the sample)."""
    C = len(tag[0])
    n = D + 1
    T = pose_every * dt
    pose = k % pose_every == 0
    slot = k % n
    # ring slot of the step the pose sample was taken at, c = max(k - D, 0)
    cs = 0 if k < D else (slot + 1 if slot + 1 < n else 0)
    r0 = (Y_ERING + 10 * slot) * C      # this step's ring entry (``_correct_chunk``'s views)
    if C > 1 and k > 0:
        # every vehicle on, not estimated yet and turning less than 2 rad in the step (the
        # rotation's series alone, not both forms blended): the chunk steps in loops across
        # vehicles that vectorise (into ES, then into the ring: a write at the ring's run-time
        # slot in the loop that reads Y would keep it scalar); at a pose step the correction too
        plain = True
        for b in range(C):
            w0, w1, w2 = _mean_rate(Y, b, C)
            turn = (w0 * dt) * (w0 * dt) + (w1 * dt) * (w1 * dt) + (w2 * dt) * (w2 * dt)
            plain &= (P[V_EST * C + b] > 0.5) & (Y[Y_EK * C + b] != k + 1) & (turn <= 4.0)
        if plain:
            # across the chunk with a bound LLVM cannot unroll (``_lanes``), so that the loop
            # vectoriser takes these loops across the vehicles
            nc = _lanes(C, C)
            for b in range(nc):
                Y[Y_EK * C + b] = k + 1
                _propagate(Y, P, b, C, dt, ES, True)
            for f in range(10):
                for b in range(C):
                    _st(Y, r0 + f * C + b, ES[(18 + f) * C + b])
            if pose:
                _correct_chunk(tag, k, P, Y, D, T, dt, cs, ES, 0, nc, pose_every)
            Rk = _at(Y, r0)
            for f in range(10):
                for b in range(C):
                    Y[(Y_EP + f) * C + b] = Rk[f * C + b]
            for f in range(7):
                for b in range(C):
                    Y[f * C + b] = Y[(Y_EP + f) * C + b]
            for f in range(3):
                for b in range(C):
                    Y[(13 + f) * C + b] = Y[(Y_EV + f) * C + b]
            if pose:
                _correct_biases(tag, P, Y, T, ES, 0, nc, k * dt)
            return
    for b in range(C):
        if P[V_EST * C + b] < 0.5:
            continue
        if Y[Y_EK * C + b] == k + 1:
            # the step was estimated already (the Python-controller path senses its last step
            # twice): restore the estimate over the raw sample
            for f in range(7):
                Y[f * C + b] = Y[(Y_EP + f) * C + b]
            for f in range(3):
                Y[(13 + f) * C + b] = Y[(Y_EV + f) * C + b]
            continue
        Y[Y_EK * C + b] = k + 1

        def y(f):
            return Y[f * C + b]

        def ring(r, f):
            return (Y_ERING + 10 * r + f) * C + b
        gx, gy, gz = y(7), y(8), y(9)
        if k == 0:
            for f in range(7):
                Y[(Y_EP + f) * C + b] = y(f)
                Y[ring(0, f)] = y(f)
            for f in range(3):
                Y[(Y_EV + f) * C + b] = 0.0
                Y[ring(0, 7 + f)] = 0.0
                Y[(Y_EBG + f) * C + b] = 0.0
                Y[(Y_EBA + f) * C + b] = 0.0
                Y[(13 + f) * C + b] = 0.0
            Y[Y_EW * C + b], Y[(Y_EW + 1) * C + b], Y[(Y_EW + 2) * C + b] = gx, gy, gz
            continue
        _propagate(Y, P, b, C, dt, ES, False)
        for f in range(10):
            _st(Y, r0 + f * C + b, ES[(18 + f) * C + b])
        if pose:
            _correct_chunk(tag, k, P, Y, D, T, dt, cs, ES, b, b + 1, pose_every)
        Rk = _at(Y, r0)
        for f in range(10):
            Y[(Y_EP + f) * C + b] = Rk[f * C + b]
        for f in range(7):
            Y[f * C + b] = Rk[f * C + b]
        for f in range(3):
            Y[(13 + f) * C + b] = Rk[(7 + f) * C + b]
        if pose:
            _correct_biases(tag, P, Y, T, ES, b, b + 1, k * dt)
