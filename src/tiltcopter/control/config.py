"""Controller settings: frozen, validated descriptions of the PIDs, the allocator and trim.

Gains are in physical output units (N/m, N m/rad, ...); ``ControllerConfig.for_vehicle``
derives them from the vehicle's mass and inertia so that each axis, taken as a double
integrator ``m e'' = u``, has a triple closed-loop pole at ``-bandwidth``:
``(s + w)^3 = s^3 + 3 w s^2 + 3 w^2 s + w^3``, i.e. ``kd = 3 m w``, ``kp = 3 m w^2``,
``ki = m w^3`` (``m`` replaced by the principal inertia for attitude).

Model-based tracking terms (``control.controller``), each on by default in ``for_vehicle``
and off in a bare ``ControllerConfig``: the servo-lag lead ``lead_time`` (s), the drag
feed-forward ``drag_feedforward``, the moving parts' feed-forward ``parts_feedforward`` and the latency-compensating estimator ``estimator``
(``control.estimator``) between the sensors and the controller.  The disturbance observer
``disturbance`` (``DisturbanceConfig``) is off in both: at the default position bandwidth of
2 rad/s it costs calm air on the paper's manoeuvre with noisy sensors 1.6 mm (the
accelerometer's bias estimate enters the force estimate).  ``ControllerConfig.for_wind`` is the
set-up for wind: the observer with a position bandwidth of 4 rad/s and the estimator's
accelerometer-bias gain decaying once the turn-on bias is found (``EstimatorConfig.for_wind``),
as accurate in calm air and an order of magnitude better in wind (``benchmarks/wind.py``).
"""

from __future__ import annotations

import math
from enum import Enum

import numpy as np
from pydantic import ConfigDict, Field, model_validator

from ..errors import InputError
from ..validation import RefusingModel

__all__ = [
    "AllocationMethod", "AllocationConfig", "PIDGains", "EstimatorConfig", "DisturbanceConfig", "FaultConfig",
    "ControllerConfig",
    "TrimConfig", "DEFAULT_SERVO_RATE", "WIND_ACCEL_BIAS_GAIN", "servo_lag", "thrust_max",
]

Vec3 = tuple[float, float, float]

DEFAULT_SERVO_RATE = math.radians(60.0) / 0.1
"""rad/s: a typical hobby servo's no-load speed, 0.1 s per 60 deg (assumed; no preset gives one)."""


class _Frozen(RefusingModel):
    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=False)


class AllocationMethod(str, Enum):
    """How a desired wrench becomes rotor angles and speeds."""

    PAPER = "paper"
    """Every rotor along the desired force (the paper's wrench generation), speeds by least squares."""
    EXACT = "exact"
    """Weighted minimum-norm rotor force vectors (linear in them); limits not enforced."""
    CONSTRAINED = "constrained"
    """Bounded least squares on angles and thrusts: angle, rate and thrust limits, with priorities."""


class AllocationConfig(_Frozen):
    """Settings shared by the allocators (each uses the ones it needs)."""

    method: AllocationMethod = AllocationMethod.CONSTRAINED
    rotor_weights: tuple[float, ...] | None = None
    """Per-rotor weight ``w_i`` of ``sum w_i |f_i|^2`` in the minimum-norm solutions; ``None``: all 1."""
    servo_rate: float = Field(default=DEFAULT_SERVO_RATE, gt=0)
    """Largest joint speed, rad/s (constrained allocator); ``inf`` is allowed and removes the rate limit."""
    priority_weight: float = Field(default=1.0e3, ge=1.0)
    """Weight of the primary rows (torque, force along world up) over the others (constrained)."""
    max_iterations: int = Field(default=12, ge=1, le=200)
    """Linearise-and-solve passes of the constrained allocator."""
    tolerance: float = Field(default=1e-12, gt=0)
    """Relative wrench residual at which the constrained allocator stops."""

    model_config = ConfigDict(frozen=True, extra="forbid", allow_inf_nan=True)

    @model_validator(mode="after")
    def _finite(self) -> AllocationConfig:
        if self.rotor_weights is not None and not all(math.isfinite(w) and w > 0 for w in self.rotor_weights):
            raise InputError(f"rotor_weights must be positive and finite, got {self.rotor_weights}")
        for name in ("priority_weight", "tolerance"):
            if not math.isfinite(getattr(self, name)):
                raise InputError(f"{name} must be finite, got {getattr(self, name)}")
        if math.isnan(self.servo_rate):
            raise InputError("servo_rate is NaN; give a positive speed in rad/s (or inf for no limit)")
        return self


