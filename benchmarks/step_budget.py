"""Where a closed-loop step goes: each leaf kernel of the loop timed alone, called by address as
``run_chunk`` calls it, on the arrays a real flight left (the batch of ``benchmarks/engine.py``:
double-tilt preset, tuned gains, exact allocation, sensors on, 0.3 s after a step in the
set-point), for a chunk of 8 and for one vehicle; then the whole loop (``run_serial`` on one
thread, 64 vehicles or one, the same flight) so that the rest (the loop's own work, the log and
the calls) shows as the difference.  CPU ns per vehicle-step, best of 7 rounds that alternate the
parts.  The budget line is what ``benchmarks/engine.py``'s batch target (8 M vehicle-steps/s on
two cores) leaves a vehicle-step: 250 ns of one core.  The last line is one JSON object.
Run: ``python benchmarks/step_budget.py``.

The controller (every ``ControllerConfig.rate``: its cost per update over the steps between
updates) is timed from the same state every call (its PID integrators and allocation
state copied back first): timed on a frozen plant, the integrators would wind up and the
allocation would take its saturated path every call.
"""

import inspect
import json
import time

import numba as nb
import numpy as np

import tiltcopter as tc
from tiltcopter.control.config import AllocationConfig, ControllerConfig
from tiltcopter.engine.batch import aligned, aligned_zeros as zeros
from tiltcopter.engine import kernels as k
from tiltcopter.engine.kernels import loop as kl

REF = [0.5, -0.2, 1.0, 0, 0, 0, 1]
T = 0.3


def flown(C: int) -> dict:
    """``run_serial``'s arguments after a flight of ``T`` s (one chunk of ``C``, or 64 vehicles), by name."""
    seen = {}
    orig = k.run_serial

    def spy(*a):
        seen["a"] = a
        return orig(*a)
    v = tc.Vehicle.from_preset("double-tilt")
    cfg = ControllerConfig.for_vehicle(v, allocation=AllocationConfig(method="exact"))
    vs = [v.replace(body__mass=m) for m in np.linspace(0.9, 1.1, C)] if C > 1 else v
    k.run_serial = spy
    try:
        tc.simulate(vs, T, reference=REF, gains=cfg, parallel=False)
    finally:
        k.run_serial = orig
    return dict(zip(inspect.signature(orig.py_func).parameters, seen["a"]))


@nb.njit
def _sense(m, opt, tag, Z, P, Y, BIAS, RING, KEY, D, pose_every, imu_every, pose_dt, k0):
    for j in range(m):
        kl._via_sense(opt[k.L_SENSE], tag, k0 + j, Z, P, Y, BIAS, RING, KEY, D, pose_every, imu_every, pose_dt)


@nb.njit
def _estimate(m, opt, tag, P, Y, D, pose_every, dt, BIAS, k0):
    for j in range(m):
        kl._via_estimate(opt[k.L_ESTIMATE], tag, k0 + j, P, Y, D, pose_every, dt, BIAS)


@nb.njit
def _control(m, opt, tag, Z, P, REFT, S, S0, Y, U, dt, status, CW, CW0, W6, DA, FAST, SAT, TQ, k0):
    for j in range(m):
        S[:] = S0
        CW[:] = CW0
        kl._via_control_update(opt[k.L_CONTROL_UPDATE], tag, k0, Z, P, REFT, 0, S, Y, U, dt, True, 0, status, CW, W6,
                               DA, FAST, SAT, TQ, 0, opt[k.L_ALLOCATE_CHUNK])


@nb.njit
def _copies(m, S, S0, CW, CW0):
    for j in range(m):
        S[:] = S0
        CW[:] = CW0


@nb.njit
def _plant(m, opt, tag, Z, P, U, ZS, ZB, K1, K2, K3, K4, WR, FR, FW, mode, TAB):
    # a step of 1e-9 s: the state stays a flying one (a 1 ms step from a frozen command drifts)
    for j in range(m):
        kl._via_derivative(opt[k.L_DERIVATIVE], tag, Z, P, U, K1, WR, FR, FW, mode, TAB)
        kl._via_rk4_step(opt[k.L_RK4_STEP], tag, Z, P, U, 1e-9, ZS, ZB, K1, K2, K3, K4, WR, FR, FW, mode, TAB)


@nb.njit
def _after(m, opt, tag, Z, P, K1, Y, BIAS, KEY, imu_every, k0):
    for j in range(m):
        kl._via_sense_after(opt[k.L_SENSE_AFTER], tag, k0 + j, Z, P, K1, Y, BIAS, KEY, imu_every)


@nb.njit
def _exit(m, opt, tag, Z, X0, status, t_exit, limits):
    alive = 0
    for j in range(m):
        alive += kl._via_check_exit(opt[k.L_CHECK_EXIT], tag, Z, X0, status, t_exit, 0.1, limits)
    return alive


