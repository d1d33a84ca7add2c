"""What the moving mass distribution (``moving_mass``, with the controller's feed-forward of the
moving parts) costs a whole flight: the double-tilt preset hovering, one vehicle (10 s) and a
batch of 2,000 on one thread (1 s), the rigid default and the option alternated, CPU time, best
of 5 (one vehicle) and of 3 (batch).  The ratios are measured in this one run.
Run: ``python benchmarks/moving_mass_speed.py``.
"""

import json
import time

import tiltcopter as tc


def main():
    v = tc.Vehicle.from_preset("double-tilt")
    ref = [0.5, -0.2, 1.0, 0, 0, 0, 1]
    for mm in (False, True):
        tc.simulate(v, 0.01, reference=ref, moving_mass=mm)
        tc.simulate([v] * 16, 0.01, reference=ref, moving_mass=mm, parallel=False)
    best = {}
    for key, n, runs in (("single", 1, 5), ("batch", 2000, 3)):
        for _ in range(runs):
            for mm in (False, True):
                t = time.process_time()
                tc.simulate(v if n == 1 else [v] * n, 10.0 if n == 1 else 1.0, reference=ref, log_rate=10,
                            moving_mass=mm, parallel=False)
                best[key, mm] = min(best.get((key, mm), 1e9), time.process_time() - t)
    s0, s1 = 1e4 / best["single", False] / 1e6, 1e4 / best["single", True] / 1e6
    b0, b1 = 2e6 / best["batch", False] / 1e6, 2e6 / best["batch", True] / 1e6
    print(f"one vehicle: rigid {s0:.3f} M steps/s, moving mass {s1:.3f} M steps/s ({s0 / s1:.2f}x slower)")
    print(f"batch of 2000, one thread: rigid {b0:.3f} M vehicle-steps/s, moving mass {b1:.3f} ({b0 / b1:.2f}x slower)")
    print(json.dumps({"single_rigid": s0, "single_moving_mass": s1, "batch_rigid": b0, "batch_moving_mass": b1}))


if __name__ == "__main__":
    main()
