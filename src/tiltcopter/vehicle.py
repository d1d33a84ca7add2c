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

import difflib
import math
import re
import tomllib
import typing
import unicodedata
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal, Union

import numpy as np
from pydantic import BaseModel, Field, ValidationError, ValidationInfo, field_validator, model_validator

from .errors import DescriptionError, InputError
from .memo import IdentityMemo
from .validation import DescriptionModel
from .validation import short_repr as _short

__all__ = [
    "Body", "Joint", "Rotor", "Arm", "Vehicle", "DescriptionError", "presets",
    "Servo", "DCMotor", "SpeedLag", "Aero", "IMU", "PoseSensor", "Sensors",
]

Vec3 = tuple[float, float, float]


TWO_PI = 2 * math.pi
MAX_ARMS = 8
"""Most arms a vehicle may have: the engine's closed kernel set serves 1 to 8."""
MAX_FILE_BYTES = 1 << 20
"""Largest vehicle TOML file, bytes."""
MAX_DEPTH = 8
"""Deepest nesting of tables and arrays in a vehicle description."""
MIN_PRINCIPAL_INERTIA = 1e-9
"""Smallest principal moment of the body's inertia, kg m^2: below it the body's angular
acceleration overflows (1e-300 flew to NaN in one step)."""
MAX_NAME = 200
"""Longest ``name``, characters (``source``: ten times that)."""

LIMITS: dict[tuple[str, str], tuple[float, float, str]] = {
    ("Vehicle", "gravity"): (0.1, 100.0, "m/s^2"),
    ("Body", "mass"): (1e-3, 1000.0, "kg"),
    ("Body", "inertia"): (-1e4, 1e4, "kg m^2"),
    ("Body", "size"): (1e-3, 20.0, "m"),
    ("Arm", "azimuth"): (-TWO_PI, TWO_PI, "rad"),
    ("Arm", "rotation_rpy"): (-TWO_PI, TWO_PI, "rad"),
    ("Arm", "offset"): (-10.0, 10.0, "m"),
    ("Arm", "L"): (-10.0, 10.0, "m"),
    ("Arm", "l"): (-10.0, 10.0, "m"),
    ("Joint", "min"): (-2 * TWO_PI, 2 * TWO_PI, "rad"),
    ("Joint", "max"): (-2 * TWO_PI, 2 * TWO_PI, "rad"),
    ("Joint", "fixed"): (-2 * TWO_PI, 2 * TWO_PI, "rad"),
    ("Servo", "cutoff_hz"): (1e-3, 1000.0, "Hz"),
    ("Servo", "damping"): (0.05, 10.0, "1"),
    ("Servo", "rate_limit"): (1e-3, 1000.0, "rad/s"),
    ("Servo", "inertia"): (0.0, 10.0, "kg m^2"),
    ("MovingPart", "mass"): (0.0, 1000.0, "kg"),
    ("MovingPart", "position"): (-10.0, 10.0, "m"),
    ("MovingPart", "inertia"): (0.0, 1e4, "kg m^2"),
    ("Rotor", "k"): (1e-12, 1.0, "N/(rad/s)^2"),
    ("Rotor", "b"): (1e-14, 1.0, "N m/(rad/s)^2"),
    ("Rotor", "inertia"): (0.0, 10.0, "kg m^2"),
    ("Rotor", "diameter"): (1e-3, 10.0, "m"),
    ("Rotor", "clearance"): (0.0, 10.0, "m"),
    ("Rotor", "max_speed"): (1.0, 1e5, "rad/s"),
    ("DCMotor", "resistance"): (1e-4, 1e3, "ohm"),
    ("DCMotor", "inductance"): (1e-9, 1.0, "H"),
    ("DCMotor", "torque_constant"): (1e-5, 10.0, "N m/A"),
    ("DCMotor", "back_emf_constant"): (1e-5, 10.0, "V s/rad"),
    ("DCMotor", "friction_torque"): (0.0, 100.0, "N m"),
    ("DCMotor", "viscous_friction"): (0.0, 10.0, "N m s/rad"),
    ("DCMotor", "friction_speed"): (1e-3, 1e4, "rad/s"),
    ("DCMotor", "rotor_inertia"): (0.0, 10.0, "kg m^2"),
    ("DCMotor", "supply_voltage"): (0.1, 1000.0, "V"),
    ("DCMotor", "speed_gain"): (0.0, 10.0, "V/(rad/s)"),
    ("SpeedLag", "time_constant_up"): (1e-3, 10.0, "s"),
    ("SpeedLag", "time_constant_down"): (1e-3, 10.0, "s"),
    ("Aero", "linear_drag"): (0.0, 1e4, "N/(m/s)"),
    ("Aero", "centre_of_pressure"): (-10.0, 10.0, "m"),
    ("Aero", "rotor_drag"): (0.0, 1.0, "N/((m/s) (rad/s))"),
    ("Aero", "rolling_moment"): (0.0, 1.0, "N m/((m/s) (rad/s))"),
    ("IMU", "rate_hz"): (1.0, 1e5, "Hz"),
    ("IMU", "gyro_noise_density"): (0.0, 10.0, "rad/s/sqrt(Hz)"),
    ("IMU", "gyro_random_walk"): (0.0, 10.0, "rad/s^2/sqrt(Hz)"),
    ("IMU", "gyro_bias_correlation_time"): (1e-3, 1e7, "s"),
    ("IMU", "gyro_turn_on_bias"): (0.0, 10.0, "rad/s"),
    ("IMU", "accel_noise_density"): (0.0, 100.0, "m/s^2/sqrt(Hz)"),
    ("IMU", "accel_random_walk"): (0.0, 100.0, "m/s^3/sqrt(Hz)"),
    ("IMU", "accel_bias_correlation_time"): (1e-3, 1e7, "s"),
    ("IMU", "accel_turn_on_bias"): (0.0, 100.0, "m/s^2"),
    ("PoseSensor", "rate_hz"): (1.0, 1e5, "Hz"),
    ("PoseSensor", "latency"): (0.0, 1.0, "s"),
    ("PoseSensor", "position_noise"): (0.0, 10.0, "m"),
    ("PoseSensor", "attitude_noise"): (0.0, 1.0, "rad"),
}
"""Physical plausibility limits ``(low, high, unit)``, inclusive, per ``(model, field)``: every
number of the field (each entry of a vector or tensor) must lie inside.  They sit above the
fields' own constraints (a mass is also ``> 0``) and refuse values no multirotor has.  Joint
limits may span two turns each way (a continuous joint); placements one turn."""


