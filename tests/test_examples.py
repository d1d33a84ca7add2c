"""Every example script runs as a user runs it (a process of its own, small sizes) and produces
what its docstring says: the flights it reports, the files it writes, the numbers it compares."""

import json
import re
import subprocess
import sys
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
# examples run elsewhere: paper_sweep.py by tests/test_paper_sweep.py
ELSEWHERE = {"paper_sweep.py"}
HERE = {"fly_paper_manoeuvre.py", "batch_sweep.py", "custom_controller.py", "scenario_file.py", "read_run_folder.py"}


def run(script, *args, tiltcopter=True, cwd=None):
    """The script's stdout; it must exit 0.  ``tiltcopter=False``: in a process where the
    package cannot be imported."""
    path = str(EXAMPLES / script)
    cmd = [sys.executable, path, *map(str, args)] if tiltcopter else \
        [sys.executable, "-c", "import runpy, sys; sys.modules['tiltcopter'] = None; sys.argv = sys.argv[1:]; "
                               "runpy.run_path(sys.argv[0], run_name='__main__')", path, *map(str, args)]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=cwd or ROOT)
    assert out.returncode == 0, f"{script} exited {out.returncode}:\n{out.stdout}\n{out.stderr}"
    return out.stdout


def test_every_example_is_run_by_a_test():
    assert {p.name for p in EXAMPLES.glob("*.py")} == HERE | ELSEWHERE


def test_fly_paper_manoeuvre(tmp_path):
    out = run("fly_paper_manoeuvre.py", "--roll-deg", "30", "--out", tmp_path / "ts.parquet")
    assert "roll 30 deg: FINISHED at t = 9.00 s" in out
    mm = float(re.search(r"max position error ([\d.]+) mm", out)[1])
    assert 0 < mm < 20
    ts = pd.read_parquet(tmp_path / "ts.parquet")
    assert len(ts) == 901 and ts["t"].iloc[-1] == 9.0                # 9 s at the 100 Hz log
    err = ((ts[["p_x", "p_y", "p_z"]].to_numpy() - ts[["p_ref_x", "p_ref_y", "p_ref_z"]].to_numpy()) ** 2).sum(1) ** 0.5
    assert abs(1e3 * err.max() - mm) < 0.01                           # the file holds the flight it reported


def test_batch_sweep(tmp_path):
    out = run("batch_sweep.py", "--rolls-deg", "0", "55", "--mass-errors", "0", "0.1", "--out", tmp_path / "r.parquet")
    lines = [ln for ln in out.splitlines() if ln.startswith("roll")]
    assert len(lines) == 4 and all("FINISHED" in ln for ln in lines)
    recs = pd.read_parquet(tmp_path / "r.parquet")
    assert list(zip(recs["roll_deg"], recs["mass_error"])) == [(0, 0), (0, 0.1), (55, 0), (55, 0.1)]
    assert (recs["status"] == "finished").all() and (recs["max_position_error_m"] < 0.02).all()
    # the mass differs, so the flights do: one batch, each vehicle its own parameters
    assert recs["max_position_error_m"].nunique() == 4


def test_custom_controller():
    out = run("custom_controller.py", "--roll-deg", "20", "--duration", "1")
    assert out.count("FINISHED at t = 1.00 s") == 2 and "the two flights are identical" in out


def test_scenario_file_then_read_its_run_folder(tmp_path):
    folder = tmp_path / "run"
    out = run("scenario_file.py", "--duration", "3.5", "--out", folder)
    assert "1 obstacle, 1 sweep axis" in out and out.count("sweep point") == 2
    assert re.search(r"flown: finished, passed=True", out)
    assert "refused: bad.toml: reference.waypoints.1.durashun: unknown key (did you mean duration?)" in out
    done = json.loads((folder / "complete.json").read_text())
    assert {"scenario.toml", "metrics.json", "timeseries.parquet", "replay.html"} <= set(done["files"])
    for name, size in done["files"].items():
        assert (folder / name).stat().st_size == size

    read = run("read_run_folder.py", folder, tiltcopter=False)       # pandas and pyarrow alone
    assert "scenario 'slide past a box'" in read and "status finished; 351 samples" in read
    a, b = map(float, re.search(r"error: ([\d.]+) mm from the time series, ([\d.]+) mm in metrics", read).groups())
    assert a == b and a > 0


def test_read_run_folder_refuses_a_folder_that_is_not_one(tmp_path):
    out = subprocess.run([sys.executable, str(EXAMPLES / "read_run_folder.py"), str(tmp_path)],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "not a finished run folder" in out.stderr
