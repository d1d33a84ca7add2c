"""Every pydantic model the project exposes refuses bad input in the project's error, on one line,
however it is built: ``Model(...)``, ``Model.model_validate``, ``model_validate_json``."""

from __future__ import annotations

import importlib
import pkgutil
import tomllib
from pathlib import Path

import pytest
from pydantic import BaseModel, ValidationError

import tiltcopter as tc
import tiltcopter.vehicle as vehicle_module
from tiltcopter.errors import DescriptionError
from tiltcopter.validation import RefusingModel


def project_models() -> list[type[BaseModel]]:
    """Every pydantic model class defined in a module of the package."""
    for m in pkgutil.walk_packages(tc.__path__, "tiltcopter."):
        if m.name.endswith("__main__"):
            continue
        importlib.import_module(m.name)
    seen, todo = set(), [BaseModel]
    while todo:
        for sub in todo.pop().__subclasses__():
            if sub not in seen:
                seen.add(sub)
                todo.append(sub)
    return sorted((c for c in seen if c.__module__.startswith("tiltcopter.") and c is not RefusingModel),
                  key=lambda c: (c.__module__, c.__qualname__))


MODELS = project_models()


def test_the_models_are_found():
    names = {c.__name__ for c in MODELS}
    assert {"Vehicle", "Body", "Arm", "ControllerConfig", "PIDGains", "AllocationConfig", "Wind", "Scenario"} <= names


@pytest.mark.parametrize("model", MODELS, ids=lambda c: f"{c.__module__}.{c.__qualname__}")
def test_every_model_refuses_in_the_projects_error(model):
    assert issubclass(model, RefusingModel)
    bad = {"no_such_field_anywhere": 1.5}
    for build in (lambda: model.model_validate(bad), lambda: model.model_validate_json('{"no_such_field_anywhere": 1.5}'),
                  lambda: model.model_validate("not a table"), lambda: model(**bad)):
        with pytest.raises(DescriptionError) as info:
            build()
        e = info.value
        assert isinstance(e, ValueError) and not isinstance(e, ValidationError)
        msg = str(e)
        assert "\n" not in msg and msg.startswith(f"{model.__name__}: ") and len(msg) <= 1000


def test_model_validate_words_errors_as_the_file_loader_does():
    v = tc.Vehicle.from_preset("double-tilt")
    d = v.model_dump()
    d["body"]["mass"] = -1.0
    d["arms"][2]["rotor"]["max_speed"] = "fast"
    with pytest.raises(DescriptionError) as direct:
        tc.Vehicle.model_validate(d)
    with pytest.raises(ValidationError) as raw:          # what the loaders see, and word themselves
        tc.Vehicle.pydantic_validate(d)
    assert str(direct.value) == vehicle_module._one_line("Vehicle", raw.value)
    assert str(direct.value) == ("Vehicle: body.mass: Input should be greater than 0 (got -1.0); "
                                 "arms.2.rotor.max_speed: expected a number, got 'fast'")
    # a file with the same fault: the loader's message, with the file as origin
    text = (Path(tc.__file__).parent / "vehicles" / "double-tilt.toml").read_text()
    with pytest.raises(DescriptionError, match=r"^a file: body.mass: Input should be greater than 0 \(got -1\)"):
        tc.Vehicle.from_dict({**tomllib.loads(text), "body": {**tomllib.loads(text)["body"], "mass": -1}},
                             origin="a file")


def test_model_validate_still_builds_valid_models():
    v = tc.Vehicle.from_preset("double-tilt")
    assert tc.Vehicle.model_validate(v.model_dump()) == v
    assert tc.Vehicle.model_validate_json(v.model_dump_json()) == v
    from tiltcopter.control import ControllerConfig
    c = ControllerConfig.for_vehicle(v)
    assert ControllerConfig.model_validate(c.model_dump()) == c


def test_a_nested_model_alone_refuses_too():
    from tiltcopter.vehicle import Body
    with pytest.raises(DescriptionError, match=r"^Body: mass: .*greater than 0"):
        Body.model_validate({"mass": -2.0, "inertia": [[1, 0, 0], [0, 1, 0], [0, 0, 1]], "size": [0.1, 0.1, 0.1]})