def _numbers(v):
    if isinstance(v, (tuple, list)):
        for e in v:
            yield from _numbers(e)
    elif isinstance(v, (int, float)):
        yield v


def _show(value: float, unit: str, degrees: bool) -> str:
    if unit == "rad" and degrees:
        return f"{math.degrees(value):.6g} deg"
    return f"{value:.6g} {unit}"


class _Frozen(DescriptionModel):
    @classmethod
    def _refusal(cls, e: ValidationError) -> DescriptionError:
        return DescriptionError(_one_line(cls.__name__, e))

    @classmethod
    def _numeric(cls, annotation) -> bool:
        ann = str(annotation)
        return "float" in ann or "Literal[1" in ann

    @field_validator("*", mode="after")
    @classmethod
    def _plausible(cls, v, info: ValidationInfo):
        lim = LIMITS.get((cls.__name__, info.field_name))
        if lim is None or v is None:
            return v
        lo, hi, unit = lim
        deg = bool(info.context and info.context.get("degrees"))
        for x in _numbers(v):
            if not lo <= x <= hi:
                raise ValueError(f"{_show(x, unit, deg)} lies outside the plausible range "
                                 f"[{_show(lo, unit, deg)}, {_show(hi, unit, deg)}]")
        return v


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


class MovingPart(_Frozen):
    """What a tilt joint turns, as one rigid body, for the configuration-dependent mass
    distribution (``tiltcopter.model.mass``).  Its mass and inertia are a share of the body's
    (``Body`` holds the whole vehicle's with the joints at rest).

    The alpha joint's part is what it turns and the beta joint does not (the alpha link: the
    beta servo, say), placed in the arm frame ``A_i`` from the alpha joint; the beta joint's is
    what both turn (motor, propeller), placed in the propeller frame ``P_i`` from the propeller
    centre, its inertia about x including the spinning part's ``I_s`` (the spin's own momentum
    is the gyroscopic term's)."""

    mass: float = Field(ge=0)
    """kg."""
    position: Vec3 = (0.0, 0.0, 0.0)
    """Centre of mass in the link's frame from its origin, m."""
    inertia: Vec3 = (0.0, 0.0, 0.0)
    """Principal moments about the centre of mass along the link frame's axes, kg m^2."""

    @field_validator("inertia")
    @classmethod
    def _rigid(cls, v):
        a, b, c = sorted(v)
        if c > a + b + 1e-12 * c:
            raise ValueError("violates the triangle inequality: no rigid body has it")
        return v


