"""Scenario files: validated like vehicle files, resolved into a self-contained file that flies the
same run bit for bit, swept over any field; every shipped example flies (shortened)."""

import json
import tomllib

import numpy as np
import pytest

from tiltcopter import scenariofile as sf
from tiltcopter.errors import InputError


def shortened(name: str) -> dict:
    """A shipped scenario as a table, its flight cut to about a second (and a sweep to two points)."""
    d = sf.load_scenario(sf.shipped_path(name)).model_dump(mode="json")
    r = d["reference"]
    if r["kind"] == "paper":
        r.update(roll_time=0.3, hold_time=0.1, move_time=0.4, settle_time=0.2)
    elif r["kind"] == "tunnel":
        r.update(turn_time=0.5, hold_time=0.2, pass_time=1.0, settle_time=0.2, length=0.2)
    else:
        for w in r["waypoints"][1:]:
            w["duration"] = 0.25
    if d["sweep"]:
        d["sweep"]["axes"]["reference.roll_deg"] = [-30.0, 30.0]
    return d


def test_shipped_examples_cover_each_capability():
    names = sf.shipped_scenarios()
    assert {"paper-manoeuvre", "roll-sweep", "waypoints-at-attitude", "rolled-tunnel", "wind"} <= set(names)
    kinds = {n: sf.load_scenario(sf.shipped_path(n)) for n in names}
    assert kinds["roll-sweep"].sweep is not None and kinds["wind"].wind.ramp_time > 0
    assert kinds["rolled-tunnel"].reference.kind == "tunnel" and kinds["rolled-tunnel"].obstacles
    assert any(w.rpy_deg != (0.0, 0.0, 0.0) for w in kinds["waypoints-at-attitude"].reference.waypoints)


@pytest.mark.parametrize("name", ["paper-manoeuvre", "roll-sweep", "waypoints-at-attitude", "rolled-tunnel", "wind"])
def test_each_shipped_example_flies(name):
    sc = sf.scenario_from_dict(shortened(name))
    points = sf.sweep_points(sc)
    runs = sf.run_points([p for _, p in points])
    assert len(runs) == (4 if name == "roll-sweep" else 1)
    for run in runs:
        assert run.record["status"] == "finished"
        assert np.all(np.isfinite(run.result.state[0]))
        # one vehicle per run, on its own time grid
        assert run.result.state.shape[0] == 1 and run.result.state.shape[1] == run.result.t.size
    if name == "rolled-tunnel":
        assert runs[0].record["least_clearance_m"] > 0 and runs[0].record["contact"] is None
    if name == "wind":
        assert np.ptp(runs[0].result.wind[0, :, 0]) > 0.5       # the mean wind ramps in


def test_sweep_point_flies_as_its_own_scenario():
    sc = sf.scenario_from_dict(shortened("roll-sweep"))
    points = sf.sweep_points(sc)
    assert [p for p, _ in points] == [{"controller.setup": s, "reference.roll_deg": r}
                                      for s in ("paper", "tuned") for r in (-30.0, 30.0)]
    batch = sf.run_points([p for _, p in points])
    alone = sf.run_scenario(points[3][1])
    assert np.array_equal(batch[3].result.state, alone.result.state, equal_nan=True)
    assert batch[3].record["roll_deg"] == 30.0 and batch[3].record["setup"] == "tuned-exact"
    assert batch[0].record["setup"] == "paper"


def test_range_axis_is_inclusive_and_bounded():
    sc = sf.load_scenario(sf.shipped_path("roll-sweep"))
    rolls = sorted({p["reference.roll_deg"] for p, _ in sf.sweep_points(sc)})
    assert rolls == [float(r) for r in range(-60, 61, 5)]
    d = shortened("roll-sweep")
    d["sweep"]["axes"]["reference.roll_deg"] = {"start": 0.0, "stop": 90.0, "step": 0.01}
    with pytest.raises(InputError, match="at most 1000"):
        sf.sweep_points(sf.scenario_from_dict(d))
    d["sweep"]["axes"] = {"reference.rol_deg": [1.0]}
    with pytest.raises(InputError, match="did you mean roll_deg"):
        sf.sweep_points(sf.scenario_from_dict(d))


