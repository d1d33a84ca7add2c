"""The closed loop: the exit check, ``run_chunk`` (one chunk's steps, calling the leaves
by address), ``run_serial`` and the Python controller's entry points."""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .allocation import cw_fields
from .compiler import (
    _LEAF,
    _OPT,
    L_ALLOCATE_CHUNK,
    L_APPLY_FAULTS,
    L_CHECK_EXIT,
    L_CHUNK_MODE,
    L_CONTROL_UPDATE,
    L_DERIVATIVE,
    L_DETECT_FAULTS,
    L_ESTIMATE,
    L_RK4_STEP,
    L_SENSE,
    L_SENSE_AFTER,
    L_TRUE_MEASUREMENT,
    L_WIND_ADVANCE,
    L_WIND_SET,
    _at,
    _by_address,
    _lanes,
    _plug,
)
from .controller import control_update, esc
from .estimator import estimate
from .faults import apply_faults, detect_faults
from .layout import (
    DIVERGED,
    HIT_GROUND,
    LEFT_BOUNDS,
    NMEAS,
    NON_FINITE,
    NREF,
    NWR,
    PAPER,
    PLUG_FAULTS,
    PLUG_PAPER,
    RUNNING,
    V_FDET,
    V_PFF,
)
from .plant import (
    MODE_MASS,
    MODE_REACT,
    chunk_mode,
    derivative,
    fr_fields,
    fw_fields,
    rk4_step,
)
from .sensors import _every, sense, sense_after, true_measurement
from .wind import wind_advance, wind_set

__all__ = ["_check_exit", "_via_apply_faults", "_via_check_exit", "_via_chunk_mode", "_via_control_update",
           "_via_derivative", "_via_detect_faults", "_via_estimate", "_via_rk4_step", "_via_sense",
           "_via_sense_after", "_via_true_measurement", "_via_wind_advance", "_via_wind_set", "esc_serial",
           "py_command", "py_cycle", "py_sense", "run_chunk", "run_serial", "sense_serial"]


@nb.njit(**_LEAF)
def _check_exit(tag, Z, X0, status, t_exit, t, limits):
    """Mark vehicles that left the envelope; ``limits`` = (ground_z, bound, max_speed, max_rate)."""
    C = len(tag[0])
    N = len(tag[1])
    NA = tag[2]
    ground, bound, vmax, wmax = limits[0], limits[1], limits[2], limits[3]
    # first branch-free passes (they vectorise): is any field of the chunk not finite, is any
    # running vehicle outside?  (A loop over a vehicle's fields inside the loop across vehicles
    # kept that one scalar; a vehicle that stopped not finite sends the chunk to the exact pass.)
    # a chunk: the body's fields in one loop and the live rotors' in six, a multiple of 8 (as
    # ``rk4_step``'s sums; half the fields at NA = 4); one vehicle: all 61 in one loop (15 against
    # 22 ns in six of NA); the padding rotors' fields are 0
    nf = 0
    for j in range(13 * C if C > 1 else 13 + 6 * N):
        nf += 0 if abs(Z[j]) < math.inf else 1
    if C > 1:
        nl = _lanes(NA * C, C)
        for f in range(6):
            Zf = _at(Z, (13 + f * N) * C)
            for j in range(nl):
                nf += 0 if abs(Zf[j]) < math.inf else 1
    bad = 0
    alive = 0
    for b in range(C):
        dist = max(abs(Z[b] - X0[b]), abs(Z[C + b] - X0[C + b]), abs(Z[2 * C + b] - X0[2 * C + b]))
        v2 = Z[7 * C + b] ** 2 + Z[8 * C + b] ** 2 + Z[9 * C + b] ** 2
        w2 = Z[10 * C + b] ** 2 + Z[11 * C + b] ** 2 + Z[12 * C + b] ** 2
        out = (v2 > vmax * vmax) | (w2 > wmax * wmax) | (Z[2 * C + b] < ground) | (dist > bound)
        running = status[b] == RUNNING
        bad += 1 if (out and running) else 0
        alive += 1 if running else 0
    if bad == 0 and nf == 0:
        return alive
    alive = 0
    for b in range(C):
        if status[b] != RUNNING:
            continue
        finite = True
        for r in range(13):
            if not math.isfinite(Z[r * C + b]):
                finite = False
        for r in range(6):
            for i in range(NA):
                if not math.isfinite(Z[(13 + r * N) * C + i * C + b]):
                    finite = False
        dist = 0.0
        for r in range(3):
            dist = max(dist, abs(Z[r * C + b] - X0[r * C + b]))
        v2 = Z[7 * C + b] ** 2 + Z[8 * C + b] ** 2 + Z[9 * C + b] ** 2
        w2 = Z[10 * C + b] ** 2 + Z[11 * C + b] ** 2 + Z[12 * C + b] ** 2
        code = RUNNING
        if not finite:
            code = NON_FINITE
        elif v2 > vmax * vmax or w2 > wmax * wmax:
            code = DIVERGED
        elif Z[2 * C + b] < ground:
            code = HIT_GROUND
        elif dist > bound:
            code = LEFT_BOUNDS
        if code != RUNNING:
            status[b] = code
            t_exit[b] = t
        else:
            alive += 1
    return alive