class Joint(_Frozen):
    """One tilt joint. ``tilt=False`` means the joint does not exist and stays at ``fixed``.

    ``servo=None`` is an ideal joint: its angle equals the (clipped) command at once, from the
    control step that issues it on (no rate, no reaction torque).  The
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
    part: MovingPart | None = None
    """What the joint turns (``MovingPart``), for the moving mass distribution; ``None``: nothing."""

    @model_validator(mode="after")
    def _limits(self, info: ValidationInfo) -> Joint:
        deg = bool(info.context and info.context.get("degrees"))
        a = lambda x: _show(x, "rad", deg)  # noqa: E731 - in the unit the user wrote
        k = "_deg" if deg else ""
        if self.tilt and not self.min < self.max:
            raise ValueError(f"limits out of order: min{k}={a(self.min)} must be below max{k}={a(self.max)}")
        if self.tilt and not self.min <= self.fixed <= self.max:
            raise ValueError(f"rest angle fixed{k}={a(self.fixed)} lies outside [min, max]=[{a(self.min)}, {a(self.max)}]")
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

    ``motor=None`` is an ideal motor: the speed equals its (clipped) reference at once, from the
    control step that issues it on.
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
    joints at rest, held constant (``tiltcopter.model.rigid_body`` states the approximation), or
    with ``moving_mass`` moving with the joints' parts (``Joint.part``, ``tiltcopter.model.mass``)."""
    size: Vec3
    """Box enclosing the hull (x, y, z extents), m; y is the paper's ``L_b``."""

    @field_validator("inertia")
    @classmethod
    def _spd(cls, v):
        J = np.asarray(v, dtype=float)
        if not np.allclose(J, J.T, rtol=1e-12, atol=1e-15):
            raise InputError("inertia tensor is not symmetric: give equal off-diagonal pairs")
        eig = np.linalg.eigvalsh(J)
        if eig.min() <= 0:
            raise InputError(f"inertia tensor is not positive definite (eigenvalues {eig.tolist()})")
        if eig.min() < MIN_PRINCIPAL_INERTIA:
            raise InputError(f"inertia tensor's smallest principal moment {eig.min():.3g} kg m^2 is below the plausible "
                             f"{MIN_PRINCIPAL_INERTIA:g} kg m^2 (a gram at a millimetre)")
        a, b, c = np.sort(eig)
        if c > a + b + 1e-12 * c:
            raise InputError("inertia tensor violates the triangle inequality: no rigid body has it")
        return v

    @field_validator("size")
    @classmethod
    def _positive(cls, v):
        if min(v) <= 0:
            raise InputError(f"box size must be positive in every axis, got {v}")
        return v


