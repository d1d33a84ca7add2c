"""What each effect of a tilting rotor's moving parts does to the paper's manoeuvre.

Flies the paper's manoeuvre (roll set-point, hold, 1 m along a line, settle) with the default
double-tilt preset, sensors and noise on, the same seeds in every variant, and prints the
largest position and attitude errors at 55 deg and the worst case of the roll sweep
(-90..90 deg in 5 deg steps) per variant, with the change each effect makes:

* engine (whole sweep, both compiled set-ups): the paper's model (the spinning part's reaction
  ``spin I_s dw/dt`` only); the gyroscopic torque (body rate and tilt rate), with the spinning
  inertia ``I_s = I_p + I_m`` and, as the engine had it, ``I_p`` alone; the servos' reaction;
  both; the moving mass distribution (``moving_mass``: the parts of the vehicle file move the
  centre of mass and the inertia, the full coupled equations, ``tiltcopter.model.mass``), with
  and without the controller's feed-forward of the moving parts (``parts_feedforward``; the
  paper's set-up has none);
* NumPy reference loop (the engine's twin; 55 deg and the sweep's worst roll, our set-up):
  the gyroscopic torque without its tilt-rate part (as the loops had it), and the
  configuration-dependent mass distribution: the plant's body accelerations from the
  independent multibody model ``tests/multibody.py`` with the preset's moving parts (servo,
  motor and propeller per arm, below), against the model with every other effect on and
  against the reference loop's own moving mass distribution (the vehicle file's parts).

Run: ``python benchmarks/moving_parts.py [--quick]`` (``--quick``: the engine part only).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))      # the independent multibody model

import tiltcopter.engine.batch as batch  # noqa: E402
import tiltcopter.engine.reference as reference  # noqa: E402
from tiltcopter import Vehicle  # noqa: E402
from tiltcopter.engine import kernels as k  # noqa: E402
from tiltcopter.metrics import phase_metrics  # noqa: E402
from tiltcopter.scenario import PaperManoeuvre  # noqa: E402
from tiltcopter.sweep import EXTENDED_ROLLS_DEG, paper_setup, roll_sweep, tuned_setup  # noqa: E402

V = Vehicle.from_preset("double-tilt")


# ---- variants --------------------------------------------------------------------------
class propeller_only_body_terms:
    """The engine as it was: the body's reaction and gyroscopic terms with ``I_p`` alone (the
    motor's dynamics keep ``I_p + I_m``), set in the packed parameters."""

    def __enter__(self):
        self.orig = batch.vehicle_row

        def row(vehicle, config, **kw):
            r = self.orig(vehicle, config, **kw)
            r[k.NV:].reshape(k.NR, vehicle.n_arms)[k.R_IP] = [a.rotor.inertia for a in vehicle.arms]
            return r
        batch._ROWS.clear()
        batch.vehicle_row = row

    def __exit__(self, *exc):
        batch.vehicle_row = self.orig
        batch._ROWS.clear()


def sweep_worst(records, roll=55.0):
    """Errors at ``roll`` and the worst case over the set-points inside +-90 deg (at +-90 the
    vehicle leaves the bounds in every variant: the rotors cannot tilt past the vertical body),
    and the set-points that were not stable."""
    at = next(r for r in records if r["roll_deg"] == roll)
    inside = [r for r in records if abs(r["roll_deg"]) < 90.0]
    worst_p = max(inside, key=lambda r: r["max_position_error_m"])
    worst_q = max(inside, key=lambda r: r["max_attitude_error_rad"])
    return dict(p55=at["max_position_error_m"], q55=at["max_attitude_error_rad"],
                p_worst=worst_p["max_position_error_m"], p_roll=worst_p["roll_deg"],
                q_worst=worst_q["max_attitude_error_rad"], q_roll=worst_q["roll_deg"],
                unstable=[f"{r['roll_deg']:+.0f}" for r in records if not r["stable"]])


