"""Speed of the engine: the full closed loop (RK4 at 1 kHz, double-tilt preset with servos, DC
motors and E block, linear drag, IMU and pose sensors with noise, PIDs at 250 Hz, exact allocation).

Prints every figure with the NumPy reference on the same work (a fixed gauge measured in the same
run: the machines' speed swings by up to 2x between minutes, so compare the ratios); the last line
is one JSON object with the keys single_steps_per_s, batch_vehicle_steps_per_s, compile_s,
cold_start_s, first_flight_s, help_s, batch_default_setup_s, python_controller_updates_per_s and
reference_steps_per_s.
Run: ``.venv/bin/python benchmarks/engine.py`` (it measures compile time in a fresh cache).
"""

import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
COLD = ("import time; t = time.perf_counter(); import tiltcopter as tc; "
        "tc.simulate(tc.Vehicle.from_preset('double-tilt'), 10.0, reference=[0.5, 0, 1, 0, 0, 0, 1]); "
        "print(time.perf_counter() - t)")


def fresh(code, env=None):
    t = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    return time.perf_counter() - t, out.stdout.strip()


def wait_for_helpers(limit: float = 600.0) -> None:
    """Wait until no compile helper (``tiltcopter.engine.compiling``) runs: a first flight leaves
    one compiling the other chunk width, which would load the machine during the next timing."""
    t = time.perf_counter()
    while time.perf_counter() - t < limit:
        if subprocess.run(["pgrep", "-f", "tiltcopter.engine.compiling"], capture_output=True).returncode != 0:
            return
        time.sleep(0.5)


def _help_time() -> float:
    t = time.perf_counter()
    subprocess.run([sys.executable, "-m", "tiltcopter", "--help"], capture_output=True, check=True)
    return time.perf_counter() - t


def best_of(n, run):
    """The shortest of ``n`` timed calls of ``run``, s."""
    best = float("inf")
    for _ in range(n):
        t = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - t)
    return best


