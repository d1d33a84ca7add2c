"""Scenario files: one TOML file describes a whole experiment, validated like a vehicle file.

A scenario names the vehicle (a preset or a vehicle file, with overrides), the controller
set-up, the reference (the paper's manoeuvre, way-points, or the rolled tunnel), obstacles,
wind, sensors, the plant's rates, the seed and, for ``tiltcopter sweep``, sweep axes: dotted
field paths, each a list of values or a ``{start, stop, step}`` range, flown as their product.

Angles are degrees in the file (keys ending in ``_deg``) and radians once built.  Every
refusal is an ``InputError`` on one line naming the file, the field, the value and what was
expected; an unknown key is refused with the nearest known one ("did you mean").

:func:`resolve` turns a scenario into its self-contained form (the vehicle's description
inline, every default written out) and :func:`dumps_toml` writes it: a run folder's
``scenario.toml``, which flies the same run bit for bit.
"""

from __future__ import annotations

import copy
import difflib
import itertools
import json
import math
import re
import typing
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal, Union

from pydantic import BaseModel, Field, ValidationError, model_validator

from .errors import DescriptionError, InputError
from .files import extends_chain, read_toml
from .plant.wind import Wind
from .validation import DescriptionModel
from .validation import short_repr as _short

__all__ = ["Scenario", "load_scenario", "scenario_from_dict", "resolve", "dumps_toml", "sweep_points",
           "shipped_scenarios", "shipped_path", "run_scenario", "run_points", "sweep_to_folder", "MAX_FILE_BYTES",
           "MAX_POINTS", "PARTS"]

MAX_FILE_BYTES = 1 << 20
"""Largest scenario file, bytes."""
MAX_POINTS = 1000
"""Most points one sweep flies (the product of its axes)."""

Vec3 = tuple[float, float, float]


class _Model(DescriptionModel):
    @classmethod
    def _refusal(cls, e: ValidationError) -> DescriptionError:
        return DescriptionError(_one_line(cls.__name__, e))

    @classmethod
    def _numeric(cls, annotation) -> bool:
        return "float" in str(annotation) or annotation is int


