"""whole loop: rigid vs moving mass (+ parts ff), single (10 s flight) and batch of 2000 (1 s), interleaved, process time best of 3/5"""
import time, sys
import numpy as np, tiltcopter as tc
v = tc.Vehicle.from_preset("double-tilt")
ref = [0.5, -0.2, 1.0, 0, 0, 0, 1]
for mm in (False, True):
    tc.simulate(v, 0.01, reference=ref, moving_mass=mm)
    tc.simulate([v] * 16, 0.01, reference=ref, moving_mass=mm, parallel=False)
best = {}
for rep in range(5):
    for mm in (False, True):
        t = time.process_time(); tc.simulate(v, 10.0, reference=ref, log_rate=10, moving_mass=mm)
        best[("single", mm)] = min(best.get(("single", mm), 1e9), time.process_time() - t)
for rep in range(3):
    for mm in (False, True):
        t = time.process_time(); tc.simulate([v] * 2000, 1.0, reference=ref, log_rate=10, moving_mass=mm, parallel=False)
        best[("batch", mm)] = min(best.get(("batch", mm), 1e9), time.process_time() - t)
s0, s1 = 10000 / best[("single", False)] / 1e6, 10000 / best[("single", True)] / 1e6
b0, b1 = 2000 * 1000 / best[("batch", False)] / 1e6, 2000 * 1000 / best[("batch", True)] / 1e6
print(f"single: rigid {s0:.3f} M steps/s, moving mass {s1:.3f} M steps/s, ratio {s0/s1:.2f}")
print(f"batch 2000 (one thread): rigid {b0:.3f} M vehicle-steps/s, moving mass {b1:.3f}, ratio {b0/b1:.2f}")