# the loop's calls of its leaves, by address (``compiler._by_address``)
_via_chunk_mode = _by_address(chunk_mode)
_via_apply_faults = _by_address(apply_faults)
_via_wind_set = _by_address(wind_set)
_via_sense = _by_address(sense)
_via_estimate = _by_address(estimate)
_via_detect_faults = _by_address(detect_faults)
_via_control_update = _by_address(control_update)
_via_derivative = _by_address(derivative)
_via_sense_after = _by_address(sense_after)
_via_true_measurement = _by_address(true_measurement)
_via_rk4_step = _by_address(rk4_step)
_via_wind_advance = _by_address(wind_advance)
_via_check_exit = _by_address(_check_exit)


@nb.njit(forceinline=True, cache=True)
def _zeros64(n):
    """``np.zeros(n)`` from a cache line's start (``batch.aligned_empty``: Numba's arrays start 0 or
    32 bytes into one)."""
    a = np.zeros(n + 8)
    o = ((64 - a.ctypes.data % 64) % 64) // 8
    return a[o:o + n]


@nb.njit(**_OPT)
def run_chunk(tag, Z, P, U, S, Y, BIAS, XW, RING, KEY, REFT, ref_idx, k0, k1, n_steps, presensed, ctl_on, opt,
              dt, pose_dt, LZ, LU, LY, LR, LW, X0, status, t_exit, limits, TAB, EV):
    """Steps ``k0 <= k < k1`` of one chunk (``t = k dt``), and the observation at ``k1`` when it
    is ``n_steps``; returns the number still running.  ``opt`` (int64): ctl_every, imu_every,
    pose_every, D, log_every, sensors, wind_on, gyroscopic, method, servo_reaction, moving_mass,
    the paper allocator's plug-in (``PLUG_PAPER``), the present-state allocation's (``PLUG_FAULTS``); ``TAB`` the aerodynamic tables
    (``table_lookup``) after the plug-ins' addresses (``TAB[0]`` the tables', ``TAB[1]`` the moving
    mass distribution's).  Each step: wind, sensors
    (unless ``presensed`` at ``k0``), controller (``ctl_on``), first stage, accelerometer,
    log (row ``k // log_every`` of each vehicle's ``LZ, LU, LY, LR, LW``, ``(C, rows, fields)``
    each), RK4 rest, wind step, envelope; before all of it the step's faults (``EV``, ``apply_faults``).
    The kernels it calls are compiled without reference counting; the reference row is read
    in place (a view taken per step would count references every step)."""
    C = len(tag[0])
    N = len(tag[1])
    NA = tag[2]
    n = (13 + 6 * N) * C
    # zeros: the padding rotors' fields (NA <= i < N) are never written and stay 0 through RK4
    ZS = _zeros64(n)
    ZB = _zeros64(n)
    K1 = _zeros64(n)
    K2 = _zeros64(n)
    K3 = _zeros64(n)
    K4 = _zeros64(n)
    WR = _zeros64(NWR * C)
    FR = _zeros64(fr_fields(N, C))
    FW = _zeros64(fw_fields(N, C))
    CW = _zeros64(cw_fields(N, C))
    W6, DA, FAST, SAT = np.empty(6 * C), np.empty(6 * C), np.empty(C), np.empty(N * C)
    TQ = np.zeros(6 * C)    # the rotors' torques: 0 unless the plug-in fills them
    WS = np.empty(10)
    ctl_every, imu_every, pose_every, D, log_every = opt[0], opt[1], opt[2], opt[3], opt[4]
    sensors, wind_on, gyro_on, method = opt[5] != 0, opt[6] != 0, opt[7] != 0, opt[8]
    react_on = opt[9] != 0
    mode = _via_chunk_mode(opt[L_CHUNK_MODE], tag, P, gyro_on, react_on, dt)
    mass_ff = 0
    if opt[10] != 0:     # moving_mass: the parts' terms replace the servo reaction
        mode = (mode | MODE_MASS) & ~MODE_REACT
        for b in range(C):
            mass_ff = int(TAB[1]) if P[V_PFF * C + b] > 0.5 else mass_ff
    alive = C
    kend = k1 + 1 if k1 == n_steps else k1
    faults = EV.shape[0] > 0
    detect = False      # a vehicle with the failed-rotor detector on
    for b in range(C):
        detect = detect or P[V_FDET * C + b] > 0.0
    for k in range(k0, kend):
        ref_row = ref_idx[k]
        if faults:
            _via_apply_faults(opt[L_APPLY_FAULTS], tag, k, Z, P, EV)
        if wind_on:
            _via_wind_set(opt[L_WIND_SET], tag, P, U, XW, k * dt)
        if sensors and not (presensed and k == k0):
            _via_sense(opt[L_SENSE], tag, k, Z, P, Y, BIAS, RING, KEY, D, pose_every, imu_every, pose_dt)
            _via_estimate(opt[L_ESTIMATE], tag, k, P, Y, D, pose_every, dt, BIAS)
        if ctl_on and (ctl_every == 1 or k % ctl_every == 0):
            if detect:
                _via_detect_faults(opt[L_DETECT_FAULTS], tag, Z, P, U, status)
            _plug(int(TAB[3]), NA, Z, P, U, TQ, TQ, TQ)                 # rotor_torques
            _via_control_update(opt[L_CONTROL_UPDATE], tag, k, Z, P, REFT, ref_row, S, Y, U, dt * ctl_every, sensors,
                                                        method, status, CW, W6, DA, FAST, SAT, TQ, mass_ff,
                                                        opt[L_ALLOCATE_CHUNK])
            if method == PAPER:
                _plug(opt[PLUG_PAPER], NA, Z, P, U, status, CW, CW)     # paper_update
            elif opt[PLUG_FAULTS] != 0:
                _plug(opt[PLUG_FAULTS], NA, Z, P, U, status, CW, Y if sensors else Z)     # faults_update
        _via_derivative(opt[L_DERIVATIVE], tag, Z, P, U, K1, WR, FR, FW, mode, TAB)
        if sensors:
            _via_sense_after(opt[L_SENSE_AFTER], tag, k, Z, P, K1, Y, BIAS, KEY, imu_every)
        else:
            _via_true_measurement(opt[L_TRUE_MEASUREMENT], tag, Z, K1, P, Y)
        row, phase = _every(k, log_every)
        if phase == 0:
            # vehicle-major rows: the result is the logs reshaped, without a transposing copy
            for b in range(C):
                for f in range(13):
                    LZ[b, row, f] = Z[f * C + b]
                for f in range(6):
                    for i in range(NA):
                        LZ[b, row, 13 + f * NA + i] = Z[(13 + f * N) * C + i * C + b]
                for f in range(4):
                    for i in range(NA):
                        LU[b, row, f * NA + i] = U[(f * N) * C + i * C + b]
                for f in range(NMEAS):
                    LY[b, row, f] = Y[f * C + b]
                for f in range(NREF):
                    LR[b, row, f] = REFT[ref_row, f * C + b]
                for f in range(NWR):
                    LW[b, row, f] = WR[f * C + b]
        if k == n_steps:
            break
        _via_rk4_step(opt[L_RK4_STEP], tag, Z, P, U, dt, ZS, ZB, K1, K2, K3, K4, WR, FR, FW, mode, TAB)
        if wind_on:
            _via_wind_advance(opt[L_WIND_ADVANCE], tag, k, P, XW, KEY, WS)
        alive = _via_check_exit(opt[L_CHECK_EXIT], tag, Z, X0, status, t_exit, (k + 1) * dt, limits)
        if alive == 0:
            break
    return alive


