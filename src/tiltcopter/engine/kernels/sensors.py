"""The sensors (twins of ``plant.sensors``): pose ring and pose sample, gyro, then the
accelerometer after the first RK4 stage."""

from __future__ import annotations

import math

import numba as nb

from ..random import normal_pair
from .compiler import _LEAF, _at, _lanes, _st
from .layout import (
    BIAS_IMU,
    BIAS_IMU_AT,
    BIAS_POSE,
    BIAS_POSE_AT,
    V_G,
    V_NA,
    V_NG,
    V_PHIA,
    V_PHIG,
    V_SA,
    V_SG,
    V_SIGP,
    V_SIGQ,
)
from .mathlib import sincos

__all__ = ["_every", "sense", "sense_after", "true_measurement"]


# ---- sensors ---------------------------------------------------------------------------
@nb.njit(forceinline=True, **_LEAF)
def _every(k, m):
    """``(k // m, k % m)``, without the division (tens of cycles) when ``m`` is 1."""
    if m == 1:
        return k, 0
    return k // m, k % m


@nb.njit(**_LEAF)
def sense(tag, k, Z, P, Y, BIAS, RING, KEY, D, pose_every, imu_every, pose_dt):
    """Pose ring, pose sample and gyro at step ``k`` (twins of ``pose_measure`` and the gyro of
    ``imu_measure``; the accelerometer and the bias step follow the first RK4 stage)."""
    C = len(tag[0])
    slot = k % (D + 1)
    # the ring's entries at a run-time slot through an offset known non-negative (``_st``, ``_at``):
    # indexed, Numba's wraparound of negative indices made the pose sample's loads gathers
    rk = slot * 7 * C       # this step's entry
    for f in range(7):
        for b in range(C):
            _st(RING, rk + f * C + b, Z[f * C + b])
    if k % pose_every == 0:
        j = k // pose_every
        src = (k - D) % (D + 1) if k >= D else (k + 1) % (D + 1)
        Rs = _at(RING, src * 7 * C)
        o = 0
        if C == 1:
            # one vehicle draws the pairs of 8 pose samples at once (as the IMU's below)
            jb = j >> 3
            if BIAS[BIAS_POSE_AT] != jb:
                key = KEY[1]
                for t in range(24):
                    BIAS[BIAS_POSE + t], BIAS[BIAS_POSE + 24 + t] = normal_pair(key, 24 * jb + t)
                BIAS[BIAS_POSE_AT] = jb
            o = BIAS_POSE + 3 * (j - 8 * jb)
        # branch-free with the own sincos: the loop vectorises across a chunk
        for b in range(C):
            if C == 1:
                n0, n1 = BIAS[o], BIAS[o + 24]
                n2, n3 = BIAS[o + 1], BIAS[o + 25]
                n4, n5 = BIAS[o + 2], BIAS[o + 26]
            else:
                key = KEY[C + b]
                n0, n1 = normal_pair(key, 3 * j)
                n2, n3 = normal_pair(key, 3 * j + 1)
                n4, n5 = normal_pair(key, 3 * j + 2)
            sp, sq = P[V_SIGP * C + b], P[V_SIGQ * C + b]
            for f in range(3):
                pm = Rs[f * C + b] + sp * (n0 if f == 0 else (n1 if f == 1 else n2))
                Y[(13 + f) * C + b] = 0.0 if j == 0 else (pm - Y[(16 + f) * C + b]) / pose_dt
                Y[(16 + f) * C + b] = pm
                Y[f * C + b] = pm
            r0, r1, r2 = sq * n3, sq * n4, sq * n5
            th = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
            sh, ch = sincos(0.5 * th)
            s = 0.5 if th == 0.0 else sh / th
            qx2, qy2, qz2, qw2 = s * r0, s * r1, s * r2, ch
            px, py, pz, pw = Rs[3 * C + b], Rs[4 * C + b], Rs[5 * C + b], Rs[6 * C + b]
            Y[3 * C + b] = pw * qx2 + px * qw2 + py * qz2 - pz * qy2
            Y[4 * C + b] = pw * qy2 - px * qz2 + py * qw2 + pz * qx2
            Y[5 * C + b] = pw * qz2 + px * qy2 - py * qx2 + pz * qw2
            Y[6 * C + b] = pw * qw2 - px * qx2 - py * qy2 - pz * qz2
    j, r = _every(k, imu_every)
    if r == 0:
        # the sample's 12 normals into BIAS 6..17 in one loop: it vectorises across the draws
        # for one vehicle and across vehicles for a chunk
        if C == 1:
            # one vehicle draws the pairs of 8 samples at once into BIAS 34..129 (BIAS_IMU_AT: the
            # block drawn): a loop of 48 pairs vectorises and overlaps, where the 6 pairs of one
            # sample are one vector's latency; the key in a local, as KEY may alias BIAS for LLVM
            jb = j >> 3
            if BIAS[BIAS_IMU_AT] != jb:
                key = KEY[0]
                for t in range(48):
                    BIAS[BIAS_IMU + t], BIAS[BIAS_IMU + 48 + t] = normal_pair(key, 3 + 48 * jb + t)
                BIAS[BIAS_IMU_AT] = jb
            o = BIAS_IMU + 6 * (j - 8 * jb)
            for s in range(6):
                BIAS[6 + 2 * s] = BIAS[o + s]
                BIAS[7 + 2 * s] = BIAS[o + 48 + s]
        else:
            # across the chunk with a bound LLVM cannot unroll (``_opaque``): unrolled, its six draws
            # were vectorised instead (in 8 lanes, their stores scattered); known a multiple of 8, it
            # needs no scalar remainder after the 8-wide body (43-48 -> 38-39 ns per vehicle-step)
            nc = _lanes(C, C)
            for s in range(6):
                for b in range(nc):
                    BIAS[(6 + 2 * s) * C + b], BIAS[(7 + 2 * s) * C + b] = normal_pair(KEY[b], 3 + 6 * j + s)
        for f in range(3):
            for b in range(C):
                Y[(7 + f) * C + b] = Z[(10 + f) * C + b] + BIAS[f * C + b] + P[V_NG * C + b] * BIAS[(6 + f) * C + b]