def test_resolved_scenario_reads_back_equal_and_flies_the_same_bits(tmp_path):
    sc = sf.scenario_from_dict(shortened("wind"))
    res = sf.resolve(sc)
    assert res.vehicle.inline is not None and res.vehicle.preset is None
    f = tmp_path / "scenario.toml"
    f.write_text(sf.scenario_toml(res))
    back = sf.load_scenario(f)
    assert back == res
    assert sf.scenario_toml(sf.resolve(back)) == f.read_text()         # resolving is idempotent
    a, b = sf.run_scenario(sc), sf.run_scenario(back)
    for field in ("state", "servo", "motor", "commands", "wind"):
        assert np.array_equal(getattr(a.result, field), getattr(b.result, field), equal_nan=True)
    assert json.dumps(a.record, sort_keys=True, default=str) == json.dumps(b.record, sort_keys=True, default=str)


def test_toml_writer_round_trips_numbers_bit_for_bit():
    d = {"a": 0.1 + 0.2, "b": [1e-300, -2.5e17, 3], "s": "quote \" and \\ and ü", "t": {"x y": True, "z": [[1.0, 2.0]]},
         "l": [{"k": 1}, {"k": 2.0000000000000004}]}
    assert tomllib.loads(sf.dumps_toml(d)) == d
    with pytest.raises(InputError, match="non-finite"):
        sf.dumps_toml({"x": float("nan")})


@pytest.mark.parametrize("table, match", [
    ({"referense": {}}, r"x\.toml: referense: unknown key \(did you mean reference\?\)"),
    ({"reference": {"kind": "paper", "rol_deg": 3}}, r"reference\.rol_deg: unknown key \(did you mean roll_deg\?\)"),
    ({"reference": {"kind": "paper", "roll_deg": "45"}}, r"reference\.roll_deg: expected a number, got '45'"),
    ({"reference": {"kind": "paper", "roll_deg": 145}}, r"reference\.roll_deg: .*less than or equal to 90 \(got 145\)"),
    ({"wind": {"mean": [1, 0, 0]}}, r"wind\.mean: unknown key \(did you mean mean_W\?\)"),
    ({"obstacles": [{"kind": "box", "center": [0, 0, 0], "size": [1, 1, 1], "nme": "a"}]},
     r"obstacles\.0\.nme: unknown key \(did you mean name\?\)"),
    ({"rates": {"log_hz": 300.0}}, r"log_hz = 300 Hz must divide"),
    ({"vehicle": {"preset": "double-tilt", "file": "v.toml"}}, r"vehicle: give exactly one of preset, file or inline"),
    ({"controller": {"setup": "paper", "allocator": "constrained"}}, r"the paper set-up has its own"),
    ({"vehicle": {"preset": "double-tilts"}}, r"vehicle: unknown preset 'double-tilts' \(did you mean double-tilt\?\)"),
])
def test_bad_scenarios_are_refused_on_one_line(table, match):
    with pytest.raises(InputError, match=match) as e:
        sf.scenario_from_dict(table, origin="x.toml")
    assert "\n" not in str(e.value) and str(e.value).startswith("x.toml: ")


def test_scenario_file_read_with_limits_and_vehicle_file_relative_to_it(tmp_path, monkeypatch):
    (tmp_path / "big.toml").write_text("x = 1\n" * 300000)
    with pytest.raises(InputError, match="more than the 1048576"):
        sf.load_scenario(tmp_path / "big.toml")
    (tmp_path / "s.json").write_text("{}")
    with pytest.raises(InputError, match="must be a .toml file"):
        sf.load_scenario(tmp_path / "s.json")
    sub = tmp_path / "cfg"
    sub.mkdir()
    (sub / "heavy.toml").write_text('extends = "double-tilt"\n[body]\nmass = 1.2\n')
    (sub / "s.toml").write_text('[vehicle]\nfile = "heavy.toml"\n[vehicle.overrides]\nname = "heavier"\n'
                                '[reference]\nkind = "paper"\n')
    monkeypatch.chdir(tmp_path)
    sc = sf.load_scenario(sub / "s.toml")
    v = sf.build_vehicle(sc)
    assert v.mass == 1.2 and v.name == "heavier"
    assert sf.build_vehicle(sf.resolve(sc)) == v


def write(tmp_path, name: str, table: dict):
    f = tmp_path / f"{name}.toml"
    f.write_text(sf.dumps_toml(table))
    return f


