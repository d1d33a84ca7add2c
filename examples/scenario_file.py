"""The scenario-file API: write an experiment as TOML, validate it, expand its sweep, fly it,
and make a run folder of it as ``tiltcopter run`` does.

    python examples/scenario_file.py [--out DIR] [--duration 4]

The scenario: the double-tilt vehicle rolls to 30 deg and slides 0.4 m sideways past a box,
attitude held, in a light wind.  A sweep axis over the roll gives one scenario per value.
With ``--out`` the scenario is flown by the command line into a run folder (scenario.toml,
metrics.json, timeseries.parquet, figures, replay.html).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from tiltcopter import InputError
from tiltcopter.cli import main as tiltcopter
from tiltcopter.scenariofile import load_scenario, resolve, run_scenario, scenario_toml, sweep_points

SCENARIO = """\
name = "slide past a box"
seed = 1
duration = {duration}

[vehicle]
preset = "double-tilt"
overrides = {{ body = {{ mass = 1.1 }} }}     # kg: the vehicle is heavier than the preset

[reference]
kind = "waypoints"
[[reference.waypoints]]
p_W = [0.0, 0.0, 1.0]
[[reference.waypoints]]
p_W = [0.0, 0.0, 1.0]
rpy_deg = [30.0, 0.0, 0.0]
duration = 1.5
phase = "roll"
[[reference.waypoints]]
p_W = [0.0, 0.4, 1.0]
rpy_deg = [30.0, 0.0, 0.0]
phase = "slide"

[[obstacles]]
kind = "box"
name = "crate"
center = [0.6, 0.2, 1.0]
size = [0.3, 0.3, 0.3]

[wind]
mean_W = [1.0, 0.0, 0.0]
ramp_time = 1.0

[sweep.axes]
"reference.waypoints.1.rpy_deg" = [[0.0, 0.0, 0.0], [30.0, 0.0, 0.0]]
"""


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", help="also write a run folder here, through `tiltcopter run`")
    p.add_argument("--duration", type=float, default=4.0, help="flight time, s")
    args = p.parse_args(argv)

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "slide.toml"
        path.write_text(SCENARIO.format(duration=args.duration))
        sc = load_scenario(path)                                   # validated, or one line saying why not
        print(f"{sc.name}: reference {sc.reference.kind}, {len(sc.obstacles)} obstacle, "
              f"{len(sc.sweep.axes)} sweep axis")

        points = sweep_points(sc)                                  # one scenario per point, validated
        for values, point in points:
            print(f"  sweep point {values}")

        one = points[-1][1]                                        # the 30 deg point, without the sweep
        run = run_scenario(one)
        rec = run.record
        print(f"flown: {rec['status']}, passed={rec['passed']}, "
              f"max position error {1e3 * rec['max_position_error_m']:.2f} mm, "
              f"least clearance {1e3 * rec['least_clearance_m']:.0f} mm")

        resolved = scenario_toml(resolve(one))                     # every default written, vehicle inline
        print(f"resolved scenario: {len(resolved.splitlines())} lines of TOML")

        bad = Path(tmp) / "bad.toml"                               # a misspelt key: refused on one line
        bad.write_text(SCENARIO.format(duration=args.duration).replace("duration = 1.5", "durashun = 1.5"))
        try:
            load_scenario(bad)
        except InputError as e:
            print(f"refused: {str(e).replace(str(bad), 'bad.toml')}")

        if args.out:                                               # the command line's run folder
            path.write_text(scenario_toml(resolve(one)))
            code = tiltcopter(["run", str(path), "--out", args.out])
            if code != 0:
                return code
    return 0 if rec["passed"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
