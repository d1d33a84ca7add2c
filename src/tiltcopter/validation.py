"""Refusing bad input in the project's errors, on one line.

* Pydantic models: building one directly with a bad field (``Body(mass=-1)``, ``Wind(turbulence="x")``)
  or through ``model_validate`` raises a ``DescriptionError`` (an ``InputError``, a ``ValueError``)
  on one line instead of pydantic's many-line ``ValidationError`` (:class:`RefusingModel`).
* Functions: :func:`checked` declares what each argument of a public function must be (a finite
  float array ending in one entry per rotor, a quaternion, a positive number, a given type ...);
  a call from outside the package that breaks it raises an ``InputError`` naming the function,
  the argument, the value and what was expected.  Calls from inside the package skip the checks:
  its own loops pass arrays it built, and its reference engine lets a state go non-finite on
  purpose to report it as a status.
"""

from __future__ import annotations

import inspect
import math
import sys
from dataclasses import dataclass
from functools import wraps

import numpy as np
from pydantic import BaseModel, ConfigDict, ValidationError, model_validator

from .errors import DescriptionError, InputError

__all__ = ["RefusingMeta", "RefusingModel", "validation_line", "Arg", "checked", "check_arguments",
           "ROTORS", "VEC3", "QUAT", "STATE", "ARRAY", "POSITIVE", "NUMBER", "FLAG", "VEHICLE", "INDEX",
           "CALLABLE", "RNG"]


def validation_line(origin: str, e: ValidationError) -> str:
    """One line for a ``ValidationError``: ``origin: field.path: reason (got value); ...``."""
    parts = []
    for err in e.errors()[:3]:
        loc = ".".join(str(p) for p in err["loc"]) or "(top level)"
        msg = err["msg"].removeprefix("Value error, ")
        val = err.get("input")
        if err["type"] not in ("value_error", "missing") and isinstance(val, (int, float, str, bool)):
            msg += f" (got {repr(val)[:40]})"
        parts.append(f"{loc}: {msg}")
    more = f" (and {e.error_count() - 3} more)" if e.error_count() > 3 else ""
    return f"{origin}: " + "; ".join(parts) + more


def _refused(cls, e: ValidationError) -> Exception:
    make = getattr(cls, "_refusal", None)
    return make(e) if make is not None else DescriptionError(validation_line(cls.__name__, e))


class RefusingMeta(type(BaseModel)):
    """Metaclass of the description and configuration models: a direct call of the class refuses
    in the project's error.  A class may define ``_refusal(cls, e) -> Exception`` to choose the
    error (``DescriptionError`` and the loader's one-line message)."""

    def __call__(cls, *args, **kwargs):
        try:
            return super().__call__(*args, **kwargs)
        except ValidationError as e:
            raise _refused(cls, e) from None


class RefusingModel(BaseModel, metaclass=RefusingMeta):
    """Base of the project's pydantic models: ``Model(...)``, ``Model.model_validate(...)``,
    ``model_validate_json`` and ``model_validate_strings`` refuse in the project's error.  Nested
    models are validated by pydantic inside the outer call, so an error deep in a vehicle is
    reported once, with its whole path.  Loaders that format the error with more context (the
    file, degrees) call :meth:`pydantic_validate`, which raises pydantic's own error."""

    @classmethod
    def pydantic_validate(cls, obj, **kwargs):
        """Pydantic's ``model_validate``: raises ``ValidationError`` (for loaders that word it themselves)."""
        return super().model_validate(obj, **kwargs)

    @classmethod
    def model_validate(cls, obj, **kwargs):
        try:
            return super().model_validate(obj, **kwargs)
        except ValidationError as e:
            raise _refused(cls, e) from None

    @classmethod
    def model_validate_json(cls, json_data, **kwargs):
        try:
            return super().model_validate_json(json_data, **kwargs)
        except ValidationError as e:
            raise _refused(cls, e) from None

    @classmethod
    def model_validate_strings(cls, obj, **kwargs):
        try:
            return super().model_validate_strings(obj, **kwargs)
        except ValidationError as e:
            raise _refused(cls, e) from None


