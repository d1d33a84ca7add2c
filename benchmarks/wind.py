"""Flight in wind: the largest position and attitude errors of the paper's manoeuvre (55 deg) per
wind level, 8 seeds each, noisy sensors, the tuned exact set-up (the defaults of ``simulate``).

Levels: calm; Dryden turbulence of MIL-F-8785C at W20 = 15, 30, 45 kt (light, moderate, severe),
alone and with a mean wind of W20 along world x.  Every level and seed is one vehicle of a
single batch.  ``--start settled`` (default): the vehicle holds its start pose while the mean wind
ramps in over 2 s, 2 s more, then flies the manoeuvre, and the errors are taken over the
manoeuvre; ``--start step``: the manoeuvre from t = 0 with the whole mean wind there from the
start (a step of wind on a vehicle at rest), the errors over the whole flight.  Prints one row per level: flights stable (finished) out of 8, then the mean and
worst of the flights' maximum position error (mm) and attitude error (mrad); the last line is
one JSON object of the same numbers.
``--old-limits`` caps the integrators as before the authority-based limits (position m g / 4,
attitude m g lever / 20): with ``--disturbance off`` the controller as it was.
``--setup wind`` flies ``ControllerConfig.for_wind`` (the observer, 4 rad/s, the estimator's
accelerometer-bias gain decaying), with ``--tau``, ``--torque-tau``, ``--actuator-tau`` and
``--position-bandwidth`` overriding its values when given.
Run: ``python benchmarks/wind.py [--setup vehicle|wind] [--disturbance default|on|off] [--start settled|step] [--tau S]
[--torque-tau S] [--actuator-tau S] [--old-limits] [--position-bandwidth W] [--preset NAME]``.
"""

import argparse
import json
import os

os.environ.setdefault("TILTCOPTER_HELPER", "1")

import numpy as np  # noqa: E402

import tiltcopter as tc  # noqa: E402
from tiltcopter.control.config import AllocationConfig, AllocationMethod, ControllerConfig  # noqa: E402
from tiltcopter.control.pid import attitude_error  # noqa: E402
from tiltcopter.plant.aero import hover_drag  # noqa: E402
from tiltcopter.plant.wind import Wind  # noqa: E402
from tiltcopter.scenario import PaperManoeuvre  # noqa: E402

KT = 0.514444
SEEDS = 8


PRE = 4.0       # s before the manoeuvre with --start settled
RAMP = 2.0      # s of the mean wind's ramp with --start settled


def levels(ramp):
    out = [("calm", None)]
    for kt in (15, 30, 45):
        out.append((f"turbulence W20 {kt} kt", Wind(turbulence="dryden", w20=kt * KT)))
    for kt in (15, 30, 45):
        out.append((f"turbulence + mean {kt} kt", Wind(mean_W=(kt * KT, 0.0, 0.0), turbulence="dryden",
                                                        ramp_time=ramp)))
    return out


def rows_of(ref, pre):
    """The manoeuvre's reference rows (K, 19) and times, after ``pre`` s holding its first pose."""
    dw = ref.domega_B if ref.domega_B is not None else np.gradient(ref.omega_B, ref.t, axis=0)
    rows = np.concatenate([ref.p_W, ref.v_W, ref.a_W, ref.q_WB, ref.omega_B, dw], axis=1)
    if pre == 0:
        return rows, ref.t
    hold = np.r_[ref.p_W[0], np.zeros(6), ref.q_WB[0], np.zeros(6)]
    return np.vstack([hold, rows]), np.r_[0.0, pre + ref.t]


