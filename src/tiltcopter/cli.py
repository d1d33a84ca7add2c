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

    if not args.roll_step_deg > 0 or args.roll_max_deg < args.roll_min_deg:
        raise ValueError("--roll-step-deg must be positive and --roll-max-deg at least --roll-min-deg")
    vs = [Vehicle.from_preset(n) for n in args.presets]
    rolls = np.arange(args.roll_min_deg, args.roll_max_deg + 1e-9, args.roll_step_deg)
    rows = hover_cost(vs, rolls)
    print(f"{'vehicle':14s} {'roll_deg':>8s} {'feasible':>8s} {'T/W':>8s} {'power_W':>9s}")
    for r in rows:
        print(f"{r['vehicle']:14s} {r['roll_deg']:8.1f} {str(r['feasible']):>8s} "
              f"{r['thrust_to_weight']:8.4f} {r['power_W']:9.2f}")
    if args.out:
        from pathlib import Path
        from .figures import efficiency_figures

        if not args.map_step_deg > 0:
            raise ValueError("--map-step-deg must be positive")
        out = Path(args.out)
        grid = np.arange(-args.map_max_deg, args.map_max_deg + 1e-9, args.map_step_deg)
        figs = efficiency_figures(out, vs, grid, grid)
        (out / "efficiency.json").write_text(json.dumps(_jsonable({"hover_cost": rows, **figs["data"]}), indent=1, allow_nan=False))
        print(f"run folder: {out} (efficiency.json, fig5.png, hover-maps.png)")
    return 0


def _jsonable(x):
    """Arrays to lists and non-finite floats to None (strict JSON)."""
    import numpy as np

    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    if isinstance(x, (float, np.floating)):
        return float(x) if np.isfinite(x) else None
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    return x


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
    if args.out:
        from pathlib import Path
        from .figures import passage_figures
        from .vehicle import Vehicle

        out = Path(args.out)
        vs = [v] + [Vehicle.from_preset(n) for n in args.compare if n != v.name]
        if not args.window_width > 0:
            raise ValueError("--window-width must be positive, m")
        figs = passage_figures(out, vs, np.arange(0.0, 90.0 + 1e-9, 5.0), args.yaw_deg, args.roll_deg or 45.0,
                               window_width=args.window_width, window_yaw_deg=args.window_yaw_deg)
        (out / "passage.json").write_text(json.dumps(_jsonable({"fit": res, **figs["data"]}), indent=1, allow_nan=False))
        print(f"run folder: {out} (passage.json, fig8-tunnel-section.png, fig11-window.png, fig11-window-plan.png)")
    return 0 if res["fits"] and t.feasible else 1