class Aero(_Frozen):
    """Aerodynamic force and torque on the body (``tiltcopter.plant.aero``).

    ``model="linear"``: the hull's ``F_B = -linear_drag * v_cp_B`` (per body axis) at the centre
    of pressure ``centre_of_pressure``, of its airspeed there, and its moment about the centre
    of mass.  ``model="table"``: force and torque interpolated from ``table`` over the body-axis
    airspeed.  Either model adds, with ``rotor_drag`` or ``rolling_moment``, every rotor's drag
    in its own plane at its hub, ``-rotor_drag |w| v_perp``, and rolling moment
    ``-rolling_moment |w| v_perp`` (Martin and Salauen, ICRA 2010; ``plant.aero.rotor_drag_wrench``).
    """

    model: Literal["linear", "table"] = "linear"
    linear_drag: Vec3 = (0.0, 0.0, 0.0)
    """Per-axis linear drag coefficients in body axes, N/(m/s)."""
    table: str | None = None
    """Table file: a shipped name (``"hull-drag.csv"``, ``plant.aero.shipped_tables()``) or a path to a
    ``.csv`` file; in a vehicle file a relative path is relative to that file's folder."""
    centre_of_pressure: Vec3 = (0.0, 0.0, 0.0)
    """Where the linear drag acts, body axes, m (the centre of mass at 0); a table holds its own moments."""
    rotor_drag: float = 0.0
    """Every rotor's in-plane drag per rotor speed and in-plane airspeed ``lambda_1``, N/((m/s) (rad/s))."""
    rolling_moment: float = 0.0
    """Every rotor's rolling moment per rotor speed and in-plane airspeed ``mu_1``, N m/((m/s) (rad/s))."""

    @model_validator(mode="after")
    def _table_given(self) -> Aero:
        if self.model == "table" and not self.table:
            raise InputError('model="table" needs table = "<file>" (e.g. "hull-drag.csv")')
        if min(self.linear_drag) < 0:
            raise InputError(f"linear_drag must be >= 0 in every axis, got {self.linear_drag}")
        if self.model == "table" and any(self.centre_of_pressure):
            raise InputError("centre_of_pressure is where the linear drag acts; a table holds its own moments: "
                             "leave it out with model=\"table\"")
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

    name: str = Field(default="vehicle", min_length=1, max_length=MAX_NAME)
    """Free text, shown in outputs (escaped there); no control characters."""
    source: str = Field(default="", max_length=10 * MAX_NAME)
    """Where the values come from."""
    body: Body
    arms: tuple[Arm, ...] = Field(min_length=1, max_length=MAX_ARMS)
    gravity: float = Field(default=9.81, gt=0)
    """Magnitude of gravity, m/s^2; the world's z axis points up."""
    aero: Aero | None = None
    """Aerodynamics of the airframe; ``None`` means none (the paper's analysis)."""
    sensors: Sensors | None = None
    """Sensors; ``None`` means the controller sees the true state."""

    @field_validator("name", "source")
    @classmethod
    def _printable(cls, v: str) -> str:
        bad = [c for c in v if unicodedata.category(c) in ("Cc", "Cf", "Cs", "Co", "Cn", "Zl", "Zp") and c != "\t"]
        if bad:
            raise ValueError(f"holds the control character {bad[0]!r}; give printable text")
        return v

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

    def model_copy(self, *, update: dict[str, Any] | None = None, deep: bool = False) -> Vehicle:
        """pydantic's copy (``update`` is not validated: ``replace`` is the checked way), without
        what was cached from the original's fields: its ``arrays`` would keep the old arms and
        body, and a copy with new arms would fly the old ones."""
        copy = super().model_copy(update=update, deep=deep)
        for name in _CACHED:
            copy.__dict__.pop(name, None)
        return copy

    @property
    def architecture(self) -> str:
        """``double-tilt``, ``single-tilt``, ``traditional`` or ``mixed``."""
        n = {sum((a.alpha.tilt, a.beta.tilt)) for a in self.arms}
        if len(n) > 1:
            return "mixed"
        return {2: "double-tilt", 1: "single-tilt", 0: "traditional"}[n.pop()]

    # ---- construction -----------------------------------------------------------------
    @classmethod
    def from_dict(cls, data: dict[str, Any], *, origin: str = "description", base_dir: str | Path | None = None,
                  _path: Path | None = None) -> Vehicle:
        """Build from a nested dict as written in a TOML file (degrees under ``*_deg`` keys).

        A frame of identical arms may give ``n_arms``, one ``[arm]`` table and a list
        ``spin`` (one entry per arm) instead of an explicit ``[[arms]]`` list.  A key
        ``extends = "<preset>"`` starts from that preset's tables and overrides them.
        A file named inside (``aero.table``) resolves relative to ``base_dir`` (the folder of
        the file that names it; default the working folder), else among the shipped tables.
        """
        try:
            if not isinstance(data, dict):
                raise ValueError(f"a vehicle description is a table of fields, got {type(data).__name__}")
            _check_depth(data)
            base = Path.cwd() if base_dir is None else Path(base_dir)
            data = resolve_extends(data, _path, base)
            _check_depth(data)
            _check_angle_keys(data)
            data = _resolve_files(data, base)
            d = _expand_arms(_degrees_to_radians(data))
            return cls.pydantic_validate(d, context={"degrees": True})
        except ValidationError as e:
            raise DescriptionError(_one_line(origin, e, degrees=True)) from None
        except (TypeError, KeyError, ValueError) as e:
            raise DescriptionError(f"{origin}: {e}") from None

    @classmethod
    def from_toml(cls, path: str | Path) -> Vehicle:
        """Load a vehicle TOML file (UTF-8, at most ``MAX_FILE_BYTES``); see ``from_dict``."""
        from .files import read_text

        if not isinstance(path, (str, Path)):
            raise DescriptionError(f"a vehicle file is a path (str or Path), got {type(path).__name__}")
        path = Path(path)
        try:
            text = read_text(path, what="vehicle TOML file", max_bytes=MAX_FILE_BYTES, suffixes=(".toml",))
        except InputError as e:
            raise DescriptionError(str(e)) from None
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as e:
            raise DescriptionError(f"{path}: not valid TOML ({e})") from None
        except RecursionError:
            raise DescriptionError(f"{path}: nested more than {MAX_DEPTH} levels deep") from None
        return cls.from_dict(data, origin=str(path), base_dir=path.parent, _path=path)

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
            new = Vehicle.pydantic_validate(d)
        except ValidationError as e:
            raise DescriptionError(_one_line(f"{self.name} (replace)", e)) from None
        touched = {key.split("__")[0] for key in changes}
        kept = {f: getattr(self, f) for f in type(self).model_fields if f not in touched}
        return new.model_copy(update=kept)