def short_repr(v, n: int = 40) -> str:
    """``repr(v)``, cut to ``n`` characters for a one-line error."""
    r = repr(v)
    return r if len(r) <= n else r[: n - 3] + "..."


def _wrong_scalar(v) -> bool:
    if isinstance(v, (list, tuple)):
        return any(_wrong_scalar(e) for e in v)
    return isinstance(v, (str, bytes, bool))


class DescriptionModel(RefusingModel):
    """Base of the models of description files (vehicle and scenario files): frozen, unknown
    keys and infinities refused, and a number field takes numbers only (pydantic's lax mode would
    read ``"2.0"`` or ``true`` as 2 or 1, a wrong type passed off as a value).  ``_numeric``
    says which annotations are number fields."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)

    @classmethod
    def _numeric(cls, annotation) -> bool:
        return "float" in str(annotation)

    @model_validator(mode="before")
    @classmethod
    def _numbers_are_numbers(cls, data):
        if isinstance(data, dict):
            for name, v in data.items():
                field = cls.model_fields.get(name) if isinstance(name, str) else None
                if field is not None and cls._numeric(field.annotation) and _wrong_scalar(v):
                    raise ValueError(f"{name}: expected a number, got {short_repr(v)}")
        return data


# ---- checked functions ------------------------------------------------------------------

@dataclass(frozen=True)
class Arg:
    """What one argument must be.

    ``kind``: ``"array"`` (real numbers, a scalar or an array), ``"number"`` (one real number),
    ``"int"`` (one integer), ``"type"`` (an instance of ``types``), ``"vehicle"`` (a
    ``tiltcopter.Vehicle``), ``"choice"`` (one of the strings ``types``), ``"rng"`` (a seed >= 0 or a numpy Generator, or a list of them), ``"seeds"`` (a list of seeds),
    ``"generators"`` (a list of numpy Generators), ``"shape"`` (an array shape, its memory
    estimated), ``"callable"``, ``"bool"`` (True or False), ``"flag"`` (a bool or an array of them).  For arrays
    ``last`` is the length of the last axis (``"N"``: one per rotor, where a length 1 or a scalar
    also broadcasts), ``finite`` whether inf is refused (NaN always is), ``lo``/``hi`` the
    inclusive range of every entry; ``optional`` lets ``None`` through."""

    kind: str = "array"
    last: int | str | None = None
    finite: bool = True
    lo: float = -math.inf
    hi: float = math.inf
    optional: bool = False
    types: tuple = ()
    what: str = ""
    scalar: bool = False
    """An array with a fixed ``last`` may also be one number (applied to every entry)."""
    nonzero: bool = False
    """Refuse a zero-length vector along the last axis (a quaternion)."""
    broadcast: bool = True
    """Whether the leading axes must broadcast with the other arrays'."""
    shape: tuple | None = None
    """The exact shape, if fixed (a 3 x 3 matrix)."""
    whole: bool = False
    """For ``last="N"``: exactly one entry per rotor (no scalar, no axis of 1)."""
    ndim: int | None = None
    """The exact number of axes (1 for one vehicle's vector), if fixed."""
    or_callable: bool = False
    """An array argument may instead be a function (of time) that gives one."""
    fields: tuple = ()
    """For ``"type"``: ``(attribute, Arg)`` pairs the object's attributes must meet as well."""

    def __call__(self, **changes) -> Arg:
        return Arg(**{**self.__dict__, **changes})


ROTORS = Arg(last="N", what="one per rotor")
VEC3 = Arg(last=3)
QUAT = Arg(last=4, nonzero=True, what="a scalar-last quaternion")
STATE = Arg(last=13, what="a rigid-body state")
ARRAY = Arg()
NUMBER = Arg("number")
POSITIVE = Arg("number", lo=0.0, what="> 0")
FLAG = Arg("flag")
VEHICLE = Arg("vehicle")
INDEX = Arg("int", lo=0)
CALLABLE = Arg("callable")
RNG = Arg("rng")
_REAL = frozenset("biuf")