@nb.njit(nogil=True, **_OPT)
def run_serial(tag, Z, P, U, S, Y, BIAS, XW, RING, KEY, REFT, ref_idx, k0, k1, n_steps, presensed, ctl_on, opt,
               dt, pose_dt, LZ, LU, LY, LR, LW, X0, status, t_exit, limits, TAB, EV):
    """``run_chunk`` over every chunk (leading axis) in turn; returns the number still running.

    Releases the GIL, so threads over disjoint ranges of chunks run it in parallel
    (``engine.simulate`` does; ``prange`` cannot pass the compile-time ``tag``).
    """
    alive = 0
    for c in range(Z.shape[0]):
        if k0 > 0 or k1 < n_steps:
            running = 0
            for b in range(status.shape[1]):
                if status[c, b] == RUNNING:
                    running += 1
            if running == 0:
                continue
        alive += run_chunk(tag, Z[c], P[c], U[c], S[c], Y[c], BIAS[c], XW[c], RING[c], KEY[c], REFT[c], ref_idx,
                           k0, k1, n_steps, presensed, ctl_on, opt, dt, pose_dt, LZ[c], LU[c], LY[c], LR[c], LW[c],
                           X0[c], status[c], t_exit[c], limits, TAB, EV[c])
    return alive


@nb.njit(nogil=True, **_OPT)
def sense_serial(tag, k, Z, P, Y, BIAS, RING, KEY, D, pose_every, imu_every, pose_dt):
    """``sense`` and ``estimate`` for every chunk at step ``k`` (the Python-controller path)."""
    for c in range(Z.shape[0]):
        sense(tag, k, Z[c], P[c], Y[c], BIAS[c], RING[c], KEY[c], D, pose_every, imu_every, pose_dt)
        estimate(tag, k, P[c], Y[c], D, pose_every, pose_dt / pose_every, BIAS[c])


