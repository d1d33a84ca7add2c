"""Command line: ``tiltcopter <command>``; every command prints JSON or a short table.

Angles are degrees on the command line (``--roll-deg``), as everywhere at the edges.  Bad input
(an option, a file, a value) is refused on one line naming it, the value and what was expected,
with exit status 2; an interrupted command exits with 130, a closed output pipe quietly with 1.
"""

from __future__ import annotations

import argparse
import math
import os
import sys

__all__ = ["main", "SETUPS", "MAX_SETPOINTS", "MAX_EFFICIENCY_POINTS"]

SETUPS = ("paper", "paper-level-mixer", "tuned", "tuned:exact", "tuned:constrained", "wind", "wind:exact",
          "wind:constrained")
"""Set-up names ``sweep --setups`` accepts (``tuned`` is ``tuned:exact``)."""
MAX_SETPOINTS = 1000
"""Most roll set-points one sweep flies (``2 max_deg / step_deg + 1``)."""
MAX_EFFICIENCY_POINTS = 181
"""Most rolls ``efficiency`` solves a hover for, per preset (1 deg steps over -90..90 deg)."""


class _Usage(Exception):
    """A command line argparse refused (its message is one line)."""


def _shown(value) -> str:
    """A default as it is typed on the command line."""
    if isinstance(value, bool):
        return "on" if value else "off"
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, (list, tuple)):
        return " ".join(_shown(v) for v in value)
    return str(value)


class _HelpFormatter(argparse.HelpFormatter):
    """Every option that has a default shows it, as typed: ``(default: 45)``, ``(default: on)``,
    ``(default: paper tuned:exact)``; a flag without a value is off unless given."""

    def _get_help_string(self, action):
        text = action.help or ""
        text = text.replace(" (default: %(default)s)", "")     # BooleanOptionalAction's own, as True/False
        flag = action.nargs == 0 and not isinstance(action, argparse.BooleanOptionalAction)
        if flag or action.default is None or action.default is argparse.SUPPRESS:
            return text
        return f"{text} (default: {_shown(action.default)})".strip().replace("%", "%%").replace("%%(", "%(")


class _Parser(argparse.ArgumentParser):
    """argparse that refuses on one line (no usage block), takes no abbreviated options (``--max``
    is not read as ``--max-deg``) and shows every default in ``--help``."""

    def __init__(self, *a, **kw):
        kw.setdefault("allow_abbrev", False)
        kw.setdefault("formatter_class", _HelpFormatter)
        super().__init__(*a, **kw)

    def error(self, message):
        raise _Usage(f"{self.prog}: {message} (see {self.prog} --help)")


def _version() -> str:
    """The package's version (its ``__version__``, the same as pyproject's; no metadata lookup,
    so ``--version`` stays as light as ``--help``)."""
    from . import __version__

    return __version__


def _number(lo: float, hi: float, unit: str, *, lo_open: bool = False):
    """An argparse type: a finite number in ``[lo, hi]`` (``(lo, hi]`` with ``lo_open``), in ``unit``."""
    def parse(text: str) -> float:
        try:
            x = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a number; expected {unit}") from None
        if not math.isfinite(x) or x > hi or x < lo or (lo_open and x == lo):
            raise argparse.ArgumentTypeError(f"{text!r}: expected a finite number {'above' if lo_open else 'from'} "
                                             f"{lo:g}{' and up' if lo_open else ''} to {hi:g} {unit}")
        return x
    parse.__name__ = "number"
    return parse


def _count(lo: int, hi: int, what: str):
    def parse(text: str) -> int:
        try:
            n = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a whole number; expected {what}") from None
        if not lo <= n <= hi:
            raise argparse.ArgumentTypeError(f"{n}: expected {what} from {lo} to {hi}")
        return n
    parse.__name__ = "integer"
    return parse


_SEED = _count(0, 2**63 - 1, "a seed")


def _vehicle(args):
    from .vehicle import Vehicle

    if getattr(args, "toml", None):
        return Vehicle.from_toml(args.toml)
    return Vehicle.from_preset(args.preset)


def _add_vehicle(p, default="double-tilt"):
    p.add_argument("--preset", default=default, help="vehicle preset (see `tiltcopter presets`)")
    p.add_argument("--toml", help="a vehicle TOML file instead of a preset")


def _strict(obj: dict) -> dict:
    """``obj`` for strict JSON: NumPy values as plain ones, a non-finite number ``null``, and
    ``null_reasons`` saying where and what it was."""
    from .files import json_safe

    obj, nulls = json_safe(obj)
    if nulls:
        obj["null_reasons"] = nulls
    return obj


def _print_json(obj: dict) -> None:
    """Strict JSON on stdout (``_strict``)."""
    from .files import dumps

    print(dumps(_strict(obj), indent=2))


def _claim(args):
    """The command's ``--out`` run folder claimed before any computing (so that a bad one costs
    nothing), or None without ``--out``; given back if the command fails before writing (``_main``)."""
    if not getattr(args, "out", None):
        return None
    from pathlib import Path

    from .files import claim_run_folder

    out, taken = claim_run_folder(Path(args.out))
    if taken is not None:
        print(f"{taken} holds another run: this one writes to {out}")
    args.claimed = out
    return out


def _finish(out, files) -> None:
    """The completion marker of a run folder, written last."""
    from .files import mark_complete

    mark_complete(out, files)
    print(f"run folder: {out} ({', '.join(files)}, complete.json)")


def _write_timeseries(out, res, fmt: str, csv: bool) -> list[str]:
    """A run's time series: ``timeseries.parquet`` (units in its schema, ``tables``) and, with
    ``csv``, the same columns as ``timeseries.csv`` (units in the header); the names written."""
    from .tables import write_csv, write_timeseries

    write_timeseries(out / "timeseries.parquet", res)
    if not csv:
        return ["timeseries.parquet"]
    write_csv(out / "timeseries.csv", res, fmt)          # a missing sample is an empty field, a null in Parquet
    return ["timeseries.parquet", "timeseries.csv"]


def _cmd_presets(args) -> int:
    from .vehicle import Vehicle, presets

    for name in presets():
        v = Vehicle.from_preset(name)
        print(f"{name:14s} {v.architecture:12s} {v.mass:7.3f} kg  {v.n_arms} arms  {v.source}")
    return 0