class VehicleSpec(_Model):
    """Exactly one of ``preset``, ``file`` (relative to the scenario file) or ``inline`` (a vehicle
    description as a vehicle file writes it); ``overrides`` are merged over it, table by table."""

    preset: str | None = None
    file: str | None = None
    inline: dict[str, Any] | None = None
    overrides: dict[str, Any] = {}

    @model_validator(mode="after")
    def _one(self) -> VehicleSpec:
        given = [k for k in ("preset", "file", "inline") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError(f"give exactly one of preset, file or inline (got {', '.join(given) or 'none'})")
        if self.preset is not None:
            from .vehicle import presets

            if self.preset not in presets():
                near = difflib.get_close_matches(self.preset, presets(), n=1, cutoff=0.6)
                raise ValueError(f"unknown preset {_short(self.preset)}{f' (did you mean {near[0]}?)' if near else ''}; "
                                 f"choose one of {', '.join(presets())}, or give file = \"<vehicle>.toml\"")
        return self


class ControllerSpec(_Model):
    """The controller set-up of ``tiltcopter.sweep``: ``tuned`` (ours, with ``allocator`` exact or
    constrained), ``paper`` or ``paper-level-mixer`` (the paper's scheme); bandwidths in rad/s."""

    setup: Literal["tuned", "paper", "paper-level-mixer"] = "tuned"
    allocator: Literal["exact", "constrained"] = "exact"
    position_bandwidth: float = Field(default=2.0, gt=0, le=100)
    attitude_bandwidth: float = Field(default=10.0, gt=0, le=1000)


class PaperReference(_Model):
    """The paper's Sec. 5 manoeuvre (``scenario.PaperManoeuvre``): roll, hold, a line, hold."""

    kind: Literal["paper"] = "paper"
    roll_deg: float = Field(default=45.0, ge=-90, le=90)
    roll_time: float = Field(default=2.0, gt=0, le=3600)
    hold_time: float = Field(default=1.0, gt=0, le=3600)
    move_time: float = Field(default=4.0, gt=0, le=3600)
    settle_time: float = Field(default=2.0, gt=0, le=3600)
    distance: float = Field(default=1.0, ge=-1e3, le=1e3)
    heading_deg: float = Field(default=45.0, ge=-360, le=360)
    start_W: Vec3 = (0.0, 0.0, 1.0)


class WaypointSpec(_Model):
    p_W: Vec3
    rpy_deg: Vec3 = (0.0, 0.0, 0.0)
    duration: float | None = Field(default=None, gt=0, le=3600)
    phase: str = Field(default="move", min_length=1, max_length=100)


class WaypointsReference(_Model):
    """Way-points at any attitude (``scenario.WaypointScenario``), from rest at the first."""

    kind: Literal["waypoints"] = "waypoints"
    waypoints: list[WaypointSpec] = Field(min_length=2, max_length=1000)
    max_speed: float = Field(default=0.5, gt=0, le=100)
    max_accel: float = Field(default=1.0, gt=0, le=100)
    max_rate: float = Field(default=1.0, gt=0, le=100)
    max_angular_accel: float = Field(default=2.0, gt=0, le=1000)
    min_duration: float = Field(default=0.5, gt=0, le=3600)
    tilt_with_acceleration: bool = False


class TunnelReference(_Model):
    """Sec. 3.1's rolled tunnel (``scenario.RolledTunnel``), its walls added to the obstacles;
    ``centred``: the vehicle's hover cross-section centred between the walls."""

    kind: Literal["tunnel"] = "tunnel"
    width: float = Field(gt=0, le=20)
    height: float = Field(gt=0, le=20)
    tunnel_roll_deg: float = Field(default=45.0, ge=-360, le=360)
    length: float = Field(default=1.0, gt=0, le=100)
    yaw_deg: float = Field(default=45.0, ge=-360, le=360)
    attitude: Literal["parallel", "level"] = "parallel"
    approach: float = Field(default=0.6, gt=0, le=100)
    beyond: float = Field(default=0.6, gt=0, le=100)
    height_W: float = Field(default=1.0, ge=-1e3, le=1e3)
    turn_time: float = Field(default=2.5, gt=0, le=3600)
    hold_time: float = Field(default=1.0, gt=0, le=3600)
    pass_time: float = Field(default=6.0, gt=0, le=3600)
    settle_time: float = Field(default=1.0, gt=0, le=3600)
    centred: bool = True


ReferenceSpec = Annotated[Union[PaperReference, WaypointsReference, TunnelReference], Field(discriminator="kind")]


class BoxSpec(_Model):
    kind: Literal["box"] = "box"
    center: Vec3
    size: Vec3
    rpy_deg: Vec3 = (0.0, 0.0, 0.0)
    name: str = Field(default="box", min_length=1, max_length=100)


class TunnelSpec(_Model):
    kind: Literal["tunnel"] = "tunnel"
    center: Vec3
    length: float = Field(gt=0, le=1e3)
    width: float = Field(gt=0, le=1e3)
    height: float = Field(gt=0, le=1e3)
    rpy_deg: Vec3 = (0.0, 0.0, 0.0)
    wall: float = Field(default=0.02, gt=0, le=100)
    name: str = Field(default="tunnel", min_length=1, max_length=100)


class WindowSpec(_Model):
    kind: Literal["window"] = "window"
    center: Vec3
    width: float = Field(gt=0, le=1e3)
    height: float = Field(gt=0, le=1e3)
    rpy_deg: Vec3 = (0.0, 0.0, 0.0)
    thickness: float = Field(default=0.02, gt=0, le=100)
    frame: float = Field(default=2.0, gt=0, le=1e3)
    name: str = Field(default="window", min_length=1, max_length=100)


ObstacleSpec = Annotated[Union[BoxSpec, TunnelSpec, WindowSpec], Field(discriminator="kind")]


class SensorsSpec(_Model):
    """``enabled``: the controller sees the vehicle's IMU and pose sensor (else the true state);
    ``noise``: with their noise and biases."""

    enabled: bool = True
    noise: bool = True


class RatesSpec(_Model):
    """Hz: the plant's RK4 step ``1/plant_hz``, the built-in controller's rate, the log's rate."""

    plant_hz: float = Field(default=1000.0, ge=10, le=1e5)
    control_hz: float = Field(default=250.0, ge=1, le=1e5)
    log_hz: float = Field(default=100.0, ge=1, le=1e5)


class PlantSpec(_Model):
    servo_reaction: bool = True
    gyroscopic: bool = True
    moving_mass: bool = False
    """The configuration-dependent mass distribution (``simulate``'s ``moving_mass``)."""


class FaultSpec(_Model):
    """A rotor's fault from ``time`` (s) on (``plant.faults.Fault``): ``kind`` coast (ESC off),
    brake (0 V), stuck-alpha or stuck-beta (the servo holds its angle); ``told_after`` (s): the
    allocator is told that long after (absent: never)."""

    rotor: int = Field(ge=0, le=63)
    time: float = Field(ge=0, le=3600)
    kind: Literal["coast", "brake", "stuck-alpha", "stuck-beta"] = "coast"
    told_after: float | None = Field(default=None, ge=0, le=3600)

    def fault(self):
        from .plant.faults import Fault

        return Fault(self.rotor, self.time, self.kind, self.told_after)


class RangeSpec(_Model):
    """``start`` to ``stop`` inclusive in steps of ``step``."""

    start: float
    stop: float
    step: float = Field(gt=0)

    def values(self) -> list[float]:
        n = int(math.floor((self.stop - self.start) / self.step + 1e-9)) + 1
        if n < 1:
            raise ValueError(f"range from {self.start:g} to {self.stop:g} is empty; give start <= stop")
        if n > MAX_POINTS:
            raise ValueError(f"range from {self.start:g} to {self.stop:g} in steps of {self.step:g} has {n} values; "
                             f"at most {MAX_POINTS}")
        return [round(self.start + k * self.step, 12) for k in range(n)]


class SweepSpec(_Model):
    """``axes``: a dotted field path (``reference.roll_deg``) to a list of values or a range."""

    axes: dict[str, Union[RangeSpec, list[Any]]] = Field(min_length=1)


class Scenario(_Model):
    """A whole experiment.  See the module docstring and ``tiltcopter schema scenario``."""

    name: str = Field(default="scenario", min_length=1, max_length=200)
    vehicle: VehicleSpec = VehicleSpec(preset="double-tilt")
    controller: ControllerSpec = ControllerSpec()
    reference: ReferenceSpec = PaperReference()
    obstacles: list[ObstacleSpec] = Field(default=[], max_length=1000)
    wind: Wind | None = None
    """Still air when absent."""
    sensors: SensorsSpec = SensorsSpec()
    rates: RatesSpec = RatesSpec()
    plant: PlantSpec = PlantSpec()
    faults: list[FaultSpec] = Field(default=[], max_length=1000)
    """In-flight faults (``[[faults]]`` tables); none when absent."""
    duration: float | None = Field(default=None, gt=0, le=3600)
    """s: fly this long, the reference holding its last pose after its end; absent: the reference's length."""
    seed: int = Field(default=0, ge=0, le=2**63 - 1)
    sweep: SweepSpec | None = None

    @model_validator(mode="after")
    def _combinations(self) -> Scenario:
        if self.controller.setup != "tuned" and self.controller.allocator != "exact":
            raise ValueError(f"controller.allocator {self.controller.allocator!r} is the tuned set-up's; the "
                             f"{self.controller.setup} set-up has its own (leave allocator out)")
        if self.reference.kind == "paper" and self.obstacles:
            raise ValueError("obstacles are checked on way-point and tunnel references; the paper's manoeuvre "
                             "flies in free space (give reference.kind = \"waypoints\")")
        if self.reference.kind != "paper" and (self.controller.setup != "tuned" or self.controller.allocator != "exact"):
            raise ValueError("way-point and tunnel references fly the built-in controller: controller.setup = "
                             "\"tuned\" with allocator \"exact\"")
        r = self.rates
        for name in ("control_hz", "log_hz"):
            ratio = r.plant_hz / getattr(r, name)
            if abs(ratio - round(ratio)) > 1e-9:
                raise ValueError(f"rates.{name} = {getattr(r, name):g} Hz must divide rates.plant_hz = {r.plant_hz:g} "
                                 "Hz a whole number of times")
        return self


# ---- reading ---------------------------------------------------------------------------

def shipped_scenarios() -> list[str]:
    """Names of the example scenario files shipped with the package."""
    return sorted(p.name[:-5] for p in resources.files("tiltcopter.scenarios").iterdir() if p.name.endswith(".toml"))


def shipped_path(name: str) -> Path:
    """The path of a shipped scenario file."""
    if name not in shipped_scenarios():
        raise InputError(f"unknown shipped scenario {name!r}; choose one of {', '.join(shipped_scenarios())}")
    return Path(str(resources.files("tiltcopter.scenarios").joinpath(f"{name}.toml")))


def deep_merge(base: dict, over: dict) -> dict:
    """``over`` merged into ``base`` table by table (the vehicle files' rule: an angle given in one
    unit replaces the other)."""
    from .vehicle import _deep_merge

    return _deep_merge(base, over)


def _sub_model(tp, key):
    """The model of the field ``key`` under annotation ``tp`` (lists and discriminated unions seen through)."""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin is Annotated:
        return _sub_model(args[0], key)
    if isinstance(tp, type) and issubclass(tp, BaseModel):
        f = tp.model_fields.get(key)
        return None if f is None else f.annotation
    if origin in (list, tuple) and isinstance(key, int):
        return args[0] if args else None
    if origin is dict:
        return args[1] if len(args) > 1 else None
    models = [a for a in args if isinstance(a, type) and issubclass(a, BaseModel)]
    for m in models:                         # a discriminated union: its tag is in the path
        kind = m.model_fields.get("kind")
        if kind is not None and kind.default == key:
            return m
    for a in args:                           # Optional[...] and plain unions
        sub = _sub_model(a, key)
        if sub is not None:
            return sub
    return None


def _known(loc) -> list[str]:
    tp: Any = Scenario
    for part in loc[:-1]:
        tp = _sub_model(tp, part)
        if tp is None:
            return []
    names: list[str] = []
    for cand in [tp] + list(typing.get_args(tp)):
        if isinstance(cand, type) and issubclass(cand, BaseModel):
            names += list(cand.model_fields)
    return names


_TAGS = ("paper", "waypoints", "tunnel", "box", "window")


def _one_line(origin: str, e: ValidationError) -> str:
    """One line for pydantic's errors: field path, reason, value; an unknown key with the nearest known one."""
    parts = []
    for err in e.errors()[:3]:
        loc = list(err["loc"])
        # a discriminated union's tag (``reference.paper.roll_deg``) is no key of the file
        shown = [str(p) for i, p in enumerate(loc)
                 if not (i > 0 and p in _TAGS and (loc[i - 1] == "reference" or isinstance(loc[i - 1], int)))]
        msg = err["msg"].removeprefix("Value error, ")
        val = err.get("input")
        typed = re.match(r"(\w+): (expected a number, .*)", msg)
        if typed:                                    # from _numbers_are_numbers: the field into the path
            shown, msg = shown + [typed.group(1)], typed.group(2)
        if err["type"] == "extra_forbidden":
            near = difflib.get_close_matches(str(loc[-1]), _known(loc), n=1, cutoff=0.6)
            msg = f"unknown key{f' (did you mean {near[0]}?)' if near else ''}"
        elif err["type"] not in ("value_error", "missing") and isinstance(val, (int, float, str, bool)):
            msg += f" (got {_short(val)})"
        parts.append(f"{'.'.join(shown) or '(top level)'}: {msg}")
    more = f" (and {e.error_count() - 3} more)" if e.error_count() > 3 else ""
    return f"{origin}: " + "; ".join(parts) + more


def scenario_from_dict(data: dict, *, origin: str = "scenario", base_dir: Path | None = None) -> Scenario:
    """A validated ``Scenario`` from a table as a scenario file writes it; a ``vehicle.file``
    relative to ``base_dir`` is made absolute."""
    if not isinstance(data, dict):
        raise InputError(f"{origin}: a scenario is a table of fields, got {type(data).__name__}")
    veh = data.get("vehicle")
    if isinstance(veh, dict) and isinstance(veh.get("file"), str) and base_dir is not None:
        p = Path(veh["file"])
        data = {**data, "vehicle": {**veh, "file": str(p if p.is_absolute() else (base_dir / p).absolute())}}
    try:
        return Scenario.pydantic_validate(data)
    except ValidationError as e:
        raise InputError(_one_line(origin, e)) from None


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file (UTF-8 TOML, at most ``MAX_FILE_BYTES``); ``extends`` names
    another scenario file, relative to this one, whose tables this one overrides."""
    if not isinstance(path, (str, Path)):
        raise InputError(f"a scenario file is a path, got {type(path).__name__}")
    path = Path(path)
    data = read_toml(path, "scenario TOML file", MAX_FILE_BYTES)
    data = extends_chain(data, path, what="scenario TOML file", max_bytes=MAX_FILE_BYTES, merge=deep_merge,
                         localise=_localise_scenario)
    return scenario_from_dict(data, origin=str(path), base_dir=path.parent)


# ---- the vehicle -----------------------------------------------------------------------

def vehicle_data(spec: VehicleSpec) -> tuple[dict, Path | None]:
    """The vehicle's description as a vehicle file writes it (``extends`` resolved, overrides
    merged), and the folder its relative names resolve in."""
    from .vehicle import MAX_FILE_BYTES as VEHICLE_BYTES

    if spec.preset is not None:
        data, base = {"extends": spec.preset}, None
    elif spec.file is not None:
        p = Path(spec.file)
        data, base = read_toml(p, "vehicle TOML file", VEHICLE_BYTES), p
    else:
        data, base = copy.deepcopy(spec.inline), None
    data = resolve_vehicle_extends(data, base)
    return deep_merge(data, copy.deepcopy(spec.overrides)), (None if base is None else base.parent)


def resolve_vehicle_extends(data: dict, path: Path | None) -> dict:
    from .vehicle import resolve_extends

    return resolve_extends(data, path)


def _localise_scenario(data: dict, folder: Path) -> dict:
    """A base scenario's ``vehicle.file`` made absolute against the base's own folder."""
    veh = data.get("vehicle")
    if isinstance(veh, dict) and isinstance(veh.get("file"), str) and not Path(veh["file"]).is_absolute():
        return {**data, "vehicle": {**veh, "file": str((folder / veh["file"]).absolute())}}
    return data


def build_vehicle(sc: Scenario, origin: str = "scenario"):
    from .vehicle import Vehicle

    data, base = vehicle_data(sc.vehicle)
    return Vehicle.from_dict(data, origin=f"{origin}: vehicle", base_dir=base)


# ---- resolving and writing -------------------------------------------------------------

def resolve(sc: Scenario) -> Scenario:
    """The scenario self-contained: the vehicle's description inline (files read, overrides
    merged), so that the written file does not depend on any other."""
    data, base = vehicle_data(sc.vehicle)
    if base is not None:
        from .vehicle import _resolve_files

        data = _resolve_files(data, base)        # aero.table made absolute
    return sc.model_copy(update={"vehicle": VehicleSpec(inline=data)})


_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def _key(k: str) -> str:
    return k if _BARE.match(k) else json.dumps(k)


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise InputError(f"a scenario holds the non-finite number {v}; TOML files hold finite numbers only")
        return repr(v)                               # shortest text that reads back to the same bits
    if isinstance(v, str):
        return json.dumps(v)                         # a JSON string is a TOML basic string
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(e) for e in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(e)}" for k, e in v.items() if e is not None) + "}"
    raise InputError(f"cannot write {type(v).__name__} to TOML")


def dumps_toml(data: dict) -> str:
    """TOML text of a table of tables, lists and numbers (``None`` values left out, as TOML has no null)."""
    lines: list[str] = []

    def table(d: dict, path: list[str]) -> None:
        simple = [(k, v) for k, v in d.items() if v is not None and not _is_table(v) and not _is_table_list(v)]
        for k, v in simple:
            lines.append(f"{_key(k)} = {_value(v)}")
        for k, v in d.items():
            if _is_table(v):
                lines.append("")
                lines.append(f"[{'.'.join(_key(p) for p in path + [k])}]")
                table(v, path + [k])
            elif _is_table_list(v):
                for item in v:
                    lines.append("")
                    lines.append(f"[[{'.'.join(_key(p) for p in path + [k])}]]")
                    table(item, path + [k])

    table(data, [])
    return "\n".join(lines).lstrip("\n") + "\n"


def _is_table(v) -> bool:
    return isinstance(v, dict)


def _is_table_list(v) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(e, dict) for e in v)


def scenario_toml(sc: Scenario) -> str:
    return dumps_toml(sc.model_dump(mode="json"))


# ---- sweeps ----------------------------------------------------------------------------

def _set(data: dict, path: str, value, origin: str) -> None:
    parts = path.split(".")
    d: Any = data
    for i, p in enumerate(parts[:-1]):
        key: Any = int(p) if isinstance(d, list) and p.isdigit() else p
        try:
            nxt = d[key]
        except (KeyError, IndexError, TypeError):
            raise InputError(f"{origin}: sweep.axes {path!r}: {'.'.join(parts[:i + 1])} names nothing in the "
                             "scenario (write the field out, or check its spelling)") from None
        if nxt is None:
            nxt = d[key] = {}
        d = nxt
    last: Any = int(parts[-1]) if isinstance(d, list) and parts[-1].isdigit() else parts[-1]
    if isinstance(d, list) and not (isinstance(last, int) and last < len(d)):
        raise InputError(f"{origin}: sweep.axes {path!r}: index {parts[-1]} out of range")
    d[last] = value


def sweep_points(sc: Scenario, origin: str = "scenario") -> list[tuple[dict, Scenario]]:
    """The sweep's points: ``(values by axis, scenario without sweep)`` in order, the last axis
    fastest.  Each point is validated as a scenario of its own."""
    if sc.sweep is None:
        return [({}, sc)]
    axes = {}
    for path, spec in sc.sweep.axes.items():
        try:
            vals = spec.values() if isinstance(spec, RangeSpec) else list(spec)
        except ValueError as e:
            raise InputError(f"{origin}: sweep.axes {path!r}: {e}") from None
        if not vals:
            raise InputError(f"{origin}: sweep.axes {path!r}: an empty list; give one value or more")
        axes[path] = vals
    n = math.prod(len(v) for v in axes.values())
    if n > MAX_POINTS:
        raise InputError(f"{origin}: the sweep's axes give {n} points; at most {MAX_POINTS}")
    base = sc.model_dump(mode="json")
    base.pop("sweep")
    out = []
    for combo in itertools.product(*axes.values()):
        d = copy.deepcopy(base)
        point = dict(zip(axes, combo))
        for path, value in point.items():
            _set(d, path, value, origin)
        where = f"{origin} (sweep point {', '.join(f'{k} = {_short(v)}' for k, v in point.items())})"
        out.append((point, scenario_from_dict(d, origin=where)))
    return out


# ---- flying ----------------------------------------------------------------------------

class ScenarioRun:
    """One flown scenario: ``record`` (metrics), ``result`` (its ``SimulationResult``, one vehicle),
    the sampled ``reference`` and the ``vehicle``."""

    def __init__(self, scenario, vehicle, record, result, reference):
        self.scenario, self.vehicle, self.record, self.result, self.reference = \
            scenario, vehicle, record, result, reference


def _setup(c: ControllerSpec, rate: float):
    from .sweep import paper_level_setup, paper_setup, tuned_setup

    s = {"paper": paper_setup, "paper-level-mixer": paper_level_setup}.get(c.setup)
    s = s() if s is not None else tuned_setup(c.allocator)
    from dataclasses import replace

    return replace(s, position_bandwidth=c.position_bandwidth, attitude_bandwidth=c.attitude_bandwidth, rate=rate)


def _paper_kw(r: PaperReference, duration: float | None) -> dict:
    settle = r.settle_time
    if duration is not None:
        settle = duration - (r.roll_time + r.hold_time + r.move_time)
        if settle <= 0:
            raise InputError(f"duration {duration:g} s is shorter than the manoeuvre's roll, hold and line "
                             f"({r.roll_time + r.hold_time + r.move_time:g} s)")
    return dict(roll_time=r.roll_time, hold_time=r.hold_time, move_time=r.move_time, settle_time=settle,
                distance=r.distance, heading=math.radians(r.heading_deg), start_W=tuple(r.start_W))


def _obstacles(sc: Scenario) -> tuple:
    from .obstacles import Box, Tunnel, Window

    out = []
    for o in sc.obstacles:
        rpy = tuple(math.radians(a) for a in o.rpy_deg)
        if o.kind == "box":
            out.append(Box(o.center, o.size, rpy, name=o.name))
        elif o.kind == "tunnel":
            out.append(Tunnel(o.center, o.length, o.width, o.height, rpy, wall=o.wall, name=o.name))
        else:
            out.append(Window(o.center, o.width, o.height, rpy, thickness=o.thickness, frame=o.frame, name=o.name))
    return tuple(out)


def waypoint_scenario(sc: Scenario, vehicle):
    """The ``scenario.WaypointScenario`` of a way-point or tunnel scenario (its obstacles added)."""
    from dataclasses import replace

    from .scenario import RolledTunnel, Waypoint, WaypointScenario

    r = sc.reference
    if r.kind == "tunnel":
        t = RolledTunnel(r.width, r.height, tunnel_roll=math.radians(r.tunnel_roll_deg), length=r.length,
                         yaw=math.radians(r.yaw_deg), attitude=r.attitude, approach=r.approach, beyond=r.beyond,
                         height_W=r.height_W, turn_time=r.turn_time, hold_time=r.hold_time, pass_time=r.pass_time,
                         settle_time=r.settle_time)
        ws = (t.centred_for(vehicle) if r.centred else t).scenario()
    else:
        wps = tuple(Waypoint(tuple(w.p_W), rpy=tuple(math.radians(a) for a in w.rpy_deg), duration=w.duration,
                             phase=w.phase) for w in r.waypoints)
        ws = WaypointScenario(wps, max_speed=r.max_speed, max_accel=r.max_accel, max_rate=r.max_rate,
                              max_angular_accel=r.max_angular_accel, min_duration=r.min_duration,
                              tilt_with_acceleration=r.tilt_with_acceleration, gravity=vehicle.gravity)
    ws = replace(ws, obstacles=tuple(ws.obstacles) + _obstacles(sc))
    if sc.duration is not None:
        extra = sc.duration - ws.duration
        if extra < -1e-9:
            raise InputError(f"duration {sc.duration:g} s is shorter than the reference's {ws.duration:g} s")
        if extra > 1e-9:
            last = ws.waypoints[-1]
            hold = Waypoint(last.p_W, rpy=last.rpy, duration=extra, phase="hold at end", q_WB=last.q_WB)
            ws = replace(ws, waypoints=ws.waypoints + (hold,))
    return ws


def _group_key(sc: Scenario) -> str:
    """Points that can fly in one batch: equal but for the seed, the wind, the faults and the paper's roll."""
    d = sc.model_dump(mode="json")
    d.pop("seed")
    d.pop("wind")
    d.pop("faults")
    if d["reference"]["kind"] == "paper":
        d["reference"].pop("roll_deg")
    return json.dumps(d, sort_keys=True)


