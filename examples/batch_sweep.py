"""A batch: roll set-points x mass errors flown in one ``simulate`` call, records as Parquet.

    python examples/batch_sweep.py [--rolls-deg 0 30 55] [--mass-errors -0.1 0 0.1] [--out FILE.parquet]

Every vehicle of the batch carries its own parameters (here the body mass, while the
controller's gains stay those of the nominal vehicle) and its own reference; the engine flies
them together, each with the bits it would have alone.  Prints one line per vehicle and writes
the records (one row per vehicle, units in the column metadata) with ``--out``.
"""

from __future__ import annotations

import argparse
import itertools

import numpy as np

import tiltcopter as tc
from tiltcopter.control.config import AllocationConfig, ControllerConfig
from tiltcopter.metrics import phase_metrics
from tiltcopter.scenario import PaperManoeuvre


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rolls-deg", type=float, nargs="+", default=[0.0, 30.0, 55.0], help="roll set-points, deg")
    p.add_argument("--mass-errors", type=float, nargs="+", default=[-0.1, 0.0, 0.1],
                   help="true mass over the mass the controller assumes, minus 1")
    p.add_argument("--out", help="write the records to this .parquet file")
    args = p.parse_args(argv)

    nominal = tc.Vehicle.from_preset("double-tilt")
    gains = ControllerConfig.for_vehicle(nominal, allocation=AllocationConfig(method="exact"))
    points = list(itertools.product(args.rolls_deg, args.mass_errors))
    vehicles = [nominal.replace(body__mass=nominal.mass * (1 + e)) for _, e in points]
    refs = [PaperManoeuvre(np.radians(r)).sample(1e-3) for r, _ in points]
    x0 = np.array([tc.make_state(p_W=r.p_W[0], q_WB=r.q_WB[0]) for r in refs])
    res = tc.simulate(vehicles, refs[0].t[-1], x0=x0, reference=refs, gains=gains,
                      seeds=np.arange(len(points)), ground_z=-1.0)

    step = int(round((res.t[1] - res.t[0]) / 1e-3))
    records = []
    for b, (roll, err) in enumerate(points):
        status, t_end = res.exit_status(b)
        log = refs[b].every(step, len(res.t))
        m = phase_metrics(res.t, res.state[b, :, 0:3], res.state[b, :, 3:7], log)["all"]
        records.append({"roll_deg": roll, "mass_error": err, "status": status.name.lower(), "exit_time_s": t_end,
                        "max_position_error_m": m["max_position"], "max_attitude_error_rad": m["max_attitude"]})
        print(f"roll {roll:5.1f} deg, mass {100 * err:+5.1f} %: {status.name:<9} "
              f"max position error {1e3 * m['max_position']:7.2f} mm, "
              f"max attitude error {1e3 * m['max_attitude']:7.2f} mrad")
    if args.out:
        from pathlib import Path

        from tiltcopter.tables import write_records

        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        print(f"{len(records)} records: {write_records(args.out, records)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