def _cmd_schema(args) -> int:
    from .files import check_output_file, dumps, write_text
    from .schema import scenario_schema, vehicle_schema

    out = check_output_file(args.out) if args.out else None
    text = dumps(vehicle_schema() if args.kind == "vehicle" else scenario_schema(), indent=2) + "\n"
    if out is None:
        sys.stdout.write(text)
    else:
        write_text(out, text)
        print(f"{args.kind} file schema: {out}")
    return 0


def _cmd_warm(args) -> int:
    from .engine.compiling import cache_dir, warm

    seconds = warm()
    print(f"engine kernels ready in {seconds:.1f} s (cache: {cache_dir() or 'NUMBA_CACHE_DIR'})")
    return 0


def _cmd_trim(args) -> int:
    import numpy as np
    from .control.trim import SERVO_MARGIN_MIN, THRUST_MARGIN_MIN, trim

    v = _vehicle(args)
    t = trim(v, *np.radians([args.roll_deg, args.pitch_deg, args.yaw_deg]))
    out = {
        "vehicle": v.name, "feasible": t.feasible, "message": t.message,
        "alpha_deg": np.degrees(t.alpha).round(6).tolist(), "beta_deg": np.degrees(t.beta).round(6).tolist(),
        "omega_rad_s": t.omega.round(6).tolist(), "total_thrust_N": t.total_thrust,
        "thrust_to_weight": t.total_thrust / v.weight, "power_W": t.power,
        "residual_force_N": t.residual_force.tolist(), "residual_torque_Nm": t.residual_torque.tolist(),
        # margins: per rotor and the least; inf (no tilting joint, no rate limit) prints as null with its reason
        "servo_margin_deg": math.degrees(t.servo_margin),
        "servo_margins_deg": np.degrees(t.servo_margins).round(6).tolist(),
        "servo_rate_margin_rad_s": t.servo_rate_margin,
        "thrust_margin_N": t.thrust_margin, "thrust_margins_N": t.thrust_margins.round(6).tolist(),
        "total_thrust_margin_N": t.total_thrust_margin,
        "margin_thresholds": {"servo_margin_deg": math.degrees(SERVO_MARGIN_MIN),
                              "thrust_margin_N": THRUST_MARGIN_MIN * t.weight_per_rotor},
        "has_margin": t.has_margin(), "margin_reason": t.margin_reason(),
    }
    _print_json(out)
    return 0 if t.feasible else 1


def _cmd_envelope(args) -> int:
    from .envelope import MAX_POINTS, envelope_angles_deg, envelope_map
    from .errors import InputError

    v = _vehicle(args)
    grid = envelope_angles_deg(args.step_deg, args.edge_deg, args.edge_step_deg)   # refused before the folder
    if grid.size ** 2 > MAX_POINTS:
        raise InputError(f"--step-deg {args.step_deg:g} / --edge-step-deg {args.edge_step_deg:g} give {grid.size ** 2} "
                         f"attitudes; a map flies at most {MAX_POINTS} (a larger step)")
    out = _claim(args)
    emap = envelope_map(v, grid, grid, tilt_time=args.tilt_time, hold_time=args.hold_time, seed=args.seed)
    pts = emap["points"]
    count = {s: sum(q["status"] == s for q in pts) for s in ("held", "lost", "refused")}
    refused_held = sum(q["status"] == "refused" and q["held"] for q in pts)
    print(f"{'roll_deg':>8s} {'pitch_deg':>9s} {'servo_margin_deg':>16s} {'thrust_margin_N':>15s} {'status':>8s}  reason")
    for q in pts:
        print(f"{q['roll_deg']:8.1f} {q['pitch_deg']:9.1f} {q['servo_margin_deg']:16.2f} {q['thrust_margin_N']:15.3f} "
              f"{q['status']:>8s}  {q['reason']}")
    print(f"{v.name}: {len(pts)} attitudes: {count['held']} held with margin, {count['lost']} lost with margin, "
          f"{count['refused']} refused (flown anyway: {refused_held} held)")
    if out:
        from .figures import plot_envelope
        from .files import write_json

        write_json(out / "envelope.json", _strict(emap), indent=1)
        fig = plot_envelope(out / "envelope.png", emap, fmt=args.figure_format)
        _finish(out, ["envelope.json", fig.name])
    return 0 if count["lost"] == 0 else 1


def _cmd_efficiency(args) -> int:
    import numpy as np
    from .efficiency import hover_cost
    from .vehicle import Vehicle

    from .errors import InputError

    if args.roll_min_deg > args.roll_max_deg:
        raise InputError(f"--roll-min-deg {args.roll_min_deg:g} is above --roll-max-deg {args.roll_max_deg:g}; "
                         "give min <= max")
    n = int(math.floor((args.roll_max_deg - args.roll_min_deg) / args.roll_step_deg + 1e-9)) + 1
    if n > MAX_EFFICIENCY_POINTS:
        raise InputError(f"--roll-min-deg {args.roll_min_deg:g} to --roll-max-deg {args.roll_max_deg:g} in steps of "
                         f"{args.roll_step_deg:g} deg gives {n} rolls; at most {MAX_EFFICIENCY_POINTS} (a larger step)")
    out = _claim(args)
    vs = [Vehicle.from_preset(n) for n in args.presets]
    rolls = np.arange(args.roll_min_deg, args.roll_max_deg + 1e-9, args.roll_step_deg)
    rows = hover_cost(vs, rolls)
    print(f"{'vehicle':14s} {'roll_deg':>8s} {'feasible':>8s} {'T/W':>8s} {'power_W':>9s}")
    for r in rows:
        print(f"{r['vehicle']:14s} {r['roll_deg']:8.1f} {str(r['feasible']):>8s} "
              f"{r['thrust_to_weight']:8.4f} {r['power_W']:9.2f}")
    if out:
        from .figures import efficiency_figures
        from .files import write_json

        grid = np.arange(-args.map_max_deg, args.map_max_deg + 1e-9, args.map_step_deg)
        figs = efficiency_figures(out, vs, grid, grid, fmt=args.figure_format)
        write_json(out / "efficiency.json", _strict({"hover_cost": rows, **figs["data"]}), indent=1)
        _finish(out, ["efficiency.json", *(k for k in figs if k != "data")])
    return 0


