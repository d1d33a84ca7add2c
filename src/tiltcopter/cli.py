"""Command line: ``tiltcopter <command>``; every command prints JSON or a short table.

Angles are degrees on the command line (``--roll-deg``), as everywhere at the edges.
"""

from __future__ import annotations

import argparse
import json
import sys

__all__ = ["main"]


def _vehicle(args):
    from .vehicle import Vehicle

    if getattr(args, "toml", None):
        return Vehicle.from_toml(args.toml)
    return Vehicle.from_preset(args.preset)


def _add_vehicle(p, default="double-tilt"):
    p.add_argument("--preset", default=default, help=f"vehicle preset (default {default}; see `tiltcopter presets`)")
    p.add_argument("--toml", help="a vehicle TOML file instead of a preset")


def _cmd_presets(args) -> int:
    from .vehicle import Vehicle, presets

    for name in presets():
        v = Vehicle.from_preset(name)
        print(f"{name:14s} {v.architecture:12s} {v.mass:7.3f} kg  {v.n_arms} arms  {v.source}")
    return 0


def _cmd_warm(args) -> int:
    from .engine.compiling import cache_dir, warm

    seconds = warm()
    print(f"engine kernels ready in {seconds:.1f} s (cache: {cache_dir() or 'NUMBA_CACHE_DIR'})")
    return 0


def _cmd_trim(args) -> int:
    import numpy as np
    from .control.trim import trim

    v = _vehicle(args)
    t = trim(v, *np.radians([args.roll_deg, args.pitch_deg, args.yaw_deg]))
    out = {
        "vehicle": v.name, "feasible": t.feasible, "message": t.message,
        "alpha_deg": np.degrees(t.alpha).round(6).tolist(), "beta_deg": np.degrees(t.beta).round(6).tolist(),
        "omega_rad_s": t.omega.round(6).tolist(), "total_thrust_N": t.total_thrust,
        "thrust_to_weight": t.total_thrust / v.weight, "power_W": t.power,
        "residual_force_N": t.residual_force.tolist(), "residual_torque_Nm": t.residual_torque.tolist(),
    }
    print(json.dumps(out, indent=2))
    return 0 if t.feasible else 1


def _cmd_efficiency(args) -> int:
    import numpy as np
    from .efficiency import hover_cost
    from .vehicle import Vehicle

    vs = [Vehicle.from_preset(n) for n in args.presets]
    rolls = np.arange(args.roll_min_deg, args.roll_max_deg + 1e-9, args.roll_step_deg)
    rows = hover_cost(vs, rolls)
    print(f"{'vehicle':14s} {'roll_deg':>8s} {'feasible':>8s} {'T/W':>8s} {'power_W':>9s}")
    for r in rows:
        print(f"{r['vehicle']:14s} {r['roll_deg']:8.1f} {str(r['feasible']):>8s} "
              f"{r['thrust_to_weight']:8.4f} {r['power_W']:9.2f}")
    return 0


def _cmd_passage(args) -> int:
    import numpy as np
    from .control.trim import trim
    from .passage import tunnel_clearance

    v = _vehicle(args)
    att = np.radians([args.roll_deg, args.pitch_deg, args.yaw_deg])
    t = trim(v, *att)
    res = tunnel_clearance(v, t.alpha, t.beta, args.width, args.height, roll=att[0], pitch=att[1], yaw=att[2])
    res = {"vehicle": v.name, "hover_feasible": t.feasible, **res}
    print(json.dumps(res, indent=2))
    return 0 if res["fits"] and t.feasible else 1


def _setup(name: str, allocator: str):
    from .sweep import paper_level_setup, paper_setup, tuned_setup

    if name == "paper":
        return paper_setup()
    if name == "paper-level-mixer":
        return paper_level_setup()
    return tuned_setup(allocator)


