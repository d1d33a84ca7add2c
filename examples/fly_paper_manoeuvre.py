"""Fly the paper's manoeuvre from Python and read the result.

    python examples/fly_paper_manoeuvre.py [--roll-deg 45] [--out FILE.parquet]

Roll to the set-point, hold, fly 1 m along a line at 45 deg about z_B, hold (Sec. 5), on the
double-tilt preset with its servos, DC motors and noisy sensors; prints the exit status, the
largest position and attitude errors and the per-phase RMS roll error, and with ``--out``
writes the time series as Parquet (units in the column metadata).
"""

from __future__ import annotations

import argparse

import numpy as np

import tiltcopter as tc
from tiltcopter.metrics import phase_metrics
from tiltcopter.scenario import PaperManoeuvre


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--roll-deg", type=float, default=45.0, help="roll set-point, deg")
    p.add_argument("--out", help="write the time series to this .parquet file")
    args = p.parse_args(argv)

    v = tc.Vehicle.from_preset("double-tilt")
    ref = PaperManoeuvre(np.radians(args.roll_deg)).sample(1e-3)          # on the plant's 1 ms grid
    x0 = tc.make_state(p_W=ref.p_W[0], q_WB=ref.q_WB[0])                   # at rest on the reference
    res = tc.simulate(v, ref.t[-1], x0=x0, reference=ref, seeds=[0])

    status, t_end = res.exit_status(0)
    log = ref.every(int(round((res.t[1] - res.t[0]) / 1e-3)), len(res.t))  # the reference on the log grid
    p_W, q_WB = res.state[0, :, 0:3], res.state[0, :, 3:7]
    m = phase_metrics(res.t, p_W, q_WB, log)
    print(f"{v.name}, roll {args.roll_deg:g} deg: {status.name} at t = {t_end:.2f} s")
    print(f"max position error {1e3 * m['all']['max_position']:.2f} mm, "
          f"max attitude error {1e3 * m['all']['max_attitude']:.2f} mrad")
    for phase in log.phases:
        print(f"  {phase:>8}: rms roll error {1e3 * m[phase]['rms_roll']:.2f} mrad")
    if args.out:
        from pathlib import Path

        from tiltcopter.tables import write_timeseries

        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        print(f"time series: {write_timeseries(args.out, res)}")
    return 0 if status == tc.ExitStatus.FINISHED else 1


if __name__ == "__main__":
    raise SystemExit(main())