def _cmd_passage(args) -> int:
    import numpy as np
    from .control.trim import trim
    from .passage import tunnel_clearance

    v = _vehicle(args)
    out = _claim(args)
    att = np.radians([args.roll_deg, args.pitch_deg, args.yaw_deg])
    t = trim(v, *att)
    res = tunnel_clearance(v, t.alpha, t.beta, args.width, args.height, roll=att[0], pitch=att[1], yaw=att[2])
    units = {"width": "width_m", "height": "height_m", "width_margin": "width_margin_m", "height_margin": "height_margin_m"}
    res = {"vehicle": v.name, "hover_feasible": t.feasible, **{units.get(k, k): val for k, val in res.items()}}
    _print_json(res)
    if out:
        from .figures import passage_figures
        from .files import write_json
        from .vehicle import Vehicle

        vs = [v] + [Vehicle.from_preset(n) for n in args.compare if n != v.name]
        figs = passage_figures(out, vs, np.arange(0.0, 90.0 + 1e-9, 5.0), args.yaw_deg, args.roll_deg or 45.0,
                               window_width=args.window_width, window_yaw_deg=args.window_yaw_deg,
                               fmt=args.figure_format)
        write_json(out / "passage.json", _strict({"fit": res, **figs["data"]}), indent=1)
        _finish(out, ["passage.json", *(k for k in figs if k != "data")])
    return 0 if res["fits"] and t.feasible else 1


def _cmd_tunnel(args) -> int:
    import numpy as np
    from pathlib import Path

    from . import figures
    from .flight import fly, tunnel_geometry, tunnel_sweep
    from .obstacles import Scene, clearance
    from .scenario import RolledTunnel
    from .vehicle import Vehicle

    out = _claim(args)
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
        from .files import write_json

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
        fig = figures.plot_clearance(out / "tunnel-clearance.png", flights.result.t, cs, labels, xs,
                                     title=f"tunnel {args.width:g} x {args.height:g} m rolled {args.roll_deg:g} deg",
                                     fmt=args.figure_format)
        files = ["tunnel.json", fig.name]
        if sweeps:
            files.append(figures.plot_tunnel_sweep(out / "tunnel-sweep.png", sweeps, fmt=args.figure_format).name)
        write_json(out / "tunnel.json", _strict({"width": args.width, "height": args.height, "roll_deg": args.roll_deg,
                                                   "yaw_deg": args.yaw_deg, "flights": rows, "sweeps": sweeps}), indent=1)
        _finish(out, files)
    return 0


def _cmd_window(args) -> int:
    import numpy as np
    from pathlib import Path

    from . import figures
    from .flight import fold_intervals, window_flight, window_passage
    from .obstacles import Scene, Window, clearance

    v = _vehicle(args)
    out = _claim(args)
    yaw = float(np.radians(args.yaw_deg))
    unfolded = window_passage(v, args.width, args.height, yaw, fold=False, step=0.005)["passes"]
    r = window_flight(v, args.width, yaw, height=args.height, seeds=args.seed)
    o = r["outcome"]
    summary = {"vehicle": v.name, "width": args.width, "height": args.height, "yaw_deg": args.yaw_deg,
               "passes_unfolded": unfolded, "folds": [{"rotor": i, "x_from": a, "x_to": b}
                                                    for i, a, b in fold_intervals(r["plan"])],
               "hover_on_three": r["plan"]["hover_on_three"], **o.summary(0)}
    _print_json(summary)
    if out:
        from .files import write_json

        res = o.result
        st, sv = res.state[0], res.servo[0]
        ok = np.all(np.isfinite(st), axis=1)
        N = v.n_arms
        c = np.full(len(st), np.nan)
        win = Scene((Window((0.0, 0.0, 1.0), args.width, args.height, thickness=0.02,
                           frame=max(2.0, 2 * max(args.width, args.height) + 0.1)),))
        c[ok] = clearance(v, win, st[ok, :3], st[ok, 3:7], sv[ok, :N], sv[ok, 2 * N:3 * N]).distance
        figs = [figures.plot_window_flight(out / "window-flight.png", res.t, st[:, 0], c, res.motor[0, :, :N],
                                           r["events"], title=f"{v.name}: rotor by rotor through a {args.width:g} m "
                                                              f"window, {args.yaw_deg:g} deg yaw", fmt=args.figure_format),
                figures.plot_window_passage(out / "window-plan.png", r["plan"], fmt=args.figure_format)]
        write_json(out / "window.json", _strict(summary), indent=1)
        _finish(out, ["window.json", *(f.name for f in figs)])
    return 0 if o.passed[0] else 1


def _setup(name: str, allocator: str):
    from .sweep import paper_level_setup, paper_setup, tuned_setup, wind_setup

    if name == "paper":
        return paper_setup()
    if name == "paper-level-mixer":
        return paper_level_setup()
    if name == "wind":
        return wind_setup(allocator)
    return tuned_setup(allocator)


def _wind(args):
    """The ``--wind`` options as a ``plant.Wind``, or None for still air."""
    if args.wind == "calm" and not any(args.wind_mean_mps) and args.wind_ramp_s == 0:
        return None
    from .plant.wind import Wind

    level = None if args.wind == "calm" else args.wind
    return Wind(mean_W=tuple(args.wind_mean_mps), turbulence="none" if level is None else "dryden", intensity=level,
                ramp_time=args.wind_ramp_s)


def _add_wind(sp) -> None:
    sp.add_argument("--wind", choices=("calm", "light", "moderate", "severe"), default="calm",
                    help="Dryden turbulence of MIL-F-8785C at W20 = 15 / 30 / 45 kt")
    sp.add_argument("--wind-mean-mps", type=_number(-100, 100, "m/s"), nargs=3, default=[0.0, 0.0, 0.0],
                    metavar=("X", "Y", "Z"), help="mean wind in the world frame, m/s")
    sp.add_argument("--wind-ramp-s", type=_number(0, 1e4, "s"), default=0.0,
                    help="time over which the mean wind grows in from 0, s (0: there from the start)")


FIGURE_FORMATS = ("png", "pdf", "svg")
"""``--figure-format`` choices (``figures.FORMATS``, not imported here: ``--help`` stays light)."""


def _add_progress(sp) -> None:
    sp.add_argument("--progress", choices=("auto", "on", "off"), default="auto",
                    help="progress on stderr for sweeps and any step over 2 s: auto shows it when stderr is a "
                         "terminal (stdout stays the results, for pipes)")


def _add_figure_format(sp) -> None:
    sp.add_argument("--figure-format", choices=FIGURE_FORMATS, default="png",
                    help="file format of the figures: png for screens, pdf or svg (vector) for papers")


