"""Figures of the paper's analyses (Figs. 5, 8, 11), of Sec. 5 (Figs. 13-16) and an allocator comparison, as PNG files."""

from __future__ import annotations

from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np

__all__ = ["plain", "plot_flight", "plot_attitude", "plot_position", "plot_rms_sweep", "plot_allocator_comparison",
           "plot_fig5", "plot_hover_maps", "plot_tunnel_section", "plot_window", "efficiency_figures", "passage_figures",
           "plot_clearance", "plot_tunnel_sweep", "plot_window_passage", "plot_window_flight", "plot_envelope"]


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plain(text) -> str:
    """``text`` as matplotlib shows it literally: ``$`` escaped, so user text (a vehicle's name)
    never starts mathtext (which could fail to parse or render markup)."""
    return str(text).replace("$", "\\$")


FORMATS = ("png", "pdf", "svg")
"""File formats the figures are written in (``fmt=``, ``--figure-format``)."""
MAX_POINTS = 2000
"""Most samples drawn per line of a time-series figure: a longer series is thinned to the
extrema of as many time buckets (``decimate``), which looks the same at any print size."""


def _figure(figsize):
    """A figure on the Agg canvas without pyplot (no figure manager, nothing to close)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize)
    FigureCanvasAgg(fig)
    return fig


def decimate(t, y, max_points: int = MAX_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """``(t, y)`` with at most about ``max_points`` samples: the first and last, and in each of
    ``max_points // 2`` equal index buckets the samples of its least and its largest ``y``, in
    time order, so every peak and trough stays drawn.  Shorter series come back as they are."""
    t, y = np.asarray(t), np.asarray(y)
    n = len(t)
    if n <= max_points:
        return t, y
    buckets = max(1, max_points // 2)
    edges = np.linspace(0, n, buckets + 1).astype(np.int64)
    bucket = np.repeat(np.arange(buckets), np.diff(edges))
    lo_y = np.where(np.isnan(y), np.inf, y)
    hi_y = np.where(np.isnan(y), -np.inf, y)
    lo = np.minimum.reduceat(lo_y, edges[:-1])[bucket]
    hi = np.maximum.reduceat(hi_y, edges[:-1])[bucket]

    def first_in_bucket(i):
        b = bucket[i]
        return i[np.r_[True, b[1:] != b[:-1]]]

    keep = np.unique(np.r_[0, n - 1, first_in_bucket(np.flatnonzero(lo_y == lo)),
                           first_in_bucket(np.flatnonzero(hi_y == hi))])
    return t[keep], y[keep]


_PHASE_NAMES = {"translate": "translation"}
"""How a phase of the reference is named on a figure, where its name is a verb."""


def phase_spans(ref) -> list[tuple[str, float, float]]:
    """The phases of a ``scenario.Reference`` as ``(name, start, end)`` (s), in order: one span
    per run of ``ref.phase``, and, where the last phase ends at rest after moving, that rest as
    its own ``hold`` (the paper's manoeuvre: roll, translation, hold).  Times come from the
    reference's samples, so any manoeuvre timing is labelled where it is."""
    t, phase = np.asarray(ref.t), np.asarray(ref.phase)
    if len(t) == 0:
        return []
    cuts = np.flatnonzero(np.diff(phase)) + 1
    starts, ends = np.r_[0, cuts], np.r_[cuts, len(t)]
    spans = [(str(ref.phases[phase[a]]) if phase[a] < len(ref.phases) else f"phase {phase[a]}", a, b)
             for a, b in zip(starts, ends)]
    moving = (np.linalg.norm(ref.v_W, axis=1) > 1e-9) | (np.linalg.norm(ref.omega_B, axis=1) > 1e-9)
    name, a, b = spans[-1]
    mv = np.flatnonzero(moving[a:b])
    if mv.size and mv[-1] + 1 < b - a - 1:            # moved, then rests for more than a sample
        rest = a + mv[-1] + 1
        spans[-1:] = [(name, a, rest), ("hold", rest, b)]
    out = []
    for k, (name, a, b) in enumerate(spans):
        end = t[spans[k + 1][1]] if k + 1 < len(spans) else t[b - 1]
        out.append((_PHASE_NAMES.get(name, name), float(t[a]), float(end)))
    return out


def _spans_of(t, phase, phases) -> list[tuple[str, float, float]]:
    """``phase_spans`` of bare arrays: the runs of ``phase`` named by ``phases`` (or numbered)."""
    from types import SimpleNamespace

    t = np.asarray(t)
    names = tuple(phases) if phases is not None else tuple(f"phase {i}" for i in range(int(np.max(phase)) + 1))
    z = np.zeros((len(t), 3))
    return phase_spans(SimpleNamespace(t=t, phase=np.asarray(phase), phases=names, v_W=z, omega_B=z))


def _draw_phases(axes, spans) -> None:
    """Each phase shaded (alternately) on every axis, its name on the top axis, a dotted line at
    each change."""
    for k, (name, a, b) in enumerate(spans):
        for ax in axes:
            if k % 2:
                ax.axvspan(a, b, color="0.93", lw=0, zorder=0, gid="phase")
            if k:
                ax.axvline(a, color="0.55", lw=0.8, ls=":", zorder=1, gid="phase")
        axes[0].text(0.5 * (a + b), 1.01, name, transform=axes[0].get_xaxis_transform(), ha="center", va="bottom",
                     fontsize=8, color="0.3", gid="phase")


def _last_finite(t, y) -> int | None:
    ok = np.flatnonzero(np.all(np.isfinite(y), axis=-1) if y.ndim > 1 else np.isfinite(y))
    return int(ok[-1]) if ok.size else None


def _draw_exit(axes, t, ys, status, exit_time) -> None:
    """Where a flight ended early: a red dashed line at ``exit_time`` on every axis, a cross on
    each flight line at its last sample and the status by the top one."""
    te = float(exit_time) if exit_time is not None and np.isfinite(exit_time) else None
    for ax, y in zip(axes, ys):
        k = _last_finite(t, y) if y is not None else None
        if te is None and k is not None:
            te = float(t[k])
        if te is not None:
            ax.axvline(te, color="tab:red", lw=1.0, ls="--", zorder=3, gid="exit")
        if k is not None:
            ax.plot([t[k]], [y[k]], "x", color="tab:red", ms=7, mew=1.6, zorder=4, gid="exit",
                    label=f"exit: {status}")
    if te is not None:
        axes[0].annotate(f"{status} at {te:.2f} s", (te, 0.0), xycoords=axes[0].get_xaxis_transform(),
                         xytext=(4, 4), textcoords="offset points", ha="left", va="bottom", fontsize=8,
                         color="tab:red", gid="exit")


def _time_series_figure(t, y, y_ref, names, unit, scale, err, err_unit, spans, title, status, exit_time,
                        max_points):
    """Rows of flight against reference (``y``, ``y_ref`` (T, 3) times ``scale``, in ``unit``) and
    a last row of the errors ``err`` (label -> (T,) already in ``err_unit``; the first is the
    norm, its maximum marked)."""
    fig = _figure((8.6, 8.0))
    axes = fig.subplots(4, 1, sharex=True, gridspec_kw={"height_ratios": (1, 1, 1, 1.25)})
    t = np.asarray(t, dtype=float)
    for i, (ax, name) in enumerate(zip(axes, names)):
        ax.plot(*decimate(t, scale * y_ref[:, i], max_points), "-", color="tab:red", lw=1.3, label="reference")
        ax.plot(*decimate(t, scale * y[:, i], max_points), "-", color="tab:blue", lw=0.9, label="flight")
        ax.set_ylabel(f"{name} [{unit}]")
    ax = axes[3]
    colours = ("k", "tab:orange", "tab:green", "tab:purple")
    for (label, e), col in zip(err.items(), colours):
        first = col == "k"
        ax.plot(*decimate(t, e, max_points), "-", color=col, lw=1.1 if first else 0.7, label=label,
                gid="error" if first else "error-axis")
    norm_label, norm = next(iter(err.items()))
    k = int(np.nanargmax(np.abs(norm))) if np.any(np.isfinite(norm)) else None
    if k is not None:
        ax.plot([t[k]], [norm[k]], "o", color="k", ms=4, gid="max",
                label=f"max {norm[k]:.2f} {err_unit} at {t[k]:.2f} s")
    ax.set_ylabel(f"error [{err_unit}]")
    axes[-1].set_xlabel("t [s]")
    early = status is not None and str(status).lower() != "finished"
    if early:
        _draw_exit(axes, t, [scale * y[:, 0], scale * y[:, 1], scale * y[:, 2], norm], str(status).lower(), exit_time)
    _draw_phases(axes, spans)
    from matplotlib.ticker import MaxNLocator

    for ax in axes:
        ax.yaxis.set_major_locator(MaxNLocator(5))      # fewer ticks to draw, as readable
        ax.grid(alpha=0.25, lw=0.5)
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7, frameon=False, borderaxespad=0.0)
    axes[0].set_xlim(t[0], t[-1])
    if title:
        fig.suptitle(plain(title), fontsize=10)
    fig.subplots_adjust(left=0.09, right=0.76, bottom=0.07, top=0.92 if title else 0.95, hspace=0.12)
    return fig


