"""One rotor failing at any time of the paper's manoeuvre, as one batched run of the compiled engine.

Every vehicle of the batch flies the paper's manoeuvre (roll to 0 or 55 deg, hold, 1 m along the
line at 45 deg, hold; 9 s) on the double-tilt preset with the tuned controller (exact allocation,
sensors with noise); in each, one rotor's ESC switches off (coasting) at one time, and the allocator
is told after a latency (``--told``, s) or never (``none``, the default: the controller's feedback,
with ``--observer TAU_F TAU_M TAU_A`` the disturbance observer, whose actuators' shortfall part makes up the lost
rotor, absorbs it).  Prints per roll, failed rotor and failure
time the largest attitude error after the failure (mrad), the largest position error (mm) and the
exit status (the ground at z = 0: a crash is HIT_GROUND), then the worst per roll and the fault-free flights beside them; the last line is one
JSON object.
Run: ``python benchmarks/faults.py [--told none|0.05] [--observer 0.2 0.2 [0.2]] [--times 0.5 1.5 ...]
[--rolls 0 55] [--kind coast|brake]``.
"""

import argparse
import json
import time

import numpy as np

from tiltcopter import Vehicle
from tiltcopter.control.config import AllocationConfig, ControllerConfig, DisturbanceConfig
from tiltcopter.engine import simulate
from tiltcopter.metrics import attitude_error_angle
from tiltcopter.plant.faults import Fault
from tiltcopter.scenario import PaperManoeuvre

DT = 1e-3


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rolls", type=float, nargs="+", default=[0.0, 55.0], help="roll set-points, deg")
    ap.add_argument("--times", type=float, nargs="+", default=[0.5, 1.5, 2.5, 3.5, 4.5, 5.5, 6.5, 7.5],
                    help="failure times, s (the manoeuvre: roll 0-2 s, hold 2-3 s, line 3-7 s, hold 7-9 s)")
    ap.add_argument("--told", default="none", help="delay before the allocator is told, s, or 'none' (default)")
    ap.add_argument("--kind", default="coast", choices=["coast", "brake"])
    ap.add_argument("--observer", type=float, nargs="+", default=None, metavar="TAU",
                    help="the disturbance observer's force, torque and (optional) actuators' shortfall time "
                         "constants, s (default: off; the shortfall makes up an untold rotor)")
    ap.add_argument("--attitude-bandwidth", type=float, default=10.0, help="the controller's, rad/s (default 10)")
    args = ap.parse_args(argv)
    told = None if args.told == "none" else float(args.told)
    v = Vehicle.from_preset("double-tilt")
    refs, faults, rows = [], [], []
    for roll in args.rolls:
        ref = PaperManoeuvre(np.radians(roll)).sample(DT)
        refs.append(ref)
        faults.append([])
        rows.append((roll, None, None))
        for i in range(v.n_arms):
            for t in args.times:
                refs.append(ref)
                faults.append([Fault(i, t, args.kind, told_after=told)])
                rows.append((roll, i, t))
    t_final = round(refs[0].t[-1], 6)
    t0 = time.perf_counter()
    x0 = np.r_[refs[0].p_W[0], 0.0, 0.0, 0.0, 1.0, np.zeros(6)]     # at rest, level, at the start (1 m up)
    if args.observer is not None and len(args.observer) not in (2, 3):
        ap.error("--observer takes 2 or 3 time constants (force, torque[, shortfall]), s")
    dob = DisturbanceConfig() if args.observer is None else DisturbanceConfig(
        force_time_constant=args.observer[0], torque_time_constant=args.observer[1],
        actuator_time_constant=args.observer[2] if len(args.observer) == 3 else None)
    cfg = ControllerConfig.for_vehicle(v, allocation=AllocationConfig(method="exact"), disturbance=dob,
                                       attitude_bandwidth=args.attitude_bandwidth)
    r = simulate([v] * len(refs), t_final, reference=refs, faults=faults, seeds=list(range(len(refs))), x0=x0,
                 ground_z=0.0, gains=cfg)
    wall = time.perf_counter() - t0
    out = []
    print(f"double-tilt, paper manoeuvre, one rotor {args.kind} at a time, allocator told "
          f"{'never' if told is None else f'after {told * 1e3:g} ms'}, disturbance observer "
          f"{'off' if args.observer is None else f'tau_F {args.observer[0]:g} s, tau_M {args.observer[1]:g} s'}; "
          f"{len(refs)} vehicles in one batch, {wall:.1f} s")
    print(f"{'roll':>5} {'rotor':>5} {'t_fail':>6}  {'peak att. err after [mrad]':>26} {'peak pos. err [mm]':>18}  status")
    for b, (roll, i, t) in enumerate(rows):
        att = attitude_error_angle(r.state[b, :, 3:7], r.reference[b, :, 9:13])
        pos = np.linalg.norm(r.state[b, :, 0:3] - r.reference[b, :, 0:3], axis=1)
        after = r.t >= (t if t is not None else 0.0)
        peak = float(np.nanmax(att[after])) if np.any(np.isfinite(att[after])) else float("nan")
        status = r.exit_status(b)
        rec = dict(roll_deg=roll, rotor=i, t_fail_s=t, peak_attitude_error_mrad=peak * 1e3,
                   peak_position_error_mm=float(np.nanmax(pos)) * 1e3, status=status[0].name,
                   exit_time_s=float(status[1]))
        out.append(rec)
        print(f"{roll:5.0f} {'-' if i is None else i:>5} {'-' if t is None else f'{t:.1f}':>6}  "
              f"{rec['peak_attitude_error_mrad']:26.1f} {rec['peak_position_error_mm']:18.1f}  {rec['status']}"
              + ("" if rec["status"] == "FINISHED" else f" at {rec['exit_time_s']:.2f} s"))
    summary = {}
    for roll in args.rolls:
        fl = [x for x in out if x["roll_deg"] == roll and x["rotor"] is not None]
        summary[f"{roll:g}"] = dict(worst_attitude_error_mrad=max(x["peak_attitude_error_mrad"] for x in fl),
                                    finished=sum(x["status"] == "FINISHED" for x in fl), flights=len(fl))
        print(f"roll {roll:g} deg: worst peak attitude error after a failure "
              f"{summary[f'{roll:g}']['worst_attitude_error_mrad']:.1f} mrad; "
              f"{summary[f'{roll:g}']['finished']}/{len(fl)} flights finished")
    res = dict(kind=args.kind, told_after_s=told, observer=args.observer, batch=len(refs), wall_s=wall, summary=summary, flights=out)
    print(json.dumps(res))
    return res


if __name__ == "__main__":
    main()