def _cmd_tunnel(args) -> int:
    import numpy as np
    from pathlib import Path

    from . import figures
    from .flight import fly, tunnel_geometry, tunnel_sweep
    from .obstacles import Scene, clearance
    from .scenario import RolledTunnel
    from .vehicle import Vehicle

    if not (args.width > 0 and args.height > 0):
        raise ValueError("--width and --height must be positive, m")
    out = Path(args.out) if args.out else None
    vs = [Vehicle.from_preset(n) for n in args.presets]
    kw = dict(tunnel_roll=float(np.radians(args.roll_deg)), yaw=float(np.radians(args.yaw_deg)))
    base = RolledTunnel(args.width, args.height, **kw)
    # every vehicle parallel to the walls on the built-in controller (one batch), and the
    # traditional ones also level on the cascade controller: the attitude they can hold
    tun = [base.centred_for(v) for v in vs]
    flights = fly(vs, [t.scenario() for t in tun], seeds=args.seed)
    rows = []
    for b, v in enumerate(vs):
        rows.append({"vehicle": v.name, "attitude": "parallel", "controller": "built-in",
                     "geometry": tunnel_geometry(v, tun[b]), **flights.summary(b)})
    trad = [v for v in vs if v.architecture == "traditional"]
    level = [RolledTunnel(args.width, args.height, attitude="level", **kw).centred_for(v) for v in trad]
    lv = fly(trad, [t.scenario() for t in level], controller="cascade", seeds=args.seed) if trad else None
    for b, v in enumerate(trad):
        rows.append({"vehicle": v.name, "attitude": "level", "controller": "cascade",
                     "geometry": tunnel_geometry(v, level[b]), **lv.summary(b)})
    print(f"tunnel {args.width:g} x {args.height:g} m rolled {args.roll_deg:g} deg")
    print(f"{'vehicle':14s} {'attitude':9s} {'hover':>5s} {'occupied w x h [m]':>19s} {'status':>11s} {'passed':>6s} "
          f"{'clearance mm':>12s}  contact")
    for r in rows:
        g, c = r["geometry"], r["contact"]
        print(f"{r['vehicle']:14s} {r['attitude']:9s} {str(g['hover_feasible']):>5s} {g['width']:9.3f} x {g['height']:.3f} "
              f"{r['status']:>11s} {str(r['passed']):>6s} {1e3 * r['least_clearance_m']:12.1f}  "
              + ("" if c is None else f"{c['part']} on {c['obstacle']} at {c['time_s']:.2f} s"))
    sweeps = []
    if args.sweep:
        step = args.sweep_step_mm / 1e3
        if not step > 0:
            raise ValueError("--sweep-step-mm must be positive")
        for v in vs:
            att, ctl = ("level", "cascade") if v.architecture == "traditional" else ("parallel", None)
            for dim, other in (("height", args.sweep_other), ("width", args.sweep_other)):
                g = tunnel_geometry(v, RolledTunnel(other, other, attitude=att, **kw))[dim]
                sizes = np.round(g, 3) + step * np.arange(-3, 10)
                sw = tunnel_sweep(v, sizes, dimension=dim, other=other, attitude=att, controller=ctl, **kw)
                sweeps.append(sw)
                print(f"sweep {v.name:14s} {att:8s} {dim:6s}: narrowest {sw['narrowest']} m, exact geometry "
                      f"{sw['geometry'][dim]:.4f} m")
    if out:
        out.mkdir(parents=True, exist_ok=True)
        every = [(flights, b, vs[b], tun[b], f"{vs[b].name} parallel") for b in range(len(vs))]
        every += [(lv, b, trad[b], level[b], f"{trad[b].name} level (cascade)") for b in range(len(trad))]
        cs, xs, labels = [], [], []
        for o, b, v, t, lab in every:
            st, sv = o.result.state[b], o.result.servo[b]
            c = np.full(len(st), np.nan)
            ok = np.all(np.isfinite(st), axis=1)
            N = v.n_arms
            if ok.any():
                c[ok] = clearance(v, Scene(t.obstacles()), st[ok, :3], st[ok, 3:7], sv[ok, :N], sv[ok, 2 * N:3 * N]).distance
            cs.append(c)
            xs.append(st[:, 0])
            labels.append(lab)
        figures.plot_clearance(out / "tunnel-clearance.png", flights.result.t, cs, labels, xs,
                               title=f"tunnel {args.width:g} x {args.height:g} m rolled {args.roll_deg:g} deg")
        files = ["tunnel.json", "tunnel-clearance.png"]
        if sweeps:
            figures.plot_tunnel_sweep(out / "tunnel-sweep.png", sweeps)
            files.append("tunnel-sweep.png")
        (out / "tunnel.json").write_text(json.dumps(_jsonable({"width": args.width, "height": args.height,
                                                              "roll_deg": args.roll_deg, "yaw_deg": args.yaw_deg,
                                                              "flights": rows, "sweeps": sweeps}),
                                                    indent=1, allow_nan=False))
        print(f"run folder: {out} ({', '.join(files)})")
    return 0