class PIDGains(_Frozen):
    """Three PIDs (one per axis): ``u = kp e + ki I + kd D``.

    ``I`` is the clamped integral of ``e`` (``|ki I| <= integral_limit``, anti-windup) and
    ``D`` the derivative of ``e`` through a first-order filter of time constant ``tau``.
    """

    kp: Vec3 = Field(description="proportional gain, output per unit error")
    ki: Vec3 = Field(description="integral gain, output per unit error second")
    kd: Vec3 = Field(description="derivative gain, output per unit error rate")
    tau: float = Field(gt=0, description="derivative filter time constant, s")
    integral_limit: Vec3 = Field(description="largest |ki I| per axis, output units")

    @model_validator(mode="after")
    def _signs(self) -> PIDGains:
        for name in ("kp", "ki", "kd", "integral_limit"):
            v = getattr(self, name)
            if min(v) < 0:
                raise InputError(f"{name} must be non-negative per axis, got {v}")
        return self


class EstimatorConfig(_Frozen):
    """The delay-compensating complementary filter of ``control.estimator``.

    Gains are per pose sample (dimensionless): at each pose sample the estimate at the
    sample's capture time moves by ``attitude_gain`` of the attitude error and
    ``position_gain`` of the position error, the velocity by ``velocity_gain`` of the position
    error per pose period, and the gyro and accelerometer bias estimates by ``gyro_bias_gain``
    of the attitude error per pose period and ``accel_bias_gain`` of the position error per
    pose period squared.  ``attitude_gain = position_gain = 1`` with the others 0 is plain
    latency compensation: the last pose sample carried to the present by the gyro and the
    accelerometer.
    """

    enabled: bool = False
    """Feed the controller the estimate instead of the raw (delayed, held) pose samples."""
    attitude_gain: float = Field(default=1.0, gt=0, le=1)
    position_gain: float = Field(default=1.0, gt=0, le=1)
    velocity_gain: float = Field(default=0.0, ge=0, lt=2)
    gyro_bias_gain: float = Field(default=0.0, ge=0, lt=1)
    accel_bias_gain: float = Field(default=0.0, ge=0, lt=1)
    accel_bias_settled_gain: float | None = Field(default=None, ge=0, lt=1)
    """The accelerometer-bias gain decays from ``accel_bias_gain`` (the turn-on bias found fast) to this
    one, ``K(t) = K_s + (K_ba - K_s) exp(-t / accel_bias_settle_time)`` (``None``: constant)."""
    accel_bias_settle_time: float = Field(default=1.0, gt=0)
    """s: the time constant of that decay."""

    @property
    def accel_bias_schedule(self) -> tuple[float, float]:
        """``(K_s, t_s)`` of the accelerometer-bias gain's decay; ``K_s = accel_bias_gain`` without one."""
        ks = self.accel_bias_gain if self.accel_bias_settled_gain is None else self.accel_bias_settled_gain
        return float(ks), float(self.accel_bias_settle_time)

    @classmethod
    def tuned(cls) -> EstimatorConfig:
        """Gains for a 100 Hz motion-capture pose (0.5 mm, 3 mrad) with a MEMS IMU at 1 kHz and
        its turn-on biases (0.5 deg/s, 0.2 m/s^2): position, velocity and accelerometer bias an
        alpha-beta-gamma filter (crossover near ``position_gain / T`` = 50 rad/s), attitude a
        complementary filter (near 20 rad/s) with gyro-bias estimation.  Chosen on the paper's
        manoeuvre (rolls -80..80 deg, several seeds): slower filters leave the turn-on biases
        in the estimate long enough to cost millimetres."""
        return cls(enabled=True, attitude_gain=0.2, position_gain=0.5, velocity_gain=0.15, gyro_bias_gain=5e-3,
                   accel_bias_gain=2e-2)

    @classmethod
    def for_wind(cls) -> EstimatorConfig:
        """``tuned()`` with the accelerometer-bias gain decaying to ``WIND_ACCEL_BIAS_GAIN`` over 1 s,
        for the disturbance observer (``ControllerConfig.for_wind`` says why)."""
        return cls(**{**cls.tuned().model_dump(), "accel_bias_settled_gain": WIND_ACCEL_BIAS_GAIN,
                      "accel_bias_settle_time": 1.0})