def _show(x) -> str:
    s = repr(x)
    return s if len(s) <= 40 else s[:37] + "..."


def _array(fn: str, name: str, x, spec: Arg, n: int | None) -> tuple[int, ...]:
    """Check one array argument; returns its leading shape (the axes it broadcasts over)."""
    if type(x) is np.ndarray and x.dtype.kind == "f":
        a = x
    elif (type(x) is float or (type(x) is int and abs(x) < 2**1023)) and (
            spec.scalar or (spec.last in (None, "N") and spec.ndim is spec.shape is None and not spec.whole)):
        if not math.isfinite(x) if spec.finite else math.isnan(x):
            raise InputError(f"{fn}: {name} = {x!r}; expected a finite number")
        if not spec.lo <= x <= spec.hi:
            raise InputError(f"{fn}: {name} = {x!r} lies outside [{spec.lo:g}, {spec.hi:g}]")
        return ()
    else:
        if isinstance(x, (str, bytes, dict, set)) or x is None:
            raise InputError(f"{fn}: {name} = {_show(x)}; expected numbers{f' {spec.what}' if spec.what else ''}")
        try:
            a = np.asarray(x)
        except (TypeError, ValueError, OverflowError):
            raise InputError(f"{fn}: {name} is a ragged or non-numeric {type(x).__name__}; expected an array of "
                             f"numbers{f' {spec.what}' if spec.what else ''}") from None
        if a.dtype.kind not in _REAL:
            raise InputError(f"{fn}: {name} holds {a.dtype} values ({_show(x)}); expected real numbers")
        a = a.astype(float)
    shape = a.shape
    if spec.shape is not None and shape != spec.shape:
        raise InputError(f"{fn}: {name} has shape {shape}; expected {spec.shape}")
    if spec.ndim is not None and a.ndim != spec.ndim and not (spec.scalar and not shape):
        raise InputError(f"{fn}: {name} has shape {shape}; expected {spec.ndim} axis(es) ({spec.what or 'one vehicle'})")
    if spec.last is not None:
        want = n if spec.last == "N" else spec.last
        if spec.last == "N":
            if spec.whole and want is not None and shape[-1:] != (want,):
                raise InputError(f"{fn}: {name} must end in an axis of {want} (one per rotor), got shape {shape}")
            if shape and want is not None and shape[-1] not in (1, want):
                raise InputError(f"{fn}: {name} must end in an axis of {want} (one per rotor), got shape {shape}")
            lead = shape[:-1]
        elif not (spec.scalar and not shape):
            if shape[-1:] != (want,):
                raise InputError(f"{fn}: {name} must end in an axis of {want}"
                                 f"{f' ({spec.what})' if spec.what else ''}, got shape {shape}")
            lead = shape[:-1]
        else:
            lead = ()
    else:
        lead = shape
    if not spec.broadcast and not a.size:
        raise InputError(f"{fn}: {name} is empty (shape {shape}); expected {spec.what or 'numbers'}")
    if a.size:
        ok = np.isfinite(a) if spec.finite else ~np.isnan(a)
        if not ok.all():
            i = tuple(int(j) for j in np.argwhere(~ok)[0])
            raise InputError(f"{fn}: {name} holds {a[i]} at index {i}; expected "
                             f"{'finite numbers' if spec.finite else 'numbers (no NaN)'}")
        if spec.lo > -math.inf or spec.hi < math.inf:
            lo, hi = float(a.min()), float(a.max())
            if lo < spec.lo or hi > spec.hi:
                bad = lo if lo < spec.lo else hi
                raise InputError(f"{fn}: {name} holds {bad:.6g}, outside [{spec.lo:g}, {spec.hi:g}]")
        if spec.nonzero and not np.all(np.any(a != 0, axis=-1)):
            raise InputError(f"{fn}: {name} holds a zero vector; expected {spec.what or 'a non-zero vector'}")
    return lead if spec.broadcast else ()