@nb.njit(nogil=True, **_OPT)
def esc_serial(tag, Z, P, U):
    """``esc`` for every chunk."""
    for c in range(Z.shape[0]):
        esc(tag, Z[c], P[c], U[c])


# ---- the Python-controller path: one compiled call per control update ----------------------
@nb.njit(nogil=True, **_OPT)
def py_sense(tag, k, Z, P, Y, BIAS, RING, KEY, opt, pose_dt, y):
    """Sense (``sense_serial``) at step ``k`` with sensors on (``opt[5]``), then ``y`` (B, 13) =
    what a Python controller sees: ``p_W, q_WB``, ``v_B = R(q)^T v_W`` and gyro from ``Y``,
    or the true rigid-body state with sensors off."""
    C = len(tag[0])
    sensors = opt[5] != 0
    if sensors:
        sense_serial(tag, k, Z, P, Y, BIAS, RING, KEY, opt[3], opt[2], opt[1], pose_dt)
    B = y.shape[0]
    for c in range(Z.shape[0]):
        Zc, Yc = Z[c], Y[c]
        for b in range(min(C, B - c * C)):
            r = c * C + b
            if not sensors:
                for f in range(13):
                    y[r, f] = Zc[f * C + b]
                continue
            qx, qy, qz, qw = Yc[3 * C + b], Yc[4 * C + b], Yc[5 * C + b], Yc[6 * C + b]
            vx, vy, vz = Yc[13 * C + b], Yc[14 * C + b], Yc[15 * C + b]
            for f in range(7):
                y[r, f] = Yc[f * C + b]
            y[r, 7] = (1 - 2 * (qy * qy + qz * qz)) * vx + 2 * (qx * qy + qz * qw) * vy + 2 * (qx * qz - qy * qw) * vz
            y[r, 8] = 2 * (qx * qy - qz * qw) * vx + (1 - 2 * (qx * qx + qz * qz)) * vy + 2 * (qy * qz + qx * qw) * vz
            y[r, 9] = 2 * (qx * qz + qy * qw) * vx + 2 * (qy * qz - qx * qw) * vy + (1 - 2 * (qx * qx + qy * qy)) * vz
            for f in range(3):
                y[r, 10 + f] = Yc[(7 + f) * C + b]


@nb.njit(nogil=True, **_OPT)
def py_command(tag, u, Z, P, U):
    """Hold the commands ``u`` ((B, 3N), or (1, 3N) for every vehicle: alpha, beta, omega) in
    ``U`` (padding lanes take the last vehicle's), then the E block (``esc``)."""
    C = len(tag[0])
    N = len(tag[1])
    NA = tag[2]
    B = u.shape[0]
    for c in range(Z.shape[0]):
        for b in range(C):
            r = min(c * C + b, B - 1)
            for f in range(3):
                for i in range(NA):
                    U[c, (f * N) * C + i * C + b] = u[r, f * NA + i]
    esc_serial(tag, Z, P, U)


@nb.njit(nogil=True, **_OPT)
def py_cycle(tag, u, Z, P, U, S, Y, BIAS, XW, RING, KEY, REFT, ref_idx, k0, k1, n_steps, opt, dt, pose_dt,
             LZ, LU, LY, LR, LW, X0, status, t_exit, limits, TAB, EV, y):
    """One update of a Python controller on one thread: hold ``u`` (``py_command``), run steps
    ``k0 .. k1`` (``run_serial``, sensed at ``k0`` already), then sense at the next control step
    into ``y`` (``py_sense``) when it is within the run.  Returns the number still running."""
    py_command(tag, u, Z, P, U)
    alive = run_serial(tag, Z, P, U, S, Y, BIAS, XW, RING, KEY, REFT, ref_idx, k0, k1, n_steps, True, False, opt,
                       dt, pose_dt, LZ, LU, LY, LR, LW, X0, status, t_exit, limits, TAB, EV)
    if alive > 0 and k0 + opt[0] <= n_steps:
        py_sense(tag, k0 + opt[0], Z, P, Y, BIAS, RING, KEY, opt, pose_dt, y)
    return alive