_CACHED = tuple(n for n, a in vars(Vehicle).items() if isinstance(a, cached_property))


class VehicleArrays:
    """Arrays of the arms' parameters, shape ``(N, ...)``; built once per vehicle."""

    __slots__ = (
        "R_BA", "offset", "L", "l", "alpha_tilt", "beta_tilt", "alpha_fixed", "beta_fixed",
        "alpha_min", "alpha_max", "beta_min", "beta_max", "k", "b", "spin_inertia", "spin",
        "bidirectional", "max_speed", "mass", "J", "J_inv", "gravity",
        "part_mass", "part_position", "part_inertia", "has_parts", "parts_rest", "body_part",
    )

    # what depends on the arms alone, kept per arms object (``Vehicle.replace`` of the body keeps
    # it): a sweep over bodies builds it once
    _ARM_FIELDS = ("R_BA", "offset", "L", "l", "alpha_tilt", "beta_tilt", "alpha_fixed", "beta_fixed",
                   "alpha_min", "alpha_max", "beta_min", "beta_max", "k", "b", "spin_inertia", "spin",
                   "bidirectional", "max_speed", "part_mass", "part_position", "part_inertia", "has_parts",
                   "parts_rest")
    _BY_ARMS = IdentityMemo(maxsize=256, copy=False)      # read-only arrays: shared, not copied

    @classmethod
    def of(cls, v: Vehicle) -> VehicleArrays:
        self = cls()
        for name, val in zip(cls._ARM_FIELDS, cls._BY_ARMS.get((v.arms,), (), lambda: self._arm_arrays(v))):
            setattr(self, name, val)
        return self._body_arrays(v)

    def _arm_arrays(self, v: Vehicle) -> tuple:
        """Set and return the fields of ``_ARM_FIELDS``."""
        from .model.mass import part_arrays, parts_at_rest
        from .model.rotations import R_X, R_Y, R_Z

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
        # the joints' moving parts (tiltcopter.model.mass): alpha's, beta's on axis 1
        self.part_mass, self.part_position, self.part_inertia = part_arrays(v)
        self.has_parts = bool(self.part_mass.any() or self.part_inertia.any())
        self.parts_rest = parts_at_rest(self)       # (S, J_O) of the parts with the joints at rest
        for name in self._ARM_FIELDS:
            val = getattr(self, name)
            if isinstance(val, np.ndarray):
                val.setflags(write=False)
        for val in self.parts_rest:
            val.setflags(write=False)
        return tuple(getattr(self, name) for name in self._ARM_FIELDS)

    def _body_arrays(self, v: Vehicle) -> VehicleArrays:
        from .model.mass import body_part

        self.mass = v.body.mass
        self.J = np.array(v.body.inertia, dtype=float)
        self.J_inv = np.linalg.inv(self.J)
        self.gravity = v.gravity
        self.body_part = body_part(self)
        for val in (self.J, self.J_inv, *self.body_part[1:]):
            val.setflags(write=False)
        return self