def _errors(p, q, ref_p, ref_q, which: str) -> dict[str, np.ndarray]:
    from .metrics import tracking_errors
    from types import SimpleNamespace

    from .model.rotations import quat_to_euler

    e = tracking_errors(p, q, SimpleNamespace(p_W=ref_p, q_WB=ref_q, rpy=quat_to_euler(ref_q)))
    if which == "position":
        return {"position error": 1e3 * e["position"], "x error": 1e3 * e["x"], "y error": 1e3 * e["y"],
                "z error": 1e3 * e["z"]}
    return {"attitude error": 1e3 * e["attitude"], "roll error": 1e3 * e["roll"], "pitch error": 1e3 * e["pitch"],
            "yaw error": 1e3 * e["yaw"]}


def attitude_figure(ref, state, title="", *, status=None, exit_time=None, max_points: int = MAX_POINTS):
    """Fig. 13 as a matplotlib ``Figure``: roll, pitch, yaw (deg) of the flight ``state`` (T, 13),
    logged on the grid of ``ref`` (a ``scenario.Reference``), against the reference, and the
    attitude error (mrad: the geodesic angle, its maximum marked, and per Euler angle) below;
    the phases labelled (``phase_spans``) and, when ``status`` is not ``finished``, the exit marked."""
    from .model.rotations import quat_to_euler

    T = min(len(ref.t), len(state))
    r = ref.every(1, T)
    st = np.asarray(state[:T], dtype=float)
    err = _errors(st[:, 0:3], st[:, 3:7], r.p_W, r.q_WB, "attitude")
    return _time_series_figure(r.t, quat_to_euler(st[:, 3:7]), r.rpy, ("roll", "pitch", "yaw"), "deg", 180.0 / np.pi,
                               err, "mrad", phase_spans(r), title, status, exit_time, max_points)