def _cmd_window(args) -> int:
    import numpy as np
    from pathlib import Path

    from . import figures
    from .flight import fold_intervals, window_flight, window_passage
    from .obstacles import Scene, Window, clearance

    v = _vehicle(args)
    if not (args.width > 0 and args.height > 0):
        raise ValueError("--width and --height must be positive, m")
    yaw = float(np.radians(args.yaw_deg))
    unfolded = window_passage(v, args.width, args.height, yaw, fold=False, step=0.005)["passes"]
    r = window_flight(v, args.width, yaw, height=args.height, seeds=args.seed)
    o = r["outcome"]
    summary = {"vehicle": v.name, "width": args.width, "height": args.height, "yaw_deg": args.yaw_deg,
               "passes_unfolded": unfolded, "folds": [{"rotor": i, "x_from": a, "x_to": b}
                                                    for i, a, b in fold_intervals(r["plan"])],
               "hover_on_three": r["plan"]["hover_on_three"], **o.summary(0)}
    print(json.dumps(_jsonable(summary), indent=2))
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        res = o.result
        st, sv = res.state[0], res.servo[0]
        ok = np.all(np.isfinite(st), axis=1)
        N = v.n_arms
        c = np.full(len(st), np.nan)
        win = Scene((Window((0.0, 0.0, 1.0), args.width, args.height, thickness=0.02,
                           frame=max(2.0, 2 * max(args.width, args.height) + 0.1)),))
        c[ok] = clearance(v, win, st[ok, :3], st[ok, 3:7], sv[ok, :N], sv[ok, 2 * N:3 * N]).distance
        figures.plot_window_flight(out / "window-flight.png", res.t, st[:, 0], c, res.motor[0, :, :N], r["events"],
                                   title=f"{v.name}: rotor by rotor through a {args.width:g} m window, "
                                         f"{args.yaw_deg:g} deg yaw")
        figures.plot_window_passage(out / "window-plan.png", r["plan"])
        (out / "window.json").write_text(json.dumps(_jsonable(summary), indent=1, allow_nan=False))
        print(f"run folder: {out} (window.json, window-flight.png, window-plan.png)")
    return 0 if o.passed[0] else 1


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
    sp.add_argument("--out", help="run folder for Fig. 5, the roll x pitch hover maps and efficiency.json")
    sp.add_argument("--map-max-deg", type=float, default=60.0, help="hover maps over +-this roll and pitch, deg")
    sp.add_argument("--map-step-deg", type=float, default=5.0, help="grid step of the hover maps, deg")
    sp.set_defaults(func=_cmd_efficiency)

    sp = sub.add_parser("passage", help="does the vehicle, hovering at an attitude, fit a tunnel (Sec. 3)?")
    _add_vehicle(sp)
    sp.add_argument("--width", type=float, required=True, help="tunnel width, m")
    sp.add_argument("--height", type=float, required=True, help="tunnel height, m")
    for a, d in (("roll", 0.0), ("pitch", 0.0), ("yaw", 45.0)):
        sp.add_argument(f"--{a}-deg", type=float, default=d)
    sp.add_argument("--out", help="run folder for Figs. 8 (against tunnel roll; the cross-sections at --roll-deg, "
                                  "else 45) and 11, and passage.json")
    sp.add_argument("--compare", nargs="*", default=["double-tilt", "single-tilt", "traditional"],
                    help="presets drawn beside the vehicle in Fig. 8")
    sp.add_argument("--window-width", type=float, default=0.43,
                    help="window of the rotor-by-rotor plan (Sec. 3.2, exact geometry), m (default 0.43)")
    sp.add_argument("--window-yaw-deg", type=float, default=40.0, help="yaw of that plan, deg (default 40)")
    sp.set_defaults(func=_cmd_passage)

    sp = sub.add_parser("tunnel", help="fly the presets through a tunnel rolled about its axis (Sec. 3.1)")
    sp.add_argument("--width", type=float, default=0.5, help="tunnel width, m (default 0.5)")
    sp.add_argument("--height", type=float, default=0.2, help="tunnel height, m (default 0.2)")
    sp.add_argument("--roll-deg", type=float, default=45.0, help="tunnel roll about its axis, deg (default 45)")
    sp.add_argument("--yaw-deg", type=float, default=45.0, help="vehicle yaw about z_B in the tunnel, deg (default 45)")
    sp.add_argument("--presets", nargs="+", default=["double-tilt", "single-tilt", "traditional"])
    sp.add_argument("--seed", type=int, default=0)
    sp.add_argument("--sweep", action="store_true", help="also find the narrowest height and width each passes")
    sp.add_argument("--sweep-step-mm", type=float, default=5.0, help="size step of the sweep, mm (default 5)")
    sp.add_argument("--sweep-other", type=float, default=0.6, help="the dimension not swept, m (default 0.6)")
    sp.add_argument("--out", help="run folder: tunnel.json, tunnel-clearance.png (and tunnel-sweep.png)")
    sp.set_defaults(func=_cmd_tunnel)

    sp = sub.add_parser("window", help="fly rotor by rotor through a narrow window (Sec. 3.2)")
    _add_vehicle(sp)
    sp.add_argument("--width", type=float, default=0.42, help="window width, m (default 0.42)")
    sp.add_argument("--height", type=float, default=0.5, help="window height, m (default 0.5)")
    sp.add_argument("--yaw-deg", type=float, default=37.5, help="vehicle yaw about z_B, deg (default 37.5)")
    sp.add_argument("--seed", type=int, default=0)
    sp.add_argument("--out", help="run folder: window.json, window-flight.png, window-plan.png")
    sp.set_defaults(func=_cmd_window)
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