def engine_table(rolls):
    off = dict(gyroscopic=False, servo_reaction=False)
    variants = [("paper's model (reaction I_s dw/dt only)", off),
                ("+ gyroscopic, I_s = I_p + I_m", {**off, "gyroscopic": True}),
                ("+ gyroscopic, body terms with I_p alone", {**off, "gyroscopic": True, "old": True}),
                ("+ servo reaction", {**off, "servo_reaction": True}),
                ("+ gyroscopic + servo reaction (the default)", dict(gyroscopic=True, servo_reaction=True)),
                ("+ gyroscopic + moving mass, no feed-forward", dict(gyroscopic=True, moving_mass=True, noff=True)),
                ("+ gyroscopic + moving mass, parts feed-forward", dict(gyroscopic=True, moving_mass=True))]
    out = {}
    for setup in (paper_setup(), tuned_setup("exact")):
        for name, kw in variants:
            kw = dict(kw)
            old = kw.pop("old", False)
            s = dataclasses.replace(setup, parts_feedforward=False) if kw.pop("noff", False) else setup
            if old:
                with propeller_only_body_terms():
                    recs = roll_sweep(V, rolls_deg=rolls, setups=[s], **kw)
            else:
                recs = roll_sweep(V, rolls_deg=rolls, setups=[s], **kw)
            out[(setup.name, name)] = sweep_worst(recs)
    return out