def least_step_drift(drag, gravity, rate, tilt_max, dt=2e-5):
    """The least peak drift (m) after a step of drag ``drag`` (N/kg) on a vehicle whose thrust can
    turn only at the servos' rate limit ``rate`` (rad/s), known at once and with no other lag:
    tilt at +rate, then at -rate, so that the tilt reaches its trim ``atan(drag/g)`` as the
    drift's speed reaches 0 (bisection on the turn-back time; the thrust keeps the height, so
    the tilt stays below ``tilt_max`` = acos(m g / T_max); where even that cannot stop the drift,
    the drift when the tilt is back at trim, still growing).  A lower bound on any controller's
    error in a step of mean wind that holds the attitude."""
    th_eq = np.arctan(drag / gravity)

    def fly(t1):
        th = x = v = t = 0.0
        while True:
            th += (rate if t < t1 else -rate) * dt
            if t >= t1 and th <= th_eq:
                return x, v
            v += (drag - gravity * np.tan(th)) * dt
            x += v * dt
            t += dt

    lo, hi = th_eq / rate, tilt_max / rate
    for _ in range(40):
        m = (lo + hi) / 2
        x, v = fly(m)
        lo, hi = (m, hi) if v > 0 else (lo, m)
    return x


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--disturbance", choices=("default", "on", "off"), default="default")
    ap.add_argument("--start", choices=("settled", "step"), default="settled")
    ap.add_argument("--tau", type=float, default=None, help="the force estimate's time constant, s (with --disturbance on)")
    ap.add_argument("--torque-tau", type=float, default=None,
                    help="the torque estimate's time constant, s (with --disturbance on; default: none)")
    ap.add_argument("--actuator-tau", type=float, default=None,
                    help="the actuators' shortfall's time constant, s (with --setup wind or --disturbance on; default: the set-up's)")
    ap.add_argument("--old-limits", action="store_true")
    ap.add_argument("--position-bandwidth", type=float, default=None,
                    help="rad/s (default: ControllerConfig.for_vehicle's 2, for_wind's 4)")
    ap.add_argument("--setup", choices=("vehicle", "wind"), default="vehicle",
                    help="ControllerConfig.for_vehicle (with --disturbance) or for_wind")
    ap.add_argument("--preset", default="double-tilt", help="double-tilt-aero: with the rotors' drag and its moments")
    args = ap.parse_args()
    pre = PRE if args.start == "settled" else 0.0
    v = tc.Vehicle.from_preset(args.preset)
    ref = PaperManoeuvre(np.radians(55.0)).sample(1e-3)
    x0 = np.r_[ref.p_W[0], ref.q_WB[0], np.zeros(6)]
    kw = {}
    if args.disturbance != "default":
        from tiltcopter.control.config import DisturbanceConfig
        dist = DisturbanceConfig.tuned() if args.disturbance == "on" else DisturbanceConfig()
        if args.disturbance == "on" and (args.tau is not None or args.torque_tau is not None or args.actuator_tau is not None):
            dist = DisturbanceConfig(force_time_constant=args.tau if args.tau is not None else dist.force_time_constant,
                                     torque_time_constant=args.torque_tau, actuator_time_constant=args.actuator_tau)
        kw["disturbance"] = dist
    exact = AllocationConfig(method=AllocationMethod.EXACT)
    if args.setup == "wind":
        from tiltcopter.control.config import DisturbanceConfig
        d = DisturbanceConfig.tuned()
        kw = {"disturbance": DisturbanceConfig(
            force_time_constant=args.tau if args.tau is not None else d.force_time_constant,
            torque_time_constant=args.torque_tau if args.torque_tau is not None else d.torque_time_constant,
            actuator_time_constant=args.actuator_tau if args.actuator_tau is not None else d.actuator_time_constant)}
        if args.position_bandwidth is not None:
            kw["position_bandwidth"] = args.position_bandwidth
        gains = ControllerConfig.for_wind(v, allocation=exact, **kw)
    else:
        gains = ControllerConfig.for_vehicle(v, allocation=exact, position_bandwidth=args.position_bandwidth or 2.0, **kw)
    if args.old_limits:
        from tiltcopter.control.config import mean_lever
        lever = mean_lever(v)
        gains = gains.model_copy(update={
            "position": gains.position.model_copy(update={"integral_limit": (0.25 * v.weight,) * 3}),
            "attitude": gains.attitude.model_copy(update={"integral_limit": (0.05 * v.weight * lever,) * 3})})
    lv = levels(RAMP if pre > 0 else 0.0)
    B = len(lv) * SEEDS
    winds = [w for _, w in lv for _ in range(SEEDS)]
    seeds = np.tile(np.arange(SEEDS), len(lv))
    rows, times = rows_of(ref, pre)
    res = tc.simulate([v] * B, pre + ref.t[-1], x0=np.tile(x0, (B, 1)), reference=np.tile(rows, (B, 1, 1)),
                      reference_times=times, gains=[gains] * B, seeds=seeds, wind=winds)
    keep = res.t >= pre - 1e-9
    table = {}
    print(f"{'level':28s} {'stable':>6s} {'pos mean':>9s} {'pos max':>8s} {'att mean':>9s} {'att max':>8s}")
    for j, (name, _) in enumerate(lv):
        pe, ae, ok = [], [], 0
        for i in range(j * SEEDS, (j + 1) * SEEDS):
            st, rf = res.state[i][keep], res.reference[i][keep]
            fin = res.exit_status(i)[0].name == "FINISHED"
            ok += fin
            good = np.all(np.isfinite(st), axis=1)
            e_p = np.linalg.norm(st[good, :3] - rf[good, :3], axis=1)
            e_a = np.linalg.norm(attitude_error(st[good, 3:7], rf[good, 9:13]), axis=1)
            pe.append(np.max(e_p) * 1e3 if fin else np.inf)
            ae.append(np.max(e_a) * 1e3 if fin else np.inf)
        fin_p = [p for p in pe if np.isfinite(p)]
        fin_a = [a for a in ae if np.isfinite(a)]
        row = dict(stable=ok, pos_mean_mm=float(np.mean(fin_p)) if fin_p else None,
                   pos_max_mm=float(np.max(fin_p)) if fin_p else None,
                   att_mean_mrad=float(np.mean(fin_a)) if fin_a else None,
                   att_max_mrad=float(np.max(fin_a)) if fin_a else None)
        table[name] = row
        f = (lambda x: f"{x:9.1f}" if x is not None else "        -")
        print(f"{name:28s} {ok:4d}/8 {f(row['pos_mean_mm'])} {f(row['pos_max_mm'])[1:]} "
              f"{f(row['att_mean_mrad'])} {f(row['att_max_mrad'])[1:]}")
    bound = {}
    if args.start == "step":
        # the servos' rate limit alone bounds what any controller can do against the step
        D = float(hover_drag(v)[0]) / v.mass
        rate = min(a.alpha.servo.rate_limit for a in v.arms)
        t_max = sum(a.rotor.k * a.rotor.max_speed ** 2 for a in v.arms)
        for kt in (15, 30, 45):
            bound[f"{kt} kt"] = least_step_drift(D * kt * KT, v.gravity, rate, np.arccos(v.weight / t_max)) * 1e3
        print("least peak drift in a step of mean wind at the servos' rate limit (mm): "
              + ", ".join(f"{k} {x:.1f}" for k, x in bound.items()))
    print(json.dumps({"preset": args.preset, "setup": args.setup, "least_step_drift_mm": bound, "disturbance": args.disturbance, "start": args.start, "tau": args.tau, "torque_tau": args.torque_tau, "actuator_tau": args.actuator_tau,
                      "old_limits": args.old_limits, "position_bandwidth": args.position_bandwidth, "levels": table}))


if __name__ == "__main__":
    main()
