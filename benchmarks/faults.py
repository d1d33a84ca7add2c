"""One rotor failing at any time of the paper's manoeuvre, as one batched run of the compiled engine.

Every vehicle of the batch flies the paper's manoeuvre (roll to 0 or 55 deg, hold, 1 m along the
line at 45 deg, hold; 9 s) on the double-tilt preset with the tuned controller (exact allocation,
sensors with noise); in each, one rotor fails at one time: its ESC switches off (``--kind coast``,
the default), its motor brakes (``brake``) or a servo sticks (``stuck-alpha``, ``stuck-beta``).
The controller takes the rotor out when its detector fires (``--detect``, rad/s of speed deficit,
default 30; ``none``: no detector; ``--angle-detect``, rad of a joint's deficit, default 0.2) or
when it is told (``--told``, s after the failure; ``none``, the default: never), and then allocates from the present state with the attitude gains slowed
(``control.config.FaultConfig``; ``--no-present``: the exact allocation of the demand instead);
with neither, its feedback (and with ``--observer TAU_F TAU_M [TAU_A]`` the disturbance observer,
whose actuators' shortfall part makes up the lost rotor) absorbs it.  Prints per roll, failed
rotor and failure time the largest attitude error after the failure (mrad), the largest position
error (mm), when the rotor was out (its speed command 0, ms after the failure, at the log's
100 Hz) and the exit status (the ground at z = 0: a crash is HIT_GROUND), then the worst per roll
and the fault-free flights beside them; the last line is one JSON object.
Run: ``python benchmarks/faults.py [--observer 0.2 0.2 [0.2]] [--detect 30|none] [--told none|0.05]
[--angle-detect 0.2|none] [--spin-down 0] [--no-present] [--attitude-slowdown 0.6] [--overdrive 5]
[--no-reaction] [--budget] [--times 0.5 1.5 ...] [--rolls 0 55] [--kind coast|brake|stuck-alpha|stuck-beta]``.
"""

import argparse
import json
import time

import numpy as np

from tiltcopter import Vehicle
from tiltcopter.control.config import AllocationConfig, ControllerConfig, DisturbanceConfig, FaultConfig
from tiltcopter.engine import simulate
from tiltcopter.metrics import attitude_error_angle
from tiltcopter.plant.faults import Fault
from tiltcopter.scenario import PaperManoeuvre

DT = 1e-3