def run_points(scenarios: list[Scenario], origin: str = "scenario") -> list[ScenarioRun]:
    """Fly scenarios (sweep points without sweep axes), one batch per group of points that differ
    only in seed, wind and (paper manoeuvre) roll: a point flies as it would alone."""
    groups: dict[str, list[int]] = {}
    for i, sc in enumerate(scenarios):
        if sc.sweep is not None:
            raise InputError(f"{origin}: has sweep axes; fly it with tiltcopter sweep")
        groups.setdefault(_group_key(sc), []).append(i)
    runs: list[ScenarioRun | None] = [None] * len(scenarios)
    for idx in groups.values():
        for i, run in zip(idx, _fly_group([scenarios[i] for i in idx], origin)):
            runs[i] = run
    return runs


def _fly_group(scs: list[Scenario], origin: str) -> list[ScenarioRun]:
    import numpy as np

    sc0 = scs[0]
    v = build_vehicle(sc0, origin)
    dt = 1.0 / sc0.rates.plant_hz
    winds = [s.wind for s in scs]
    seeds = np.array([s.seed for s in scs], dtype=np.int64)
    kw = dict(noise=sc0.sensors.noise, dt=dt, log_rate=sc0.rates.log_hz, servo_reaction=sc0.plant.servo_reaction,
              gyroscopic=sc0.plant.gyroscopic, moving_mass=sc0.plant.moving_mass,
              faults=[[f.fault() for f in s.faults] for s in scs])
    if sc0.reference.kind == "paper":
        from .scenario import PaperManoeuvre
        from .sweep import roll_sweep

        setup = _setup(sc0.controller, sc0.rates.control_hz)
        man = _paper_kw(sc0.reference, sc0.duration)
        rolls = [s.reference.roll_deg for s in scs]
        recs, results = roll_sweep(v, rolls, [setup], sensors=sc0.sensors.enabled, seeds=seeds, manoeuvre=man,
                                   wind=winds, return_results=True, **kw)
        res = results[setup.name]
        refs = [PaperManoeuvre(math.radians(r), **man).sample(dt) for r in rolls]
        return [ScenarioRun(s, v, rec, _one(res, b), refs[b]) for b, (s, rec) in enumerate(zip(scs, recs))]
    from .control.config import AllocationConfig, AllocationMethod, ControllerConfig
    from .flight import fly
    from .metrics import phase_metrics

    c = sc0.controller
    cfg = ControllerConfig.for_vehicle(v, position_bandwidth=c.position_bandwidth,
                                       attitude_bandwidth=c.attitude_bandwidth, rate=sc0.rates.control_hz,
                                       allocation=AllocationConfig(method=AllocationMethod.EXACT))
    wss = [waypoint_scenario(s, v) for s in scs]
    out = fly([v] * len(scs), wss, gains=cfg, sensors=sc0.sensors.enabled, seeds=seeds, wind=winds, **kw)
    runs = []
    log_every = int(round(sc0.rates.plant_hz / sc0.rates.log_hz))
    for b, s in enumerate(scs):
        res = _one(out.result, b)
        rec = {"setup": "tuned-exact", **out.summary(b)}
        rec["status"] = rec["status"].lower()
        st = res.state[0]
        ok = np.all(np.isfinite(st), axis=1)
        ref = out.references[b].every(log_every, st.shape[0])
        n = int(np.argmin(ok)) if not ok.all() else len(ok)
        if n >= 2:
            mm = phase_metrics(ref.t[:n], st[:n, 0:3], st[:n, 3:7], ref.every(1, n))
            rec["max_position_error_m"] = mm["all"]["max_position"]
            rec["max_attitude_error_rad"] = mm["all"]["max_attitude"]
        runs.append(ScenarioRun(s, v, rec, res, out.references[b]))
    return runs


