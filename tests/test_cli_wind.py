"""Wind from the command line: `--wind LEVEL`, `--wind-mean-mps`, `--wind-ramp-s` and the wind
set-up fly exactly what roll_sweep flies with the same Wind and set-up; bad values are refused."""

import json

import pytest

import tiltcopter as tc
from tiltcopter.cli import main
from tiltcopter.plant.wind import Wind
from tiltcopter.sweep import roll_sweep, wind_setup

V = tc.Vehicle.from_preset("double-tilt")
KEYS = ("max_position_error_m", "max_attitude_error_rad", "status", "stable")


def test_run_with_wind_flies_what_roll_sweep_flies(tmp_path):
    out = tmp_path / "r"
    assert main(["run", "--roll-deg", "30", "--setup", "wind", "--wind", "moderate", "--wind-mean-mps", "7.7", "0", "0",
                 "--wind-ramp-s", "1", "--out", str(out)]) == 0
    w = Wind(mean_W=(7.7, 0.0, 0.0), turbulence="dryden", intensity="moderate", ramp_time=1.0)
    rec = roll_sweep(V, [30.0], [wind_setup()], seed=0, wind=w)[0]
    m = json.loads((out / "metrics.json").read_text())
    assert all(m[k] == rec[k] for k in KEYS) and m["setup"] == "wind-exact"
    sc = json.loads((out / "scenario.json").read_text())
    assert sc["wind"]["intensity"] == "moderate" and sc["wind"]["ramp_time"] == 1.0 and sc["wind"]["mean_W"][0] == 7.7
    calm = roll_sweep(V, [30.0], [wind_setup()], seed=0)[0]
    assert calm["max_position_error_m"] != rec["max_position_error_m"]          # the wind reached the flight


def test_sweep_with_wind_flies_what_roll_sweep_flies(tmp_path):
    f = tmp_path / "s.json"
    assert main(["sweep", "--setups", "wind", "tuned", "--step-deg", "45", "--max-deg", "45", "--wind", "light",
                 "--out", str(f)]) == 0
    recs = json.loads(f.read_text())
    ref = roll_sweep(V, [-45.0, 0.0, 45.0], [wind_setup(), tc_tuned()], seed=0,
                     wind=Wind(turbulence="dryden", intensity="light"))
    key = lambda r: (r["setup"], r["roll_deg"])  # noqa: E731
    assert [[r[k] for k in KEYS] for r in sorted(recs, key=key)] == [[r[k] for k in KEYS] for r in sorted(ref, key=key)]


def tc_tuned():
    from tiltcopter.sweep import tuned_setup
    return tuned_setup("exact")


@pytest.mark.parametrize("argv", [["run", "--wind-mean-mps", "nan", "0", "0"], ["run", "--wind-ramp-s", "-1"],
                                  ["run", "--wind", "gale"], ["sweep", "--wind-mean-mps", "1", "2"]])
def test_bad_wind_options_are_refused_on_one_line(tmp_path, capsys, argv):
    assert main(argv + ["--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "wind" in err


def test_wind_options_beside_a_scenario_file_are_refused(tmp_path, capsys):
    from importlib import resources

    f = resources.files("tiltcopter") / "scenarios" / "paper-manoeuvre.toml"
    assert main(["run", str(f), "--wind", "light", "--out", str(tmp_path / "x")]) == 2
    assert "--wind" in capsys.readouterr().err
