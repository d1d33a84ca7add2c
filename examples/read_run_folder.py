"""Read a run folder with pandas, without tiltcopter: scenario, metrics, time series and units.

    python examples/read_run_folder.py [FOLDER]      (default runs/paper-manoeuvre)

Make a folder first with ``tiltcopter run`` (or ``python examples/scenario_file.py --out DIR``).
Prints the scenario's name, the metrics' status, the time series' size and the units of a few
columns (from the Parquet schema), and recomputes the largest position error from the
time series' position and reference columns beside the one ``metrics.json`` reports.
"""

from __future__ import annotations

import json
import sys
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow.parquet as pq


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    folder = Path(argv[0] if argv else "runs/paper-manoeuvre")
    if not (folder / "complete.json").is_file():
        print(f"{folder}: not a finished run folder (no complete.json); make one with tiltcopter run", file=sys.stderr)
        return 2

    scenario = tomllib.loads((folder / "scenario.toml").read_text())
    metrics = json.loads((folder / "metrics.json").read_text())
    ts = pd.read_parquet(folder / "timeseries.parquet")
    units = json.loads(pq.read_schema(folder / "timeseries.parquet").metadata[b"tiltcopter.units"])

    print(f"scenario {scenario['name']!r}: vehicle {scenario['vehicle']['inline']['name']!r}, "
          f"reference {scenario['reference']['kind']!r}")
    print(f"status {metrics['status']}; {len(ts)} samples x {len(ts.columns)} columns over "
          f"{ts['t'].iloc[-1]:.2f} {units['t']}")
    for col in ("p_x", "q_w", "omega_0", "voltage_0", "F_z"):
        print(f"  {col:>10}: mean {ts[col].mean():10.4f} {units[col]}")

    flown = ts.dropna(subset=["p_x"])
    error = np.linalg.norm(flown[["p_x", "p_y", "p_z"]].to_numpy() - flown[["p_ref_x", "p_ref_y", "p_ref_z"]].to_numpy(),
                           axis=1)
    print(f"largest position error: {1e3 * error.max():.3f} mm from the time series, "
          f"{1e3 * metrics['max_position_error_m']:.3f} mm in metrics.json")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