def presets() -> list[str]:
    """Names of the vehicle presets shipped with the package."""
    files = resources.files("tiltcopter.vehicles").iterdir()
    return sorted(p.name[:-5] for p in files if p.name.endswith(".toml"))


# ---- helpers --------------------------------------------------------------------------
def _preset_data(name: str) -> dict[str, Any]:
    if name not in presets():
        raise InputError(f"unknown preset {name!r}; choose one of {', '.join(presets())}")
    return tomllib.loads(resources.files("tiltcopter.vehicles").joinpath(f"{name}.toml").read_text())


def resolve_extends(data: dict[str, Any], path: Path | None = None, folder: Path | None = None) -> dict[str, Any]:
    """``data`` with its ``extends`` chain resolved: a preset by name, or a vehicle file (``.toml``,
    relative to the file ``path`` that names it, else to ``folder``), whose own ``aero.table`` stays
    relative to its folder; cycles and chains of more than ``files.MAX_EXTENDS`` files refused."""
    from .files import extends_chain

    return extends_chain(data, path, what="vehicle TOML file", max_bytes=MAX_FILE_BYTES, merge=_deep_merge,
                         preset=lambda name: _resolve_extends(_preset_data(name), 1), localise=_resolve_files,
                         folder=folder)


def _resolve_extends(data: dict[str, Any], depth: int = 0) -> dict[str, Any]:
    if "extends" not in data:
        return data
    if depth > 8:
        raise InputError("extends chain is too deep (a cycle?)")
    data = dict(data)
    name = data.pop("extends")
    if not isinstance(name, str):
        raise InputError(f"extends names a preset ({', '.join(presets())}), got {_short(name)}")
    base = _resolve_extends(_preset_data(name), depth + 1)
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


def _degrees_to_radians(x: Any, where: str = "") -> Any:
    if isinstance(x, dict):
        out = {}
        for k, v in x.items():
            at = f"{where}.{k}" if where else str(k)
            if isinstance(k, str) and k.endswith("_deg"):
                base = k[:-4]
                if base not in ANGLE_KEYS:
                    raise ValueError(f"{at}: only angles are given in degrees ({', '.join(a + '_deg' for a in ANGLE_KEYS)}); "
                                     f"{base} is not one")
                if base in x:
                    raise InputError(f"{at}: both {base!r} and {k!r} given; keep one")
                try:
                    out[base] = _map_numbers(v, math.radians)
                except InputError as e:
                    raise InputError(f"{at}: {e}") from None
            else:
                out[k] = _degrees_to_radians(v, at)
        return out
    if isinstance(x, list):
        return [_degrees_to_radians(v, f"{where}.{i}") for i, v in enumerate(x)]
    return x