def position_figure(ref, state, title="", *, status=None, exit_time=None, max_points: int = MAX_POINTS):
    """Fig. 14 as a matplotlib ``Figure``: x, y, z (m) against the reference and the position
    error (mm: its norm, maximum marked, and per axis) below; as ``attitude_figure``."""
    T = min(len(ref.t), len(state))
    r = ref.every(1, T)
    st = np.asarray(state[:T], dtype=float)
    err = _errors(st[:, 0:3], st[:, 3:7], r.p_W, r.q_WB, "position")
    return _time_series_figure(r.t, st[:, 0:3], r.p_W, ("x", "y", "z"), "m", 1.0, err, "mm", phase_spans(r), title,
                               status, exit_time, max_points)


def plot_attitude(path, t, rpy, rpy_ref, phase=None, title="", *, phases=None, status=None, exit_time=None,
                  fmt: str | None = None) -> Path:
    """Fig. 13 from arrays: roll, pitch, yaw (rad, shown in deg) and their references against
    time (s), the attitude error (mrad) below; ``phase`` (int per sample) names its runs by
    ``phases``.  Returns the file written (``fmt``: see ``plot_flight``)."""
    from .model.rotations import euler_to_quat

    rpy, rpy_ref = np.asarray(rpy, dtype=float), np.asarray(rpy_ref, dtype=float)
    q, q_ref = euler_to_quat(*rpy.T), euler_to_quat(*rpy_ref.T)
    z = np.zeros((len(rpy), 3))
    err = _errors(z, q, z, q_ref, "attitude")
    spans = _spans_of(t, phase, phases) if phase is not None else []
    return _save(_time_series_figure(t, rpy, rpy_ref, ("roll", "pitch", "yaw"), "deg", 180.0 / np.pi, err, "mrad",
                                     spans, title, status, exit_time, MAX_POINTS), path, fmt)


def plot_position(path, t, p, p_ref, phase=None, title="", *, phases=None, status=None, exit_time=None,
                  fmt: str | None = None) -> Path:
    """Fig. 14 from arrays: x, y, z (m) and their references against time (s), the position error
    (mm) below; as ``plot_attitude``."""
    p, p_ref = np.asarray(p, dtype=float), np.asarray(p_ref, dtype=float)
    q = np.tile([0.0, 0.0, 0.0, 1.0], (len(p), 1))
    err = _errors(p, q, p_ref, q, "position")
    spans = _spans_of(t, phase, phases) if phase is not None else []
    return _save(_time_series_figure(t, p, p_ref, ("x", "y", "z"), "m", 1.0, err, "mm", spans, title, status,
                                     exit_time, MAX_POINTS), path, fmt)


def flight_figures(ref, state, title="", *, status=None, exit_time=None, max_points: int = MAX_POINTS):
    """``(attitude_figure, position_figure)`` of one flight (matplotlib ``Figure`` objects)."""
    kw = dict(status=status, exit_time=exit_time, max_points=max_points)
    return attitude_figure(ref, state, title, **kw), position_figure(ref, state, title, **kw)


def plot_flight(attitude_path, position_path, ref, state, title="", *, status=None, exit_time=None,
                fmt: str | None = None) -> tuple[Path, Path]:
    """Figs. 13 and 14 of one flight into files: ``state`` (T, 13) logged on the grid of ``ref``
    (a ``scenario.Reference``; samples beyond either are left out), with the error panels, the
    phases and, for a flight that ended early (``status`` such as ``hit_ground`` at
    ``exit_time`` s), the exit marked.  ``fmt``: ``png``, ``pdf`` or ``svg`` (the paths' suffix is
    set to it; None: as the paths say, else PNG).  Returns the files written."""
    a, p = flight_figures(ref, state, title, status=status, exit_time=exit_time)
    return _save(a, attitude_path, fmt), _save(p, position_path, fmt)