def _one(res, b: int):
    """Vehicle ``b`` of a batch's ``SimulationResult`` as a result of its own."""
    from dataclasses import fields, is_dataclass, replace

    import numpy as np

    B = res.n_vehicles
    if B == 1:
        return res
    change = {}
    for f in fields(res) if is_dataclass(res) else ():
        val = getattr(res, f.name)
        if isinstance(val, np.ndarray) and val.ndim >= 1 and val.shape[0] == B and f.name != "t":
            change[f.name] = val[b:b + 1]
    return replace(res, **change)


def run_scenario(sc: Scenario, origin: str = "scenario") -> ScenarioRun:
    """Fly one scenario (no sweep axes)."""
    return run_points([sc], origin)[0]


# ---- a sweep into a run folder: each finished chunk kept, the same command resumes -------

PARTS = "sweep.parts"
"""Folder of a sweep's finished chunks inside its run folder, removed once the sweep is complete."""


def _point_record(point: dict, run: ScenarioRun) -> dict:
    """A sweep point's record as its JSON says it (``metrics.json_record``, read back)."""
    from .files import dumps
    from .metrics import json_record

    rec = json_record({k: val for k, val in run.record.items() if k != "contact"})
    if "contact" in run.record:
        rec["contact"] = run.record["contact"]
    return json.loads(dumps({"point": point, **rec}))


