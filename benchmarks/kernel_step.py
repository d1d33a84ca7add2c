"""The compiled plant step alone: ``derivative`` then ``rk4_step`` of the engine's kernels, for
one vehicle and for a chunk of 8, looped in a compiled driver on the arrays of a real flight
(the double-tilt preset hovering, servo and motor models as flown, gyroscopic and reaction
terms as simulate's defaults), and the same with the moving mass distribution (``moving_mass``,
its plug-in).  CPU time per step, best of 7: steadier than whole flights on a shared machine, and
what kernel changes move.  The last line is one JSON object.
Run: ``python benchmarks/kernel_step.py``.

(A driver timing ``derivative`` alone measures nothing: its inputs do not change between
iterations and its arrays are ``noalias``, so LLVM hoists the whole body out of the loop.)
"""

import json
import time

import numba as nb
import numpy as np

import tiltcopter as tc
from tiltcopter.engine import kernels as k
from tiltcopter.engine.batch import aligned
from tiltcopter.engine.kernels import loop as kl


def arrays(C: int) -> dict:
    """The arguments ``run_serial`` gets in a short flight of ``C`` vehicles (chunk 0)."""
    import inspect

    seen = {}
    orig = k.run_serial

    def spy(*a):
        seen["a"] = a
        return orig(*a)
    k.run_serial = spy
    try:
        v = tc.Vehicle.from_preset("double-tilt")
        tc.simulate([v] * C if C > 1 else v, 0.2, reference=[0.5, -0.2, 1.0, 0, 0, 0, 1], sensors=False,
                    parallel=False)
    finally:
        k.run_serial = orig
    return dict(zip(inspect.signature(orig.py_func).parameters, seen["a"]))


@nb.njit
def drive(m, tag, Z, P, U, K1, WR, FR, FW, mode, TAB):
    n = Z.size
    # from a cache line's start, as the loop's scratch (unaligned, every field's vector spans two lines)
    ZS, ZB, K2, K3, K4 = kl._zeros64(n), kl._zeros64(n), kl._zeros64(n), kl._zeros64(n), kl._zeros64(n)
    for _ in range(m):
        k.derivative(tag, Z, P, U, K1, WR, FR, FW, mode, TAB)
        k.rk4_step(tag, Z, P, U, 1e-6, ZS, ZB, K1, K2, K3, K4, WR, FR, FW, mode, TAB)


def step_ns(C: int, m: int = 20000) -> tuple[float, float]:
    """CPU ns per step, ``(as flown, with the moving mass distribution)``, best of 7 rounds that
    alternate the two."""
    from tiltcopter.engine import plugins

    A = arrays(C)
    tag, Z, P, U, TAB = A["tag"], aligned(A["Z"][0].copy()), aligned(A["P"][0]), aligned(A["U"][0]), A["TAB"]
    N = len(tag[1])
    FR, WR, FW = (aligned(np.zeros(n)) for n in (k.fr_fields(N, C), k.NWR * C, k.fw_fields(N, C)))
    opt = A["opt"]
    mode = k.chunk_mode(tag, P, opt[7] != 0, opt[9] != 0, 1e-3)
    TABm = TAB.copy()
    TABm[:k.TAB_PLUGS] = plugins.table_head(C, N, mass=True)
    runs = [(aligned(Z.copy()), mode, TAB), (aligned(Z.copy()), (mode | k.MODE_MASS) & ~k.MODE_REACT, TABm)]
    K1 = aligned(np.zeros(Z.size))
    best = [np.inf, np.inf]
    for z, md, tab in runs:
        drive(1, tag, z, P, U, K1, WR, FR, FW, md, tab)
    for _ in range(7):
        for j, (z, md, tab) in enumerate(runs):
            t = time.process_time()
            drive(m, tag, z, P, U, K1, WR, FR, FW, md, tab)
            best[j] = min(best[j], time.process_time() - t)
    return best[0] / m * 1e9, best[1] / m * 1e9


def main():
    (one, one_m), (chunk, chunk_m) = step_ns(1), step_ns(8)
    print(f"plant step (derivative + RK4), one vehicle: {one:.0f} ns")
    print(f"plant step, chunk of 8: {chunk:.0f} ns, {chunk / 8:.0f} ns per vehicle ({8 * one / chunk:.2f}x one vehicle's rate)")
    print(f"with the moving mass distribution: one vehicle {one_m:.0f} ns ({one_m / one:.2f}x), chunk of 8 "
          f"{chunk_m:.0f} ns ({chunk_m / chunk:.2f}x)")
    print(json.dumps({"one_vehicle_step_ns": one, "chunk8_step_ns": chunk, "chunk_speedup": 8 * one / chunk,
                      "moving_mass_one_vehicle_step_ns": one_m, "moving_mass_chunk8_step_ns": chunk_m}))


if __name__ == "__main__":
    main()
