"""The exported JSON Schemas accept every shipped vehicle preset and example scenario as written,
and refuse what the loaders refuse for its shape (an unknown key, an angle under its radian name)."""

import json
import tomllib
from importlib import resources

import jsonschema
import pytest

from tiltcopter import scenariofile as sf
from tiltcopter.cli import main
from tiltcopter.schema import scenario_schema, vehicle_schema
from tiltcopter.vehicle import presets


def validator(schema):
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def exported(kind, tmp_path):
    out = tmp_path / f"{kind}.json"
    assert main(["schema", kind, "--out", str(out)]) == 0
    return json.loads(out.read_text())


@pytest.mark.parametrize("name", presets())
def test_shipped_presets_validate_against_the_exported_schema(name, tmp_path):
    data = tomllib.loads(resources.files("tiltcopter.vehicles").joinpath(f"{name}.toml").read_text())
    assert list(validator(exported("vehicle", tmp_path)).iter_errors(data)) == []


def test_vehicle_schema_refuses_what_the_loader_refuses():
    v = validator(vehicle_schema())
    assert not v.is_valid({"extends": "double-tilt", "bodyy": {}})
    assert not v.is_valid({"arm": {"alpha": {"max": 3.0}}})           # angles are degrees in a file
    assert v.is_valid({"extends": "double-tilt", "arm": {"alpha": {"max_deg": 170.0}}})
    assert not v.is_valid({"body": {"mass": "heavy"}})


@pytest.mark.parametrize("name", sf.shipped_scenarios())
def test_shipped_scenarios_and_their_resolved_form_validate(name, tmp_path):
    v = validator(exported("scenario", tmp_path))
    assert list(v.iter_errors(tomllib.loads(sf.shipped_path(name).read_text()))) == []
    resolved = tomllib.loads(sf.scenario_toml(sf.resolve(sf.load_scenario(sf.shipped_path(name)))))
    assert list(v.iter_errors(resolved)) == []


def test_scenario_schema_refuses_unknown_keys_and_tags():
    v = validator(scenario_schema())
    assert not v.is_valid({"referense": {}})
    assert not v.is_valid({"reference": {"kind": "circle"}})
    assert not v.is_valid({"wind": {"mean": [1.0, 0.0, 0.0]}})
    assert v.is_valid({"extends": "base.toml", "seed": 3})
    # the vehicle's overrides and an inline vehicle are checked as vehicle files
    assert v.is_valid({"vehicle": {"preset": "double-tilt", "overrides": {"body": {"mass": 1.2}}}})
    assert not v.is_valid({"vehicle": {"preset": "double-tilt", "overrides": {"bodyy": {"mass": 1.2}}}})
    assert not v.is_valid({"vehicle": {"inline": {"arm": {"alpha": {"max": 3.0}}}}})


def test_schema_prints_json(capsys):
    assert main(["schema", "scenario"]) == 0
    assert json.loads(capsys.readouterr().out)["title"] == "tiltcopter scenario file"
