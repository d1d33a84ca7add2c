"""Vehicle description: a frozen, validated picture of a multirotor with tilting rotors.

Angles are radians here; in TOML files every angle is written in degrees under a key
ending in ``_deg`` (``min_deg = 0``), converted on load.  Lengths in m, masses in kg.

Frames follow the paper (Sec. 2.1): the arm frame B'i is the body frame rotated by the
arm's placement ``R_BA`` (``R_Z(azimuth)`` for the usual axisymmetric frames, optionally
followed by a fixed roll-pitch-yaw rotation for frames that are not), with its origin at
the arm joint ``offset``.  The joint alpha turns about x of B'i (Eq. 1), beta about y of
the arm frame (Eq. 4); a vehicle without a joint holds it at its ``fixed`` angle.
"""

from __future__ import annotations

import math
import tomllib
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal, Union

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

__all__ = [
    "Body", "Joint", "Rotor", "Arm", "Vehicle", "DescriptionError", "presets",
    "Servo", "DCMotor", "SpeedLag", "Aero", "IMU", "PoseSensor", "Sensors",
]

Vec3 = tuple[float, float, float]


class DescriptionError(ValueError):
    """A vehicle description was refused; the message names the source, field and reason."""


class _Frozen(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class Servo(_Frozen):
    """The servo that drives a tilt joint (see ``tiltcopter.plant.servo`` for its equations).

    The joint angle follows its command through a low-pass whose -3 dB frequency is
    ``cutoff_hz`` (first order, or second order with damping ratio ``damping``), saturated
    in rate by ``rate_limit`` and in angle by the joint's ``[min, max]``.
    """

    order: Literal[1, 2] = 1
    cutoff_hz: float = Field(gt=0)
    """-3 dB frequency of the small-signal response, Hz (for both orders)."""
    damping: float = Field(default=math.sqrt(0.5), gt=0)
    """Damping ratio of the second-order servo (ignored for order 1)."""
    rate_limit: float | None = Field(default=None, gt=0)
    """Largest joint speed, rad/s; ``None`` means unlimited."""
    inertia: float = Field(default=0.0, ge=0)
    """Inertia of the moving part about the joint axis, kg m^2, for the reaction torque on the body."""


class Joint(_Frozen):
    """One tilt joint. ``tilt=False`` means the joint does not exist and stays at ``fixed``.

    ``servo=None`` is an ideal joint: its angle equals the (clipped) command at once.  The
    servo of an absent joint is ignored (so a preset may extend one with servos).
    """

    tilt: bool = True
    min: float = 0.0
    """Lower angle limit, rad."""
    max: float = math.pi
    """Upper angle limit, rad."""
    fixed: float = math.pi / 2
    """Angle of an absent joint (and the rest angle of a present one), rad."""
    servo: Servo | None = None

    @model_validator(mode="after")
    def _limits(self) -> Joint:
        if self.tilt and not self.min < self.max:
            raise ValueError(f"limits out of order: min={self.min} must be below max={self.max} (rad)")
        if self.tilt and not self.min <= self.fixed <= self.max:
            raise ValueError(f"rest angle fixed={self.fixed} lies outside [min, max]=[{self.min}, {self.max}] (rad)")
        return self


class DCMotor(_Frozen):
    """A DC motor driven by a voltage, its ESC and supply (``tiltcopter.plant.motor``).

    ``L di/dt = V - R i - K_e w`` and ``(I_p + I_m) dw/dt = K_t i - friction(w) - b w|w|``.
    With ``current="quasi-static"`` (the default) the current is algebraic,
    ``i = (V - K_e w) / R``: right when ``L/R`` is far below the integration step.
    """

    model: Literal["dc"] = "dc"
    resistance: float = Field(gt=0)
    """Armature (winding) resistance ``R``, ohm."""
    inductance: float = Field(gt=0)
    """Armature inductance ``L``, H."""
    torque_constant: float = Field(gt=0)
    """``K_t``, N m/A."""
    back_emf_constant: float = Field(gt=0)
    """``K_e``, V s/rad (equal to ``K_t`` for an ideal machine: ``60 / (2 pi Kv[rpm/V])``)."""
    friction_torque: float = Field(default=0.0, ge=0)
    """Coulomb friction ``tau_c``, N m, applied as ``tau_c tanh(w / friction_speed)``."""
    viscous_friction: float = Field(default=0.0, ge=0)
    """Viscous friction ``c_v``, N m s/rad."""
    friction_speed: float = Field(default=1.0, gt=0)
    """Speed over which Coulomb friction changes sign, rad/s (regularises ``sign(w)``)."""
    rotor_inertia: float = Field(default=0.0, ge=0)
    """Inertia of the motor's own rotor about the spin axis, kg m^2, added to the rotor's ``I_p``."""
    supply_voltage: float = Field(gt=0)
    """Largest voltage the ESC applies, V; a unidirectional ESC applies ``[0, V]``, a bidirectional ``[-V, V]``."""
    speed_gain: float = Field(default=0.0, ge=0)
    """Speed feedback of the speed-to-voltage block (the paper's E block), V/(rad/s)."""
    current: Literal["quasi-static", "dynamic"] = "quasi-static"
    """Whether the current is algebraic or a state (a state needs a step below ``2.78 L/R`` in RK4)."""


class SpeedLag(_Frozen):
    """First-order lag of the rotor speed to its reference, as RotorS and others model motors."""

    model: Literal["lag"] = "lag"
    time_constant_up: float = Field(gt=0)
    """s, when the speed magnitude rises toward the reference."""
    time_constant_down: float | None = Field(default=None, gt=0)
    """s, when it falls; ``None`` uses ``time_constant_up``."""


Motor = Annotated[Union[DCMotor, SpeedLag], Field(discriminator="model")]


class Rotor(_Frozen):
    """Propeller and its aerodynamic constants (paper Eqs. 13 and 17).

    ``motor=None`` is an ideal motor: the speed equals its (clipped) reference at once.
    """

    k: float = Field(gt=0)
    """Thrust constant, N/(rad/s)^2: ``F_T = k w|w|``."""
    b: float = Field(gt=0)
    """Drag-torque constant, N m/(rad/s)^2: ``M_T = b w|w| + I_p dw/dt``."""
    inertia: float = Field(ge=0)
    """Propeller inertia about the spin axis ``I_p``, kg m^2 (the motor's own rotor is ``motor.rotor_inertia``)."""
    diameter: float = Field(gt=0)
    """Propeller diameter ``d``, m."""
    clearance: float = Field(ge=0)
    """Distance ``lambda`` from the propeller to its lowest point along -z_P (Sec. 3.1), m."""
    spin: Literal[1, -1]
    """Handedness: +1 spins about -x_P for positive thrust (the paper's sign), -1 the mirror."""
    bidirectional: bool = False
    """Whether the motor may reverse, reversing the thrust."""
    max_speed: float = Field(gt=0)
    """Largest propeller speed magnitude, rad/s."""
    motor: Motor | None = None

    @property
    def spinning_inertia(self) -> float:
        """``I_s = I_p + I_m``: the propeller and the motor's rotor about the spin axis, kg m^2.

        The one value wherever the spinning part acts: the motor's dynamics, the reaction torque
        ``spin I_s dw/dt`` and the gyroscopic torque of ``h = -spin I_s w x_P``."""
        return self.inertia + getattr(self.motor, "rotor_inertia", 0.0)


class Arm(_Frozen):
    """One arm: its placement, geometry, joints and rotor."""

    azimuth: float | None = None
    """Rotation of B'i about z_B, rad; ``None`` places arm i at ``i 2 pi / N`` (Eq. 1)."""
    rotation_rpy: Vec3 = (0.0, 0.0, 0.0)
    """Extra fixed rotation after the azimuth, ``R_Z(yaw) R_Y(pitch) R_X(roll)``, rad."""
    offset: Vec3 = (0.0, 0.0, 0.0)
    """Position of the arm joint in the body frame, m (zero in the paper)."""
    L: Vec3
    """Arm joint to motor joint, in the arm frame A_i, m (the paper's ``L``)."""
    l: Vec3 = (0.0, 0.0, 0.0)  # noqa: E741 - the paper's name
    """Motor joint to propeller, in the propeller frame P_i, m (the paper's ``l``)."""
    alpha: Joint = Joint()
    beta: Joint = Joint()
    rotor: Rotor


class Body(_Frozen):
    """Rigid body without the rotors' spin."""

    mass: float = Field(gt=0)
    """kg."""
    inertia: tuple[Vec3, Vec3, Vec3]
    """Inertia tensor about the centre of mass in body axes, kg m^2: the whole vehicle's with the
    joints at rest, held constant (``tiltcopter.model.rigid_body`` states the approximation)."""
    size: Vec3
    """Box enclosing the hull (x, y, z extents), m; y is the paper's ``L_b``."""

    @field_validator("inertia")
    @classmethod
    def _spd(cls, v):
        J = np.asarray(v, dtype=float)
        if not np.allclose(J, J.T, rtol=1e-12, atol=1e-15):
            raise ValueError("inertia tensor is not symmetric: give equal off-diagonal pairs")
        eig = np.linalg.eigvalsh(J)
        if eig.min() <= 0:
            raise ValueError(f"inertia tensor is not positive definite (eigenvalues {eig.tolist()})")
        a, b, c = np.sort(eig)
        if c > a + b + 1e-12 * c:
            raise ValueError("inertia tensor violates the triangle inequality: no rigid body has it")
        return v

    @field_validator("size")
    @classmethod
    def _positive(cls, v):
        if min(v) <= 0:
            raise ValueError(f"box size must be positive in every axis, got {v}")
        return v


class Aero(_Frozen):
    """Aerodynamic force and torque on the centre of gravity (``tiltcopter.plant.aero``).

    ``model="linear"``: ``F_B = -linear_drag * v_air_B`` (per body axis), no torque.
    ``model="table"``: force and torque interpolated from ``table`` over the body-axis airspeed.
    """

    model: Literal["linear", "table"] = "linear"
    linear_drag: Vec3 = (0.0, 0.0, 0.0)
    """Per-axis linear drag coefficients in body axes, N/(m/s)."""
    table: str | None = None
    """Table file: a name in ``tiltcopter/data`` (``"hull-drag.csv"``) or a path."""

    @model_validator(mode="after")
    def _table_given(self) -> Aero:
        if self.model == "table" and not self.table:
            raise ValueError('model="table" needs table = "<file>" (e.g. "hull-drag.csv")')
        if min(self.linear_drag) < 0:
            raise ValueError(f"linear_drag must be >= 0 in every axis, got {self.linear_drag}")
        return self


class IMU(_Frozen):
    """Gyroscope and accelerometer at the centre of mass, body axes (``tiltcopter.plant.sensors``)."""

    rate_hz: float = Field(gt=0)
    """Sample rate, Hz."""
    gyro_noise_density: float = Field(ge=0)
    """White noise, rad/s/sqrt(Hz)."""
    gyro_random_walk: float = Field(ge=0)
    """Bias random walk, rad/s^2/sqrt(Hz)."""
    gyro_bias_correlation_time: float | None = Field(default=None, gt=0)
    """s; ``None`` is a pure random walk, a value a first-order Gauss-Markov bias."""
    gyro_turn_on_bias: float = Field(default=0.0, ge=0)
    """Standard deviation of the initial bias, rad/s."""
    accel_noise_density: float = Field(ge=0)
    """White noise, m/s^2/sqrt(Hz)."""
    accel_random_walk: float = Field(ge=0)
    """Bias random walk, m/s^3/sqrt(Hz)."""
    accel_bias_correlation_time: float | None = Field(default=None, gt=0)
    """s; as for the gyroscope."""
    accel_turn_on_bias: float = Field(default=0.0, ge=0)
    """Standard deviation of the initial bias, m/s^2."""


class PoseSensor(_Frozen):
    """Position and attitude measurement, like motion capture."""

    rate_hz: float = Field(gt=0)
    """Sample rate, Hz."""
    latency: float = Field(default=0.0, ge=0)
    """Age of each measurement when it is delivered, s."""
    position_noise: float = Field(default=0.0, ge=0)
    """Standard deviation per world axis, m."""
    attitude_noise: float = Field(default=0.0, ge=0)
    """Standard deviation of the small rotation per body axis, rad."""


class Sensors(_Frozen):
    imu: IMU | None = None
    pose: PoseSensor | None = None


class Vehicle(_Frozen):
    """A multirotor: a body and N >= 1 arms.

    Build one with ``Vehicle.from_preset(name)``, ``Vehicle.from_toml(path)`` or
    ``Vehicle.from_dict(data)``; derive a modified copy with ``vehicle.replace(...)``.
    """

    name: str = "vehicle"
    source: str = ""
    """Where the values come from."""
    body: Body
    arms: tuple[Arm, ...] = Field(min_length=1)
    gravity: float = Field(default=9.81, gt=0)
    """Magnitude of gravity, m/s^2; the world's z axis points up."""
    aero: Aero | None = None
    """Aerodynamics of the airframe; ``None`` means none (the paper's analysis)."""
    sensors: Sensors | None = None
    """Sensors; ``None`` means the controller sees the true state."""

    # ---- convenient views -------------------------------------------------------------
    @property
    def mass(self) -> float:
        """Total mass, kg."""
        return self.body.mass

    @property
    def n_arms(self) -> int:
        return len(self.arms)

    @property
    def weight(self) -> float:
        """m g, N."""
        return self.body.mass * self.gravity

    @cached_property
    def arrays(self) -> VehicleArrays:
        """The description packed as arrays (read-only) for the model's vectorised code."""
        return VehicleArrays.of(self)

    @property
    def architecture(self) -> str:
        """``double-tilt``, ``single-tilt``, ``traditional`` or ``mixed``."""
        n = {sum((a.alpha.tilt, a.beta.tilt)) for a in self.arms}
        if len(n) > 1:
            return "mixed"
        return {2: "double-tilt", 1: "single-tilt", 0: "traditional"}[n.pop()]

    # ---- construction -----------------------------------------------------------------
    @classmethod
    def from_dict(cls, data: dict[str, Any], *, origin: str = "description") -> Vehicle:
        """Build from a nested dict as written in a TOML file (degrees under ``*_deg`` keys).

        A frame of identical arms may give ``n_arms``, one ``[arm]`` table and a list
        ``spin`` (one entry per arm) instead of an explicit ``[[arms]]`` list.  A key
        ``extends = "<preset>"`` starts from that preset's tables and overrides them.
        """
        try:
            d = _expand_arms(_degrees_to_radians(_resolve_extends(data)))
            return cls.model_validate(d)
        except ValidationError as e:
            raise DescriptionError(_one_line(origin, e)) from None
        except (TypeError, KeyError, ValueError) as e:
            raise DescriptionError(f"{origin}: {e}") from None

    @classmethod
    def from_toml(cls, path: str | Path) -> Vehicle:
        path = Path(path)
        try:
            data = tomllib.loads(path.read_text())
        except FileNotFoundError:
            raise DescriptionError(f"{path}: no such file; give the path of a vehicle TOML file") from None
        except tomllib.TOMLDecodeError as e:
            raise DescriptionError(f"{path}: not valid TOML ({e})") from None
        return cls.from_dict(data, origin=str(path))

    @classmethod
    def from_preset(cls, name: str) -> Vehicle:
        names = presets()
        if name not in names:
            raise DescriptionError(f"unknown preset {name!r}; choose one of {', '.join(names)}")
        return cls.from_dict(_preset_data(name), origin=f"preset {name}")

    def replace(self, **changes: Any) -> Vehicle:
        """A validated copy with fields changed; nested fields by ``__``: ``replace(body__mass=1.2)``.

        ``arms__<field>=value`` changes that field on every arm.  The parts not named keep their
        objects (``copy.arms is vehicle.arms`` after ``replace(body__mass=...)``), so that a batch
        of such copies is grouped by identity when it is packed, not compared field by field.
        """
        d = self.model_dump()
        for key, value in changes.items():
            parts = key.split("__")
            targets = [d]
            for p in parts[:-1]:
                nxt = []
                for t in targets:
                    if p not in t:
                        raise DescriptionError(f"replace: {key!r} names no field ({p!r} unknown)")
                    v = t[p]
                    nxt.extend(v if isinstance(v, (list, tuple)) else [v])
                targets = nxt
            for t in targets:
                if parts[-1] not in t:
                    raise DescriptionError(f"replace: {key!r} names no field ({parts[-1]!r} unknown)")
                t[parts[-1]] = value
        try:
            new = Vehicle.model_validate(d)
        except ValidationError as e:
            raise DescriptionError(_one_line(f"{self.name} (replace)", e)) from None
        touched = {key.split("__")[0] for key in changes}
        kept = {f: getattr(self, f) for f in type(self).model_fields if f not in touched}
        return new.model_copy(update=kept)


class VehicleArrays:
    """Arrays of the arms' parameters, shape ``(N, ...)``; built once per vehicle."""

    __slots__ = (
        "R_BA", "offset", "L", "l", "alpha_tilt", "beta_tilt", "alpha_fixed", "beta_fixed",
        "alpha_min", "alpha_max", "beta_min", "beta_max", "k", "b", "spin_inertia", "spin",
        "bidirectional", "max_speed", "mass", "J", "J_inv", "gravity",
    )

    @classmethod
    def of(cls, v: Vehicle) -> VehicleArrays:
        from .model.rotations import R_X, R_Y, R_Z

        self = cls()
        n = v.n_arms
        R = []
        for i, a in enumerate(v.arms):
            az = a.azimuth if a.azimuth is not None else i * 2 * math.pi / n
            r, p, y = a.rotation_rpy
            R.append(R_Z(az) @ R_Z(y) @ R_Y(p) @ R_X(r))
        self.R_BA = np.array(R)
        f = lambda get: np.array([get(a) for a in v.arms], dtype=float)  # noqa: E731
        self.offset = f(lambda a: a.offset)
        self.L = f(lambda a: a.L)
        self.l = f(lambda a: a.l)
        self.alpha_tilt = np.array([a.alpha.tilt for a in v.arms])
        self.beta_tilt = np.array([a.beta.tilt for a in v.arms])
        self.alpha_fixed = f(lambda a: a.alpha.fixed)
        self.beta_fixed = f(lambda a: a.beta.fixed)
        self.alpha_min = np.where(self.alpha_tilt, f(lambda a: a.alpha.min), self.alpha_fixed)
        self.alpha_max = np.where(self.alpha_tilt, f(lambda a: a.alpha.max), self.alpha_fixed)
        self.beta_min = np.where(self.beta_tilt, f(lambda a: a.beta.min), self.beta_fixed)
        self.beta_max = np.where(self.beta_tilt, f(lambda a: a.beta.max), self.beta_fixed)
        self.k = f(lambda a: a.rotor.k)
        self.b = f(lambda a: a.rotor.b)
        self.spin_inertia = f(lambda a: a.rotor.spinning_inertia)   # I_p + I_m
        self.spin = f(lambda a: a.rotor.spin)
        self.bidirectional = np.array([a.rotor.bidirectional for a in v.arms])
        self.max_speed = f(lambda a: a.rotor.max_speed)
        self.mass = v.body.mass
        self.J = np.array(v.body.inertia, dtype=float)
        self.J_inv = np.linalg.inv(self.J)
        self.gravity = v.gravity
        for name in cls.__slots__:
            val = getattr(self, name)
            if isinstance(val, np.ndarray):
                val.setflags(write=False)
        return self


def presets() -> list[str]:
    """Names of the vehicle presets shipped with the package."""
    files = resources.files("tiltcopter.vehicles").iterdir()
    return sorted(p.name[:-5] for p in files if p.name.endswith(".toml"))


# ---- helpers --------------------------------------------------------------------------
def _preset_data(name: str) -> dict[str, Any]:
    if name not in presets():
        raise ValueError(f"unknown preset {name!r}; choose one of {', '.join(presets())}")
    return tomllib.loads(resources.files("tiltcopter.vehicles").joinpath(f"{name}.toml").read_text())


def _resolve_extends(data: dict[str, Any], depth: int = 0) -> dict[str, Any]:
    if "extends" not in data:
        return data
    if depth > 8:
        raise ValueError("extends chain is too deep (a cycle?)")
    data = dict(data)
    base = _resolve_extends(_preset_data(data.pop("extends")), depth + 1)
    return _deep_merge(base, data)


def _deep_merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _deep_merge(out[k], v)
        else:
            # an angle given in one unit replaces the other
            twin = k[:-4] if k.endswith("_deg") else f"{k}_deg"
            out.pop(twin, None)
            out[k] = v
    return out


def _degrees_to_radians(x: Any) -> Any:
    if isinstance(x, dict):
        out = {}
        for k, v in x.items():
            if k.endswith("_deg"):
                base = k[:-4]
                if base in x:
                    raise ValueError(f"both {base!r} and {k!r} given; keep one")
                out[base] = _map_numbers(v, math.radians)
            else:
                out[k] = _degrees_to_radians(v)
        return out
    if isinstance(x, list):
        return [_degrees_to_radians(v) for v in x]
    return x


def _map_numbers(v: Any, fn) -> Any:
    if isinstance(v, bool):
        raise ValueError(f"an angle must be a number, got {v!r}")
    if isinstance(v, (int, float)):
        return fn(v)
    if isinstance(v, list):
        return [_map_numbers(e, fn) for e in v]
    raise ValueError(f"an angle must be a number, got {v!r}")


def _expand_arms(d: dict[str, Any]) -> dict[str, Any]:
    if "arm" not in d:
        for key in ("n_arms", "spin"):
            if key in d:
                raise ValueError(f"{key!r} needs an [arm] table to apply to; or list the arms as [[arms]]")
        return d
    if "arms" in d:
        raise ValueError("give either [arm] with n_arms (identical arms) or [[arms]] (explicit), not both")
    d = dict(d)
    template = d.pop("arm")
    n = d.pop("n_arms", None)
    spin = d.pop("spin", None)
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise ValueError(f"n_arms must be an integer >= 1, got {n!r}")
    if spin is None:
        spin = [1 if i % 2 == 0 else -1 for i in range(n)]
    if not isinstance(spin, list) or len(spin) != n:
        raise ValueError(f"spin must list one +1/-1 per arm ({n} entries), got {spin!r}")
    if "spin" in template.get("rotor", {}):
        raise ValueError("with an [arm] template give the spins as the top-level list spin = [...], one per arm")
    arms = []
    for s in spin:
        a = {**template, "rotor": {**template.get("rotor", {}), "spin": s}}
        arms.append(a)
    d["arms"] = arms
    return d


def _one_line(origin: str, e: ValidationError) -> str:
    errs = e.errors()
    parts = []
    for err in errs[:3]:
        loc = ".".join(str(p) for p in err["loc"]) or "(top level)"
        msg = err["msg"].removeprefix("Value error, ")
        parts.append(f"{loc}: {msg}")
    more = f" (and {len(errs) - 3} more)" if len(errs) > 3 else ""
    return f"{origin}: " + "; ".join(parts) + more