def _setup_of(text: str):
    from .errors import InputError

    if text not in SETUPS:
        raise InputError(f"--setups: unknown set-up {text!r}; choose from {', '.join(SETUPS)}")
    name, _, allocator = text.partition(":")
    return _setup(name, allocator or "exact")


_WITH_FILE = ("out", "csv", "figure_format", "chunk_size", "progress")
"""Options that go with a scenario file: where and how the results are written, not what is flown."""


def _file_only(args, command: str) -> None:
    """With a scenario file every setting is the file's: an option besides ``--out`` is refused."""
    from .errors import InputError

    defaults = vars(_parser().parse_args([command]))
    given = [k for k, v in vars(args).items() if k not in _WITH_FILE + ("file", "func", "command", "claimed")
             and defaults.get(k) != v]
    if given:
        raise InputError(f"{args.file}: the scenario file sets the flight; give --{given[0].replace('_', '-')} in it "
                         f"(only {', '.join('--' + k.replace('_', '-') for k in _WITH_FILE)} go with a file)")


def _default_out(args) -> str:
    from pathlib import Path

    return args.out or f"runs/{Path(args.file).stem}"


def _write_flight(out, run, title: str, csv: bool = False, fig_format: str = "png") -> list[str]:
    """A flown scenario's files in its run folder: metrics, time series, figures, replay."""
    import numpy as np

    from . import figures
    from .files import atomic_path, write_json
    from .metrics import json_record, unit_of
    from .replay import replay_data, write_replay

    rec, res, v = run.record, run.result, run.vehicle
    metrics = json_record({k: val for k, val in rec.items() if k != "contact"})
    if "contact" in rec:
        metrics["contact"] = rec["contact"]
    units = {}
    for k, val in rec.items():
        if isinstance(val, (int, float)) and not isinstance(val, bool):
            try:
                units[k] = unit_of(k)
            except KeyError:
                units[k] = "m" if k.endswith("_m") else ("s" if k.endswith("_s") else "1")
    metrics["units"] = units
    write_json(out / "metrics.json", metrics)
    series = _write_timeseries(out, res, "%.17g", csv)          # every bit of every float
    st = res.state[0]
    ok = np.all(np.isfinite(st), axis=1)
    every = int(round(float(res.t[1] - res.t[0]) / float(run.reference.t[1] - run.reference.t[0])))
    ref = run.reference.every(every)
    figs = figures.plot_flight(out / "attitude.png", out / "position.png", ref, st, title=title, status=rec["status"],
                               exit_time=rec.get("exit_time_s", rec.get("time_s")), fmt=fig_format)
    N = v.n_arms
    scene = None
    if run.scenario.reference.kind != "paper":
        from .scenariofile import waypoint_scenario
        scene = waypoint_scenario(run.scenario, v).obstacles
    write_replay(out / "replay.html", replay_data(v, res.t[ok], st[ok], res.servo[0, ok, :N],
                                                  res.servo[0, ok, 2 * N:3 * N], ref.p_W[:len(st)][ok[:len(ref.p_W)]],
                                                  omega=res.motor[0, ok, :N], scene=scene, contact=rec.get("contact")),
                 title=title)
    return ["metrics.json", *series, *(f.name for f in figs), "replay.html"]


def _cmd_run_file(args) -> int:
    from pathlib import Path

    from .errors import InputError
    from .files import claim_run_folder, mark_complete, write_text
    from .scenariofile import load_scenario, resolve, run_scenario, scenario_toml

    _file_only(args, "run")
    sc = load_scenario(args.file)
    if sc.sweep is not None:
        raise InputError(f"{args.file}: has sweep axes ({', '.join(sc.sweep.axes)}); fly it with tiltcopter sweep "
                         f"{args.file}")
    text = scenario_toml(resolve(sc))
    out, taken = claim_run_folder(Path(_default_out(args)))
    args.claimed = out
    if taken is not None:
        print(f"{taken} holds another run: this one writes to {out}")
    prog = _progress(args)
    with prog.step(f"flying {sc.name}"):
        run = run_scenario(sc, origin=str(args.file))
    with prog.step("writing the run folder"):
        write_text(out / "scenario.toml", text)
        files = ["scenario.toml"] + _write_flight(out, run, f"{run.vehicle.name}: {sc.name}", args.csv,
                                                  args.figure_format)
        mark_complete(out, files)
    rec = run.record
    print(f"{run.vehicle.name}, {sc.name}: {rec['status']}"
          + (f", stable={rec['stable']}" if "stable" in rec else f", passed={rec['passed']}"))
    print(f"max position error {_mm(rec.get('max_position_error_m'))} mm, "
          f"max attitude error {_mm(rec.get('max_attitude_error_rad'))} mrad")
    print(f"run folder: {out} ({', '.join(files)}, complete.json)")
    print()
    _run_summary(rec)
    return 0 if rec.get("stable", rec.get("passed")) else 1


def _cmd_sweep_file(args) -> int:
    from pathlib import Path

    from .errors import InputError
    from .scenariofile import load_scenario, sweep_points, sweep_to_folder

    _file_only(args, "sweep")
    sc = load_scenario(args.file)
    if sc.sweep is None:
        raise InputError(f"{args.file}: has no [sweep.axes]; fly it with tiltcopter sweep {args.file}, or add axes")
    sweep_points(sc, str(args.file))                   # every point validated before a folder is claimed

    def claimed(out, taken):
        args.claimed = out
        if taken is not None:
            print(f"{taken} holds another run: this one writes to {out}")

    prog = _progress(args)
    with prog.bar(0, "sweep", "chunks") as bar:
        def progress(done, total):
            bar.total = total
            bar.update(done)
        out, recs, resumed, _ = sweep_to_folder(sc, Path(_default_out(args)), str(args.file),
                                                chunk_size=args.chunk_size, progress=progress, claimed=claimed)
    names = list(recs[0]["point"])
    _print_table([*names, "status", "max pos mm", "max att mrad"],
                 [[*(r["point"][n] for n in names), r["status"], _mm(r.get("max_position_error_m")),
                   _mm(r.get("max_attitude_error_rad"))] for r in recs])
    chunks = f" ({resumed} finished chunks read back from an interrupted run)" if resumed else ""
    print(f"{len(recs)} points; run folder: {out} (scenario.toml, sweep.json, sweep.parquet, complete.json){chunks}")
    print()
    _sweep_summary(recs, names[0] if len(names) > 1 else None, lambda r: r["point"].get(names[0]))
    return 0