def main():
    # compile time: a fresh process with an empty cache, then the cold start on the warm cache
    base_env = {k: v for k, v in os.environ.items() if k != "TILTCOPTER_CACHE_DIR"}    # it would win over NUMBA_CACHE_DIR
    with tempfile.TemporaryDirectory() as cache:
        env = dict(base_env, NUMBA_CACHE_DIR=cache)
        t_first, _ = fresh(COLD + "; tc.simulate([tc.Vehicle.from_preset('double-tilt')] * 64, 0.01)", env)
        wait_for_helpers()
        t_cold, _ = fresh(COLD, env)
        t_cold = min(t_cold, fresh(COLD, env)[0])
    compile_s = t_first - t_cold
    print(f"compile (single + batch kernels, empty cache): {compile_s:.2f} s   [target <= 60 s]")
    print(f"cold start, warm cache (fresh process, 10 s of one vehicle): {t_cold:.2f} s   [target <= 2 s]")
    # the user's first command: `python -m tiltcopter` with an empty cache, in a scratch folder
    with tempfile.TemporaryDirectory() as cache, tempfile.TemporaryDirectory() as work:
        env = dict(base_env, NUMBA_CACHE_DIR=cache)
        t = time.perf_counter()
        subprocess.run([sys.executable, "-m", "tiltcopter"], cwd=work, env=env, check=True, capture_output=True)
        first_flight = time.perf_counter() - t
        wait_for_helpers()
    print(f"first flight (python -m tiltcopter, empty cache): {first_flight:.1f} s   [target <= 30 s]")
    help_s = min(_help_time() for _ in range(3))
    print(f"tiltcopter --help: {help_s:.2f} s   [target <= 0.3 s]")

    import tiltcopter as tc
    from tiltcopter.control.config import AllocationConfig, ControllerConfig

    v = tc.Vehicle.from_preset("double-tilt")
    ref = [0.5, -0.2, 1.0, 0, 0, 0, 1]
    tc.simulate(v, 0.01, reference=ref)
    tc.simulate([v] * 16, 0.01, reference=ref)
    wait_for_helpers()      # a first flight's helper compiles the other width's features meanwhile

    # one flight of 20 s, set-up included (best of 7: the machines are shared, and their speed
    # swings by a factor of up to 2 between minutes); a 5 s flight shows what the ~1 ms set-up
    # costs a short one
    T1 = 20.0
    single = T1 * 1000 / best_of(7, lambda: tc.simulate(v, T1, reference=ref, log_rate=10))
    short = 5000 / best_of(5, lambda: tc.simulate(v, 5.0, reference=ref, log_rate=10))
    setup1 = best_of(5, lambda: tc.simulate(v, 0.001, reference=ref, log_rate=10))
    print(f"one vehicle, one core: {single / 1e6:.2f} M steps/s ({single / 1000:.0f}x real time; a {T1:g} s flight)"
          f"   [target >= 1.5 M]")
    print(f"  a 5 s flight: {short / 1e6:.2f} M steps/s; set-up and one step: {setup1 * 1e3:.2f} ms")

    # 10,000 masses, one controller tuned for the nominal vehicle (a robustness sweep; set-up and
    # result included, best of 5 as the machine's speed swings); the
    # vehicles share their arms, aero and sensors objects (model_copy), so set-up groups them
    # without comparing them
    B, TB = 10_000, 1.0
    cfg = ControllerConfig.for_vehicle(v, allocation=AllocationConfig(method="exact"))
    vs = [v.model_copy(update={"body": v.body.model_copy(update={"mass": m})}) for m in np.linspace(0.9, 1.1, B)]
    tc.simulate(vs[:128], 0.01, reference=ref, gains=cfg)
    t = time.perf_counter()
    tc.simulate(vs, 0.001, reference=ref, gains=cfg)
    setup = time.perf_counter() - t
    batch = B * TB * 1000 / best_of(5, lambda: tc.simulate(vs, TB, reference=ref, gains=cfg, log_rate=10))
    print(f"batch of {B} (heterogeneous masses), all cores: {batch / 1e6:.2f} M vehicle-steps/s   [target >= 8 M]"
          f"  (set-up and one step: {setup:.2f} s)")
    vr = [v.replace(body__mass=m) for m in np.linspace(0.9, 1.1, 1000)]
    t = time.perf_counter()
    tc.simulate(vr, 0.001, reference=ref, gains=cfg)
    t_rep = time.perf_counter() - t
    t = time.perf_counter()
    tc.simulate(vr[:200], 0.001, reference=ref)
    t_gain = time.perf_counter() - t
    print(f"  set-up per vehicle: {t_rep:.3f} ms built by Vehicle.replace; "
          f"{t_gain / 200 * 1e3:.2f} ms with default gains (200 vehicles)")
    # the default path: 10,000 vehicles made by Vehicle.replace, flown with default gains
    vd = [v.replace(body__mass=m) for m in np.linspace(0.9, 1.1, B)]
    tc.simulate(vd[:16], 0.001, reference=ref)
    default_setup = best_of(3, lambda: tc.simulate(vd, 0.001, reference=ref))
    flight_default = best_of(2, lambda: tc.simulate(vd, TB, reference=ref, log_rate=10))
    print(f"  default path (Vehicle.replace, default gains), batch of {B}: set-up and one step "
          f"{default_setup:.3f} s, a {TB:g} s flight {flight_default:.2f} s: set-up "
          f"{default_setup / flight_default * 100:.1f} % of it   [target <= 10 %]")

    N = v.n_arms
    w0 = np.sqrt(v.weight / (N * v.arrays.k[0]))
    u_hover = np.r_[np.full(2 * N, np.pi / 2), np.full(N, w0)]
    tc.simulate(v, 0.01, controller=lambda t, y: u_hover)
    py = 5000 / best_of(3, lambda: tc.simulate(v, 5.0, controller=lambda t, y: u_hover, log_rate=10))
    print(f"Python controller at 1 kHz, one vehicle: {py / 1e3:.1f} k control updates/s   [target >= 50 k]")

    # the NumPy reference closed loop on the same work (tiltcopter.engine.reference)
    from tiltcopter.engine.reference import LoopOptions, reference_loop
    cfg = ControllerConfig.for_vehicle(v, allocation=AllocationConfig(method="exact"))
    opts = LoopOptions(1e-3, 4, 1, 10, 10, 100, True, True, True, (-np.inf, 100.0, 100.0, 100.0))  # simulate's defaults
    n_ref = 300
    rows = np.zeros((n_ref + 1, 19))
    rows[:, 0:3], rows[:, 9:13] = ref[:3], ref[3:]
    x = np.r_[0, 0, 0, 0, 0, 0, 1.0, 0, 0, 0, 0, 0, 0]
    reference = n_ref / best_of(2, lambda: reference_loop(v, cfg, opts, n_ref, x, rows, True, 0))
    print(f"NumPy reference, same loop, one vehicle: {reference / 1e3:.2f} k steps/s; "
          f"engine/reference: single {single / reference:.0f}x, batch {batch / reference:.0f}x")
    print(json.dumps({"single_steps_per_s": single, "batch_vehicle_steps_per_s": batch, "compile_s": compile_s,
                      "cold_start_s": t_cold, "first_flight_s": first_flight, "help_s": help_s,
                      "batch_default_setup_s": default_setup, "python_controller_updates_per_s": py,
                      "reference_steps_per_s": reference}))


if __name__ == "__main__":
    main()
