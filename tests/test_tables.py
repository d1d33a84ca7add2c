"""Parquet results: a run folder's time series and a sweep's records read back by pandas and by
polars in a process where tiltcopter cannot be imported, equal to what the run wrote as CSV and
JSON, with every column's unit in the file."""

import json
import subprocess
import sys

import numpy as np

from tiltcopter.cli import main

# a reader that has pandas, polars and pyarrow but no tiltcopter (its import fails)
READ = r"""
import json, sys
sys.modules["tiltcopter"] = None
import pandas as pd, polars as pl, pyarrow.parquet as pq
path = sys.argv[1]
a, b = pd.read_parquet(path), pl.read_parquet(path)
schema = pq.read_schema(path)
units = {f.name: f.metadata[b"unit"].decode() for f in schema}
print(json.dumps({"columns": list(a.columns), "polars_columns": b.columns, "rows": len(a), "polars_rows": b.height,
                  "units": units, "meta_units": json.loads(schema.metadata[b"tiltcopter.units"]),
                  "data": {c: [None if v != v else v for v in a[c].tolist()] for c in a.columns},
                  "same": all(a[c].equals(b[c].to_pandas()) for c in a.columns)}))
"""


def read_elsewhere(path):
    out = subprocess.run([sys.executable, "-c", READ, str(path)], capture_output=True, text=True, check=True,
                         cwd="/")
    return json.loads(out.stdout)


def test_run_folder_time_series_as_parquet(tmp_path):
    out = tmp_path / "run"
    main(["run", "--roll-deg", "20", "--no-noise", "--csv", "--out", str(out)])
    r = read_elsewhere(out / "timeseries.parquet")
    header = (out / "timeseries.csv").read_text().splitlines()[0].split(",")
    names = [h.split(" [")[0] for h in header]
    csv_units = {h.split(" [")[0]: h.split(" [")[1].rstrip("]") for h in header}
    assert r["columns"] == r["polars_columns"] == names and r["rows"] == r["polars_rows"] and r["same"]
    assert r["units"] == r["meta_units"] == csv_units and r["units"]["p_x"] == "m" and r["units"]["t"] == "s"
    csv = np.loadtxt(out / "timeseries.csv", delimiter=",", skiprows=1)
    pq = np.column_stack([np.array(r["data"][n], dtype=float) for n in names])
    assert csv.shape == pq.shape
    np.testing.assert_allclose(pq, csv, rtol=1e-8, atol=1e-12)     # the CSV holds 9 digits, Parquet every bit
    assert "timeseries.parquet" in json.loads((out / "complete.json").read_text())["files"]


def test_sweep_records_as_parquet_beside_the_json(tmp_path):
    out = tmp_path / "sweep.json"
    main(["sweep", "--setups", "tuned", "--step-deg", "45", "--max-deg", "45", "--no-noise", "--out", str(out)])
    recs = json.loads(out.read_text())
    r = read_elsewhere(tmp_path / "sweep.parquet")
    assert r["rows"] == r["polars_rows"] == len(recs) == 3 and r["same"]
    for k in ("roll_deg", "max_position_error_m", "max_attitude_error_rad", "stable", "setup"):
        assert r["data"][k] == [rec[k] for rec in recs]
    assert r["units"]["max_position_error_m"] == "m" and r["units"]["roll_deg"] == "deg"


def _fall():
    """A batch of two: one hovers to the end, one is spun down and hits the ground: its samples after
    the exit are missing."""
    import tiltcopter as tc
    from tiltcopter.engine import ExitStatus
    v = tc.Vehicle.from_preset("double-tilt")
    w = np.sqrt(v.weight / 4 / v.arrays.k[0])

    def ctl(t, y):
        u = np.tile(np.r_[np.full(8, np.pi / 2), np.full(4, w)], (len(y), 1))
        u[1, 8:] = 0.0
        return u
    res = tc.simulate([v, v], 1.5, controller=ctl, control_rate=250, sensors=False)
    assert list(res.status) == [ExitStatus.FINISHED, ExitStatus.HIT_GROUND]
    return res


def test_missing_samples_are_empty_csv_fields_and_parquet_nulls(tmp_path):
    import pandas as pd
    import polars as pl
    from tiltcopter.tables import write_csv, write_timeseries

    res = _fall()
    write_csv(tmp_path / "ts.csv", res)
    write_timeseries(tmp_path / "ts.parquet", res)
    text = (tmp_path / "ts.csv").read_text()
    assert "nan" not in text.lower() and ",," in text
    a = pd.read_csv(tmp_path / "ts.csv")
    a.columns = [c.split(" [")[0] for c in a.columns]
    b = pd.read_parquet(tmp_path / "ts.parquet")
    assert list(a.columns) == list(b.columns) and a.shape == b.shape
    assert (a.isna().to_numpy() == b.isna().to_numpy()).all()
    # exactly the falling vehicle's samples from its exit on are missing (the time and index columns never)
    late = (b["vehicle"] == 1) & (b["t"] >= res.exit_time[1] - 1e-12)
    assert late.sum() > 0
    state = [c for c in b.columns if c not in ("vehicle", "t")]
    assert b.loc[late, state].isna().all().all() and not b.loc[~late, ["p_x", "p_z", "q_w"]].isna().any().any()
    np.testing.assert_allclose(a.to_numpy(float), b.to_numpy(float), rtol=1e-8, atol=1e-12, equal_nan=True)
    # polars reads both as nulls, the same count
    pc, pp = pl.read_csv(tmp_path / "ts.csv"), pl.read_parquet(tmp_path / "ts.parquet")
    assert sum(pc.null_count().row(0)) == sum(pp.null_count().row(0)) == int(b.isna().to_numpy().sum())
