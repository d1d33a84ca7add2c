"""The paper's Sec. 5 roll sweep for every allocator, with the figures of Figs. 13-16.

    python examples/paper_sweep.py [--out FILE] [--figures DIR] [--step-deg 5] [--quick]

Writes one JSON list (default ``paper_sweep.json``) with a record per allocator and roll
set-point (``allocator``, ``roll_deg``, ``stable``, ``max_position_error_m``,
``max_attitude_error_rad``, ``rms_<phase>_<axis>``, ...), and PNG figures (default next to the
JSON file): attitude and position against their references at 55 deg (Figs. 13-14) per
set-up, the per-phase RMS errors against the set-point (Figs. 15-16) per set-up, and a
comparison of the allocators.  Prints a table of the errors per set-point.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

from tiltcopter import figures
from tiltcopter.files import check_output_file, write_json
from tiltcopter.metrics import json_record
from tiltcopter.scenario import PaperManoeuvre
from tiltcopter.sweep import COMPILED_ALLOCATORS, default_setups, roll_sweep


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="paper_sweep.json", help="JSON file of the records")
    p.add_argument("--figures", default=None, help="folder for the PNG figures (default: beside --out)")
    p.add_argument("--step-deg", type=float, default=5.0, help="set-point spacing, deg")
    p.add_argument("--max-deg", type=float, default=90.0, help="largest |roll| set-point, deg")
    p.add_argument("--quick", action="store_true", help="only the set-ups the engine runs compiled (seconds, not minutes)")
    args = p.parse_args(argv)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    check_output_file(args.out)                                        # before the minutes of flying
    rolls = np.arange(-args.max_deg, args.max_deg + 1e-9, args.step_deg)
    setups = [s for s in default_setups() if not (args.quick and (s.allocator not in COMPILED_ALLOCATORS or s.level_mixer))]
    t0 = time.perf_counter()
    records, results = roll_sweep(rolls_deg=rolls, setups=setups, return_results=True)
    wall = time.perf_counter() - t0

    out = Path(args.out)
    write_json(out, [json_record(r) for r in records], indent=1)      # strict JSON, atomically
    fig_dir = Path(args.figures) if args.figures else out.parent
    for s in setups:
        recs = [r for r in records if r["setup"] == s.name]
        figures.plot_rms_sweep(fig_dir / f"fig15_attitude_rms_{s.name}.png", recs, ("roll", "pitch", "yaw"), "mrad",
                               1e3, title=f"RMS attitude errors ({s.name})")
        figures.plot_rms_sweep(fig_dir / f"fig16_position_rms_{s.name}.png", recs, ("x", "y", "z"), "mm", 1e3,
                               title=f"RMS position errors ({s.name})")
        j = int(np.argmin(np.abs(rolls - 55.0)))
        res = results[s.name]
        ref = PaperManoeuvre(math.radians(rolls[j])).sample(float(res.t[1] - res.t[0]))
        figures.plot_flight(fig_dir / f"fig13_attitude_{s.name}.png", fig_dir / f"fig14_position_{s.name}.png", ref,
                            res.state[j], title=f"roll set-point {rolls[j]:g} deg ({s.name})")
    figures.plot_allocator_comparison(fig_dir / "allocator_comparison.png",
                                      [dict(r, allocator=r["setup"]) for r in records],
                                      title="maximum errors over the manoeuvre")

    print(f"{len(records)} flights in {wall:.1f} s; records in {out}, figures in {fig_dir}")
    print(f"{'setup':18s} {'roll':>6s} {'stable':>6s} {'max pos mm':>10s} {'max att mrad':>12s} "
          f"{'rms roll (ph1/ph2) mrad':>24s} {'rms y (ph1/ph2) mm':>20s}")
    for r in records:
        rr = f"{1e3 * r.get('rms_roll_roll', math.nan):7.2f}/{1e3 * r.get('rms_translate_roll', math.nan):<7.2f}"
        ry = f"{1e3 * r.get('rms_roll_y', math.nan):7.2f}/{1e3 * r.get('rms_translate_y', math.nan):<7.2f}"
        print(f"{r['setup']:18s} {r['roll_deg']:6.0f} {str(r['stable']):>6s} {1e3 * r['max_position_error_m']:10.2f} "
              f"{1e3 * r['max_attitude_error_rad']:12.2f} {rr:>24s} {ry:>20s}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