class DisturbanceConfig(_Frozen):
    """The disturbance observer of ``control.controller``: the external force and torque on the
    body estimated from the sensors and subtracted from the wrench the allocator is given.

    Per control step (period ``T``), from the accelerometer's specific force ``f_B`` (less the
    estimator's bias estimate), the rotors' force ``F_rot_B`` and torque ``M_rot_B`` at the
    measured servo angles and motor speeds and the body rate ``w`` (the sensor-based increments
    of incremental nonlinear dynamic inversion, Smeur, Chu and de Croon, J. Guid. Control Dyn.
    39(3), 2016, as a disturbance observer)::

        d_W = a_F d_W + (1 - a_F) R_WB (m f_B - F_rot_B)
        m_1 = a_M m_1 + (1 - a_M) (J (w - w_prev) / T + w x J w - (M_rot_B + M_rot_B_prev) / 2)
        d_M = a_M d_M + (1 - a_M) m_1
        e_A = a_A e_A + (1 - a_A) (M_rot_B - M_alloc_B)     (added to d_M where it is used)

    (``M_alloc_B`` the rotors' torque at the last allocation's commands), ``a = tau / (tau + T)``: the force through one first-order low-pass filter, the torque
    through two (the differentiated gyro's noise filtered at second order; the rotors' torque
    through the same filter, so the two sides stay in step).  ``None``: that part not estimated.
    """

    force_time_constant: float | None = Field(default=None, gt=0)
    """s: the force estimate's filter (``None``: no force estimate)."""
    torque_time_constant: float | None = Field(default=None, gt=0)
    """s: the torque estimate's filter (``None``: no torque estimate)."""
    actuator_time_constant: float | None = Field(default=None, gt=0)
    """s: the actuators' shortfall, added to the torque estimate: the rotors' torque at the measured
    actuators against the torque of the last allocation's commands, first-order filtered, so
    that a rotor failed without the allocator knowing is made up (``None``: not estimated).
    Slow only: against the servos' lag this loop integrates the gyro's noise at high frequency
    (0.2 s holds, the commanded-torque estimate at 50 ms lost every flight)."""

    @property
    def enabled(self) -> bool:
        return (self.force_time_constant is not None or self.torque_time_constant is not None
                or self.actuator_time_constant is not None)

    def actuator_coefficient(self, period: float) -> float:
        """``a_A`` of the shortfall's filter for the control period (s); 1 without it."""
        t = self.actuator_time_constant
        return 1.0 if t is None else t / (t + period)

    def coefficients(self, period: float) -> tuple[float, float]:
        """``(a_F, a_M)`` for the control period ``period`` (s); 1 for a part not estimated (its
        estimate stays 0)."""
        f, m = self.force_time_constant, self.torque_time_constant
        return (1.0 if f is None else f / (f + period)), (1.0 if m is None else m / (m + period))

    @classmethod
    def tuned(cls) -> DisturbanceConfig:
        """The force estimate at 8 ms and the torque estimate at 20 ms a stage (settled to 2 % in
        0.128 s), chosen on the paper's 55 deg manoeuvre in Dryden turbulence and mean wind with
        noisy sensors (``benchmarks/wind.py --setup wind``: at 50 and 15 ms gusts were rejected
        less, calm air the same; with the torque estimate the position errors are the same, and
        where wind makes moments, ``double-tilt-aero``, the worst attitude error in turbulence with
        45 kt of mean wind falls from 15.5 to 10.0 mrad, calm air's 4.8 -> 5.0 mrad)."""
        return cls(force_time_constant=0.008, torque_time_constant=0.02)


WIND_ACCEL_BIAS_GAIN = 5e-3
"""``ControllerConfig.for_wind``'s settled accelerometer-bias gain, a quarter of the tuned one
(``benchmarks/wind.py``; as constant gains there, 2e-3 flies the same and 1e-2 costs calm air 0.3 mm)."""