def braking_budget(v) -> dict:
    """Lower bounds on the yaw a braking rotor gives the body, from the vehicle's own parameters
    (``--budget``; no flight): rotor 0's spin momentum ``I_s w_h`` reaches the body along its
    braking time constant ``I_s R / (K_t K_e)``; rotors 1 and 3 (the neighbours) answer at once at
    the speed cap, tilted tangentially at the servos' rate limit from the first control update
    (4 ms) up to the tilt at which they still carry the weight (optimistic: no servo lag, no
    spin-up time); the yaw angle when its rate first returns to 0 bounds the peak from below. The
    rows add what the others must change: the opposite rotor 2's spin momentum, at its own time
    constant (as fast as rotor 0's holds the pitch), and rotors 1 and 3 spun up to the cap.  The
    last row is why rotor 2 must follow: held at hover, the time at which the pitch passes 50 mrad."""
    from tiltcopter.control.allocation import RotorGeometry
    from tiltcopter.plant.motor import motor_params
    from tiltcopter.plant.servo import servo_params

    A = v.arrays
    mp = motor_params(v)
    I_s, k, w_max, J_z = float(A.spin_inertia[0]), float(A.k[0]), float(A.max_speed[0]), float(A.J[2, 2])
    lever = RotorGeometry(v).levers(A.alpha_fixed, A.beta_fixed)
    r = float(np.hypot(lever[1, 0], lever[1, 1]))
    tau_b = float(mp.J[0] * mp.R[0] / (mp.K_t[0] * mp.K_e[0]))
    rate = float(servo_params(v, "alpha").rate_limit[0])
    w_h = float(np.sqrt(v.weight / (v.n_arms * k)))
    h0, T_max = I_s * w_h, k * w_max ** 2
    tilt = float(np.arccos(min(1.0, 2.0 * v.weight / v.n_arms / T_max)))
    t = np.arange(0.0, 0.6, 1e-5)

    def bound(dumps):
        d = sum(h * (1.0 - np.exp(-t / tc)) for h, tc in dumps)
        tau = 2.0 * T_max * r * np.sin(np.clip(rate * (t - 0.004), 0.0, tilt))
        wz = (np.cumsum(tau) * 1e-5 - d) / J_z
        i = 10 + int(np.argmax(wz[10:] >= 0.0))
        return float(-np.cumsum(wz)[i] * 1e-5 * 1e3)

    up = 2.0 * I_s * (w_max * np.cos(tilt) - w_h)
    rows = {"rotor 0 alone": bound([(h0, tau_b)]),
            "rotors 0 and 2 as fast": bound([(h0, tau_b), (h0, tau_b)]),
            "and rotors 1 and 3 spun up to the cap": bound([(h0, tau_b), (h0, tau_b), (up, tau_b)])}
    rows.update({f"rotor 2's spin-down at {t2 * 1e3:.0f} ms": bound([(h0, tau_b), (h0, t2)]) for t2 in (0.06, 0.1, 0.2)})
    # why rotor 2 must follow rotor 0 down: held at hover, the pitch from the two's thrust
    # difference (thrust ~ w^2, w falling at tau_b), against the gyroscopic torque of rotors 1 and
    # 3 tilted at the servos' rate limit from 4 ms to the tilt bound (the only fast pitch torque
    # left: they lie on the pitch axis, and rotor 2's own tilt lowers its thrust as cos)
    J_y = float(A.J[1, 1])
    tilting = (t >= 0.004) & (t <= 0.004 + tilt / rate)
    pitch_torque = r * v.weight / v.n_arms * (1.0 - np.exp(-2.0 * t / tau_b)) - 2.0 * h0 * rate * tilting
    pitch = np.cumsum(np.cumsum(pitch_torque) * 1e-5) * 1e-5 / J_y
    past = pitch >= 0.05
    rows["rotor 2 held at hover: pitch past 50 mrad at, ms"] = float(t[np.argmax(past)] * 1e3) if past.any() else None
    print(f"braking budget: I_s {I_s:.3g} kg m^2, hover {w_h:.0f} rad/s, spin momentum {h0:.4f} N m s, braking time "
          f"constant {tau_b * 1e3:.1f} ms; neighbours at {T_max:.2f} N tilted <= {np.degrees(tilt):.0f} deg at "
          f"{rate:.2f} rad/s, lever {r:.3f} m; body J_z {J_z:.4f} kg m^2")
    for name, mrad in rows.items():
        if name.startswith("rotor 2 held"):
            print(f"  rotor 2 held at hover instead (the pitch; rotors 1 and 3's gyroscopic torque against it, body J_y "
                  f"{J_y:.4f} kg m^2): the pitch passes 50 mrad at {mrad:.0f} ms" if mrad is not None else
                  "  rotor 2 held at hover instead: the pitch stays within 50 mrad")
        else:
            print(f"  {name}: yaw >= {mrad:.1f} mrad")
    return rows


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rolls", type=float, nargs="+", default=[0.0, 55.0], help="roll set-points, deg")
    ap.add_argument("--times", type=float, nargs="+", default=[0.5, 1.5, 2.5, 3.5, 4.5, 5.5, 6.5, 7.5],
                    help="failure times, s (the manoeuvre: roll 0-2 s, hold 2-3 s, line 3-7 s, hold 7-9 s)")
    ap.add_argument("--told", default="none",
                    help="delay before the allocator is told, s, or 'none' (default; a stuck servo is never told)")
    ap.add_argument("--kind", default="coast", choices=["coast", "brake", "stuck-alpha", "stuck-beta"])
    ap.add_argument("--observer", type=float, nargs="+", default=None, metavar="TAU",
                    help="the disturbance observer's force, torque and (optional) actuators' shortfall time "
                         "constants, s (0: that part off; default: off; the shortfall makes up an untold rotor)")
    ap.add_argument("--attitude-bandwidth", type=float, default=10.0, help="the controller's, rad/s (default 10)")
    ap.add_argument("--detect", default="30", metavar="RAD_S",
                    help="the failed-rotor detector's speed deficit, rad/s (FaultConfig.speed_deficit; default 30), "
                         "or 'none' (no detector: only being told takes the rotor out)")
    ap.add_argument("--angle-detect", default="0.2", metavar="RAD",
                    help="the detector's angle deficit, rad (FaultConfig.angle_deficit, for a stuck servo; default 0.2), "
                         "or 'none'")
    ap.add_argument("--spin-down", type=float, default=FaultConfig().spin_down_rate, metavar="RAD_S2",
                    help="FaultConfig.spin_down_rate of a rotor out for an angle deficit (default %(default)g; 0: held)")
    ap.add_argument("--no-present", action="store_true",
                    help="a rotor out: the exact allocation of the demand (not from the present state)")
    ap.add_argument("--attitude-slowdown", type=float, default=FaultConfig().attitude_slowdown,
                    help="FaultConfig.attitude_slowdown once a rotor is out (default %(default)g; 1: the healthy gains)")
    ap.add_argument("--priority", type=float, default=FaultConfig().priority_weight,
                    help="FaultConfig.priority_weight (default %(default)g)")
    ap.add_argument("--turn", type=float, default=FaultConfig().turn_weight,
                    help="FaultConfig.turn_weight (default %(default)g)")
    ap.add_argument("--overdrive", type=float, default=FaultConfig().joint_overdrive,
                    help="FaultConfig.joint_overdrive once a rotor is out (default %(default)g; 1: none)")
    ap.add_argument("--no-reaction", action="store_true",
                    help="FaultConfig.reaction_feedforward off (the out rotor's motor torque not taken from the demand)")
    ap.add_argument("--shortfall", default=str(FaultConfig().shortfall_time_constant).lower(), metavar="TAU",
                    help="FaultConfig.shortfall_time_constant once a rotor is out, s (default %(default)s; 'none': "
                         "the observer's own)")
    ap.add_argument("--budget", action="store_true", help="print the braking budget's bounds (no flight)")
    args = ap.parse_args(argv)
    if args.budget:
        return braking_budget(Vehicle.from_preset("double-tilt"))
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
                faults.append([Fault(i, t, args.kind, told_after=None if args.kind.startswith("stuck") else told)])
                rows.append((roll, i, t))
    t_final = round(refs[0].t[-1], 6)
    t0 = time.perf_counter()
    x0 = np.r_[refs[0].p_W[0], 0.0, 0.0, 0.0, 1.0, np.zeros(6)]     # at rest, level, at the start (1 m up)
    if args.observer is not None and len(args.observer) not in (2, 3):
        ap.error("--observer takes 2 or 3 time constants (force, torque[, shortfall]), s")
    dob = DisturbanceConfig() if args.observer is None else DisturbanceConfig(
        force_time_constant=args.observer[0] or None, torque_time_constant=args.observer[1] or None,
        actuator_time_constant=args.observer[2] if len(args.observer) == 3 else None)
    detect = None if args.detect == "none" else float(args.detect)
    # the angle deficit is a check of the detector's (FaultConfig.angle_deficit needs speed_deficit)
    angle = None if args.angle_detect == "none" or detect is None else float(args.angle_detect)
    fc = FaultConfig(speed_deficit=detect, angle_deficit=angle, present_state=not args.no_present,
                     priority_weight=args.priority, turn_weight=args.turn, joint_overdrive=args.overdrive,
                     spin_down_rate=args.spin_down, attitude_slowdown=args.attitude_slowdown,
                     reaction_feedforward=not args.no_reaction,
                     shortfall_time_constant=None if args.shortfall == "none" else float(args.shortfall))
    cfg = ControllerConfig.for_vehicle(v, allocation=AllocationConfig(method="exact"), disturbance=dob,
                                       attitude_bandwidth=args.attitude_bandwidth, faults=fc)
    r = simulate([v] * len(refs), t_final, reference=refs, faults=faults, seeds=list(range(len(refs))), x0=x0,
                 ground_z=0.0, gains=cfg)
    wall = time.perf_counter() - t0
    out = []
    print(f"double-tilt, paper manoeuvre, one rotor {args.kind} at a time, allocator told "
          f"{'never' if told is None else f'after {told * 1e3:g} ms'}, detector "
          f"{'off' if detect is None else f'at {detect:g} rad/s'}{'' if angle is None else f' and {angle:g} rad'}"
          f"{'' if fc.present_state else ', the exact allocation of the demand once out'}, disturbance observer "
          f"{'off' if args.observer is None else f'tau_F {args.observer[0]:g} s, tau_M {args.observer[1]:g} s'}; "
          f"{len(refs)} vehicles in one batch, {wall:.1f} s")
    print(f"{'roll':>5} {'rotor':>5} {'t_fail':>6}  {'peak att. err after [mrad]':>26} {'peak pos. err [mm]':>18} "
          f"{'out after [ms]':>14}  status")
    for b, (roll, i, t) in enumerate(rows):
        att = attitude_error_angle(r.state[b, :, 3:7], r.reference[b, :, 9:13])
        pos = np.linalg.norm(r.state[b, :, 0:3] - r.reference[b, :, 0:3], axis=1)
        after = r.t >= (t if t is not None else 0.0)
        peak = float(np.nanmax(att[after])) if np.any(np.isfinite(att[after])) else float("nan")
        status = r.exit_status(b)
        # a rotor out (told or detected) is commanded to speed 0 from then on: the first sample of it
        off = np.flatnonzero(np.any(r.commands[b, :, 2 * v.n_arms:3 * v.n_arms] == 0.0, axis=1))
        t_out = float(r.t[off[0]]) if off.size else None
        rec = dict(roll_deg=roll, rotor=i, t_fail_s=t, peak_attitude_error_mrad=peak * 1e3,
                   peak_position_error_mm=float(np.nanmax(pos)) * 1e3, status=status[0].name,
                   exit_time_s=float(status[1]), out_after_ms=None if t_out is None else (t_out - (t or 0.0)) * 1e3)
        out.append(rec)
        print(f"{roll:5.0f} {'-' if i is None else i:>5} {'-' if t is None else f'{t:.1f}':>6}  "
              f"{rec['peak_attitude_error_mrad']:26.1f} {rec['peak_position_error_mm']:18.1f} "
              f"{'-' if t_out is None else format(rec['out_after_ms'], '.0f'):>14}  {rec['status']}"
              + ("" if rec["status"] == "FINISHED" else f" at {rec['exit_time_s']:.2f} s"))
    summary = {}
    for roll in args.rolls:
        fl = [x for x in out if x["roll_deg"] == roll and x["rotor"] is not None]
        calm = [x for x in out if x["roll_deg"] == roll and x["rotor"] is None]
        outs = [x["out_after_ms"] for x in fl if x["out_after_ms"] is not None]
        summary[f"{roll:g}"] = dict(worst_attitude_error_mrad=max(x["peak_attitude_error_mrad"] for x in fl),
                                    finished=sum(x["status"] == "FINISHED" for x in fl), flights=len(fl),
                                    out=len(outs), latest_out_ms=max(outs) if outs else None,
                                    fault_free_out=sum(x["out_after_ms"] is not None for x in calm))
        sm = summary[f"{roll:g}"]
        print(f"roll {roll:g} deg: worst peak attitude error after a failure {sm['worst_attitude_error_mrad']:.1f} mrad; "
              f"{sm['finished']}/{len(fl)} flights finished; the failed rotor out in {sm['out']}/{len(fl)}"
              + ("" if not outs else f" (at the latest {sm['latest_out_ms']:.0f} ms after the failure, sampled at 100 Hz)")
              + f"; a rotor out in {sm['fault_free_out']}/{len(calm)} fault-free flights")
    res = dict(kind=args.kind, told_after_s=told, detect_rad_s=detect, present_state=fc.present_state,
               observer=args.observer, batch=len(refs), wall_s=wall, summary=summary, flights=out)
    print(json.dumps(res))
    return res


if __name__ == "__main__":
    main()
