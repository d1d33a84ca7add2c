"""Environment steps per second of ``tiltcopter.rl`` beside the engine's own figure, in one run.

For 1 and 1,000 environments (the double-tilt preset holding a hover, sensors and noise on,
actions at 100 Hz over the 1 kHz plant: 10 plant steps an env step):

* ``engine``: ``simulate`` with the built-in controller, vehicle-steps (plant steps) per second;
* ``stepped``: ``start_flight`` advanced by a Python loop with a fixed command (the Flight's
  own cost, no environment);
* ``env``: ``TiltcopterEnv`` (1) or ``TiltcopterVectorEnv`` (1,000), actuator actions;
* ``env wrench``: the same with wrench actions through the exact allocator (NumPy, per vehicle).

Each env figure is given as env-steps/s, as the plant steps it drives per second, and as that
over the engine's vehicle-steps/s at the same batch size (the share of the engine's speed an
environment keeps).  Best of 3 wall-clock repeats; the last line is one JSON object.
Run: ``python benchmarks/rl.py``.
"""

import json
import time

import numpy as np

import tiltcopter as tc
from tiltcopter.rl import TiltcopterEnv, TiltcopterVectorEnv

V = tc.Vehicle.from_preset("double-tilt")
RATE, DT = 100.0, 1e-3
PER_ENV_STEP = int(round(1.0 / (RATE * DT)))
T_FINAL = 1.0


def best(f, repeats=3) -> float:
    f()             # warm: compiled kernels, allocator caches
    out = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        f()
        out = min(out, time.perf_counter() - t0)
    return out


def engine(B: int) -> float:
    vs = V if B == 1 else [V] * B
    wall = best(lambda: tc.simulate(vs, T_FINAL, reference=[0, 0, 1.0, 0, 0, 0, 1], seeds=list(range(B)),
                                    x0=[0, 0, 1.0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0]))
    return B * T_FINAL / DT / wall


def stepped(B: int) -> float:
    t = tc.trim(V, 0.0, 0.0)
    u = np.r_[t.alpha, t.beta, t.omega]

    def run():
        f = tc.start_flight(V if B == 1 else [V] * B, T_FINAL, control_rate=RATE, seeds=list(range(B)),
                            x0=[0, 0, 1.0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0])
        while not f.done:
            f.command(u)
    return B * (T_FINAL * RATE + 1) / best(run)


def env_steps(B: int, action: str) -> float:
    steps = int(T_FINAL * RATE)
    make = (lambda: TiltcopterEnv(V, action=action, episode_s=T_FINAL)) if B == 1 else \
        (lambda: TiltcopterVectorEnv(B, V, action=action, episode_s=T_FINAL))
    env = make()
    t = tc.trim(V, 0.0, 0.0)
    if action == "actuators":
        a = env._task.action_of(np.r_[t.alpha, t.beta, t.omega])
    else:
        a = np.r_[0, 0, V.weight / env._task.force_scale, 0, 0, 0]
    acts = a if B == 1 else np.tile(a, (B, 1))

    def run():
        env.reset(seed=0)
        for _ in range(steps):
            env.step(acts)
    return B * steps / best(run, repeats=2 if (B > 1 and action == "wrench") else 3)


def main() -> None:
    out = {}
    for B in (1, 1000):
        e = engine(B)
        row = {"engine_vehicle_steps_per_s": e}
        print(f"{B:5d} vehicle(s)  engine (built-in controller): {e:12,.0f} vehicle-steps/s")
        s = stepped(B)
        row["stepped_commands_per_s"] = s
        print(f"{'':20s}stepped flight, fixed command: {s:10,.0f} commands/s = {s * PER_ENV_STEP:12,.0f} "
              f"plant steps/s  ({s * PER_ENV_STEP / e:.2f} x engine)")
        for action in ("actuators", "wrench"):
            r = env_steps(B, action)
            row[f"env_{action}_steps_per_s"] = r
            print(f"{'':20s}env, {action:9s} actions:     {r:10,.0f} env-steps/s = {r * PER_ENV_STEP:12,.0f} "
                  f"plant steps/s  ({r * PER_ENV_STEP / e:.2f} x engine)")
        out[str(B)] = row
    print(json.dumps(out))


if __name__ == "__main__":
    main()
