"""Every key a run's ``metrics.json`` and a sweep's JSON hold is documented by the record schema
(``metrics.unit_of``: a unit, ``text``, ``bool`` or one of ``NESTED``'s objects), walked in real
files written by the command line; the units a file states are the schema's."""

from __future__ import annotations

import json
from importlib import resources

import pyarrow.parquet as pq
import pytest

from tiltcopter.cli import main
from tiltcopter.metrics import CONTACT_UNITS, NESTED, unit_of

TWO_POINTS = """name = "two rolls"
seed = 0
[vehicle]
preset = "double-tilt"
[vehicle.overrides.body]
mass = 1.0
[reference]
kind = "paper"
[sweep.axes]
"reference.roll_deg" = [0.0, 20.0]
"controller.setup" = ["tuned"]
"""


def undocumented(rec: dict, where: str) -> list[str]:
    """The keys of one record (and of its nested objects) the schema does not document."""
    bad = []
    for key, val in rec.items():
        try:
            unit = unit_of(key)
        except KeyError:
            bad.append(f"{where}: {key}")
            continue
        if key == "units":
            bad += [f"{where}: units.{k} = {u!r}, the schema says {unit_of(k)!r}" for k, u in val.items()
                    if k not in rec or unit_of(k) != u]
        elif key == "null_reasons":
            bad += [f"{where}: null_reasons.{k} names no null" for k in val if rec.get(k, 0) is not None]
        elif key == "contact" and val is not None:
            bad += [f"{where}: contact.{k}" for k in val if k not in CONTACT_UNITS]
        elif key == "point":
            for k in val:
                try:
                    unit_of(f"point.{k}")
                except KeyError:
                    bad.append(f"{where}: point.{k}")
        elif unit == "object":
            assert key in NESTED
    return bad


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    d = tmp_path_factory.mktemp("schema")
    tunnel = resources.files("tiltcopter.scenarios").joinpath("rolled-tunnel.toml")
    (d / "points.toml").write_text(TWO_POINTS)
    for argv in (["run", "--roll-deg", "20", "--no-noise", "--out", str(d / "run")],
                 ["run", str(tunnel), "--out", str(d / "tunnel")],
                 ["sweep", "--setups", "paper", "--step-deg", "30", "--max-deg", "30", "--no-noise",
                  "--out", str(d / "sweep.json")],
                 ["sweep", str(d / "points.toml"), "--out", str(d / "points")]):
        assert main(argv) in (0, 1), argv
    return d


def test_every_key_written_is_in_the_schema(written):
    files = {"run/metrics.json": "run", "tunnel/metrics.json": "run", "sweep.json": "sweep",
             "points/sweep.json": "sweep"}
    bad, seen = [], set()
    for name, kind in files.items():
        data = json.loads((written / name).read_text())
        recs = [data] if kind == "run" else data
        assert recs and all(isinstance(r, dict) for r in recs)
        for i, r in enumerate(recs):
            bad += undocumented(r, f"{name}[{i}]")
            seen |= set(r)
    assert not bad, bad
    # the files hold the kinds of key the schema distinguishes: per-phase metrics, a flight's, nested ones
    assert {"max_all_position", "roll_settling_time_attitude", "passed", "least_clearance_m", "units", "point",
            "contact"} <= seen


def test_a_metrics_file_states_every_numeric_keys_unit(written):
    for name in ("run/metrics.json", "tunnel/metrics.json"):
        m = json.loads((written / name).read_text())
        numeric = {k for k, v in m.items() if k not in NESTED and (isinstance(v, (int, float)) or v is None)
                   and not isinstance(v, bool) and unit_of(k) not in ("text", "bool")}
        assert numeric and numeric <= set(m["units"]), (name, numeric - set(m["units"]))


def test_the_sweep_tables_give_every_column_a_unit(written):
    for name in ("sweep.parquet", "points/sweep.parquet"):
        schema = pq.read_schema(written / name)
        missing = [f.name for f in schema if not f.metadata or not f.metadata.get(b"unit")]
        assert not missing, (name, missing)
        assert {f.name: f.metadata[b"unit"].decode() for f in schema}.get(
            "point.reference.roll_deg", "deg") == "deg"


def test_a_key_outside_the_schema_is_caught():
    assert undocumented({"max_all_position": 0.1, "speed_of_light": 3e8, "point": {"reference.warp": 9}}, "x") == [
        "x: speed_of_light", "x: point.reference.warp"]