def plot_rms_sweep(path, records: Sequence[Mapping], keys: Iterable[str], unit: str, scale: float,
                   phases: Sequence[str] = ("roll", "translate"), title="", fmt: str | None = None) -> Path:
    """Figs. 15-16: per-phase RMS errors against the roll set-point (deg), stable runs only.

    ``records`` hold ``roll_deg``, ``stable`` and ``rms_<phase>_<key>``; values are multiplied by
    ``scale`` and labelled with ``unit``.
    """
    plt = _pyplot()
    keys = list(keys)
    fig, axes = plt.subplots(1, len(phases), sharey=True, figsize=(4 * len(phases), 3.6))
    axes = np.atleast_1d(axes)
    recs = sorted((r for r in records if r["stable"]), key=lambda r: r["roll_deg"])
    x = [r["roll_deg"] for r in recs]
    for ax, ph in zip(axes, phases):
        for k in keys:
            ax.plot(x, [scale * r[f"rms_{ph}_{k}"] for r in recs], "o-", ms=3, label=plain(k))
        ax.set_title(f"phase: {ph}")
        ax.set_xlabel("roll set-point [deg]")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel(f"RMS error [{unit}]")
    axes[0].legend(fontsize=8)
    if title:
        fig.suptitle(plain(title))
    return _save(fig, path, fmt)


def plot_allocator_comparison(path, records: Sequence[Mapping], title="", fmt: str | None = None) -> Path:
    """Maximum position (mm) and attitude (mrad) errors against the roll set-point, one line per
    allocator; unstable set-points are marked with crosses on the axis."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8))
    allocators = sorted({r["allocator"] for r in records})
    for name in allocators:
        recs = sorted((r for r in records if r["allocator"] == name), key=lambda r: r["roll_deg"])
        ok = [r for r in recs if r["stable"]]
        bad = [r["roll_deg"] for r in recs if not r["stable"]]
        for ax, key, scale in ((axes[0], "max_position_error_m", 1e3), (axes[1], "max_attitude_error_rad", 1e3)):
            line, = ax.semilogy([r["roll_deg"] for r in ok], [max(scale * r[key], 1e-3) for r in ok], "o-", ms=3,
                                label=plain(name))
            if bad:
                ax.plot(bad, np.full(len(bad), 1e-3), "x", color=line.get_color())
    axes[0].set_ylabel("max position error [mm]")
    axes[1].set_ylabel("max attitude error [mrad]")
    for ax in axes:
        ax.set_xlabel("roll set-point [deg]")
        ax.grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=8)
    if title:
        fig.suptitle(plain(title))
    return _save(fig, path, fmt)


def plot_fig5(path, data: Mapping, title="", fmt: str | None = None) -> Path:
    """Fig. 5: ``|F_H|`` and ``F_T`` (N) of Eq. (25) against roll, one black line per tilt, the
    double-tilt line in red, and the single-tilt vehicle's exact least-power trim (``data`` from
    ``efficiency.fig5_data``)."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.9))
    x = data["roll_deg"]
    for k, b in enumerate(data["tilt_deg"]):
        for ax, y in ((axes[0], np.abs(data["F_H"][k])), (axes[1], data["F_T"][k])):
            ax.plot(x, y, "k-", lw=0.9)
            ax.annotate(f"{b:g}", (x[-1], y[-1]), fontsize=7, xytext=(2, 0), textcoords="offset points")
    axes[0].plot(x, data["double_F_H"], "r-", lw=1.6, label="double tilt")
    axes[1].plot(x, data["double_F_T"], "r-", lw=1.6, label="double tilt")
    axes[0].plot(x, data["trim_F_H"], "b--", lw=1.2, label=f"{data['vehicle']}: least-power trim")
    axes[1].plot(x, data["trim_F_T"], "b--", lw=1.2, label=f"{data['vehicle']}: least-power trim")
    axes[2].plot(x, data["eq25_best_power_W"], "k-", label="Eq. (25), best tilt (at 0 deg only the fixed pair lifts)")
    axes[2].plot(x, data["trim_power_W"], "b--", label="exact trim")
    axes[0].set_ylabel("|F_H| [N]")
    axes[1].set_ylabel("F_T [N]")
    axes[2].set_ylabel("hover power [W] (momentum theory)")
    axes[1].set_ylim(0, min(4 * data["weight_N"], float(np.nanmax(data["F_T"])) * 1.05))
    axes[0].set_ylim(0, min(3 * data["weight_N"], float(np.nanmax(np.abs(data["F_H"]))) * 1.05))
    for ax in axes:
        ax.set_xlabel("roll phi [deg]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left")
    fig.suptitle(title or f"Fig. 5: single tilt (black, labels: tilt beta [deg]) vs double tilt (red), "
                          f"{data['mass']:g} kg")
    return _save(fig, path, fmt)


