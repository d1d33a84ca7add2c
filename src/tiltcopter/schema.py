"""JSON Schemas of the files a user writes: vehicle files and scenario files (``tiltcopter schema``).

Both describe the *file*, not only the model behind it: a vehicle file gives its angles in
degrees (``min_deg``), may give one ``[arm]`` template with ``n_arms`` and ``spin``, and either
file may ``extends`` another, which can supply any field, so no field is required except the
tags (``kind``) that pick a variant.  Beyond the schema the loaders check what a schema cannot
(plausible ranges, an inertia a body can have, a sweep axis naming a field).
"""

from __future__ import annotations

import copy
from typing import Any

__all__ = ["vehicle_schema", "scenario_schema", "SCHEMA_DIALECT"]

SCHEMA_DIALECT = "https://json-schema.org/draft/2020-12/schema"

_ANGLES = {"Arm": ("azimuth", "rotation_rpy"), "Joint": ("min", "max", "fixed")}


def _relax(node: Any, keep=("kind",)) -> Any:
    """Every ``required`` list cut to the tags in ``keep`` (a base file may give the rest)."""
    if isinstance(node, dict):
        out = {k: _relax(v, keep) for k, v in node.items()}
        if "required" in out:
            req = [r for r in out["required"] if r in keep]
            if req:
                out["required"] = req
            else:
                del out["required"]
        return out
    if isinstance(node, list):
        return [_relax(v, keep) for v in node]
    return node


def _degrees(prop: dict) -> dict:
    import math

    prop = copy.deepcopy(prop)
    d = prop.get("default")
    if isinstance(d, (int, float)) and not isinstance(d, bool):
        prop["default"] = math.degrees(d)
    elif isinstance(d, list):
        prop["default"] = [math.degrees(x) for x in d]
    prop["description"] = (prop.get("description", "") + " (degrees in a file)").strip()
    return prop


def vehicle_schema() -> dict:
    """The schema of a vehicle TOML file (from ``Vehicle.model_json_schema()``)."""
    from .vehicle import MAX_ARMS, Vehicle

    s = copy.deepcopy(Vehicle.model_json_schema())
    for name, keys in _ANGLES.items():
        props = s["$defs"][name]["properties"]
        for k in keys:
            props[f"{k}_deg"] = _degrees(props.pop(k))
    top = s["properties"]
    top["extends"] = {"type": "string", "description": "a preset's name or a vehicle file (relative to this one) "
                                                       "whose tables this file overrides"}
    top["n_arms"] = {"type": "integer", "minimum": 1, "maximum": MAX_ARMS,
                     "description": "number of identical arms made from the [arm] template"}
    top["arm"] = {"$ref": "#/$defs/Arm", "description": "the template of identical arms (with n_arms and spin)"}
    top["spin"] = {"type": "array", "items": {"enum": [1, -1]}, "description": "the spin of each templated arm's rotor"}
    s = _relax(s, keep=("model",))
    return {**s, "$schema": SCHEMA_DIALECT, "title": "tiltcopter vehicle file"}


def scenario_schema() -> dict:
    """The schema of a scenario TOML file (from ``scenariofile.Scenario.model_json_schema()``)."""
    from .scenariofile import Scenario

    s = copy.deepcopy(Scenario.model_json_schema())
    # the vehicle given inline or as overrides is (part of) a vehicle file: checked by its schema
    v = vehicle_schema()
    vdefs = v.pop("$defs")
    clash = set(vdefs) & set(s["$defs"])
    if clash:                                    # a model renamed into a clash: a bug, not bad input
        raise RuntimeError(f"schema names defined by both files' models: {sorted(clash)}")
    s["$defs"].update(vdefs)
    s["$defs"]["VehicleFile"] = {k: val for k, val in v.items() if k not in ("$schema", "title")}
    spec = s["$defs"]["VehicleSpec"]["properties"]
    spec["inline"] = {"anyOf": [{"$ref": "#/$defs/VehicleFile"}, {"type": "null"}], "default": None,
                      "description": "a vehicle description as a vehicle file writes it"}
    spec["overrides"] = {"$ref": "#/$defs/VehicleFile", "description": "tables merged over the vehicle"}
    s["properties"]["extends"] = {"type": "string", "description": "a scenario file (relative to this one) whose "
                                                                    "tables this file overrides"}
    s = _relax(s)
    return {**s, "$schema": SCHEMA_DIALECT, "title": "tiltcopter scenario file"}