def _map_numbers(v: Any, fn) -> Any:
    if isinstance(v, bool):
        raise InputError(f"an angle must be a number, got {_short(v)}")
    if isinstance(v, (int, float)):
        return fn(v)
    if isinstance(v, list):
        return [_map_numbers(e, fn) for e in v]
    raise InputError(f"an angle must be a number, got {_short(v)}")


def _expand_arms(d: dict[str, Any]) -> dict[str, Any]:
    if "arm" not in d:
        for key in ("n_arms", "spin"):
            if key in d:
                raise InputError(f"{key!r} needs an [arm] table to apply to; or list the arms as [[arms]]")
        return d
    if "arms" in d:
        raise InputError("give either [arm] with n_arms (identical arms) or [[arms]] (explicit), not both")
    d = dict(d)
    template = d.pop("arm")
    n = d.pop("n_arms", None)
    spin = d.pop("spin", None)
    if not isinstance(n, int) or isinstance(n, bool) or not 1 <= n <= MAX_ARMS:
        raise InputError(f"n_arms must be an integer from 1 to {MAX_ARMS}, got {_short(n)}")
    if not isinstance(template, dict) or not isinstance(template.get("rotor", {}), dict):
        raise InputError("[arm] and [arm.rotor] must be tables")
    if spin is None:
        spin = [1 if i % 2 == 0 else -1 for i in range(n)]
    if not isinstance(spin, list) or len(spin) != n:
        raise InputError(f"spin must list one +1/-1 per arm ({n} entries), got {_short(spin)}")
    if "spin" in template.get("rotor", {}):
        raise InputError("with an [arm] template give the spins as the top-level list spin = [...], one per arm")
    arms = []
    for s in spin:
        a = {**template, "rotor": {**template.get("rotor", {}), "spin": s}}
        arms.append(a)
    d["arms"] = arms
    return d


ANGLE_KEYS = ("min", "max", "fixed", "azimuth", "rotation_rpy")
"""Fields that are angles: a file gives them in degrees, as ``<name>_deg``."""


def _check_depth(data: Any) -> None:
    stack = [(data, 0)]
    while stack:
        x, depth = stack.pop()
        if depth > MAX_DEPTH:
            raise ValueError(f"nested more than {MAX_DEPTH} levels deep; a vehicle has no such structure")
        if isinstance(x, dict):
            stack.extend((v, depth + 1) for v in x.values())
        elif isinstance(x, (list, tuple)):
            stack.extend((v, depth + 1) for v in x)


def _check_angle_keys(data: dict[str, Any]) -> None:
    """Refuse an angle under its radian name (``max`` for ``max_deg``): a file gives degrees."""
    arms = [("arm", data.get("arm"))] + [(f"arms.{i}", a) for i, a in enumerate(data.get("arms") or [])
                                          if isinstance(data.get("arms"), list)]
    for where, arm in arms:
        if not isinstance(arm, dict):
            continue
        tables = [(where, arm, ("azimuth", "rotation_rpy"))]
        tables += [(f"{where}.{j}", arm[j], ("min", "max", "fixed")) for j in ("alpha", "beta")
                   if isinstance(arm.get(j), dict)]
        for loc, table, keys in tables:
            for key in keys:
                if key in table:
                    raise ValueError(f"{loc}.{key}: a file gives angles in degrees; write {key}_deg = "
                                     f"{_short(table[key])} in degrees")


def _resolve_files(data: dict[str, Any], base: Path) -> dict[str, Any]:
    """``aero.table`` as an absolute path (relative to ``base``) or a shipped table's name, the file
    checked and parsed now, so that a bad table is refused with the description."""
    aero = data.get("aero")
    if not isinstance(aero, dict) or "table" not in aero:
        return data
    name = aero["table"]
    if not isinstance(name, str) or not name or len(name) > 4096:
        raise ValueError(f"aero.table must be a file name (text), got {_short(name)}")
    from .plant.aero import load_aero_table, shipped_tables

    p = Path(name)
    cand = p if p.is_absolute() else base / p
    if cand.exists() or cand.is_symlink():
        resolved = str(cand.absolute())
    elif name in shipped_tables():
        resolved = name
    else:
        raise ValueError(f"aero.table {_short(name)}: no such file in {base}, nor a shipped table "
                         f"({', '.join(shipped_tables())})")
    try:
        load_aero_table(resolved)
    except InputError as e:
        raise ValueError(f"aero.table: {e}") from None
    return {**data, "aero": {**aero, "table": resolved}}