def leaves(C: int, m: int = 4000, rounds: int = 7) -> dict:
    """CPU ns per vehicle-step of each leaf for a chunk of ``C``."""
    A = flown(C)
    tag, opt = A["tag"], A["opt"]
    N = len(tag[1])
    # every array from a cache line's start, as the loop's (``batch.aligned``, ``loop._zeros64``)
    Z, P, U, Y, S, BIAS, RING, KEY = (aligned(A[f][0].copy()) for f in ("Z", "P", "U", "Y", "S", "BIAS", "RING",
                                                                           "KEY"))
    REFT, X0, limits = aligned(A["REFT"][0]), A["X0"][0], A["limits"]
    status, t_exit = A["status"][0].copy(), A["t_exit"][0].copy()
    D, pose_every, imu_every, pose_dt = int(opt[3]), int(opt[2]), int(opt[1]), A["pose_dt"]
    n = Z.size
    ZS, ZB, K1, K2, K3, K4 = (zeros(n) for _ in range(6))
    WR, FR, FW = zeros(k.NWR * C), zeros(k.fr_fields(N, C)), zeros(k.fw_fields(N, C))
    CW = zeros(k.cw_fields(N, C))
    W6, DA, FAST, SAT, TQ = zeros(6 * C), zeros(6 * C), zeros(C), zeros(N * C), zeros(6 * C)
    mode = k.chunk_mode(tag, P, True, True, 1e-3)
    k0 = int(round(T * 1000))
    # one controller update first, so that CW holds what a flight's update starts from
    kl_ctl = (opt, tag, Z, P, REFT, S, S.copy(), Y, U, 1e-3, status, CW, CW.copy(), W6, DA, FAST, SAT, TQ, k0)
    _control(1, *kl_ctl)
    S0, CW0 = S.copy(), CW.copy()
    kl_ctl = (opt, tag, Z, P, REFT, S, S0, Y, U, 1e-3, status, CW, CW0, W6, DA, FAST, SAT, TQ, k0)
    runs = {
        "sense": lambda mm: _sense(mm, opt, tag, Z, P, Y, BIAS, RING, KEY, D, pose_every, imu_every, pose_dt, k0),
        "estimate": lambda mm: _estimate(mm, opt, tag, P, Y, D, pose_every, 1e-3, BIAS, k0),
        "control": lambda mm: _control(mm, *kl_ctl),
        "control copies": lambda mm: _copies(mm, S, S0, CW, CW0),
        "plant": lambda mm: _plant(mm, opt, tag, Z, P, U, ZS, ZB, K1, K2, K3, K4, WR, FR, FW, mode, A["TAB"]),
        "sense_after": lambda mm: _after(mm, opt, tag, Z, P, K1, Y, BIAS, KEY, imu_every, k0),
        "check_exit": lambda mm: _exit(mm, opt, tag, Z, X0, status, t_exit, limits),
    }
    best = {name: np.inf for name in runs}
    for f in runs.values():
        f(2)
    for _ in range(rounds):
        for name, f in runs.items():
            t = time.process_time()
            f(m)
            best[name] = min(best[name], time.process_time() - t)
    ns = {name: b / m / C * 1e9 for name, b in best.items()}
    # the controller runs every ctl_every steps (the tuned gains: 250 Hz, every 4th)
    ns["control"] = (ns["control"] - ns.pop("control copies")) / int(opt[0])
    return ns


def whole(C: int, rounds: int = 5) -> float:
    """CPU ns per vehicle-step of a flight on one thread, set-up included: 64 vehicles (8 chunks of
    8) for 2 s, or one for 20 s."""
    B = 64 if C > 1 else 1
    v = tc.Vehicle.from_preset("double-tilt")
    cfg = ControllerConfig.for_vehicle(v, allocation=AllocationConfig(method="exact"))
    vs = [v.replace(body__mass=m) for m in np.linspace(0.9, 1.1, B)] if B > 1 else v
    tc.simulate(vs, 0.01, reference=REF, gains=cfg, parallel=False)
    Tw = 2.0 if B > 1 else 20.0      # the set-up (about 0.3 ms) a few ns of a step
    best = np.inf
    for _ in range(rounds):
        t = time.process_time()
        tc.simulate(vs, Tw, reference=REF, gains=cfg, parallel=False, log_rate=10)
        best = min(best, time.process_time() - t)
    return best / (B * Tw * 1000) * 1e9


def main():
    out = {}
    for C in (8, 1):
        ns = leaves(C)
        loop = whole(C)
        ns["rest (loop, log, calls, set-up)"] = loop - sum(ns.values())
        label = "chunk of 8" if C > 1 else "one vehicle"
        print(f"{label}: whole loop {loop:.0f} ns per vehicle-step (one thread)")
        for name, v in ns.items():
            print(f"  {name:32s} {v:6.0f} ns  {v / loop * 100:5.1f} %")
        out[f"C{C}"] = dict(ns, whole=loop)
    print(f"budget of benchmarks/engine.py's batch target (8 M vehicle-steps/s on 2 cores): 250 ns per vehicle-step; "
          f"the chunk's loop is {out['C8']['whole'] / 250:.2f}x that")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