def plot_hover_maps(path, maps: Sequence[Mapping], title="", fmt: str | None = None) -> Path:
    """Least hover thrust (per weight) and power over roll x pitch, one column per vehicle
    (``maps`` from ``efficiency.hover_map``); blank where the vehicle cannot hover."""
    plt = _pyplot()
    fig, axes = plt.subplots(2, len(maps), figsize=(4.2 * len(maps), 7), squeeze=False)
    tw_max = max([1.0] + [float(np.nanmax(m["thrust_to_weight"])) for m in maps])
    pw = [m["power_W"][np.isfinite(m["power_W"])] for m in maps]
    p_lo, p_hi = min(float(p.min()) for p in pw), max(float(p.max()) for p in pw)
    for j, m in enumerate(maps):
        ext = (m["pitch_deg"][0], m["pitch_deg"][-1], m["roll_deg"][0], m["roll_deg"][-1])
        for i, (key, lo, hi, lab) in enumerate((("thrust_to_weight", 1.0, tw_max, "thrust / weight"),
                                               ("power_W", p_lo, p_hi, "power [W]"))):
            ax = axes[i, j]
            im = ax.imshow(m[key], origin="lower", extent=ext, aspect="auto", vmin=lo, vmax=max(hi, lo + 1e-9))
            fig.colorbar(im, ax=ax, label=lab)
            if m["feasible"].sum() <= 2:
                r, q = np.nonzero(m["feasible"])
                ax.plot(m["pitch_deg"][q], m["roll_deg"][r], "ko", ms=5, label="hovers only here")
                ax.legend(fontsize=7)
            ax.set_xlabel("pitch [deg]")
            ax.set_ylabel("roll [deg]")
            ax.set_title(f"{m['vehicle']}: {lab}", fontsize=9)
    if title:
        fig.suptitle(title)
    return _save(fig, path, fmt)


_ARCH_COLOUR = {"double-tilt": "tab:red", "single-tilt": "tab:blue", "traditional": "tab:gray", "mixed": "tab:green"}


def plot_tunnel_section(path, sections: Sequence[Mapping], outlines: Sequence[tuple] = (), title="",
                        fmt: str | None = None) -> Path:
    """Fig. 8: the occupied width and height (m) across a tunnel against its roll about its axis,
    one colour per vehicle (``sections`` from ``passage.tunnel_section``; dashed where the
    vehicle cannot hold the parallel attitude and hovers level), and the cross-sections
    ``outlines``: ``(label, tunnel_roll_deg, polygons from passage.section_outline)``, drawn in
    the tunnel's (side, up) axes with the least square tunnel around them."""
    plt = _pyplot()
    ncol = 2 + len(outlines)
    fig, axes = plt.subplots(1, ncol, figsize=(4.2 * ncol, 4.0))
    for s in sections:
        col = _ARCH_COLOUR.get(s["architecture"], None)
        for ax, key in ((axes[0], "width"), (axes[1], "height")):
            x, y, par = s["tunnel_roll_deg"], s[key], s["parallel"]
            ax.plot(x, np.where(par, y, np.nan), "-", color=col, label=f"{s['vehicle']} (parallel)")
            ax.plot(x, np.where(par, np.nan, y), "--", color=col, label=f"{s['vehicle']} (level)")
    for ax, key in ((axes[0], "width"), (axes[1], "height")):
        ax.set_xlabel("tunnel roll about its axis [deg]")
        ax.set_ylabel(f"occupied {key} [m]")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    for ax, (label, roll_deg, polys) in zip(axes[2:], outlines):
        for k, poly in enumerate(polys):
            ax.fill(poly[:, 0], poly[:, 1], alpha=0.35, color="0.4" if k == 0 else "tab:orange", lw=0.8, ec="k")
        allp = np.vstack(polys)
        lo, hi = allp.min(0), allp.max(0)
        ax.add_patch(plt.Rectangle(lo, *(hi - lo), fill=False, ec="k", lw=1.2))
        ax.set_aspect("equal")
        ax.set_title(f"{label}: tunnel rolled {roll_deg:g} deg\n{hi[0] - lo[0]:.3f} x {hi[1] - lo[1]:.3f} m", fontsize=9)
        ax.set_xlabel("across the tunnel [m]")
        ax.set_ylabel("tunnel up [m]")
    fig.suptitle(title or "Fig. 8: cross-section occupied while hovering in a rolled tunnel")
    return _save(fig, path, fmt)