class FaultConfig(_Frozen):
    """What the built-in controller does about a rotor that fails (``plant.faults``).

    A rotor is *out* once the controller is told (``Fault.told_after``) or its detector fires:
    with ``speed_deficit`` set and no rotor out yet, the rotor whose measured speed (the ESC's) is
    farthest below the speed the controller commanded at the step before, if by more than
    ``speed_deficit`` rad/s, is taken out for the rest of the flight, as if told (a healthy motor
    follows its command within its small-signal lag; a coasting or braking one falls away from
    it).  It detects one failure: with a rotor out the others' commands jump farther than their
    motors follow at once, and a second rotor lost cannot be flown anyway.  With a rotor out and the
    exact allocator, ``present_state`` allocates from the actuators' present state
    (``control.allocation``): the out rotor's wrench at its present angles and measured speed
    (it spins down, still pushing) is taken from the demand, the others' angles are the exact
    allocation of the rest, and their thrusts are fitted along the directions their servos
    have now, the torque and the force along the world's up weighing ``priority_weight``
    against the horizontal force, the others' joints overdriven toward their targets
    (``joint_overdrive``).  With ``angle_deficit`` the detector also takes out a rotor whose joint
    stays behind its command (a stuck servo), holding its speed.
    """

    speed_deficit: float | None = Field(default=None, gt=0)
    """rad/s: the detector's threshold (``None``: no detector; only being told takes a rotor out)."""
    angle_deficit: float | None = Field(default=None, gt=0)
    """rad: the detector also takes out, where no rotor's speed falls that far behind, the rotor one
    of whose tilting joints is farthest from the angle commanded at the step before, if by more than
    this while it moved slower than ``stuck_rate`` since the step before (a stuck servo: a healthy one
    runs toward a far command; ``None``: not; needs ``speed_deficit``).
    A stuck servo is not told, and its rotor, thrusting along a direction the allocator no longer
    sets, is better out (``benchmarks/faults.py --kind stuck-alpha``)."""
    present_state: bool = True
    """Allocate from the present state once a rotor is out (exact allocator); False: the exact
    allocation of the demand with the rotor at zero thrust."""
    priority_weight: float = Field(default=30.0, ge=1.0)
    """Weight of the torque and the vertical force over the horizontal force in the thrust fit."""
    attitude_slowdown: float = Field(default=0.65, gt=0.0, le=1.0)
    """Once a rotor is out the attitude PIDs act as a triple pole at this fraction ``r`` of their
    bandwidth (``kp r^2``, ``ki r^3``, ``kd r``; the integral limit kept): with a rotor lost some
    torques come from tilting, through the servos' lag and rate limit, and the healthy gains
    oscillate there (the double-tilt preset at 55 deg roll, 10 rad/s: lost; 6 rad/s: held;
    ``benchmarks/faults.py --observer 0.2 0.2`` with the reaction feed-forward: 0.65 held every
    braking failure, within 130/195 mrad at 0/55 deg, against 139/200 at 0.6; 0.7 330 at 55 deg)."""
    turn_weight: float = Field(default=3.0, ge=1.0)
    """Cost of a rotor's force across its present direction over the cost along it, in the
    allocation of the angles (the servos must travel for it; ``benchmarks/faults.py``: 30 held the
    55 deg failures within 55 mrad, 3 within 42, 1 lost some with the gains slowed less)."""
    shortfall_time_constant: float | None = Field(default=None, gt=0)
    """s: with the disturbance observer on, once a rotor is out its actuators' shortfall part
    (``DisturbanceConfig.actuator_time_constant``) filters at this time constant (``None``, the
    default: the observer's own, none without one).  Against the measured actuators the torque
    estimate does not see what the three rotors fall short of while their servos turn; this part
    makes it up (``benchmarks/faults.py --observer 0.2 0.2``: at 0.4 s the worst coasting failure
    at 55 deg 37 mrad instead of 42, but 25 of 32 braking failures flown instead of 30).  With the
    present-state allocation the shortfall compares the rotors' torque at the actuators against
    the torque that allocation was asked for, from its second step on (its commands hold the out
    rotor at speed 0 while it coasts, and its coasting share, taken from the demand, would count
    twice)."""

    stuck_rate: float = Field(default=0.5, gt=0)
    """rad/s: a joint behind its command by ``angle_deficit`` counts as stuck only if it turned
    slower than this over the control period before (a healthy first-order servo that far behind runs
    at its rate limit or ``cutoff x deficit``: the double-tilt preset's 5.5 rad/s)."""
    spin_down_rate: float = Field(default=0.0, ge=0)
    """rad/s^2: a rotor taken out for a joint's angle deficit (its motor healthy) is commanded down
    from its last speed command at this rate (0, the default: held there), not to 0 at once: its
    ESC's 0 V would brake it within some 80 ms, its spin's momentum reaching the body as a torque
    impulse that the others' servos cannot meet in time.  Its thrust, along the direction it is
    stuck in, is taken from the demand as any out rotor's (``benchmarks/faults.py --kind stuck-alpha``
    at 55 deg: held 33 mrad at worst, 1500 rad/s^2 78, 0 V at once 192)."""
    joint_overdrive: float = Field(default=5.0, ge=1.0)
    """Once a rotor is out, each other rotor's tilting joint is commanded this many times as far
    from its measured angle as the present-state allocation's target (within its travel; 1: the
    target itself).  A first-order servo commanded to the target approaches it along its lag,
    while the torque the vehicle lacks is needed at once; overdriven, it runs at its rate limit
    until it is near, and the next control update (the target from the new present state)
    brings it in (``benchmarks/faults.py --observer 0.2 0.2``: 1 held the coasting failures within
    38/42 mrad at 0/55 deg and flew 30 of 32 braking ones at 55 deg; 5 within 26/31 mrad, and
    every braking one)."""

    reaction_feedforward: bool = True
    """Once a rotor is out, its motor's torque on the body, which the allocation leaves out, is
    taken from the torque demanded: the rate of change of its spin momentum ``s I_s w d`` (at the
    measured angles and speed, over the control period before) and its drag torque.  A braking
    motor's 0 V stops its rotor within some 0.1 s, the momentum reaching the body as a yaw torque of
    up to 13 times a rotor's hover drag torque; a coasting one passes almost none (its drag
    decelerates its rotor); a healthy motor taken out for a stuck servo passes its drag torque."""

    def shortfall_coefficient(self, period: float) -> float:
        """The shortfall filter's coefficient once a rotor is out at control period ``period`` (1: none of its own)."""
        t = self.shortfall_time_constant
        return 1.0 if t is None else t / (t + period)

    @model_validator(mode="after")
    def _finite(self) -> FaultConfig:
        for name in ("speed_deficit", "angle_deficit", "priority_weight", "turn_weight", "attitude_slowdown",
                     "shortfall_time_constant", "joint_overdrive", "spin_down_rate", "stuck_rate"):
            v = getattr(self, name)
            if v is not None and not math.isfinite(v):
                raise InputError(f"faults.{name} must be finite, got {v}")
        if self.angle_deficit is not None and self.speed_deficit is None:
            raise InputError("faults.angle_deficit is a check of the detector: set faults.speed_deficit too "
                             "(e.g. 30 rad/s)")
        return self


