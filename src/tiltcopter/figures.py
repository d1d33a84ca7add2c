"""Figures of the paper's Sec. 5 (Figs. 13-16) and an allocator comparison, as PNG files."""

from __future__ import annotations

from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np

__all__ = ["plain", "plot_flight", "plot_attitude", "plot_position", "plot_rms_sweep", "plot_allocator_comparison"]


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plain(text) -> str:
    """``text`` as matplotlib shows it literally: ``$`` escaped, so user text (a vehicle's name)
    never starts mathtext (which could fail to parse or render markup)."""
    return str(text).replace("$", "\\$")


def _shade_phases(ax, t, phase):
    edges = np.flatnonzero(np.diff(phase)) + 1
    for e in edges:
        ax.axvline(t[e], color="0.6", lw=0.8, ls=":")


def _three_axes(path, t, y, y_ref, names, unit, scale, phase, title) -> Path:
    plt = _pyplot()
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(7, 6))
    for i, (ax, name) in enumerate(zip(axes, names)):
        ax.plot(t, scale * y_ref[:, i], "r-", lw=1.2, label="reference")
        ax.plot(t, scale * y[:, i], "b-", lw=1.0, label=name)
        ax.set_ylabel(f"{name} [{unit}]")
        if phase is not None:
            _shade_phases(ax, t, phase)
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("t [s]")
    if title:
        axes[0].set_title(plain(title))
    return _save(fig, path)


def plot_attitude(path, t, rpy, rpy_ref, phase=None, title="") -> Path:
    """Fig. 13: roll, pitch, yaw (deg; given in rad) and their references against time (s)."""
    return _three_axes(path, t, rpy, rpy_ref, ("roll", "pitch", "yaw"), "deg", 180.0 / np.pi, phase, title)


def plot_position(path, t, p, p_ref, phase=None, title="") -> Path:
    """Fig. 14: x, y, z (m) and their references against time (s)."""
    return _three_axes(path, t, p, p_ref, ("x", "y", "z"), "m", 1.0, phase, title)


def plot_flight(attitude_path, position_path, ref, state, title="") -> tuple[Path, Path]:
    """Figs. 13 and 14 of one flight: ``state`` (T, 13) logged on the grid of ``ref`` (a
    ``scenario.Reference``; samples beyond either are left out)."""
    from .model.rotations import quat_to_euler

    T = min(len(ref.t), len(state))
    r = ref.every(1, T)
    return (plot_attitude(attitude_path, r.t, quat_to_euler(state[:T, 3:7]), r.rpy, r.phase, title),
            plot_position(position_path, r.t, state[:T, 0:3], r.p_W, r.phase, title))


def plot_rms_sweep(path, records: Sequence[Mapping], keys: Iterable[str], unit: str, scale: float,
                   phases: Sequence[str] = ("roll", "translate"), title="") -> Path:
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
    return _save(fig, path)


def plot_allocator_comparison(path, records: Sequence[Mapping], title="") -> Path:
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
    return _save(fig, path)


def _save(fig, path) -> Path:
    from .files import atomic_path

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120)
    import matplotlib.pyplot as plt

    plt.close(fig)
    return path
