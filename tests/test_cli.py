"""The command line: each command runs, prints what it promises and refuses bad input in one line."""

import json

import pytest

from tiltcopter.cli import main


def test_presets(capsys):
    assert main(["presets"]) == 0
    assert "double-tilt" in capsys.readouterr().out


def test_trim_json(capsys):
    assert main(["trim", "--roll-deg", "45"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["feasible"] and out["thrust_to_weight"] == pytest.approx(1.0, rel=1e-6)
    assert out["servo_margin_deg"] == pytest.approx(45.0, abs=1e-5) and len(out["servo_margins_deg"]) == 4
    assert out["total_thrust_margin_N"] == pytest.approx(4 * out["thrust_margins_N"][0], rel=1e-5)
    assert out["has_margin"] and out["margin_thresholds"]["servo_margin_deg"] == 5.0
    assert main(["trim", "--preset", "traditional", "--roll-deg", "10"]) == 1  # no tilted hover


def test_passage(capsys):
    assert main(["passage", "--width", "0.5", "--height", "0.3", "--roll-deg", "30"]) == 0
    assert json.loads(capsys.readouterr().out)["fits"]
    assert main(["passage", "--width", "0.3", "--height", "0.3"]) == 1


def test_bad_preset_is_one_line(capsys):
    assert main(["trim", "--preset", "nope"]) == 2
    err = capsys.readouterr().err
    assert "unknown preset" in err and err.count("\n") == 1


def test_run_writes_a_run_folder(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["run", "--roll-deg", "30", "--csv", "--out", str(out)])
    text = capsys.readouterr().out
    assert code == 0 and "stable=True" in text
    for name in ("scenario.json", "metrics.json", "timeseries.csv", "attitude.png", "position.png", "replay.html"):
        assert (out / name).stat().st_size > 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["roll_deg"] == 30.0 and metrics["stable"]
    header = (out / "timeseries.csv").read_text().splitlines()[0]
    assert header.startswith("vehicle [index in the batch],t [s],p_x [m]")


def test_sweep_writes_records(tmp_path):
    out = tmp_path / "s.json"
    assert main(["sweep", "--setups", "paper", "--step-deg", "30", "--max-deg", "30", "--out", str(out)]) == 0
    recs = json.loads(out.read_text())
    assert [r["roll_deg"] for r in recs] == [-30.0, 0.0, 30.0] and all(r["allocator"] == "paper" for r in recs)


def test_tunnel_run_folder(tmp_path, capsys):
    import json

    assert main(["tunnel", "--presets", "double-tilt", "traditional", "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "tunnel.json").read_text())
    rows = {(r["vehicle"], r["attitude"]): r for r in data["flights"]}
    assert rows[("double-tilt", "parallel")]["passed"] and rows[("double-tilt", "parallel")]["least_clearance_m"] > 0.015
    assert not rows[("traditional", "parallel")]["geometry"]["hover_feasible"]
    assert not rows[("traditional", "parallel")]["passed"]
    assert rows[("traditional", "level")]["status"] == "CONTACT"
    assert (tmp_path / "tunnel-clearance.png").read_bytes()[:4] == b"\x89PNG"
    assert "rotor" in capsys.readouterr().out
    assert main(["tunnel", "--width", "0"]) == 2


def test_window_run_folder(tmp_path, capsys):
    import json

    assert main(["window", "--width", "0.43", "--yaw-deg", "40", "--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "window.json").read_text())
    assert data["passed"] and not data["passes_unfolded"] and [f["rotor"] for f in data["folds"]] == [3, 1]
    assert data["least_clearance_m"] > 0.002 and data["contact"] is None
    assert (tmp_path / "window-flight.png").read_bytes()[:4] == b"\x89PNG"
    assert main(["window", "--width", "0.3"]) == 2            # no rotor-by-rotor passage that narrow


def test_tiltcopter_alone_runs_the_main_job_like_python_m(monkeypatch):
    """The console script (``tiltcopter.cli:main``, no argv) and ``python -m tiltcopter`` both run
    ``run`` with its defaults when given no command."""
    import runpy
    import sys
    import tomllib
    from pathlib import Path

    from tiltcopter import cli

    scripts = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())["project"]["scripts"]
    assert scripts == {"tiltcopter": "tiltcopter.cli:main"}
    seen = []
    monkeypatch.setattr(cli, "_cmd_run", lambda args: seen.append((args.command, args.file, args.roll_deg)) or 0)
    monkeypatch.setattr(sys, "argv", ["tiltcopter"])
    assert cli.main() == 0
    monkeypatch.setattr(sys, "argv", ["python -m tiltcopter"])
    with pytest.raises(SystemExit) as e:
        runpy.run_module("tiltcopter", run_name="__main__", alter_sys=True)
    assert e.value.code == 0
    assert seen == [("run", None, 45.0), ("run", None, 45.0)]