def thrust_max(vehicle) -> float:
    """Largest total thrust of the rotors, ``sum k_i w_max_i^2``, N."""
    A = vehicle.arrays
    return float(np.sum(A.k * A.max_speed ** 2))


def servo_lag(vehicle) -> float:
    """Largest low-frequency lag of the vehicle's tilt servos, s: ``1 / (2 pi cutoff)`` for a
    first-order servo, ``2 zeta / w_n`` (its group delay at low frequency) for a second-order
    one, 0 for ideal or absent joints."""
    from ..plant.servo import FIRST_ORDER, SECOND_ORDER, servo_params

    lag = 0.0
    for joint in ("alpha", "beta"):
        p = servo_params(vehicle, joint)
        d = np.where(p.kind == FIRST_ORDER, 1.0 / p.omega_c,
                     np.where(p.kind == SECOND_ORDER, 2.0 * p.zeta / p.omega_n, 0.0))
        lag = max(lag, float(np.max(d, initial=0.0)))
    return lag


def mean_lever(vehicle) -> float:
    """Mean distance of the rotors' pivots from the centre of mass, m (an arm's lever)."""
    A = vehicle.arrays
    return float(np.mean(np.linalg.norm(A.offset + np.einsum("nij,nj->ni", A.R_BA, A.L), axis=-1)))