def _number(fn: str, name: str, x, spec: Arg) -> None:
    if isinstance(x, bool) or not isinstance(x, (int, float, np.integer, np.floating)):
        raise InputError(f"{fn}: {name} = {_show(x)}; expected a number{f' {spec.what}' if spec.what else ''}")
    v = float(x)
    if not math.isfinite(v):
        raise InputError(f"{fn}: {name} = {v}; expected a finite number")
    if spec.what == "> 0" and not v > 0:
        raise InputError(f"{fn}: {name} = {v:g}; expected a number > 0")
    if not spec.lo <= v <= spec.hi:
        raise InputError(f"{fn}: {name} = {v:g} lies outside [{spec.lo:g}, {spec.hi:g}]")


def _rotor_count(x) -> int | None:
    """Rotors of a vehicle (``n_arms``), or the length of a parameter set's per-rotor arrays."""
    for attr in ("n_arms", "n"):                     # a vehicle, a rotor geometry
        n = getattr(x, attr, None)
        if isinstance(n, int):
            return n
    if isinstance(x, np.ndarray):                    # per-rotor matrices (N, 3, 3)
        return int(x.shape[0]) if x.ndim == 3 else None
    kind = getattr(x, "kind", None)
    return int(kind.shape[-1]) if isinstance(kind, np.ndarray) and kind.ndim else None


def _broadcasts(shapes: list[tuple[int, ...]]) -> bool:
    """Whether the shapes broadcast together (numpy's rule; ``np.broadcast_shapes`` costs ten times more)."""
    out: list[int] = []
    for shape in shapes:
        for k in range(1, len(shape) + 1):
            d = shape[-k]
            if k > len(out):
                out.insert(0, d)
            elif out[-k] == 1:
                out[-k] = d
            elif d != 1 and d != out[-k]:
                return False
    return True