def reference_flight(vehicle, roll_deg, seed, *, gyroscopic, servo_reaction, tilt_rate=True, plant=None,
                     moving_mass=False):
    """The NumPy reference loop as ``roll_sweep`` flies one set-point with our set-up; returns
    ``(max position error m, max attitude error rad)``.  ``tilt_rate=False`` drops the
    gyroscopic tilt-rate part; ``plant=(body, trees)`` takes the body accelerations from the
    multibody model (needs ``servo_reaction`` for the joints' accelerations)."""
    from tiltcopter.engine.simulate import reference_rows

    cfg = tuned_setup("exact").config(vehicle)
    dt = 1e-3
    man = PaperManoeuvre(math.radians(roll_deg))
    ref = man.sample(dt)
    x0 = np.r_[ref.p_W[0], ref.q_WB[0], np.zeros(6)]
    s = vehicle.sensors
    log_every = 10
    opts = reference.LoopOptions(dt, int(round(1 / (cfg.rate * dt))), int(round(1 / (s.imu.rate_hz * dt))),
                                 int(round(1 / (s.pose.rate_hz * dt))), int(np.ceil(s.pose.latency / dt - 1e-9)),
                                 log_every, True, True, gyroscopic, (-np.inf, 10.0, 100.0, 50.0), servo_reaction,
                                 moving_mass)
    n = int(round(man.duration / dt))
    rt, rows = reference_rows(ref, None, 1, x0[None])
    idx = np.searchsorted(rt, np.arange(n + 1) * dt + 1e-9 * dt, side="right") - 1
    saved = reference.rotor_wrench, reference.servo_acceleration, reference.state_derivative
    stash = {}
    try:
        if not tilt_rate:
            def rotor_wrench(*a, alpha_dot=None, beta_dot=None, **kw):
                return saved[0](*a, **kw)
            reference.rotor_wrench = rotor_wrench
        if plant is not None:
            from multibody import body_acceleration
            body, trees = plant

            def rotor_wrench(veh, ta, tb, w, dw, **kw):
                F, M = saved[0](veh, ta, tb, w, dw, **kw)
                stash.update(ta=ta, tb=tb, w=w, dw=dw, ad=kw["alpha_dot"], bd=kw["beta_dot"], F=F, acc=[])
                return F, M

            def servo_acceleration(*a):
                acc = saved[1](*a)
                stash["acc"].append(acc)
                return acc

            def state_derivative(x, F, M, *a):
                dx = saved[2](x, F, M, *a)
                from tiltcopter.model.rotations import quat_to_rot
                a_O, dw_B = body_acceleration(body, trees, quat_to_rot(x[3:7]), x[10:13], vehicle.gravity,
                                              stash["ta"], stash["tb"], stash["ad"], stash["bd"], stash["acc"][0],
                                              stash["acc"][1], stash["w"], stash["dw"], F_body=F - stash["F"])
                dx[7:10] = a_O - np.cross(x[10:13], x[7:10])
                dx[10:13] = dw_B
                return dx
            reference.rotor_wrench = rotor_wrench
            reference.servo_acceleration = servo_acceleration
            reference.state_derivative = state_derivative
        out = reference.reference_loop(vehicle, cfg, opts, n, x0, rows[0, idx], True, seed)
    finally:
        reference.rotor_wrench, reference.servo_acceleration, reference.state_derivative = saved
    assert out["status"] == reference.FINISHED, out["status"]
    st = out["state"]
    r = ref.every(log_every, st.shape[0])
    mm = phase_metrics(r.t, st[:, 0:3], st[:, 3:7], r)
    return mm["all"]["max_position"], mm["all"]["max_attitude"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="the engine part only")
    args = ap.parse_args(argv)
    rolls = list(EXTENDED_ROLLS_DEG)
    t0 = time.perf_counter()
    eng = engine_table(rolls)
    print(f"# engine, roll sweep {rolls[0]:g}..{rolls[-1]:g} deg (worst case inside +-90), seeds 0.. per set-point "
          f"({time.perf_counter() - t0:.0f} s)")
    print(f"{'set-up':12s} {'variant':46s} {'pos 55 mm':>9s} {'att 55 mrad':>11s} {'worst pos mm (roll)':>20s} "
          f"{'worst att mrad (roll)':>22s}  not stable")
    for (setup, name), r in eng.items():
        print(f"{setup:12s} {name:46s} {1e3 * r['p55']:9.3f} {1e3 * r['q55']:11.3f} "
              f"{1e3 * r['p_worst']:12.3f} ({r['p_roll']:+4.0f}) {1e3 * r['q_worst']:14.3f} ({r['q_roll']:+4.0f}) "
              f" {' '.join(r['unstable']) or '-'}")
    if args.quick:
        return
    worst = eng[("tuned-exact", "+ gyroscopic + servo reaction (the default)")]["q_roll"]
    worst_mm = eng[("tuned-exact", "+ gyroscopic + moving mass, parts feed-forward")]["p_roll"]
    from multibody import preset_parts

    body, trees, model = preset_parts(V)
    print(f"\n# NumPy reference loop, tuned-exact, at 55 deg and at the sweep's worst rolls {worst:+.0f} deg (the default) "
          f"and {worst_mm:+.0f} deg (the moving mass's position), the sweep's seeds")
    print(f"{'roll':>5s} {'variant':58s} {'pos mm':>8s} {'att mrad':>9s}")
    for roll in dict.fromkeys([55.0, worst, worst_mm]):
        rows = [("gyroscopic (full)", dict(vehicle=V, gyroscopic=True, servo_reaction=False)),
                ("gyroscopic without its tilt-rate part (as before)",
                 dict(vehicle=V, gyroscopic=True, servo_reaction=False, tilt_rate=False)),
                ("parts' servo inertias: model, every effect on, constant J", dict(vehicle=model, gyroscopic=True,
                                                                                  servo_reaction=True)),
                ("parts' servo inertias: multibody plant (J, CoM moving)",
                 dict(vehicle=model, gyroscopic=True, servo_reaction=True, plant=(body, trees))),
                ("moving mass distribution (model.mass), every effect", dict(vehicle=V, gyroscopic=True,
                                                                             servo_reaction=True, moving_mass=True))]
        for name, kw in rows:
            t1 = time.perf_counter()
            p, q = reference_flight(roll_deg=roll, seed=rolls.index(roll), **kw)
            print(f"{roll:5.0f} {name:58s} {1e3 * p:8.3f} {1e3 * q:9.3f}   ({time.perf_counter() - t1:.0f} s)",
                  flush=True)


if __name__ == "__main__":
    main()
