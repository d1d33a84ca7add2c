"""No result lost or corrupted: atomic writes, claimed and completed run folders, --out checked before
any computing, strict JSON with units, and sweeps that resume after SIGINT or SIGKILL of a real process."""

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import tiltcopter.sweep as sweep_mod
from processes import env as _env
from processes import interrupt
from tiltcopter.cli import main
import tiltcopter.errors as tc_errors
from tiltcopter.errors import OutputError
from tiltcopter.files import COMPLETE, atomic_path, claim_run_folder, write_text
from tiltcopter.metrics import json_record, unit_of



def test_atomic_write_leaves_old_file_whole_on_failure(tmp_path):
    f = tmp_path / "out.json"
    write_text(f, "old")
    with pytest.raises(RuntimeError):
        with atomic_path(f) as tmp:
            tmp.write_text("half")
            raise RuntimeError("killed mid-write")
    assert f.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["out.json"]
    write_text(f, "new")
    assert f.read_text() == "new" and oct(f.stat().st_mode & 0o777) != oct(0o600)


def test_run_folder_claimed_once(tmp_path):
    a, taken_a = claim_run_folder(tmp_path / "r")
    b, taken_b = claim_run_folder(tmp_path / "r")
    assert (a, taken_a) == (tmp_path / "r", None) and (b, taken_b) == (tmp_path / "r-2", tmp_path / "r")
    (tmp_path / "f").write_text("x")
    with pytest.raises(OutputError, match="is a file"):
        claim_run_folder(tmp_path / "f")
    with pytest.raises(OutputError, match="folder name"):
        claim_run_folder("")


def test_a_run_that_fails_before_writing_gives_its_folder_back(tmp_path, monkeypatch, capsys):
    def fails(*a, **k):
        raise tc_errors.InputError("the flight was refused")
    monkeypatch.setattr(sweep_mod, "roll_sweep", fails)
    assert main(["run", "--out", str(tmp_path / "r")]) == 2
    assert "the flight was refused" in capsys.readouterr().err and not (tmp_path / "r").exists()


def test_two_runs_into_one_folder_get_a_folder_each(tmp_path):
    out = tmp_path / "run"
    cmd = [sys.executable, "-m", "tiltcopter", "run", "--roll-deg", "20", "--csv", "--out", str(out)]
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=_env())
             for _ in range(2)]
    results = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], results
    folders = sorted(p.name for p in tmp_path.iterdir())
    assert folders == ["run", "run-2"]
    for name in folders:
        done = json.loads((tmp_path / name / COMPLETE).read_text())
        assert done["status"] == "complete"
        for f, size in done["files"].items():
            assert (tmp_path / name / f).stat().st_size == size > 0
        rows = (tmp_path / name / "timeseries.csv").read_text().splitlines()
        assert len(rows) == 902 and all(len(r.split(",")) == len(rows[0].split(",")) for r in rows)


def test_a_run_killed_while_writing_leaves_no_torn_file_and_no_completion_marker(tmp_path):
    out = tmp_path / "run"
    p = subprocess.Popen([sys.executable, "-m", "tiltcopter", "run", "--roll-deg", "20", "--csv", "--out", str(out)],
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=_env())
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and p.poll() is None and not (out / "scenario.json").exists():
        time.sleep(0.002)
    assert p.poll() is None, "the run ended before it could be killed"
    p.kill()
    p.wait(timeout=60)
    assert (out / ".tiltcopter-run").exists() and not (out / COMPLETE).exists()
    for f in out.iterdir():                    # what carries a final name is whole
        if f.suffix == ".json" and not f.name.startswith("."):
            json.loads(f.read_text())
        if f.name == "timeseries.csv":
            assert len(f.read_text().splitlines()) == 902
        if f.name == "timeseries.parquet":
            import pyarrow.parquet as pq
            assert pq.read_table(f).num_rows == 901
    again, taken = claim_run_folder(out)
    assert taken == out and again.name == "run-2"   # the killed run's folder is not reused


def test_bad_out_refused_before_computing(tmp_path, capsys, monkeypatch):
    def boom(*a, **k):
        raise AssertionError("computed before checking --out")
    monkeypatch.setattr(sweep_mod, "roll_sweep", boom)
    assert main(["sweep", "--setups", "paper", "--out", str(tmp_path / "missing" / "s.json")]) == 2
    err = capsys.readouterr().err
    assert "does not exist" in err and err.count("\n") == 1
    assert main(["sweep", "--setups", "paper", "--out", str(tmp_path)]) == 2
    assert "is a folder" in capsys.readouterr().err
    (tmp_path / "file").write_text("")
    assert main(["run", "--out", str(tmp_path / "file")]) == 2
    assert "is a file" in capsys.readouterr().err