def plot_window(path, data: Mapping, title="", fmt: str | None = None) -> Path:
    """Fig. 11: a rotor cone's extent against the angle of the window's narrow direction from its
    axis, with Eq. (32)'s least extent, and the top view of the vehicle with the folded rotor
    crossing a window as wide as Eq. (33), Eq. (31)'s bound dashed (``data`` from
    ``passage.window_figure_data``)."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.3))
    ax = axes[0]
    ax.plot(np.degrees(data["angle"]), data["profile"], "k-", label="cone extent (exact)")
    ax.axhline(data["eq32"], color="r", ls="--", label="Eq. (32)")
    ax.plot(np.degrees(data["lowest_angle"]), data["lowest_extent"], "ro")
    ax.set_xlabel("angle from the cone axis [deg]")
    ax.set_ylabel("extent [m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax = axes[1]
    for k, poly in enumerate(data["top_view"]):
        ax.fill(poly[:, 0], poly[:, 1], alpha=0.35, color="0.4" if k == 0 else "tab:orange", ec="k", lw=0.8)
    for seg in data["arms"]:
        ax.plot(seg[:, 0], seg[:, 1], "k-", lw=2)
    for w, style, lab in ((data["eq33"], "-", "Eq. (33)"), (data["eq31"], "--", "Eq. (31)")):
        for sgn in (-1, 1):
            ax.axhline(data["window_centre"] + sgn * w / 2, color="k", ls=style, lw=1.2, label=lab if sgn > 0 else None)
    ax.set_aspect("equal")
    ax.set_xlabel("x_W [m] (direction of flight)")
    ax.set_ylabel("y_W [m]")
    ax.legend(fontsize=8, loc="upper right")
    ax.set_title(f"rotor {data['rotor']} folded and off: window {data['eq33']:.3f} m (Eq. 33) vs {data['eq31']:.3f} m "
                 "(Eq. 31)", fontsize=9)
    fig.suptitle(title or "Fig. 11: rotor by rotor through a narrow window")
    return _save(fig, path, fmt)


def efficiency_figures(out, vehicles, roll_deg, pitch_deg, fmt: str | None = None) -> dict[str, Path]:
    """Fig. 5 and the hover maps of ``vehicles`` over ``roll_deg`` x ``pitch_deg`` into folder
    ``out``: ``fig5.png`` and ``hover-maps.png`` (``fmt``: another suffix); returns the paths,
    by file name, and the data."""
    from .efficiency import fig5_data, hover_map

    out = Path(out)
    d5 = fig5_data()
    maps = [hover_map(v, roll_deg, pitch_deg) for v in vehicles]
    paths = [plot_fig5(out / "fig5.png", d5, fmt=fmt), plot_hover_maps(out / "hover-maps.png", maps, fmt=fmt)]
    return {**{p.name: p for p in paths}, "data": {"fig5": d5, "maps": maps}}


def passage_figures(out, vehicles, tunnel_roll_deg, yaw_deg: float = 45.0, outline_roll_deg: float = 45.0,
                    window_width: float | None = None, window_yaw_deg: float = 40.0, fmt: str | None = None) -> dict:
    """Figs. 8 and 11 into folder ``out`` (``fig8-tunnel-section.png``, ``fig11-window.png``) for
    ``vehicles`` (Fig. 11 for the first), and with ``window_width`` (m) the rotor-by-rotor plan
    through such a window (0.5 m tall) at ``window_yaw_deg`` (``fig11-window-plan.png``);
    ``fmt``: another suffix.  Returns the paths, by file name, and the data."""
    from .passage import section_outline, tunnel_section, window_figure_data

    out = Path(out)
    secs = [tunnel_section(v, tunnel_roll_deg, yaw_deg) for v in vehicles]
    g = np.radians(outline_roll_deg)
    side, up = np.array([0.0, np.cos(g), np.sin(g)]), np.array([0.0, -np.sin(g), np.cos(g)])
    outlines = []
    for v in vehicles:
        s = tunnel_section(v, [outline_roll_deg], yaw_deg)
        outlines.append((v.name, outline_roll_deg, section_outline(v, s["alpha"][0], s["beta"][0], s["rpy"][0], side, up)))
    w = window_figure_data(vehicles[0])
    paths = [plot_tunnel_section(out / "fig8-tunnel-section.png", secs, outlines, fmt=fmt),
             plot_window(out / "fig11-window.png", w, fmt=fmt)]
    out_d = {**{p.name: p for p in paths}, "data": {"sections": secs, "window": w}}
    if window_width is not None:
        from .flight import window_passage

        plan = window_passage(vehicles[0], window_width, 0.5, np.radians(window_yaw_deg), step=0.005)
        f = plot_window_passage(out / "fig11-window-plan.png", plan, fmt=fmt)
        out_d[f.name] = f
        out_d["data"]["window_plan"] = plan
    return out_d


def plot_clearance(path, t, clearances: Sequence, labels: Sequence[str], x=None, title="",
                   fmt: str | None = None) -> Path:
    """Clearance to the obstacles (mm) against time (s), one line per flight (NaN after its exit);
    with ``x`` (one array per flight, m) a second panel against the position along the tunnel."""
    plt = _pyplot()
    fig, axes = plt.subplots(1, 2 if x is not None else 1, figsize=(11 if x is not None else 6, 3.8), squeeze=False)
    for k, (c, lab) in enumerate(zip(clearances, labels)):
        axes[0, 0].plot(t, 1e3 * np.minimum(c, 0.5), lw=1.0, label=lab)
        if x is not None:
            axes[0, 1].plot(x[k], 1e3 * np.minimum(c, 0.5), lw=1.0, label=lab)
    axes[0, 0].set_xlabel("t [s]")
    if x is not None:
        axes[0, 1].set_xlabel("x along the tunnel [m]")
    for ax in axes[0]:
        ax.set_ylabel("least clearance [mm] (capped at 500)")
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    if title:
        fig.suptitle(title)
    return _save(fig, path, fmt)


def plot_tunnel_sweep(path, sweeps: Sequence[Mapping], title="", fmt: str | None = None) -> Path:
    """Which tunnel sizes each vehicle passed (``flight.tunnel_sweep`` records), with the exact
    hover cross-section as a vertical line; one panel per swept dimension."""
    plt = _pyplot()
    dims = sorted({s["dimension"] for s in sweeps})
    fig, axes = plt.subplots(1, len(dims), figsize=(6 * len(dims), 3.6), squeeze=False)
    names = sorted({s["vehicle"] for s in sweeps})
    for s in sweeps:
        ax = axes[0, dims.index(s["dimension"])]
        y = names.index(s["vehicle"])
        sz = np.asarray(s["sizes"])
        ok = np.asarray(s["passed"], dtype=bool)
        ax.plot(sz[ok], np.full(ok.sum(), y), "o", color="tab:green", ms=4)
        ax.plot(sz[~ok], np.full((~ok).sum(), y), "x", color="tab:red", ms=4)
        ax.plot([s["geometry"][s["dimension"]]] * 2, [y - 0.3, y + 0.3], "k-", lw=2)
    for ax, d in zip(axes[0], dims):
        ax.set_yticks(range(len(names)), names)
        ax.set_xlabel(f"tunnel {d} [m]")
        ax.set_ylim(-0.6, len(names) - 0.4)
        ax.grid(alpha=0.3)
        ax.set_title(f"o passed, x did not; bar: exact hover {d}", fontsize=9)
    if title:
        fig.suptitle(title)
    return _save(fig, path, fmt)


def plot_window_passage(path, plan: Mapping, title="", fmt: str | None = None) -> Path:
    """Sec. 3.2's rotor-by-rotor plan (``flight.window_passage``): the clearance (mm) and the
    folded rotor against the position through the window (m)."""
    plt = _pyplot()
    fig, axes = plt.subplots(2, 1, sharex=True, figsize=(8, 5))
    x = np.asarray(plan["x"])
    axes[0].plot(x, 1e3 * np.minimum(plan["clearance"], 0.5), "k-")
    axes[0].set_ylabel("least clearance [mm]")
    axes[0].grid(alpha=0.3)
    f = np.asarray(plan["folded"])
    axes[1].step(x, np.where(f < 0, np.nan, f), where="mid", color="tab:orange")
    axes[1].set_yticks(range(len(plan["hover_on_three"])))
    axes[1].set_ylabel("folded rotor (off)")
    axes[1].set_xlabel("x_W of the centre of mass, window plane at 0 [m]")
    axes[1].grid(alpha=0.3)
    fig.suptitle(title or f"rotor by rotor through a {plan['width']:.3f} m window at "
                          f"{np.degrees(plan['yaw']):.0f} deg yaw: {'passes' if plan['passes'] else 'does not pass'}")
    return _save(fig, path, fmt)


def plot_window_flight(path, t, x, clearance, omega, events, title="", fmt: str | None = None) -> Path:
    """A rotor-by-rotor window flight (``flight.window_flight``): position along the path (m),
    clearance (mm) and each rotor's speed (rad/s) against time (s), the rotors' off spans shaded."""
    plt = _pyplot()
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(8, 7))
    axes[0].plot(t, x, "k-")
    axes[0].axhline(0.0, color="0.5", ls=":")
    axes[0].set_ylabel("x_W [m] (window at 0)")
    axes[1].plot(t, 1e3 * np.minimum(clearance, 0.3), "k-")
    axes[1].set_ylabel("least clearance [mm]")
    for i in range(omega.shape[1]):
        axes[2].plot(t, omega[:, i], lw=1.0, label=f"rotor {i}")
    axes[2].set_ylabel("rotor speed [rad/s]")
    axes[2].set_xlabel("t [s]")
    axes[2].legend(fontsize=7, ncol=4)
    for i, t_off, _, _, t_on, _ in events:
        for ax in axes:
            ax.axvspan(t_off, t_on, color="tab:orange", alpha=0.12)
        axes[0].annotate(f"rotor {i} off", (t_off, axes[0].get_ylim()[1]), fontsize=7, va="top")
    for ax in axes:
        ax.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    return _save(fig, path, fmt)


def plot_envelope(path, emap: Mapping, title="", fmt: str | None = None) -> Path:
    """The attitude envelope (``envelope.envelope_map``'s result) over roll x pitch: left, trim's
    servo travel margin (deg) with the points without margin ringed; right, each point's
    status — held with margin, lost with margin, refused (flown anyway: held or not)."""
    plt = _pyplot()
    pts = emap["points"]
    r = np.array([q["roll_deg"] for q in pts])
    p = np.array([q["pitch_deg"] for q in pts])
    sm = np.array([q["servo_margin_deg"] if np.isfinite(q["servo_margin_deg"]) else 90.0 for q in pts])
    margin = np.array([q["has_margin"] for q in pts])
    held = np.array([q["held"] for q in pts])
    fig, axes = plt.subplots(1, 2, figsize=(13.5, 5.5))
    sc = axes[0].scatter(p, r, c=sm, s=22, marker="s", cmap="viridis", vmin=0.0, vmax=max(1.0, float(sm.max())))
    fig.colorbar(sc, ax=axes[0], label="trim servo travel margin [deg]")
    axes[0].scatter(p[~margin], r[~margin], s=45, facecolors="none", edgecolors="r", lw=0.8,
                    label=f"no margin (< {emap['thresholds']['servo_margin_deg']:g} deg or thrust)")
    axes[0].legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.12))
    kinds = ((margin & held, "s", "tab:green", "margin, held"), (margin & ~held, "X", "tab:red", "margin, lost"),
             (~margin & held, "o", "tab:orange", "refused (flown: held)"), (~margin & ~held, "x", "k", "refused (flown: lost)"))
    for m, mk, col, lab in kinds:
        axes[1].scatter(p[m], r[m], marker=mk, c=col, s=22, label=f"{lab}: {int(m.sum())}")
    axes[1].legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    lim = emap["hold_limits"]
    axes[1].set_title(f"hold {emap['hold_time_s']:g} s after a {emap['tilt_time_s']:g} s tilt; held: errors below "
                      f"{1e3 * lim['max_position_error_m']:g} mm, {1e3 * lim['max_attitude_error_rad']:g} mrad", fontsize=8)
    for ax in axes:
        ax.set_xlabel("pitch [deg]")
        ax.set_ylabel("roll [deg]")
        ax.grid(alpha=0.3)
    axes[0].set_title(f"{emap['vehicle']}: trim margin", fontsize=9)
    fig.suptitle(title or f"{emap['vehicle']}: attitude envelope")
    return _save(fig, path, fmt)


def _literal(fig) -> None:
    """Every title, axis label, legend entry and annotation of ``fig`` as literal text (``plain``
    on each ``$`` not escaped yet): the figures use no mathtext, and vehicle names reach them in
    many places.  Tick labels are left as the formatters make them (log axes use mathtext)."""
    import re

    texts = list(fig.texts)
    for leg in fig.legends:
        texts += leg.get_texts()
    for ax in fig.axes:
        texts += [ax.title, ax._left_title, ax._right_title, ax.xaxis.label, ax.yaxis.label, *ax.texts]
        leg = ax.get_legend()
        if leg is not None:
            texts += leg.get_texts()
    for t in texts:
        t.set_text(re.sub(r"(?<!\\)\$", r"\\$", t.get_text()))


DPI = 120
"""Resolution of PNG figures, dots per inch."""


def _write_png(fig, path) -> None:
    """``fig`` as an RGB PNG at ``DPI``: the canvas drawn once and its opaque pixels written without
    the alpha channel, at a light zlib level (Agg's RGBA at level 6 took twice as long to encode,
    for files 10 % smaller)."""
    from PIL import Image

    fig.set_dpi(DPI)
    fig.canvas.draw()
    rgba = np.asarray(fig.canvas.buffer_rgba())
    Image.fromarray(np.ascontiguousarray(rgba[..., :3])).save(path, format="png", compress_level=3,
                                                               dpi=(DPI, DPI))


def _save(fig, path, fmt: str | None = None) -> Path:
    """Write ``fig`` to ``path`` atomically, in ``fmt`` (``FORMATS``; the suffix is set to it) or
    as the suffix says (PNG if it names none of them); returns the file written."""
    from .errors import InputError
    from .files import atomic_path

    path = Path(path)
    if fmt is not None:
        if fmt not in FORMATS:
            raise InputError(f"figure format {fmt!r}: choose one of {', '.join(FORMATS)}")
        path = path.with_suffix(f".{fmt}")
    kind = path.suffix.lower().lstrip(".")
    kind = kind if kind in FORMATS else "png"
    path.parent.mkdir(parents=True, exist_ok=True)
    _literal(fig)
    if fig.canvas.manager is not None:              # a pyplot figure: laid out and closed as before
        fig.tight_layout()
    # no date in PDF and SVG files: the same figure gives the same bytes
    meta = {"pdf": {"Creator": "tiltcopter", "CreationDate": None},
            "svg": {"Creator": "tiltcopter", "Date": None}}.get(kind)
    import matplotlib

    with atomic_path(path) as tmp, matplotlib.rc_context({"svg.hashsalt": "tiltcopter"}):   # SVG ids not random
        if kind == "png":
            _write_png(fig, tmp)
        else:
            fig.savefig(tmp, dpi=DPI, format=kind, metadata=meta)
    if fig.canvas.manager is not None:
        import matplotlib.pyplot as plt

        plt.close(fig)
    return path