def check_arguments(fn: str, values: dict, specs: dict, rotors: int | None = None) -> None:
    """Check ``values`` (argument name -> value) against ``specs`` (name -> :class:`Arg`); the
    arrays' leading axes must broadcast together."""
    leads, names = [], []
    for name, spec in specs.items():
        x = values.get(name)
        if x is None:
            if spec.optional:
                continue
            raise InputError(f"{fn}: {name} is missing (None); expected {spec.what or spec.kind}")
        if spec.kind == "array":
            if spec.or_callable and callable(x):
                continue
            leads.append(_array(fn, name, x, spec, rotors))
            names.append(name)
        elif spec.kind == "number":
            _number(fn, name, x, spec)
        elif spec.kind == "type":
            if not isinstance(x, spec.types):
                want = " or ".join(t.__name__ for t in spec.types)
                raise InputError(f"{fn}: {name} is a {type(x).__name__}; expected a {want}")
            if spec.fields:
                check_arguments(fn, {f"{name}.{a}": getattr(x, a, None) for a, _ in spec.fields},
                                {f"{name}.{a}": sub for a, sub in spec.fields}, rotors)
        elif spec.kind == "int":
            if isinstance(x, bool) or not isinstance(x, (int, np.integer)):
                raise InputError(f"{fn}: {name} = {_show(x)}; expected an integer")
            if not spec.lo <= x <= spec.hi:
                if spec.lo == 0 and spec.hi == math.inf:
                    raise InputError(f"{fn}: {name} = {x}; expected a non-negative integer")
                raise InputError(f"{fn}: {name} = {x} lies outside [{spec.lo:g}, {spec.hi:g}]")
        elif spec.kind == "vehicle":
            from .vehicle import Vehicle
            if not isinstance(x, Vehicle):
                raise InputError(f"{fn}: {name} is a {type(x).__name__}; expected a tiltcopter.Vehicle "
                                 "(Vehicle.from_preset, Vehicle.from_toml)")
        elif spec.kind == "choice":
            if not (isinstance(x, str) and x in spec.types):
                raise InputError(f"{fn}: {name} = {_show(x)}; expected one of {', '.join(map(repr, spec.types))}")
        elif spec.kind == "rng":
            one = x if isinstance(x, (list, tuple)) else [x]
            for r in one:
                if not isinstance(r, np.random.Generator) and (isinstance(r, bool) or not isinstance(r, (int, np.integer))
                                                               or r < 0):
                    raise InputError(f"{fn}: {name} = {_show(x)}; expected a seed (an integer >= 0) or a "
                                     "numpy Generator, or a list of them (one per vehicle)")
        elif spec.kind == "seeds":
            ok = isinstance(x, (list, tuple, range, np.ndarray)) and all(
                not isinstance(r, (bool, np.bool_)) and isinstance(r, (int, np.integer)) and r >= 0 for r in x)
            if not ok:
                raise InputError(f"{fn}: {name} = {_show(x)}; expected a list of seeds (integers >= 0), one per vehicle")
        elif spec.kind == "generators":
            if not (isinstance(x, (list, tuple)) and x and all(isinstance(r, np.random.Generator) for r in x)):
                raise InputError(f"{fn}: {name} = {_show(x)}; expected a list of numpy Generators, one per vehicle")
        elif spec.kind == "shape":
            ok = isinstance(x, (int, np.integer)) and not isinstance(x, bool) and x >= 0
            if not ok and isinstance(x, tuple):
                ok = all(isinstance(d, (int, np.integer)) and not isinstance(d, bool) and d >= 0 for d in x)
            if not ok:
                raise InputError(f"{fn}: {name} = {_show(x)}; expected an array shape (integers >= 0)")
            from .memory import check_memory
            check_memory(8.0 * math.prod(x if isinstance(x, tuple) else (x,)) * max(1, len(values.get("rngs") or ())),
                         f"{fn}: {name} = {x}", "ask for fewer numbers")
        elif spec.kind == "callable":
            if not callable(x):
                raise InputError(f"{fn}: {name} is a {type(x).__name__}; expected a function")
        elif spec.kind == "bool":
            if not isinstance(x, (bool, np.bool_)):
                raise InputError(f"{fn}: {name} = {_show(x)}; expected True or False")
        elif spec.kind == "flag":
            try:
                a = np.asarray(x) if not isinstance(x, bool) else None
            except (TypeError, ValueError):
                a = np.asarray(0.0)
            if a is not None and a.dtype.kind != "b":
                raise InputError(f"{fn}: {name} = {_show(x)}; expected True/False (or an array of them)")
    if len(leads) > 1 and not _broadcasts(leads):
        raise InputError(f"{fn}: the leading axes of {', '.join(names)} do not broadcast together "
                         f"({', '.join(str(s) for s in leads)})")


def checked(rotors: str | None = None, **specs: Arg):
    """Decorate a public function with what its arguments must be (``name=Arg``).

    ``rotors`` names the argument (a vehicle, a parameter set, or ``"self.vehicle"`` for a
    method) that gives the rotor count ``N`` of ``ROTORS`` arrays.  A call from outside the
    package is checked (a few microseconds); a call from inside it is not.  The undecorated
    function is ``.unchecked``."""
    def wrap(f):
        sig = inspect.signature(f)
        names = list(sig.parameters)
        defaults = {k: p.default for k, p in sig.parameters.items() if p.default is not inspect.Parameter.empty}
        unknown = set(specs) - set(names)
        if unknown:
            raise TypeError(f"checked: {f.__qualname__} has no argument {sorted(unknown)}")
        where, _, attr = (rotors or "").partition(".")
        label = f.__qualname__
        method = bool(names) and names[0] == "self"      # named by the instance's class, not the base's
        order = {k: specs[k] for k in sorted(specs, key=lambda k: k != where)}   # the rotor count's source first

        @wraps(f)
        def call(*args, **kwargs):
            if sys._getframe(1).f_globals.get("__name__", "").startswith("tiltcopter."):
                return f(*args, **kwargs)
            values = dict(defaults)
            values.update(zip(names, args))
            values.update(kwargs)
            n = None
            if where:
                src = values.get(where)
                n = _rotor_count(getattr(src, attr, None) if attr else src)
            who = f"{type(values['self']).__name__}.{f.__name__}" if method else label
            check_arguments(who, values, order, n)
            return f(*args, **kwargs)

        call.unchecked = f
        return call
    return wrap