def test_metrics_json_is_strict_with_units_and_reasons(tmp_path):
    rec = {"setup": "paper", "allocator": "paper", "roll_deg": 80.0, "status": "left_bounds", "exit_time_s": 3.5,
           "max_position_error_m": float("inf"), "max_attitude_error_rad": float("nan"), "stable": False}
    out = json_record(rec)
    assert out["max_position_error_m"] is None and out["max_attitude_error_rad"] is None
    assert "left_bounds at t = 3.5 s" in out["null_reasons"]["max_position_error_m"]
    json.loads(json.dumps(out, allow_nan=False))
    assert unit_of("rms_translate_yaw") == "rad" and unit_of("max_roll_x") == "m"
    assert unit_of("roll_settling_time_position") == "s" and unit_of("all_energy") == "J"
    with pytest.raises(KeyError):
        unit_of("rms_roll_unknown")
    assert main(["run", "--roll-deg", "10", "--out", str(tmp_path / "r")]) == 0
    text = (tmp_path / "r" / "metrics.json").read_text()
    assert "Infinity" not in text and "NaN" not in text
    m = json.loads(text)
    numeric = [k for k, v in m.items() if k not in ("units", "null_reasons") and not isinstance(v, (str, bool))]
    assert numeric and set(numeric) == set(m["units"])
    assert all(m[k] is not None or k in m["null_reasons"] for k in numeric)


SWEEP = ["sweep", "--setups", "paper", "--step-deg", "1", "--max-deg", "60", "--chunk-size", "1", "--no-noise"]
TOTAL = 121


def _interrupt(out: Path, sig: int, at_least: int = 5):
    return interrupt([*SWEEP, "--out", str(out)], out.with_name(out.name + ".parts"), sig, at_least)


@pytest.fixture(scope="module")
def whole_sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("whole") / "s.json"
    assert main([*SWEEP, "--out", str(out)]) == 0
    return json.loads(out.read_text())


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT])
def test_sweep_resumes_after_a_kill(tmp_path, sig, whole_sweep, monkeypatch, capsys):
    out = tmp_path / "s.json"
    code, err, done = _interrupt(out, sig)
    if sig == signal.SIGINT:
        assert code == 130 and "resumes" in err and "Traceback" not in err
    else:
        assert code == -signal.SIGKILL
    assert 5 <= len(done) < TOTAL and not out.exists()
    flown = []
    real = sweep_mod.roll_sweep
    monkeypatch.setattr(sweep_mod, "roll_sweep", lambda v, rolls, *a, **k: flown.extend(rolls) or real(v, rolls, *a, **k))
    assert main([*SWEEP, "--out", str(out)]) == 0
    assert f"({len(done)} finished chunks read back" in capsys.readouterr().out
    assert len(flown) == TOTAL - len(done)                     # nothing finished is flown again
    print(f"\n{signal.Signals(sig).name}: stopped after {len(done)} of {TOTAL} chunks; the same command flew "
          f"the other {len(flown)}")
    recs = json.loads(out.read_text())
    assert [r["roll_deg"] for r in recs] == [float(r) for r in range(-60, 61)]   # none lost, none twice
    assert recs == whole_sweep                                 # the same records as an uninterrupted sweep
    assert not out.with_name("s.json.parts").exists()


def test_resume_refuses_a_different_sweep(tmp_path, capsys):
    out = tmp_path / "s.json"
    parts = tmp_path / "s.json.parts"
    parts.mkdir()
    (parts / "manifest.json").write_text('{"format": 1, "other": true}')
    assert main(["sweep", "--setups", "paper", "--max-deg", "0", "--out", str(out)]) == 2
    assert "different sweep" in capsys.readouterr().err


def _strict(text):
    def refuse(name):
        raise AssertionError(f"{name} in JSON")
    return json.loads(text, parse_constant=refuse)


def test_printed_json_is_strict_with_units(capsys):
    assert main(["passage", "--width", "0.5", "--height", "0.3", "--roll-deg", "30"]) == 0
    out = _strict(capsys.readouterr().out)
    assert {"width_m", "height_m", "width_margin_m", "height_margin_m", "fits"} <= set(out)
    main(["trim", "--preset", "traditional", "--roll-deg", "80"])
    out = _strict(capsys.readouterr().out)
    assert out["feasible"] is False and "power_W" in out


def test_json_safe_names_each_null():
    from tiltcopter.files import dumps, json_safe
    import numpy as np
    obj, nulls = json_safe({"a": [1.0, float("nan")], "b": {"c": np.float64("inf")}, "d": np.arange(2)})
    assert obj == {"a": [1.0, None], "b": {"c": None}, "d": [0, 1]}
    assert set(nulls) == {"a.1", "b.c"} and "nan" in nulls["a.1"]
    with pytest.raises(ValueError):
        dumps({"x": float("nan")})