def _cmd_run(args) -> int:
    if args.file:
        return _cmd_run_file(args)
    args.out = args.out or "runs/paper-manoeuvre"
    return _cmd_run_manoeuvre(args)


def _manoeuvre_scenario_toml(args, wind) -> str | None:
    """The paper's manoeuvre as ``tiltcopter run`` flies it, as a resolved scenario file (the
    vehicle inline): ``tiltcopter run FOLDER/scenario.toml`` flies it again, bit for bit.  None for
    the wind set-up, whose disturbance observer a scenario file does not describe."""
    from pathlib import Path

    from .scenariofile import resolve, scenario_from_dict, scenario_toml

    if args.setup == "wind":
        return None
    data = {"name": "paper manoeuvre", "seed": args.seed,
            "vehicle": {"file": str(Path(args.toml).resolve())} if args.toml else {"preset": args.preset},
            "controller": {"setup": args.setup, "allocator": args.allocator},
            "reference": {"kind": "paper", "roll_deg": args.roll_deg},
            "sensors": {"enabled": True, "noise": not args.no_noise},
            "plant": {"servo_reaction": args.servo_reaction, "gyroscopic": args.gyroscopic,
                      "moving_mass": args.moving_mass}}
    if wind is not None:
        data["wind"] = wind.model_dump(mode="json")
    return scenario_toml(resolve(scenario_from_dict(data)))


def _cmd_run_manoeuvre(args) -> int:
    import numpy as np
    from pathlib import Path

    from . import figures
    from .files import atomic_path, claim_run_folder, json_safe, mark_complete, release_run_folder, write_json, write_text
    from .metrics import json_record, unit_of
    from .replay import replay_data, write_replay
    from .scenario import PaperManoeuvre
    from .sweep import roll_sweep

    v = _vehicle(args)
    setup = _setup(args.setup, args.allocator)
    wind = _wind(args)
    out, taken = claim_run_folder(Path(args.out))      # before any computing: a bad --out costs nothing
    if taken is not None:
        print(f"{taken} holds another run: this one writes to {out}")
    prog = _progress(args)
    try:
        with prog.step("flying the paper's manoeuvre"):
            recs, results = roll_sweep(v, [args.roll_deg], [setup], noise=not args.no_noise, seed=args.seed,
                                       servo_reaction=args.servo_reaction, gyroscopic=args.gyroscopic,
                                       moving_mass=args.moving_mass, wind=wind, return_results=True)
    except BaseException:
        release_run_folder(out)                        # nothing written: the name is free again
        raise
    rec, res = recs[0], results[setup.name]
    m = PaperManoeuvre(math.radians(args.roll_deg))
    scenario = {"vehicle": v.name, "vehicle_source": v.source, "roll_deg": args.roll_deg, "setup": setup.name,
                "allocator": setup.allocator, "noise": not args.no_noise, "seed": args.seed,
                "servo_reaction": args.servo_reaction, "gyroscopic": args.gyroscopic, "moving_mass": args.moving_mass,
                "wind": None if wind is None else wind.model_dump(mode="json"),
                "manoeuvre": {k: getattr(m, k) for k in ("roll_time", "hold_time", "move_time", "settle_time",
                                                          "distance", "heading", "start_W")},
                "controller": setup.config(v).model_dump(mode="json")}
    scenario, nulls = json_safe(scenario)
    if nulls:
        scenario["null_reasons"] = nulls
    with prog.step("writing the run folder"):
        write_json(out / "scenario.json", scenario)
        as_file = _manoeuvre_scenario_toml(args, wind)
        if as_file is not None:
            write_text(out / "scenario.toml", as_file)
        metrics = json_record(rec)
        metrics["units"] = {k: unit_of(k) for k, val in rec.items() if not isinstance(val, (str, bool))}
        write_json(out / "metrics.json", metrics)
        series = _write_timeseries(out, res, "%.9g", args.csv)
        st = res.state[0]
        ok = np.all(np.isfinite(st), axis=1)
        ref = m.sample(float(res.t[1] - res.t[0]))
        figs = figures.plot_flight(out / "attitude.png", out / "position.png", ref, st,
                                   title=f"{v.name}, roll {args.roll_deg:g} deg, {setup.name}", status=rec["status"],
                                   exit_time=rec["exit_time_s"], fmt=args.figure_format)
        N = v.n_arms
        write_replay(out / "replay.html", replay_data(v, res.t[ok], st[ok], res.servo[0, ok, :N],
                                                      res.servo[0, ok, 2 * N:3 * N], ref.p_W[:len(st)],
                                                      omega=res.motor[0, ok, :N]),
                     title=f"{v.name}: roll {args.roll_deg:g} deg, {setup.name}")
        files = ["scenario.json", *(["scenario.toml"] if as_file is not None else []), "metrics.json", *series,
                 *(f.name for f in figs), "replay.html"]
        mark_complete(out, files)
    print(f"{v.name}, roll {args.roll_deg:g} deg, {setup.name}: {rec['status']}, stable={rec['stable']}")
    print(f"max position error {_mm(rec['max_position_error_m'])} mm, "
          f"max attitude error {_mm(rec['max_attitude_error_rad'])} mrad")
    for ph in ("roll", "translate"):
        if f"rms_{ph}_roll" in rec:
            print(f"  phase {ph:9s}: RMS roll/pitch/yaw "
                  + "/".join(f"{1e3 * rec[f'rms_{ph}_{a}']:.2f}" for a in ("roll", "pitch", "yaw"))
                  + " mrad, RMS x/y/z " + "/".join(f"{1e3 * rec[f'rms_{ph}_{a}']:.2f}" for a in "xyz") + " mm")
    print(f"run folder: {out} ({', '.join(files)}, complete.json)")
    print()
    _run_summary(rec)
    return 0 if rec["stable"] else 1


def _progress(args):
    from .progress import Progress

    return Progress(getattr(args, "progress", "off"))


def _mm(x) -> str:
    """m or rad as mm or mrad with two decimals; ``-`` for null (the flight stopped early)."""
    return "-" if x is None or not math.isfinite(x) else f"{1e3 * x:.2f}"