def _cmd_run(args) -> int:
    import numpy as np
    import math
    from pathlib import Path

    from . import figures
    from .replay import replay_data, write_replay
    from .scenario import PaperManoeuvre
    from .sweep import roll_sweep

    v = _vehicle(args)
    setup = _setup(args.setup, args.allocator)
    recs, results = roll_sweep(v, [args.roll_deg], [setup], noise=not args.no_noise, seed=args.seed,
                               servo_reaction=args.servo_reaction, gyroscopic=args.gyroscopic, return_results=True)
    rec, res = recs[0], results[setup.name]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    m = PaperManoeuvre(math.radians(args.roll_deg))
    scenario = {"vehicle": v.name, "vehicle_source": v.source, "roll_deg": args.roll_deg, "setup": setup.name,
                "allocator": setup.allocator, "noise": not args.no_noise, "seed": args.seed,
                "servo_reaction": args.servo_reaction, "gyroscopic": args.gyroscopic,
                "manoeuvre": {k: getattr(m, k) for k in ("roll_time", "hold_time", "move_time", "settle_time",
                                                          "distance", "heading", "start_W")},
                "controller": setup.config(v).model_dump(mode="json")}
    (out / "scenario.json").write_text(json.dumps(scenario, indent=2))
    (out / "metrics.json").write_text(json.dumps(rec, indent=2, default=float))
    table, units = res.to_table(), res.columns()
    header = ",".join(f"{k} [{u}]" for k, u in units.items())
    np.savetxt(out / "timeseries.csv", np.column_stack([table[k] for k in units]), delimiter=",", header=header,
               comments="", fmt="%.9g")
    st = res.state[0]
    ok = np.all(np.isfinite(st), axis=1)
    ref = m.sample(float(res.t[1] - res.t[0]))
    figures.plot_flight(out / "attitude.png", out / "position.png", ref, st,
                        title=f"{v.name}, roll {args.roll_deg:g} deg, {setup.name}")
    N = v.n_arms
    write_replay(out / "replay.html", replay_data(v, res.t[ok], st[ok], res.servo[0, ok, :N],
                                                  res.servo[0, ok, 2 * N:3 * N], ref.p_W[:len(st)]),
                 title=f"{v.name}: roll {args.roll_deg:g} deg, {setup.name}")
    print(f"{v.name}, roll {args.roll_deg:g} deg, {setup.name}: {rec['status']}, stable={rec['stable']}")
    print(f"max position error {1e3 * rec['max_position_error_m']:.2f} mm, "
          f"max attitude error {1e3 * rec['max_attitude_error_rad']:.2f} mrad")
    for ph in ("roll", "translate"):
        if f"rms_{ph}_roll" in rec:
            print(f"  phase {ph:9s}: RMS roll/pitch/yaw "
                  + "/".join(f"{1e3 * rec[f'rms_{ph}_{a}']:.2f}" for a in ("roll", "pitch", "yaw"))
                  + " mrad, RMS x/y/z " + "/".join(f"{1e3 * rec[f'rms_{ph}_{a}']:.2f}" for a in "xyz") + " mm")
    print(f"run folder: {out} (scenario.json, metrics.json, timeseries.csv, attitude.png, position.png, replay.html)")
    return 0 if rec["stable"] else 1