def _model_of(tp):
    if isinstance(tp, type) and issubclass(tp, BaseModel):
        return tp
    for a in typing.get_args(tp):
        m = _model_of(a)
        if m is not None:
            return m
    return None


def _models_in(tp) -> list:
    if isinstance(tp, type) and issubclass(tp, BaseModel):
        return [tp]
    return [m for a in typing.get_args(tp) for m in _models_in(a)]


def _known_keys(loc: list[str], degrees: bool) -> list[str]:
    """The keys a table at ``loc`` (a field path in a ``Vehicle``) may hold, as a file writes them."""
    model, ann = Vehicle, None
    for part in loc[:-1]:
        if part.isdigit():
            continue
        field = model.model_fields.get(part)
        if field is None and ann is not None:      # a union's tag: motor.dc.<key>
            tagged = [m for m in _models_in(ann) if getattr(m.model_fields.get("model"), "default", None) == part]
            if tagged:
                model, ann = tagged[0], None
                continue
        ann = None if field is None else field.annotation
        model = None if field is None else _model_of(ann)
        if model is None:
            return []
    return [f"{k}_deg" if degrees and k in ANGLE_KEYS else k for k in model.model_fields]


def _one_line(origin: str, e: ValidationError, degrees: bool = False) -> str:
    """One line for pydantic's errors: field path, reason, value (in degrees where the file wrote
    degrees); an error repeated on every arm (an ``[arm]`` template) is given once as ``arms.*``."""
    found: dict[tuple[str, str], list[str]] = {}
    errs = e.errors()
    if any(err["loc"][:1] == ("arms",) and len(err["loc"]) > 1 for err in errs):   # items failed: not "too short"
        errs = [err for err in errs if not (err["loc"] == ("arms",) and err["type"] == "too_short")]
    for err in errs:
        loc = [str(p) for p in err["loc"]]
        msg = err["msg"].removeprefix("Value error, ")
        val = err.get("input")
        typed = re.match(r"(\w+): (expected a number, .*)", msg)
        if typed:                                    # from _numbers_are_numbers: the field into the path
            loc, msg = loc + [typed.group(1)], typed.group(2)
        angle = degrees and len(loc) > 0 and (loc[-1] in ANGLE_KEYS or (len(loc) > 1 and loc[-2] == "rotation_rpy"))
        if angle:
            i = -1 if loc[-1] in ANGLE_KEYS else -2
            loc[i] += "_deg"
        if err["type"] == "extra_forbidden":
            near = difflib.get_close_matches(loc[-1], _known_keys(loc, degrees), n=1, cutoff=0.6)
            msg = f"unknown key{f' (did you mean {near[0]}?)' if near else ''}"
        elif err["type"] not in ("value_error", "missing") and isinstance(val, (int, float, str, bool)):
            shown = _short(math.degrees(val) if angle and isinstance(val, (int, float)) and not isinstance(val, bool)
                           else val)
            msg += f" (got {shown}{' deg' if angle and not isinstance(val, (str, bool)) else ''})"
        generic = ".".join("*" if j == 1 and loc[0] == "arms" and p.isdigit() else p for j, p in enumerate(loc))
        found.setdefault((generic, msg), []).append(".".join(loc))
    parts = [f"{(generic if len(locs) > 1 else locs[0]) or '(top level)'}: {msg}"
             for (generic, msg), locs in list(found.items())[:3]]
    more = f" (and {len(found) - 3} more)" if len(found) > 3 else ""
    return f"{origin}: " + "; ".join(parts) + more