def default_pid_arrays(mass, J_diag, weight, lever, thrust, n_rotors, position_bandwidth: float = 2.0,
                       attitude_bandwidth: float = 10.0) -> tuple[np.ndarray, ...]:
    """``ControllerConfig.for_vehicle``'s PID gains for B bodies at once: ``(kp, ki, kd,
    integral_limit)``, each (B, 6) (position x, y, z, then attitude), from masses (B,) kg,
    principal inertias (B, 3) kg m^2, weights (B,) N, the arms' mean levers (B,) m, the largest
    total thrusts (B,) N (``thrust_max``) and the rotor counts (B,).  A triple pole at each
    bandwidth (rad/s); the integrators limited to the actuators' authority beyond hover: the
    thrust margin ``T_max - m g`` (position, N) and two rotors' shares of it at the lever
    (attitude, ``2 lever (T_max - m g) / N``, N m); 0 (no integral) for a vehicle that cannot hover."""
    m = np.asarray(mass, dtype=float)[:, None]
    J = np.asarray(J_diag, dtype=float)
    w = np.asarray(weight, dtype=float)[:, None]
    wp, wa = position_bandwidth, attitude_bandwidth
    ones = np.ones((1, 3))
    kp = np.concatenate([3 * m * wp**2 * ones, 3 * J * wa**2], axis=1)
    ki = np.concatenate([m * wp**3 * ones, J * wa**3], axis=1)
    kd = np.concatenate([3 * m * wp * ones, 3 * J * wa], axis=1)
    arm = np.maximum(np.asarray(lever, dtype=float), 1e-3)[:, None]
    margin = np.maximum(np.asarray(thrust, dtype=float)[:, None] - w, 0.0)
    lim = np.concatenate([margin * ones, 2.0 * margin * arm / np.asarray(n_rotors, dtype=float)[:, None] * ones], axis=1)
    return kp, ki, kd, lim