def _cmd_sweep(args) -> int:
    import numpy as np
    from pathlib import Path

    from .sweep import roll_sweep

    v = _vehicle(args)
    rolls = np.arange(-args.max_deg, args.max_deg + 1e-9, args.step_deg)
    setups = [_setup(n, a) for n, a in (s.split(":") if ":" in s else (s, "exact") for s in args.setups)]
    if args.scheduler:
        from .distributed import cluster_roll_sweep

        recs = cluster_roll_sweep(args.scheduler, v, rolls, setups, noise=not args.no_noise, seed=args.seed)
    else:
        recs = roll_sweep(v, rolls, setups, noise=not args.no_noise, seed=args.seed)
    Path(args.out).write_text(json.dumps(recs, indent=1, default=float))
    print(f"{'setup':18s} {'roll_deg':>8s} {'stable':>6s} {'max pos mm':>10s} {'max att mrad':>12s}")
    for r in recs:
        print(f"{r['setup']:18s} {r['roll_deg']:8.1f} {str(r['stable']):>6s} {1e3 * r['max_position_error_m']:10.2f} "
              f"{1e3 * r['max_attitude_error_rad']:12.2f}")
    print(f"{len(recs)} records in {args.out}")
    return 0


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="tiltcopter", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    sp = sub.add_parser("run", help="fly the paper's manoeuvre (roll, then 1 m at 45 deg) and write a run folder")
    _add_vehicle(sp)
    sp.add_argument("--roll-deg", type=float, default=45.0, help="roll set-point, deg (default 45)")
    sp.add_argument("--setup", choices=("tuned", "paper", "paper-level-mixer"), default="tuned",
                    help="our controller (default) or the paper's scheme")
    sp.add_argument("--allocator", choices=("exact", "constrained"), default="exact",
                    help="allocator of the tuned set-up (default exact)")
    sp.add_argument("--no-noise", action="store_true", help="sensors without noise")
    sp.add_argument("--servo-reaction", action=argparse.BooleanOptionalAction, default=True,
                    help="the servos' reaction torque on the body (default on; off as the paper's analysis)")
    sp.add_argument("--gyroscopic", action=argparse.BooleanOptionalAction, default=True,
                    help="the spinning rotors' gyroscopic torque (default on; off as the paper's analysis)")
    sp.add_argument("--seed", type=int, default=0)
    sp.add_argument("--out", default="runs/paper-manoeuvre", help="run folder (default runs/paper-manoeuvre)")
    sp.set_defaults(func=_cmd_run)

    sp = sub.add_parser("sweep", help="the manoeuvre over roll set-points, per set-up (Figs. 15-16)")
    _add_vehicle(sp)
    sp.add_argument("--setups", nargs="+", default=["paper", "tuned:exact"],
                    help="set-ups: paper, paper-level-mixer, tuned:exact, tuned:constrained")
    sp.add_argument("--step-deg", type=float, default=5.0)
    sp.add_argument("--max-deg", type=float, default=90.0)
    sp.add_argument("--no-noise", action="store_true")
    sp.add_argument("--seed", type=int, default=0)
    sp.add_argument("--out", default="sweep.json")
    sp.add_argument("--scheduler", help="dask.distributed scheduler address: run the set-points on a cluster")
    sp.set_defaults(func=_cmd_sweep)

    sp = sub.add_parser("warm", help="compile the engine's kernels for this machine now (once; then cached)")
    sp.set_defaults(func=_cmd_warm)
    sp = sub.add_parser("presets", help="list the shipped vehicles")
    sp.set_defaults(func=_cmd_presets)

    sp = sub.add_parser("trim", help="least-power hover inputs at an attitude")
    _add_vehicle(sp)
    for a in ("roll", "pitch", "yaw"):
        sp.add_argument(f"--{a}-deg", type=float, default=0.0)
    sp.set_defaults(func=_cmd_trim)

    sp = sub.add_parser("efficiency", help="hover thrust and power per architecture against roll (Sec. 2.4)")
    sp.add_argument("--presets", nargs="+", default=["double-tilt", "single-tilt", "traditional"])
    sp.add_argument("--roll-min-deg", type=float, default=0.0)
    sp.add_argument("--roll-max-deg", type=float, default=60.0)
    sp.add_argument("--roll-step-deg", type=float, default=15.0)
    sp.set_defaults(func=_cmd_efficiency)

    sp = sub.add_parser("passage", help="does the vehicle, hovering at an attitude, fit a tunnel (Sec. 3)?")
    _add_vehicle(sp)
    sp.add_argument("--width", type=float, required=True, help="tunnel width, m")
    sp.add_argument("--height", type=float, required=True, help="tunnel height, m")
    for a, d in (("roll", 0.0), ("pitch", 0.0), ("yaw", 45.0)):
        sp.add_argument(f"--{a}-deg", type=float, default=d)
    sp.set_defaults(func=_cmd_passage)
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)      # before any heavy import: --help answers at once
    from .vehicle import DescriptionError

    try:
        return args.func(args)
    except (DescriptionError, ValueError) as e:
        print(f"tiltcopter {args.command}: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