@nb.njit(**_LEAF)
def sense_after(tag, k, Z, P, K1, Y, BIAS, KEY, imu_every):
    """Accelerometer (specific force from the first stage ``K1``) and the bias step (``imu_measure``)."""
    C = len(tag[0])
    j, r = _every(k, imu_every)
    if r != 0:
        return
    for b in range(C):
        qx, qy, qz, qw = Z[3 * C + b], Z[4 * C + b], Z[5 * C + b], Z[6 * C + b]
        vx, vy, vz = Z[7 * C + b], Z[8 * C + b], Z[9 * C + b]
        wx, wy, wz = Z[10 * C + b], Z[11 * C + b], Z[12 * C + b]
        g = P[V_G * C + b]
        fB0 = K1[7 * C + b] + (wy * vz - wz * vy) + g * (2 * (qx * qz - qy * qw))
        fB1 = K1[8 * C + b] + (wz * vx - wx * vz) + g * (2 * (qy * qz + qx * qw))
        fB2 = K1[9 * C + b] + (wx * vy - wy * vx) + g * (1 - 2 * (qx * qx + qy * qy))
        Y[10 * C + b], Y[11 * C + b], Y[12 * C + b] = fB0, fB1, fB2
    # Y accel holds the specific force until here; the normals were drawn by ``sense`` (BIAS 6..17)
    for f in range(3):
        for b in range(C):
            Y[(10 + f) * C + b] = Y[(10 + f) * C + b] + BIAS[(3 + f) * C + b] + P[V_NA * C + b] * BIAS[(9 + f) * C + b]
            BIAS[f * C + b] = P[V_PHIG * C + b] * BIAS[f * C + b] + P[V_SG * C + b] * BIAS[(12 + f) * C + b]
            BIAS[(3 + f) * C + b] = P[V_PHIA * C + b] * BIAS[(3 + f) * C + b] + P[V_SA * C + b] * BIAS[(15 + f) * C + b]


@nb.njit(**_LEAF)
def true_measurement(tag, Z, K1, P, Y):
    """With sensors off the measurement is the true state (p, q, omega, specific force, v_W)."""
    C = len(tag[0])
    for b in range(C):
        qx, qy, qz, qw = Z[3 * C + b], Z[4 * C + b], Z[5 * C + b], Z[6 * C + b]
        vx, vy, vz = Z[7 * C + b], Z[8 * C + b], Z[9 * C + b]
        wx, wy, wz = Z[10 * C + b], Z[11 * C + b], Z[12 * C + b]
        for f in range(7):
            Y[f * C + b] = Z[f * C + b]
        Y[7 * C + b], Y[8 * C + b], Y[9 * C + b] = wx, wy, wz
        g = P[V_G * C + b]
        Y[10 * C + b] = K1[7 * C + b] + (wy * vz - wz * vy) + g * (2 * (qx * qz - qy * qw))
        Y[11 * C + b] = K1[8 * C + b] + (wz * vx - wx * vz) + g * (2 * (qy * qz + qx * qw))
        Y[12 * C + b] = K1[9 * C + b] + (wx * vy - wy * vx) + g * (1 - 2 * (qx * qx + qy * qy))
        Y[13 * C + b] = (1 - 2 * (qy * qy + qz * qz)) * vx + 2 * (qx * qy - qz * qw) * vy + 2 * (qx * qz + qy * qw) * vz
        Y[14 * C + b] = 2 * (qx * qy + qz * qw) * vx + (1 - 2 * (qx * qx + qz * qz)) * vy + 2 * (qy * qz - qx * qw) * vz
        Y[15 * C + b] = 2 * (qx * qz - qy * qw) * vx + 2 * (qy * qz + qx * qw) * vy + (1 - 2 * (qx * qx + qy * qy)) * vz