class ControllerConfig(_Frozen):
    """The six PIDs, the control rate and the allocator.

    ``position`` gains act on the world-frame position error (m) and give a world force (N);
    ``attitude`` gains act on the body-frame attitude error (rad) and give a body torque (N m).
    """

    rate: float = Field(default=250.0, gt=0)
    """Control rate, Hz; the allocator's rate limits use the period ``1/rate``."""
    position: PIDGains
    attitude: PIDGains
    allocation: AllocationConfig = AllocationConfig()
    lead_time: float = Field(default=0.0, ge=0)
    """s: the body force is expressed at the attitude predicted this far ahead from the body
    rate, ``F_B = expm(-[omega_B lead_time]x) R_WB^T F_W``, so that lagging servos turn the
    rotors to where the body will be when they arrive (0: no lead)."""
    drag_feedforward: bool = False
    """Add the vehicle's linear drag at the reference velocity, ``D (R_pred^T v_ref_W)``
    (``D = aero.linear_drag``, body axes) and every rotor's in-plane drag at the measured
    actuators (``Controller.drag_feedforward``), to the body force."""
    parts_feedforward: bool = False
    """With the moving mass distribution (``simulate(moving_mass=True)``): the wrench of the rigid
    body made the moving one's that gives the body the same accelerations, from the parts' motion
    at the measured joints and held commands (``Controller.moving_parts_wrench``)."""
    estimator: EstimatorConfig = EstimatorConfig()
    """With sensors: what the controller sees (``control.estimator``)."""
    disturbance: DisturbanceConfig = DisturbanceConfig()
    """The disturbance observer (off in a bare config)."""
    faults: FaultConfig = FaultConfig()
    """A failed rotor: its detector and the allocation once it is out (``FaultConfig``)."""

    @property
    def period(self) -> float:
        """Control period, s."""
        return 1.0 / self.rate

    @classmethod
    def for_vehicle(cls, vehicle, *, position_bandwidth: float = 2.0, attitude_bandwidth: float = 10.0,
                    rate: float = 250.0, allocation: AllocationConfig | None = None,
                    derivative_filter: float | None = None, lead_time: float | None = None,
                    drag_feedforward: bool = True, estimator: EstimatorConfig | None = None,
                    disturbance: DisturbanceConfig | None = None, parts_feedforward: bool = True,
                    faults: FaultConfig | None = None) -> ControllerConfig:
        """Gains from the vehicle's mass (kg) and principal inertia (kg m^2).

        ``*_bandwidth`` (rad/s) places a triple pole per axis (module docstring); the
        derivative filter defaults to four control periods, much faster than either loop.
        ``lead_time`` (s) defaults to the servos' lag (``servo_lag``), ``estimator`` to
        ``EstimatorConfig.tuned()``, ``disturbance`` to off (``DisturbanceConfig()``, the module
        docstring says why); pass ``lead_time=0``, ``drag_feedforward=False`` and
        ``estimator=EstimatorConfig()`` for plain PIDs on the raw measurement.
        """
        for name, w in (("position_bandwidth", position_bandwidth), ("attitude_bandwidth", attitude_bandwidth)):
            if not (w > 0 and math.isfinite(w)):
                raise InputError(f"{name} must be a positive finite rate in rad/s, got {w!r}")
        if not (rate > 0 and math.isfinite(rate)):
            raise InputError(f"rate must be a positive finite frequency in Hz, got {rate!r}")
        tau = 4.0 / rate if derivative_filter is None else derivative_filter
        kp, ki, kd, lim = default_pid_arrays(np.array([vehicle.mass]), np.diag(vehicle.arrays.J)[None],
                                             np.array([vehicle.weight]), np.array([mean_lever(vehicle)]),
                                             np.array([thrust_max(vehicle)]), np.array([vehicle.n_arms]),
                                             position_bandwidth, attitude_bandwidth)
        position = PIDGains(kp=tuple(kp[0, :3].tolist()), ki=tuple(ki[0, :3].tolist()), kd=tuple(kd[0, :3].tolist()),
                            tau=tau, integral_limit=tuple(lim[0, :3].tolist()))
        attitude = PIDGains(kp=tuple(kp[0, 3:].tolist()), ki=tuple(ki[0, 3:].tolist()), kd=tuple(kd[0, 3:].tolist()),
                            tau=tau, integral_limit=tuple(lim[0, 3:].tolist()))
        return cls(rate=rate, position=position, attitude=attitude,
                   allocation=allocation if allocation is not None else AllocationConfig(),
                   lead_time=servo_lag(vehicle) if lead_time is None else lead_time,
                   drag_feedforward=drag_feedforward, parts_feedforward=parts_feedforward,
                   estimator=EstimatorConfig.tuned() if estimator is None else estimator,
                   disturbance=DisturbanceConfig() if disturbance is None else disturbance,
                   faults=FaultConfig() if faults is None else faults)

    @classmethod
    def for_wind(cls, vehicle, **kwargs) -> ControllerConfig:
        """``for_vehicle`` with the disturbance observer (``DisturbanceConfig.tuned()``), a
        position bandwidth of 4 rad/s (module docstring) and ``EstimatorConfig.tuned()`` whose
        accelerometer-bias gain decays to ``WIND_ACCEL_BIAS_GAIN`` over 1 s; ``kwargs`` as ``for_vehicle``'s.

        Why the decay: the observer puts the estimator's bias estimate straight into the force
        command, and at the tuned gain that estimate follows the pose sensor's noise (on the 55 deg
        manoeuvre with noisy sensors, settled: worst attitude error 6.8 mrad, 4.9 with the decay;
        without the pose's position noise 4.6); the tuned gain over the first second still finds the
        turn-on bias (from t = 0: 3.7 mm, against 6.3 mm at the settled gain throughout)."""
        kwargs.setdefault("position_bandwidth", 4.0)
        kwargs.setdefault("disturbance", DisturbanceConfig.tuned())
        kwargs.setdefault("estimator", EstimatorConfig.for_wind())
        return cls.for_vehicle(vehicle, **kwargs)


class TrimConfig(_Frozen):
    """Settings of ``trim``."""

    air_density: float = Field(default=1.225, gt=0)
    """kg/m^3 (ISA sea level); momentum theory: ``P_i = |T_i|^1.5 / sqrt(2 rho A_i)``."""
    tolerance: float = Field(default=1e-7, gt=0)
    """Largest residual force and torque, relative to ``m g`` (and ``m g`` times the arm), for feasible."""
    active: tuple[bool, ...] | None = None
    """Rotors in use; ``None``: all."""