def _resumable(base: Path, manifest: dict) -> Path | None:
    """The run folder ``base``, ``base-2``, ... that holds an interrupted sweep of ``manifest``."""
    from .files import COMPLETE, dumps

    want = json.loads(dumps(manifest))
    for n in range(1, 1000):
        cand = base if n == 1 else base.with_name(f"{base.name}-{n}")
        if not cand.is_dir():
            return None
        mf = cand / PARTS / "manifest.json"
        if mf.is_file() and not (cand / COMPLETE).exists():
            try:
                if json.loads(mf.read_text()) == want:
                    return cand
            except (OSError, ValueError):
                pass
    return None


def sweep_to_folder(sc: Scenario, base: str | Path, origin: str = "scenario", *, chunk_size: int = 8,
                    progress=None, claimed=None) -> tuple[Path, list[dict], int, int]:
    """Fly a scenario's sweep into a run folder, ``chunk_size`` points at a time, resumable.

    The folder is ``base`` (``base-2``, ... if it holds another run: ``files.claim_run_folder``),
    or the folder of an interrupted sweep of the same resolved scenario and chunking, which is
    taken up where it stopped.  ``scenario.toml`` is written first; each finished chunk is
    written (atomically) into ``sweep.parts/`` as it completes, beside a manifest; at the end
    ``sweep.json`` and ``sweep.parquet`` (a record per point, in the points' order, with its axis
    values), the completion marker, and the parts folder removed.  Every point keeps its own
    seed, so the records do not depend on where the sweep stopped.  A second process on the
    same sweep is refused (a lock held while it runs, released however the process ends).
    ``progress(done, total)`` is called with the chunks done (first with those read back);
    ``claimed(folder)`` as soon as a new folder is claimed (to give it back on an early failure).
    Returns ``(folder, records, chunks read back, chunks flown)``.
    """
    import shutil

    from .files import claim_run_folder, lock_parts_folder, mark_complete, write_json, write_text
    from .tables import write_records

    if not (isinstance(chunk_size, int) and not isinstance(chunk_size, bool) and chunk_size >= 1):
        raise InputError(f"chunk_size must be a whole number of points >= 1, got {chunk_size!r}")
    points = sweep_points(sc, origin)
    text = scenario_toml(resolve(sc))
    manifest = {"format": 1, "scenario": text, "points": [p for p, _ in points], "chunk_size": chunk_size}
    base = Path(base)
    out = _resumable(base, manifest)
    if out is None:
        out, taken = claim_run_folder(base)
        if claimed is not None:
            claimed(out, taken)
    parts = out / PARTS
    lock = lock_parts_folder(out, parts)
    try:
        write_text(out / "scenario.toml", text)
        if not (parts / "manifest.json").exists():
            write_json(parts / "manifest.json", manifest)
        starts = range(0, len(points), chunk_size)
        files = [parts / f"chunk-{k // chunk_size:05d}.json" for k in starts]
        done: dict[int, list] = {}
        for n, (k, f) in enumerate(zip(starts, files)):
            want = [json.loads(json.dumps(p)) for p, _ in points[k:k + chunk_size]]
            if f.exists():
                try:
                    recs = json.loads(f.read_text())
                    if [r["point"] for r in recs] == want:
                        done[n] = recs
                except (OSError, ValueError, KeyError, TypeError):
                    pass                     # a torn or foreign file: fly the chunk again
        resumed = len(done)
        if progress is not None:
            progress(len(done), len(files))
        missing = [n for n in range(len(files)) if n not in done]
        for n in missing:
            chunk = points[starts[n]:starts[n] + chunk_size]
            runs = run_points([s for _, s in chunk], origin)
            recs = [_point_record(p, run) for (p, _), run in zip(chunk, runs)]
            write_json(files[n], recs, indent=None)
            done[n] = recs
            if progress is not None:
                progress(len(done), len(files))
        records = [r for n in range(len(files)) for r in done[n]]
        write_json(out / "sweep.json", records, indent=1)
        write_records(out / "sweep.parquet", records)
        mark_complete(out, ["scenario.toml", "sweep.json", "sweep.parquet"])
        shutil.rmtree(parts, ignore_errors=True)
        return out, records, resumed, len(missing)
    finally:
        lock.close()
