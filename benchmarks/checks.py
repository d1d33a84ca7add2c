"""Cost of the argument checks of the public plant, control and model functions (``tiltcopter.validation.checked``).

Run: ``python benchmarks/checks.py``.  For each function, one call in a loop three ways, best
of several repeats, microseconds per call:

* ``bare``: the undecorated function (``f.unchecked``);
* ``inside``: called from a module of the package (the reference engine's loops, the
  controller, the plant's own helpers), which skips the checks: only the caller test remains;
* ``outside``: called from user code, arguments checked.

The ratios are ``inside / bare`` and ``outside / bare`` measured in this one run, each time the
best of 15 interleaved rounds.
"""

from __future__ import annotations

import inspect
import timeit

import numpy as np

import tiltcopter as tc
from tiltcopter import control as C, model as M, plant as P


def cases():
    v = tc.Vehicle.from_preset("double-tilt")
    half, z, w = np.full(4, np.pi / 2), np.zeros(4), np.full(4, 400.0)
    x = np.r_[0, 0, 1, 0, 0, 0, 1, np.zeros(6)]
    sp, mp = P.servo_params(v, "alpha"), P.motor_params(v)
    ctrl = C.Controller(v)
    ref = C.Reference()
    cs = ctrl.initial_state(x, ref)
    J = v.arrays.J
    Ji = np.linalg.inv(J)
    F = np.array([0.0, 0.0, 10.0])
    return [
        ("propeller_load", P.propeller_load, (w, 1e-7)),
        ("servo_derivative", P.servo_derivative, (half, z, half, sp)),
        ("motor_derivative", P.motor_derivative, (w, z, np.full(4, 5.0), z, mp)),
        ("state_derivative", M.state_derivative, (x, F, np.zeros(3), 1.0, J, Ji, 9.81)),
        ("rotor_forces", M.rotor_forces, (v, half, half, w)),
        ("rotor_moments", M.rotor_moments, (v, half, half, w)),
        ("allocate", C.make_allocator(v).allocate, (F, np.zeros(3), half, half)),
        ("Controller.step", ctrl.step, (cs, x, ref)),
    ]


def best_of(variants: dict, args, number: int, rounds: int = 15) -> dict:
    """Microseconds per call of each variant, the best of ``rounds`` rounds run interleaved (so a
    busy machine slows all of them alike)."""
    best = {k: float("inf") for k in variants}
    for _ in range(rounds):
        for k, (f, ns_name) in variants.items():
            t = timeit.timeit("f(*args)", globals={"__name__": ns_name, "f": f, "args": args}, number=number)
            best[k] = min(best[k], t / number * 1e6)
    return best


def main() -> None:
    print(f"{'function':20s} {'bare us':>9s} {'inside us':>10s} {'outside us':>11s} {'inside/bare':>12s} "
          f"{'outside/bare':>13s}")
    for name, f, args in cases():
        bare = f.unchecked.__get__(f.__self__) if inspect.ismethod(f) else f.unchecked
        number = 20 if name in ("Controller.step", "allocate") else 2000
        t = best_of({"bare": (bare, "__main__"), "inside": (f, "tiltcopter._bench"), "outside": (f, "__main__")},
                    args, number)
        print(f"{name:20s} {t['bare']:9.2f} {t['inside']:10.2f} {t['outside']:11.2f} {t['inside'] / t['bare']:12.3f} "
              f"{t['outside'] / t['bare']:13.3f}")


if __name__ == "__main__":
    main()