def _print_table(headers, rows) -> None:
    """A plain text table on stdout: the first column left-aligned, the others right-aligned."""
    cells = [[str(h) for h in headers]] + [[str(c) for c in r] for r in rows]
    widths = [max(len(r[i]) for r in cells) for i in range(len(headers))]
    for r in cells:
        print("  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(r, widths))).rstrip())


def _sweep_summary(recs, name, key) -> None:
    """The summary table closing a sweep: per group (``key`` of a record; one group without
    ``name``), the points, how many ended early, how many are stable (or passed), and the median
    and worst largest errors of the finished flights."""
    import statistics

    groups: dict = {}
    for r in recs:
        groups.setdefault(key(r) if name else "all", []).append(r)
    rows = []
    for g, rs in groups.items():
        fin = [r for r in rs if r.get("status") == "finished"]
        good = sum(bool(r.get("stable", r.get("passed", False))) for r in rs)

        def stat(f, k):
            vals = [r[k] for r in fin if r.get(k) is not None]
            return _mm(f(vals)) if vals else "-"
        rows.append([g, len(rs), len(rs) - len(fin), good,
                     stat(statistics.median, "max_position_error_m"), stat(max, "max_position_error_m"),
                     stat(statistics.median, "max_attitude_error_rad"), stat(max, "max_attitude_error_rad")])
    print("summary (errors: the largest of each finished flight)")
    _print_table([name or "sweep", "points", "ended early", "stable/passed", "median pos mm", "worst pos mm",
                  "median att mrad", "worst att mrad"], rows)


def _run_summary(rec) -> None:
    """The summary table closing a run: per phase of the reference (and all), RMS and largest
    position (mm) and attitude (mrad) errors."""
    phases = [k[len("rms_"):-len("_position")] for k in rec if k.startswith("rms_") and k.endswith("_position")]
    rows = [[ph, _mm(rec.get(f"rms_{ph}_position")), _mm(rec.get(f"max_{ph}_position")),
             _mm(rec.get(f"rms_{ph}_attitude")), _mm(rec.get(f"max_{ph}_attitude"))] for ph in phases]
    if "all" not in phases:
        rows.append(["all", "-", _mm(rec.get("max_position_error_m")), "-", _mm(rec.get("max_attitude_error_rad"))])
    print("summary")
    _print_table(["phase", "RMS pos mm", "max pos mm", "RMS att mrad", "max att mrad"], rows)


def _cmd_sweep(args) -> int:
    if args.file:
        return _cmd_sweep_file(args)
    args.out = args.out or "sweep.json"
    return _cmd_roll_sweep(args)


def _cmd_roll_sweep(args) -> int:
    import numpy as np

    from .errors import InputError
    from .files import check_output_file
    from .sweep import roll_sweep_to_file

    n = int(math.floor(2 * args.max_deg / args.step_deg + 1e-9)) + 1
    if n > MAX_SETPOINTS:
        raise InputError(f"--max-deg {args.max_deg:g} with --step-deg {args.step_deg:g} gives {n} set-points; "
                         f"a sweep flies at most {MAX_SETPOINTS} (give a larger --step-deg)")
    setups = [_setup_of(s) for s in args.setups]
    names = [s.name for s in setups]
    if len(set(names)) != len(names):
        raise InputError(f"--setups names a set-up twice ({', '.join(args.setups)}; tuned is tuned:exact); give each once")
    out = check_output_file(args.out)                  # before any computing
    v = _vehicle(args)
    rolls = np.arange(-args.max_deg, args.max_deg + 1e-9, args.step_deg)
    client = None
    if args.scheduler:
        try:
            from distributed import Client
        except ImportError:
            raise InputError("--scheduler needs dask.distributed: pip install 'tiltcopter[cluster]'") from None
        try:
            client = Client(args.scheduler, timeout=30)
        except (OSError, TimeoutError, ValueError, TypeError) as e:
            raise InputError(f"--scheduler {args.scheduler!r}: cannot reach it ({_one_line(e)})") from None
    total = len(setups) * -(-len(rolls) // args.chunk_size)
    try:
        with _progress(args).bar(total, "sweep", "chunks") as bar:
            recs, resumed, _ = roll_sweep_to_file(out, v, rolls, setups, chunk_size=args.chunk_size,
                                                  noise=not args.no_noise, seed=args.seed, wind=_wind(args),
                                                  client=client, progress=lambda done, _: bar.update(done))
    finally:
        if client is not None:
            client.close()
    _print_table(["setup", "roll_deg", "stable", "max pos mm", "max att mrad"],
                 [[r["setup"], f"{r['roll_deg']:.1f}", r["stable"], _mm(r["max_position_error_m"]),
                   _mm(r["max_attitude_error_rad"])] for r in recs])
    chunks = f" ({resumed} finished chunks read back from an interrupted run)" if resumed else ""
    from .tables import write_records

    table = write_records(out.with_suffix(".parquet" if out.suffix != ".parquet" else ".records.parquet"), recs)
    print(f"{len(recs)} records in {out} and {table}{chunks}")
    print()
    _sweep_summary(recs, "setup", lambda r: r["setup"])
    return 0


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="tiltcopter", description="Model, simulate, control and analyse multirotors with tilting "
                                                "rotors: each command prints JSON or a short table; angles in deg.",
                epilog="`tiltcopter` alone flies the paper's manoeuvre (`tiltcopter run`); "
                       "`tiltcopter COMMAND --help` for a command's options")
    p.add_argument("--version", action="version", version=f"%(prog)s {_version()}",
                   help="print the version and exit")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    sp = sub.add_parser("run", help="fly a scenario file, or the paper's manoeuvre (roll, then 1 m at 45 deg), "
                                    "and write a run folder")
    sp.add_argument("file", nargs="?", help="a scenario TOML file (see `tiltcopter schema scenario`); without it the "
                                            "options below set the paper's manoeuvre")
    _add_vehicle(sp)
    sp.add_argument("--roll-deg", type=_number(-90, 90, "deg"), default=45.0, help="roll set-point, deg")
    sp.add_argument("--setup", choices=("tuned", "wind", "paper", "paper-level-mixer"), default="tuned",
                    help="our controller, ours for wind (its disturbance observer on), or the paper's scheme "
                         "(with the level vehicle's mixer)")
    sp.add_argument("--allocator", choices=("exact", "constrained"), default="exact",
                    help="allocator of the tuned and wind set-ups")
    sp.add_argument("--no-noise", action="store_true", help="sensors without noise")
    sp.add_argument("--servo-reaction", action=argparse.BooleanOptionalAction, default=True,
                    help="the servos' reaction torque on the body (off: as the paper's analysis)")
    sp.add_argument("--gyroscopic", action=argparse.BooleanOptionalAction, default=True,
                    help="the spinning rotors' gyroscopic torque (off: as the paper's analysis)")
    sp.add_argument("--moving-mass", action=argparse.BooleanOptionalAction, default=False,
                    help="the joints' moving parts move the centre of mass and the inertia (the vehicle file's "
                         "[arm.alpha.part], [arm.beta.part]; they replace the servo reaction)")
    sp.add_argument("--seed", type=_SEED, default=0, help="seed of the sensor noise and the turbulence")
    sp.add_argument("--out", help="run folder (default runs/paper-manoeuvre, with a file runs/<its name>; if it "
                                  "holds another run: <out>-2, ...)")
    sp.add_argument("--csv", action="store_true", help="also write the time series as timeseries.csv (Parquet always)")
    _add_figure_format(sp)
    _add_progress(sp)
    _add_wind(sp)
    sp.set_defaults(func=_cmd_run)

    sp = sub.add_parser("sweep", help="a scenario file's sweep axes, or the manoeuvre over roll set-points, per "
                                      "set-up (Figs. 15-16)")
    sp.add_argument("file", nargs="?", help="a scenario TOML file with [sweep.axes]; without it the options below "
                                            "set the roll sweep")
    _add_vehicle(sp)
    sp.add_argument("--setups", nargs="+", default=["paper", "tuned:exact"], metavar="SETUP",
                    help=f"controller set-ups, each flown over every set-point: {', '.join(SETUPS)}")
    sp.add_argument("--step-deg", type=_number(0.01, 180, "deg"), default=5.0, help="step between roll set-points, deg")
    sp.add_argument("--max-deg", type=_number(0, 90, "deg"), default=90.0,
                    help="roll set-points from -this to +this, deg")
    sp.add_argument("--no-noise", action="store_true", help="sensors without noise")
    sp.add_argument("--seed", type=_SEED, default=0, help="seed of the first set-point; the i-th gets seed + i")
    sp.add_argument("--out", help="JSON file (default sweep.json); finished chunks are kept in <out>.parts/ so "
                                  "that the same command resumes; with a file, a run folder (default runs/<its name>; "
                                  "the same command resumes an interrupted one)")
    sp.add_argument("--chunk-size", type=_count(1, MAX_SETPOINTS, "set-points a chunk"), default=8,
                    help="set-points (with a file: points) flown and saved together; an interrupted sweep loses at "
                         "most the chunks in flight")
    sp.add_argument("--scheduler", help="dask.distributed scheduler address: fly the chunks on a cluster")
    _add_progress(sp)
    _add_wind(sp)
    sp.set_defaults(func=_cmd_sweep)

    sp = sub.add_parser("schema", help="print the JSON Schema of vehicle or scenario files")
    sp.add_argument("kind", choices=("vehicle", "scenario"), help="which files")
    sp.add_argument("--out", help="write it to this .json file instead of printing it")
    sp.set_defaults(func=_cmd_schema)

    sp = sub.add_parser("warm", help="compile the engine's kernels for this machine now (once; then cached)")
    sp.set_defaults(func=_cmd_warm)
    sp = sub.add_parser("presets", help="list the shipped vehicles")
    sp.set_defaults(func=_cmd_presets)

    sp = sub.add_parser("trim", help="least-power hover inputs at an attitude")
    _add_vehicle(sp)
    for a in ("roll", "pitch", "yaw"):
        sp.add_argument(f"--{a}-deg", type=_number(-360, 360, "deg"), default=0.0, help=f"{a} of the hover, deg")
    sp.set_defaults(func=_cmd_trim)

    sp = sub.add_parser("envelope", help="where trim has margin and a closed-loop hold holds, over roll x pitch")
    _add_vehicle(sp)
    sp.add_argument("--step-deg", type=_number(1, 90, "deg"), default=15.0, help="grid step over -90..90 deg")
    sp.add_argument("--edge-deg", type=_number(0, 90, "deg"), default=75.0, help="beyond +-this the grid is finer, deg")
    sp.add_argument("--edge-step-deg", type=_number(0.5, 90, "deg"), default=5.0, help="the finer step, deg")
    sp.add_argument("--tilt-time", type=_number(0.1, 60, "s"), default=2.0, help="time to tilt from level, s")
    sp.add_argument("--hold-time", type=_number(0.1, 60, "s"), default=2.0, help="time held at the attitude, s")
    sp.add_argument("--seed", type=_SEED, default=0, help="seed of the sensor noise")
    sp.add_argument("--out", help="run folder: envelope.json and envelope.png")
    _add_figure_format(sp)
    sp.set_defaults(func=_cmd_envelope)

    sp = sub.add_parser("efficiency", help="hover thrust and power per architecture against roll (Sec. 2.4)")
    sp.add_argument("--presets", nargs="+", default=["double-tilt", "single-tilt", "traditional"], metavar="PRESET",
                    help="vehicles compared (see `tiltcopter presets`)")
    sp.add_argument("--roll-min-deg", type=_number(-90, 90, "deg"), default=0.0, help="least roll of the table, deg")
    sp.add_argument("--roll-max-deg", type=_number(-90, 90, "deg"), default=60.0, help="largest roll of the table, deg")
    sp.add_argument("--roll-step-deg", type=_number(0.01, 180, "deg"), default=15.0, help="roll step of the table, deg")
    sp.add_argument("--out", help="run folder for Fig. 5, the roll x pitch hover maps and efficiency.json")
    sp.add_argument("--map-max-deg", type=_number(0, 90, "deg"), default=60.0,
                    help="hover maps over +-this roll and pitch, deg")
    sp.add_argument("--map-step-deg", type=_number(0.5, 90, "deg"), default=5.0, help="grid step of the hover maps, deg")
    _add_figure_format(sp)
    sp.set_defaults(func=_cmd_efficiency)

    sp = sub.add_parser("passage", help="does the vehicle, hovering at an attitude, fit a tunnel (Sec. 3)?")
    _add_vehicle(sp)
    sp.add_argument("--width", type=_number(0, 1000, "m", lo_open=True), required=True, help="tunnel width, m")
    sp.add_argument("--height", type=_number(0, 1000, "m", lo_open=True), required=True, help="tunnel height, m")
    for a, d in (("roll", 0.0), ("pitch", 0.0), ("yaw", 45.0)):
        sp.add_argument(f"--{a}-deg", type=_number(-360, 360, "deg"), default=d, help=f"{a} of the hover, deg")
    sp.add_argument("--out", help="run folder for Figs. 8 (against tunnel roll; the cross-sections at --roll-deg, "
                                  "else 45) and 11, and passage.json")
    sp.add_argument("--compare", nargs="*", default=["double-tilt", "single-tilt", "traditional"], metavar="PRESET",
                    help="presets drawn beside the vehicle in Fig. 8")
    sp.add_argument("--window-width", type=_number(0.0, 20.0, "m", lo_open=True), default=0.43,
                    help="window of the rotor-by-rotor plan (Sec. 3.2, exact geometry), m")
    sp.add_argument("--window-yaw-deg", type=_number(-360, 360, "deg"), default=40.0, help="yaw of that plan, deg")
    _add_figure_format(sp)
    sp.set_defaults(func=_cmd_passage)

    sp = sub.add_parser("tunnel", help="fly the presets through a tunnel rolled about its axis (Sec. 3.1)")
    sp.add_argument("--width", type=_number(0.0, 20.0, "m", lo_open=True), default=0.5, help="tunnel width, m")
    sp.add_argument("--height", type=_number(0.0, 20.0, "m", lo_open=True), default=0.2, help="tunnel height, m")
    sp.add_argument("--roll-deg", type=_number(-360, 360, "deg"), default=45.0, help="tunnel roll about its axis, deg")
    sp.add_argument("--yaw-deg", type=_number(-360, 360, "deg"), default=45.0,
                    help="vehicle yaw about z_B in the tunnel, deg")
    sp.add_argument("--presets", nargs="+", default=["double-tilt", "single-tilt", "traditional"], metavar="PRESET",
                    help="vehicles flown (see `tiltcopter presets`)")
    sp.add_argument("--seed", type=_SEED, default=0, help="seed of the sensor noise")
    sp.add_argument("--sweep", action="store_true", help="also find the narrowest height and width each passes")
    sp.add_argument("--sweep-step-mm", type=_number(0.1, 1000.0, "mm"), default=5.0, help="size step of the sweep, mm")
    sp.add_argument("--sweep-other", type=_number(0.0, 20.0, "m", lo_open=True), default=0.6,
                    help="the dimension not swept, m")
    sp.add_argument("--out", help="run folder: tunnel.json, tunnel-clearance.png (and tunnel-sweep.png)")
    _add_figure_format(sp)
    sp.set_defaults(func=_cmd_tunnel)

    sp = sub.add_parser("window", help="fly rotor by rotor through a narrow window (Sec. 3.2)")
    _add_vehicle(sp)
    sp.add_argument("--width", type=_number(0.0, 20.0, "m", lo_open=True), default=0.42, help="window width, m")
    sp.add_argument("--height", type=_number(0.0, 20.0, "m", lo_open=True), default=0.5, help="window height, m")
    sp.add_argument("--yaw-deg", type=_number(-360, 360, "deg"), default=37.5, help="vehicle yaw about z_B, deg")
    sp.add_argument("--seed", type=_SEED, default=0, help="seed of the sensor noise")
    sp.add_argument("--out", help="run folder: window.json, window-flight.png, window-plan.png")
    _add_figure_format(sp)
    sp.set_defaults(func=_cmd_window)
    for choice in sub._choices_actions:                # a command's own --help opens with what it does
        sub.choices[choice.dest].description = choice.help
    return p


def _quiet_stdout() -> None:
    """After a closed pipe (``tiltcopter ... | head``): send what is left to /dev/null, so that
    Python's flush at exit raises nothing either."""
    try:
        if sys.stdout is sys.__stdout__ and sys.stdout is not None:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
            os.close(devnull)
    except (OSError, ValueError):
        pass


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


DEFAULT_COMMAND = ["run"]
"""What ``tiltcopter`` alone does (the console script and ``python -m tiltcopter`` alike): the paper's manoeuvre."""


def main(argv: list[str] | None = None) -> int:
    """Run one command (``sys.argv[1:]`` by default; none given: ``DEFAULT_COMMAND``); returns the
    exit status (0 done, 1 a negative answer, 2 refused input, 3 an internal error, 130
    interrupted).  Never ends in a traceback."""
    argv = list(sys.argv[1:] if argv is None else argv) or list(DEFAULT_COMMAND)
    try:
        code = _main(argv)
        if sys.stdout is not None:
            sys.stdout.flush()                 # a closed pipe shows here, not in Python's flush at exit
        return code
    except BrokenPipeError:
        _quiet_stdout()
        return 1
    except KeyboardInterrupt:
        print("tiltcopter: interrupted; a sweep run again with the same arguments resumes", file=sys.stderr)
        return 130


def _run(args) -> int:
    """The command; a run folder it claimed is given back if it fails before writing."""
    try:
        return args.func(args)
    except BaseException:
        if getattr(args, "claimed", None) is not None:
            from .files import release_run_folder

            release_run_folder(args.claimed)       # nothing written: the name is free again
        raise


def _main(argv) -> int:
    try:
        args = _parser().parse_args(argv)      # before any heavy import: --help answers at once
    except _Usage as e:
        print(_one_line(e), file=sys.stderr)
        return 2
    except SystemExit as e:                    # --help, --version
        return int(e.code or 0)
    from .errors import TiltcopterError

    where = f"tiltcopter {args.command}"
    try:
        return _run(args)
    except (TiltcopterError, ValueError) as e:
        print(f"{where}: {_one_line(e)}", file=sys.stderr)
        return 2
    except MemoryError:
        print(f"{where}: out of memory; ask for less (fewer set-points, a shorter flight)", file=sys.stderr)
        return 2
    except (BrokenPipeError, KeyboardInterrupt):
        raise
    except OSError as e:
        print(f"{where}: {_one_line(e.strerror or e)}{f' ({e.filename})' if e.filename else ''}", file=sys.stderr)
        return 2
    except Exception as e:  # noqa: BLE001 - the one place a bug is turned into a line, not a traceback
        if os.environ.get("TILTCOPTER_DEBUG"):
            raise
        print(f"{where}: internal error ({type(e).__name__}: {_one_line(e)}); please report it "
              "(TILTCOPTER_DEBUG=1 shows the traceback)", file=sys.stderr)
        return 3


if __name__ == "__main__":
    raise SystemExit(main())
