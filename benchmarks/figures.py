"""Figures of a run: seconds per figure, before and after the current method, and the share of a
``tiltcopter run`` spent in them.

*Before* is the method the figures had (pyplot figures, ``tight_layout`` — a second draw —,
``legend(loc="best")``, every sample drawn; copied below as it was, three rows, no error panel);
*after* is ``figures.plot_flight`` now (an Agg canvas without pyplot, fixed margins, legends beside
the axes, an error panel, phases and exits, series thinned to ``figures.MAX_POINTS`` extrema-keeping
samples, PNG written as RGB at a light zlib level).  Both draw the same flight in the same
process, best of 3: the default run's 901 samples, and a 60 s flight logged at 1 kHz (60,001
samples).  As the figures now hold more (four panels, four legends), the figures of now are also
saved the way before (``tight_layout``, Agg's RGBA PNG): the method's own ratio on the same content.  Then ``tiltcopter run`` twice in
process (the first pays matplotlib's import), with the time inside the figure calls.
Run: ``python benchmarks/figures.py``.
"""

import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("TILTCOPTER_HELPER", "1")

import numpy as np  # noqa: E402


def _before(path, t, y, y_ref, names, unit, scale, phase, title):
    """The method before (``figures._three_axes`` and ``_save`` as they were)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(7, 6))
    for i, (ax, name) in enumerate(zip(axes, names)):
        ax.plot(t, scale * y_ref[:, i], "r-", lw=1.2, label="reference")
        ax.plot(t, scale * y[:, i], "b-", lw=1.0, label=name)
        ax.set_ylabel(f"{name} [{unit}]")
        for e in np.flatnonzero(np.diff(phase)) + 1:
            ax.axvline(t[e], color="0.6", lw=0.8, ls=":")
    axes[0].legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("t [s]")
    axes[0].set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _flight(duration_scale: float, dt: float):
    from tiltcopter.model.rotations import euler_to_quat
    from tiltcopter.scenario import PaperManoeuvre

    s = duration_scale
    ref = PaperManoeuvre(np.radians(45), roll_time=2 * s, hold_time=s, move_time=4 * s, settle_time=2 * s).sample(dt)
    rng = np.random.default_rng(0)
    st = np.zeros((len(ref.t), 13))
    st[:, 0:3] = ref.p_W + 1e-3 * rng.normal(size=ref.p_W.shape)
    st[:, 3:7] = euler_to_quat(*(ref.rpy + 2e-3 * rng.normal(size=ref.rpy.shape)).T)
    return ref, st


def best(n, f):
    """The shortest of ``n`` calls of ``f``: ``(wall s, CPU s of this process)``; on a shared
    machine the CPU time is the steadier measure of the work a figure takes."""
    wall = cpu = float("inf")
    for _ in range(n):
        t, c = time.perf_counter(), time.process_time()
        f()
        wall, cpu = min(wall, time.perf_counter() - t), min(cpu, time.process_time() - c)
    return np.array([wall, cpu])


def main():
    from tiltcopter import figures
    from tiltcopter.model.rotations import quat_to_euler

    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        for label, (ref, st) in (("9 s at 100 Hz (the default run)", _flight(1.0, 0.01)),
                                 ("60 s at 1 kHz", _flight(60.0 / 9.0, 0.001))):
            rpy = quat_to_euler(st[:, 3:7])
            before = best(3, lambda: (_before(d / "a.png", ref.t, rpy, ref.rpy, ("roll", "pitch", "yaw"), "deg",
                                              180 / np.pi, ref.phase, "t"),
                                      _before(d / "p.png", ref.t, st[:, :3], ref.p_W, ("x", "y", "z"), "m", 1.0,
                                              ref.phase, "t"))) / 2
            after = {fmt: best(3, lambda: figures.plot_flight(d / "a.png", d / "p.png", ref, st, "t", fmt=fmt)) / 2
                     for fmt in figures.FORMATS}
            s = lambda x: f"{x[0]:.3f} s ({x[1]:.3f} s CPU)"  # noqa: E731
            print(f"{label}, {len(ref.t)} samples: per figure before {s(before)}, after "
                  + ", ".join(f"{fmt} {s(x)}" for fmt, x in after.items())
                  + f"; before / after (png) {before[0] / after['png'][0]:.2f} wall, "
                    f"{before[1] / after['png'][1]:.2f} CPU")
            def old_method(fig, path):
                fig.tight_layout()                     # a layout pass that draws every text once more
                fig.savefig(path, dpi=120)             # Agg's RGBA PNG at zlib level 6

            same = best(3, lambda: [old_method(f, d / f"o{i}.png") for i, f in
                                    enumerate(figures.flight_figures(ref, st, "t"))]) / 2
            print(f"  these figures (error panels and all) saved by the method before: {s(same)} per figure; "
                  f"before / after {same[0] / after['png'][0]:.2f} wall, {same[1] / after['png'][1]:.2f} CPU")
            if len(ref.t) > figures.MAX_POINTS:
                every = best(3, lambda: [figures._save(f, d / f"x{i}.png") for i, f in
                                         enumerate(figures.flight_figures(ref, st, "t", max_points=10 ** 9))]) / 2
                print(f"  the same without thinning (every sample drawn): {s(every)} per figure; "
                      f"every sample / thinned {every[0] / after['png'][0]:.2f} wall, "
                      f"{every[1] / after['png'][1]:.2f} CPU")

        from tiltcopter.cli import main as cli

        spent = []
        real = figures.plot_flight

        def timed(*a, **k):
            t, c = time.perf_counter(), time.process_time()
            out = real(*a, **k)
            spent.append((time.perf_counter() - t, time.process_time() - c))
            return out

        figures.plot_flight = timed
        try:
            for k in range(2):
                t, c = time.perf_counter(), time.process_time()
                cli(["run", "--out", str(d / f"run{k}")])
                wall, cpu = time.perf_counter() - t, time.process_time() - c
                fw, fc = spent[-1]
                print(f"tiltcopter run ({'first in the process: imports matplotlib' if k == 0 else 'again'}): "
                      f"{wall:.2f} s wall ({cpu:.2f} s CPU), of which figures {fw:.2f} s ({fc:.2f} s CPU), "
                      f"{fw / 2:.2f} s per figure; share of the run {fw / wall:.0%} wall, {fc / cpu:.0%} CPU")
        finally:
            figures.plot_flight = real


if __name__ == "__main__":
    main()