def test_cli_run_file_then_its_folder_scenario_repeats_the_run_bit_for_bit(tmp_path, capsys):
    from tiltcopter.cli import main

    f = write(tmp_path, "tunnel", shortened("rolled-tunnel"))
    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["run", str(f), "--csv", "--out", str(a)]) in (0, 1)
    assert main(["run", str(a / "scenario.toml"), "--csv", "--out", str(b)]) in (0, 1)
    for name in ("scenario.toml", "metrics.json", "timeseries.csv"):
        assert (a / name).read_bytes() == (b / name).read_bytes(), name
    done = json.loads((a / "complete.json").read_text())["files"]
    assert {"scenario.toml", "metrics.json", "timeseries.csv", "replay.html", "attitude.png"} <= set(done)
    # the time series holds every bit: read back it equals the flight
    header = (a / "timeseries.csv").read_text().splitlines()[0].split(",")
    table = np.loadtxt(a / "timeseries.csv", delimiter=",", skiprows=1)
    run = sf.run_scenario(sf.load_scenario(a / "scenario.toml"))
    x = header.index("p_x [m]")
    assert np.array_equal(table[:, x:x + 13], run.result.state[0], equal_nan=True)
    out = capsys.readouterr().out
    assert "run folder:" in out
    # the replay shows the tunnel's walls and the thrusts the rotors made
    import re
    page = (a / "replay.html").read_text()
    data = json.loads(re.search(r'<script id="flight" type="application/json">(.*?)</script>', page, re.S).group(1))
    walls = sf.waypoint_scenario(run.scenario, run.vehicle).obstacles
    assert len(data["boxes"]) == sum(len(w.boxes()) for w in walls) > 0
    k = run.vehicle.arrays.k
    w = run.result.motor[0, 0, :run.vehicle.n_arms]
    np.testing.assert_allclose(data["thrust"][0], k * w * np.abs(w), rtol=1e-4)


def test_cli_sweep_file_writes_one_record_per_point(tmp_path, capsys):
    from tiltcopter.cli import main

    f = write(tmp_path, "rolls", shortened("roll-sweep"))
    assert main(["sweep", str(f), "--out", str(tmp_path / "s")]) == 0
    recs = json.loads((tmp_path / "s" / "sweep.json").read_text())
    assert [(r["point"]["controller.setup"], r["point"]["reference.roll_deg"], r["roll_deg"]) for r in recs] == \
        [("paper", -30.0, -30.0), ("paper", 30.0, 30.0), ("tuned", -30.0, -30.0), ("tuned", 30.0, 30.0)]
    assert sf.load_scenario(tmp_path / "s" / "scenario.toml").sweep is not None
    assert "4 points" in capsys.readouterr().out


def test_cli_refuses_a_file_with_options_and_a_sweep_file_to_run(tmp_path, capsys):
    from tiltcopter.cli import main

    f = write(tmp_path, "rolls", shortened("roll-sweep"))
    assert main(["run", str(f), "--out", str(tmp_path / "r")]) == 2
    assert "has sweep axes" in capsys.readouterr().err
    assert main(["run", str(f), "--roll-deg", "10"]) == 2
    assert "give --roll-deg in it" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()                 # a refused run leaves no folder behind


def test_readme_scenario_example_is_a_valid_scenario():
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    d = tomllib.loads(re.search(r"```toml\n(.*?)```", text, re.S).group(1))
    assert d.pop("extends") == "base.toml"
    sc = sf.scenario_from_dict(d, origin="README.md")
    points = sf.sweep_points(sc)
    assert len(points) == 10 and points[-1][1].seed == 4
    assert points[1][1].seed == 1 and points[5][1].reference.waypoints[1].rpy_deg == (30.0, 0.0, 0.0)  # last axis fastest
    assert sf.build_vehicle(sc).mass == 1.2
    assert sf.waypoint_scenario(sc, sf.build_vehicle(sc)).duration == pytest.approx(12.0)


def test_the_main_command_writes_a_scenario_file_that_repeats_it_bit_for_bit(tmp_path):
    """``tiltcopter run`` (the paper's manoeuvre on its options) writes ``scenario.toml`` beside its
    other files; ``tiltcopter run FOLDER/scenario.toml`` flies the same time series, every bit."""
    import pandas as pd

    from tiltcopter.cli import main

    a, b = tmp_path / "a", tmp_path / "b"
    assert main(["run", "--roll-deg", "30", "--seed", "3", "--out", str(a)]) == 0
    assert (a / "scenario.toml").is_file()
    sc = sf.load_scenario(a / "scenario.toml")
    assert sc.reference.roll_deg == 30.0 and sc.seed == 3 and sc.vehicle.inline is not None
    assert main(["run", str(a / "scenario.toml"), "--out", str(b)]) == 0
    ta, tb = pd.read_parquet(a / "timeseries.parquet"), pd.read_parquet(b / "timeseries.parquet")
    assert list(ta.columns) == list(tb.columns)
    assert np.array_equal(ta.to_numpy(), tb.to_numpy(), equal_nan=True)
    assert "scenario.toml" in json.loads((a / "complete.json").read_text())["files"]
