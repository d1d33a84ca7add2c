"""``simulate``: the compiled, batched closed loop, and its result."""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from enum import IntEnum
from functools import lru_cache, wraps
from typing import Callable

import numpy as np

from ..errors import InputError
from ..memo import IdentityMemo
from ..memory import available_memory, check_memory
from . import kernels as k
from . import plugins
from .compiling import leaf_addresses
from .batch import (TablePack, aligned, aligned_zeros, body_arrays, chunk_width, group_vehicles, identity_cached,
                    initial_states, one_object, pack_parameters, rotor_slots, tag_of, to_chunks, widen)
from .random import normals_of_nb, stream_key_rows

__all__ = ["ExitStatus", "SimulationResult", "simulate", "COLUMNS", "reference_rows", "check_memory",
           "available_memory", "BodyWrench", "RotorCommands", "GROUND_BELOW_START"]


GROUND_BELOW_START = 1.0
"""m: ``simulate``'s default ground lies this far below the lowest start."""


class ExitStatus(IntEnum):
    """Why a vehicle's simulation stopped (``SimulationResult.status``)."""

    RUNNING = k.RUNNING
    """Not stopped (never in a returned result)."""
    FINISHED = k.FINISHED
    """Reached ``t_final`` inside the envelope."""
    DIVERGED = k.DIVERGED
    """Speed or body rate beyond ``max_speed`` / ``max_rate``."""
    NON_FINITE = k.NON_FINITE
    """A state component became NaN or infinite."""
    HIT_GROUND = k.HIT_GROUND
    """``p_W z`` fell below ``ground_z``."""
    LEFT_BOUNDS = k.LEFT_BOUNDS
    """Moved farther than ``bound`` (any axis, m) from the initial position."""
    CONTACT = 16
    """Touched an obstacle of the scenario (``tiltcopter.obstacles.check_flight``: the exact
    geometry checked along the logged flight; obstacles exert no force, so the log is cut there)."""


def _columns(N: int) -> dict[str, str]:
    cols = {"vehicle": "index in the batch", "t": "s"}
    for n, u in zip(["p_x", "p_y", "p_z", "q_x", "q_y", "q_z", "q_w", "v_x", "v_y", "v_z", "w_x", "w_y", "w_z"],
                    ["m"] * 3 + ["1"] * 4 + ["m/s"] * 3 + ["rad/s"] * 3):
        cols[n] = u
    for name, unit in (("alpha", "rad"), ("alpha_dot", "rad/s"), ("beta", "rad"), ("beta_dot", "rad/s"),
                       ("omega", "rad/s"), ("current", "A"), ("alpha_cmd", "rad"), ("beta_cmd", "rad"),
                       ("omega_cmd", "rad/s"), ("voltage", "V")):
        for i in range(N):
            cols[f"{name}_{i}"] = unit
    for n, u in zip(["p_meas_x", "p_meas_y", "p_meas_z", "q_meas_x", "q_meas_y", "q_meas_z", "q_meas_w",
                     "gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z", "v_meas_x", "v_meas_y", "v_meas_z"],
                    ["m"] * 3 + ["1"] * 4 + ["rad/s"] * 3 + ["m/s^2"] * 3 + ["m/s"] * 3):
        cols[n] = u
    for n, u in zip(["p_ref_x", "p_ref_y", "p_ref_z", "v_ref_x", "v_ref_y", "v_ref_z", "a_ref_x", "a_ref_y", "a_ref_z",
                     "q_ref_x", "q_ref_y", "q_ref_z", "q_ref_w", "w_ref_x", "w_ref_y", "w_ref_z",
                     "dw_ref_x", "dw_ref_y", "dw_ref_z"],
                    ["m"] * 3 + ["m/s"] * 3 + ["m/s^2"] * 3 + ["1"] * 4 + ["rad/s"] * 3 + ["rad/s^2"] * 3):
        cols[n] = u
    for n, u in zip(["F_x", "F_y", "F_z", "M_x", "M_y", "M_z"], ["N"] * 3 + ["N m"] * 3):
        cols[n] = u
    return cols


COLUMNS = _columns(4)
"""Column names of ``SimulationResult.to_table()`` with their units, for a 4-rotor vehicle
(rotor columns ``*_i`` run over ``i = 0..N-1``).  ``p_*`` position of B in W; ``q_*`` attitude
``q_WB`` scalar-last; ``v_*`` velocity in body axes; ``w_*`` body rate; ``alpha_i`` ...
``current_i`` the plant's servo angles and rates, motor speeds and currents; ``*_cmd_i`` and
``voltage_i`` the commands held from the sample on (allocator output, E-block voltage);
``*_meas_*``, ``gyro_*``, ``accel_*`` what the controller sees (``v_meas`` world axes);
``*_ref_*`` the reference in force (world ``p, v, a``; ``q``; body ``w, dw``); ``F_*``, ``M_*``
rotors' plus aerodynamic force and moment on the body, body axes."""


@dataclass(frozen=True)
class SimulationResult:
    """Time series per vehicle; sample ``j`` is at ``t[j]``.  A vehicle that stopped early (``status``
    not FINISHED) has NaN samples from its ``exit_time`` on: the state that left the envelope is not logged."""

    t: np.ndarray
    """s, (T,)."""
    state: np.ndarray
    """(B, T, 13): p_W (m), q_WB (xyzw), v_B (m/s), omega_B (rad/s)."""
    servo: np.ndarray
    """(B, T, 4N): alpha (rad), alpha_dot (rad/s), beta (rad), beta_dot (rad/s), N each."""
    motor: np.ndarray
    """(B, T, 2N): omega (rad/s), current (A)."""
    commands: np.ndarray
    """(B, T, 4N): alpha_cmd, beta_cmd (rad), omega_cmd (rad/s), voltage (V), held from the sample on."""
    measurement: np.ndarray
    """(B, T, 16): p (m), q (xyzw), gyro (rad/s), accel (m/s^2), v_W estimate (m/s)."""
    reference: np.ndarray
    """(B, T, 19): p_W, v_W, a_W, q_WB, omega_B, domega_B."""
    wrench: np.ndarray
    """(B, T, 6): F_B (N), M_B (N m), body axes, rotors and aerodynamics."""
    status: np.ndarray
    """(B,) ``ExitStatus`` codes."""
    exit_time: np.ndarray
    """(B,) s: when the vehicle stopped (``t_final`` when finished)."""
    wind: np.ndarray | None = None
    """(B, T, 3) m/s: the wind velocity in the world frame the plant flew in (mean, its ramp and
    the turbulence), not in ``to_table``."""

    @property
    def n_vehicles(self) -> int:
        return self.state.shape[0]

    @property
    def actuators(self) -> np.ndarray:
        """(B, T, 3N): the plant's alpha, beta (rad) and omega (rad/s)."""
        N = self.motor.shape[-1] // 2
        return np.concatenate([self.servo[..., :N], self.servo[..., 2 * N:3 * N], self.motor[..., :N]], axis=-1)

    def exit_status(self, vehicle: int = 0) -> tuple[ExitStatus, float]:
        """``(status, time in s)`` of one vehicle."""
        return ExitStatus(int(self.status[vehicle])), float(self.exit_time[vehicle])

    def to_table(self) -> dict[str, np.ndarray]:
        """Columnar dict, one row per vehicle and sample (vehicle-major); names and units in ``columns()``."""
        B, T, _ = self.state.shape
        names = list(self.columns())
        data = np.concatenate([self.state, self.servo, self.motor, self.commands, self.measurement, self.reference,
                               self.wrench], axis=-1).reshape(B * T, -1)
        out = {"vehicle": np.repeat(np.arange(B), T), "t": np.tile(self.t, B)}
        for j, name in enumerate(names[2:]):
            out[name] = data[:, j]
        return out

    def columns(self) -> dict[str, str]:
        """``{column name: unit}`` of ``to_table()``."""
        return _columns(self.motor.shape[-1] // 2)


def _default_configs(vehicles, groups):
    """Default gains of a batch: ``(configs, pids)``, the config of each group's first vehicle for
    every vehicle of the group (what does not depend on the body: rate, filter, lead time, drag
    feed-forward, estimator, allocation), and a function of ``body_arrays`` giving every vehicle's
    own PID gains (kp, ki, kd, i_max, (B, 6) each) and its attitude gains once a rotor is out
    (``out_gain_arrays``' kp, ki, kd, i_max, (B, 3) each): ``ControllerConfig.for_vehicle`` of each
    vehicle, without a config object per vehicle (10,000 of them took seconds)."""
    from ..control.config import default_pid_arrays, mean_lever, thrust_max
    from ..control.pid import integral_bound, slowed_gains

    reps, group = groups
    made = [_kind_gains(r) for r in reps]
    configs = [made[0]] * len(vehicles) if len(reps) == 1 else [made[g] for g in group]
    lever = np.array([mean_lever(r) for r in reps])[group]
    gravity = np.array([r.gravity for r in reps])[group]
    thrust = np.array([thrust_max(r) for r in reps])[group]
    n_rotors = np.array([r.n_arms for r in reps])[group]
    slowdown = np.array([c.faults.attitude_slowdown for c in made])[group]

    def pids(bodies):
        mass, J, _ = bodies
        kp, ki, kd, lim = default_pid_arrays(mass, np.diagonal(J, axis1=1, axis2=2), mass * gravity, lever, thrust,
                                             n_rotors)
        okp, oki, okd = slowed_gains(kp[:, 3:], ki[:, 3:], kd[:, 3:], slowdown[:, None])
        return kp, ki, kd, integral_bound(ki, lim), okp, oki, okd, integral_bound(oki, lim[:, 3:])
    return configs, pids


# a small batch's set-up, kept for a repeated run of the same objects: a repeated one-vehicle
# run skips packing, most of its set-up (hits are copies: the kernels write what they get)
_MEMO = {name: IdentityMemo() for name in ("configs", "bodies", "rows", "rest")}
_STEP_CHECKED = IdentityMemo(maxsize=256, copy=False)     # arms whose motors passed ``check_step`` at a dt
_KINDS = IdentityMemo(maxsize=256, copy=False)            # a default config per (arms, aero, sensors, gravity)


@lru_cache(maxsize=64)
def _wind_filter(wind, dt: float):
    """``plant.wind.wind_filter``, kept per (frozen) wind and step: a still-air run builds it
    every call otherwise."""
    from ..plant.wind import wind_filter
    return wind_filter(wind, dt)


def _kind_gains(vehicle):
    """``_default_gains`` of the first vehicle seen with ``vehicle``'s arms, aero and sensors (the
    same objects, as ``Vehicle.replace`` of the body keeps them) and gravity: what a default config
    holds besides the PIDs does not depend on the body, and ``_default_configs`` packs every
    vehicle's own PIDs, so a new body skips building a config (half of its set-up)."""
    return _KINDS.get((vehicle.arms, vehicle.aero, vehicle.sensors), (vehicle.gravity,),
                      lambda: _default_gains(vehicle))


@identity_cached(256)
@lru_cache(maxsize=256)
def _default_gains(vehicle):
    """``ControllerConfig.for_vehicle(vehicle, exact allocation)``, kept for repeated runs (a
    ``Vehicle`` is frozen, so equal vehicles share it)."""
    from ..control.config import AllocationConfig, AllocationMethod, ControllerConfig
    return ControllerConfig.for_vehicle(vehicle, allocation=AllocationConfig(method=AllocationMethod.EXACT))


def _n_threads() -> int:
    import numba
    return max(1, int(numba.config.NUMBA_NUM_THREADS))


def _pool(threads: int):
    """A pool of ``threads`` workers kept for later runs (starting threads costs a few ms a run);
    per process, as a forked child has none of its parent's threads."""
    return _pool_of(threads, os.getpid())


@lru_cache(maxsize=4)
def _pool_of(threads: int, pid: int):
    from concurrent.futures import ThreadPoolExecutor
    return ThreadPoolExecutor(threads, thread_name_prefix="tiltcopter")


def _positive(x, name: str, unit: str) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        v = math.nan
    if isinstance(x, bool) or not (math.isfinite(v) and v > 0):
        raise InputError(f"{name} must be a positive finite number in {unit}, got {x!r}")
    return v


def _floats(x, name: str) -> np.ndarray:
    try:
        return np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be an array of numbers, got {type(x).__name__}") from None


def _per_vehicle(x, B: int, width: int, name: str) -> np.ndarray:
    a = _floats(x, name)
    if a.ndim == 1:
        a = np.broadcast_to(a, (B, a.shape[0]))
    if a.shape != (B, width):
        raise InputError(f"{name} must have shape ({width},) or ({B}, {width}), got {np.shape(x)}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name} has non-finite entries; give finite values")
    return np.array(a)


def _full_rows(rows: np.ndarray) -> np.ndarray:
    """(..., 7) pose rows or (..., 19) full rows -> (..., 19)."""
    if rows.shape[-1] == k.NREF:
        return rows
    out = np.zeros(rows.shape[:-1] + (k.NREF,))
    out[..., 0:3], out[..., 9:13] = rows[..., 0:3], rows[..., 3:7]
    return out


def _scenario_rows(r) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(r.t, dtype=float)
    if getattr(r, "domega_B", None) is not None:
        dw = np.asarray(r.domega_B, dtype=float)
    else:
        dw = np.gradient(np.asarray(r.omega_B, dtype=float), t, axis=0) if t.size > 1 else np.zeros((t.size, 3))
    return t, np.concatenate([r.p_W, r.v_W, r.a_W, r.q_WB, r.omega_B, dw], axis=1)


def reference_rows(reference, reference_times, B: int, x0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(times (K,), rows (B, K, 19))`` from any accepted ``reference`` (see ``simulate``)."""
    from ..scenario import Reference as Track

    if reference is None:
        return np.zeros(1), _full_rows(x0[:, None, 0:7])
    if isinstance(reference, Track) or (isinstance(reference, (list, tuple)) and reference
                                        and all(isinstance(r, Track) for r in reference)):
        refs = [reference] * B if isinstance(reference, Track) else list(reference)
        if len(refs) != B:
            raise InputError(f"give one scenario Reference or a list of {B}, got {len(refs)}")
        pairs = [_scenario_rows(r) for r in refs]
        t = pairs[0][0]
        if any(p[0].shape != t.shape or np.any(p[0] != t) for p in pairs):
            raise InputError("the scenario References of a batch must share their time grid; sample them with one dt")
        if reference_times is not None:
            raise InputError("reference_times is taken from the scenario Reference; leave it out")
        return t, np.stack([p[1] for p in pairs])
    ref = _floats(reference, "reference")
    if ref.ndim == 0 or ref.shape[-1] not in (7, k.NREF):
        raise InputError(f"reference rows must have 7 (p, q) or 19 (p, v, a, q, omega, domega) columns, got shape "
                         f"{ref.shape}")
    w = ref.shape[-1]
    if ref.ndim < 3:
        ref = _per_vehicle(ref, B, w, "reference")[:, None, :]
    if ref.ndim != 3 or ref.shape[0] != B or not np.all(np.isfinite(ref)):
        raise InputError(f"reference must be finite with shape ({w},), ({B}, {w}) or ({B}, K, {w}), got "
                         f"{np.shape(reference)}")
    rt = np.zeros(1) if reference_times is None else _floats(reference_times, "reference_times")
    return rt, _full_rows(ref)


def _simulate(vehicles, t_final: float, *, dt: float = 1e-3, x0=None, reference=None, reference_times=None,
             controller: Callable | None = None, control_rate: float | None = None, gains=None,
             sensors: bool | None = None, noise: bool = True, seeds=None, wind=None, log_rate: float = 100.0,
             gyroscopic: bool = True, ground_z: float | str | None = "below_start", bound: float = 100.0,
             max_speed: float = 100.0, max_rate: float = 100.0, parallel: bool | None = None,
             servo_reaction: bool = True, faults=None, moving_mass: bool = False) -> SimulationResult:
    """Fly one vehicle or a heterogeneous batch in closed loop; the whole plant compiled, RK4 at ``dt``.

    The loop is ``tiltcopter.engine.reference``'s (its docstring gives the order of a step):
    servos, DC motors / speed lags, rotor wrench, aerodynamics (each vehicle's ``aero``: linear
    drag, or its table over airspeed and configuration, ``plant.aero``), wind, IMU and pose
    sensors, the controller and the E block.

    Parameters
    ----------
    vehicles : Vehicle or sequence of B Vehicles (same number of arms; each its own parameters).
    t_final : float, s — a whole number of steps ``dt``.
    dt : float, s — plant step (RK4), default 1 ms.
    x0 : (13,) or (B, 13) — initial rigid-body states ``p_W, q_WB, v_B, omega_B``; default at
        rest, level, at the origin.  Servos start at rest and motors at ``sqrt(m g / (N k))``.
    reference : one of
        * rows (7,), (B, 7) or (B, K, 7): ``p_ref_W`` (m), ``q_ref_WB`` — a set-point with zero
          velocity, acceleration and rates;
        * rows (19,), (B, 19) or (B, K, 19): ``p_W (m), v_W (m/s), a_W (m/s^2), q_WB,
          omega_B (rad/s), domega_B (rad/s^2)``;
        * a ``tiltcopter.scenario.Reference`` (e.g. ``PaperManoeuvre(roll).sample(dt)``) or a
          list of B of them on one time grid (angular acceleration its ``domega_B``, else by ``np.gradient``).

        Rows are held (zero-order) from ``reference_times[j]`` (s, (K,), increasing, first 0)
        on.  Default: hold ``x0``'s pose.  The built-in controller applies every feed-forward
        term (``control.controller``): velocity and rate errors in the derivatives,
        ``m a_ref``, ``J domega_ref + omega x J omega``, and as its config says the servo-lag
        lead and the drag at ``v_ref``.
    controller : callable ``(t, y, *, reference, actuators) -> u`` or None.  ``None`` runs the
        built-in controller (six PIDs, exact or paper allocation per ``gains.allocation.method``,
        E block).  A Python controller is called at the control rate with

        * ``t`` (s) and ``y`` (B, 13), what the built-in one sees — with sensors on the
          delay-compensating estimate (``control.estimator``, gains ``EstimatorConfig.tuned()``)
          of ``p_W, q_WB, v_B`` and the gyro, the true state otherwise;
        * if it accepts them by name (or takes ``**kwargs``): ``reference`` (B, 19), the
          reference row in force at ``t`` (``p_W, v_W, a_W, q_WB, omega_B, domega_B``, as
          below), and ``actuators`` (B, 3N), the plant's servo angles alpha, beta (rad) and
          motor speeds omega (rad/s) at ``t``, before the command (``Flight.actuators``);

        and returns either the rotor commands ``u`` (B, 3N) or (3N,) — alpha, beta (rad, N
        each) for the servos, omega (rad/s, N) for the motors through the E block, an array
        or a ``RotorCommands`` — or a ``BodyWrench`` (``F_B`` N, ``M_B`` N m, body axes, (3,)
        or (B, 3) each), which the allocator of ``gains.allocation`` (default exact; the paper
        and constrained ones too, ``control.allocation.make_allocator``) turns into rotor
        commands at the plant's actuator state.  A command is held until the next update (an
        ideal servo or motor is at it from its step on); the plant runs compiled between updates.
        Example::

            def hover(t, y):                       # rotors vertical, speeds for m g
                w = np.sqrt(9.81 * 1.0 / (4 * 8.54858e-06))
                return np.r_[np.full(4, np.pi / 2), np.full(4, np.pi / 2), np.full(4, w)]

            def level(t, y, *, reference):         # a body wrench: thrust m g up, no torque
                return BodyWrench(F_B=quat_to_rot(y[0, 3:7]).T @ [0, 0, 9.81 * 1.0], M_B=np.zeros(3))

            simulate(Vehicle.from_preset("double-tilt"), 1.0, controller=hover, control_rate=250)

    control_rate : Hz — a Python controller's rate (default ``1/dt``); the built-in one runs at
        ``gains.rate``.  ``1 / (rate dt)`` must be a whole number.
    gains : ControllerConfig or list of B — default ``ControllerConfig.for_vehicle(v,
        allocation=AllocationConfig(method="exact"))``; one allocation method per batch.  With
        a Python controller only its ``allocation`` is used (for ``BodyWrench`` commands).
    sensors : feed the controller the IMU and pose sensor (each vehicle's ``sensors``; rates,
        latency and noise as described there) instead of the true state; default: when every
        vehicle has both.  ``noise=False`` keeps rates and latency but no noise or bias.  With
        ``gains.estimator.enabled`` (the default of ``for_vehicle``) the controller sees the
        estimator's output, else the raw held pose samples; the log's ``measurement`` is what
        the controller sees.
    seeds : int or (B,) non-negative ints — each vehicle's random streams
        (``engine.random``); default ``0..B-1``.  Pass them explicitly for results independent
        of a vehicle's position in the batch.
    wind : ``tiltcopter.plant.Wind`` (mean and Dryden turbulence) for every vehicle, or a list of B
        (each vehicle its own; ``None`` in it: still air); default still air.
    log_rate : Hz — samples per second in the result (a whole divisor of ``1/dt``).
    gyroscopic : the spinning rotors' gyroscopic torque, of the body's rotation and of the
        tilting joints' (on by default; off is the paper's analysis, Sec. 2.2).
    servo_reaction : the servos' reaction torque on the body, ``-I theta_ddot`` about each joint
        axis and the rest of the driven parts' momentum rate (``plant.servo.servo_reaction_torque``,
        inertias ``Joint.servo.inertia``; on by default).  Both are on by default because each
        changes the tuned controller's largest attitude error in the paper's manoeuvre by 10-30 %
        (the gyroscopic torque -15 % at 55 deg, nearly all of it the tilt-rate part; the servos'
        reaction +28 % in the sweep's worst case).
    moving_mass : the configuration-dependent mass distribution (``model.mass``): the parts the
        joints turn (``Joint.part``) move the centre of mass and the inertia with the angles, with
        the full coupled equations of the body and its driven parts; their inertial terms replace
        the servos' reaction (``servo_reaction`` is then unused); the built-in controller feeds the
        moving parts forward (``ControllerConfig.parts_feedforward``).  Off by default: a flight
        costs 1.6-2 times as much with it (``benchmarks/moving_mass_speed.py``), and the tuned 55 deg
        manoeuvre's largest position error is 1.99 mm on the rigid plant against 1.92 mm with the
        moving parts fed forward (12 mm with them not fed forward: a controller that ignores them
        is judged too kindly on the rigid plant).
    ground_z, bound, max_speed, max_rate : the envelope (m, m, m/s, rad/s), finite.  ``ground_z`` is the
        height of a ground plane: a vehicle whose ``p_W z`` falls below it stops as HIT_GROUND.  The
        default ``"below_start"`` puts it ``GROUND_BELOW_START`` (1 m) below the lowest start
        (``x0``), the floor sweeps and runs fly over, so a fall is never reported as FINISHED;
        ``None`` removes it (a vehicle still falling inside ``bound`` at ``t_final`` is then
        FINISHED).  A flight that stays above the ground is bit-identical with or without it.
    parallel : run chunks of vehicles on all threads; default for batches of 128 or more.
    faults : ``tiltcopter.plant.faults.Fault`` (a motor coasting or braking, a servo stuck, from a
        time on; told to the allocator after a delay or never), a list of them for every vehicle,
        or a list of B lists (each vehicle its own); default none.  Applied in the compiled loop
        at their steps, as the reference loop does.
    """
    from ..control.config import AllocationMethod
    from ..plant.wind import Wind, wind_initial_state, wind_velocity_W
    from ..vehicle import Vehicle

    vs = [vehicles] if isinstance(vehicles, Vehicle) else list(vehicles)
    if not vs or not all(issubclass(t, Vehicle) for t in set(map(type, vs))):
        raise InputError("vehicles must be a Vehicle or a non-empty sequence of Vehicles")
    # vehicles of a group share arms and sensors: the checks on those run over the groups
    groups = group_vehicles(vs)
    reps = groups[0]
    N = vs[0].n_arms
    if any(v.n_arms != N for v in reps):
        raise InputError("every vehicle of a batch needs the same number of arms; split the batch by n_arms")
    if moving_mass:
        from ..model.mass import check_parts

        for v in {id(v): v for v in vs}.values():
            check_parts(v)
    B = len(vs)
    dt = _positive(dt, "dt", "s")
    from ..plant.motor import check_step, motor_params

    for r in reps:      # a dynamic motor current RK4 cannot integrate at dt would blow up, not fly
        try:
            _STEP_CHECKED.get((r.arms,), (dt,), lambda: check_step(motor_params(r), dt))
        except InputError as e:
            raise InputError(f"vehicle {r.name!r}: {e}") from None
    bound, max_speed, max_rate = (_positive(x, n, u) for x, n, u in ((bound, "bound", "m"),
                                                                      (max_speed, "max_speed", "m/s"),
                                                                      (max_rate, "max_rate", "rad/s")))
    if ground_z is not None and not (isinstance(ground_z, str) and ground_z == "below_start") and not (
            isinstance(ground_z, (int, float, np.floating)) and not isinstance(ground_z, bool) and math.isfinite(ground_z)):
        raise InputError(f"ground_z must be a finite height in m, 'below_start' (the default: {GROUND_BELOW_START:g} m "
                         f"below the lowest start) or None (no ground), got {ground_z!r}")
    try:
        t_final = float(t_final)
    except (TypeError, ValueError):
        raise InputError(f"t_final must be a time in s, got {t_final!r}") from None
    n_steps = int(round(t_final / dt)) if math.isfinite(t_final / dt) else -1
    if not (t_final >= 0 and np.isfinite(t_final)) or abs(n_steps * dt - t_final) > 1e-9 * max(1.0, t_final):
        raise InputError(f"t_final={t_final!r} s must be a non-negative whole number of steps dt={dt} s")

    def every(rate, name):
        try:
            rate = float(rate)
        except (TypeError, ValueError):
            raise InputError(f"{name} must be a rate in Hz, got {rate!r}") from None
        n = int(round(1.0 / (rate * dt))) if rate > 0 and math.isfinite(1.0 / (rate * dt)) else 0
        if not (rate > 0) or n < 1 or abs(n * rate * dt - 1.0) > 1e-9:
            raise InputError(f"{name}={rate!r} Hz must divide the plant rate {1 / dt:g} Hz a whole number of times")
        return n

    builtin = controller is None
    pids = None
    if builtin:
        if gains is None:
            cfgs, pids = _MEMO["configs"].get(vs, (), lambda: _default_configs(vs, groups))
        else:
            cfgs = list(gains) if isinstance(gains, (list, tuple)) else [gains] * B
        if len(cfgs) != B:
            raise InputError(f"gains must be one ControllerConfig or a list of {B}, got {len(cfgs)}")
        distinct = cfgs[:1] if one_object(cfgs) else {id(c): c for c in cfgs}.values()
        if len({c.rate for c in distinct}) != 1 or len({c.allocation.method for c in distinct}) != 1:
            raise InputError("every ControllerConfig of a batch needs the same rate and allocation method; split the batch")
        rate = cfgs[0].rate
        method = k.PAPER if cfgs[0].allocation.method == AllocationMethod.PAPER else k.EXACT
    else:
        if not callable(controller) and controller is not _STEPPED:
            raise InputError("controller must be a callable (t, y) -> u, or None for the built-in one")
        cfgs = [None] * B
        if gains is not None:
            alloc_cfgs = [getattr(g, "allocation", None) for g in (gains if isinstance(gains, (list, tuple))
                                                                      else [gains] * B)]
            if len(alloc_cfgs) != B or any(a is None for a in alloc_cfgs):
                raise InputError(f"gains must be one ControllerConfig or a list of {B} (a Python controller uses "
                                 "their allocation)")
        else:
            alloc_cfgs = [None] * B
        rate = control_rate if control_rate is not None else 1.0 / dt
        method = k.EXACT
    ctl_every = every(rate, "control_rate")
    log_every = every(log_rate, "log_rate")

    for name, flag in (("sensors", sensors), ("noise", noise), ("gyroscopic", gyroscopic),
                       ("servo_reaction", servo_reaction)):
        if not (flag is None and name == "sensors") and not isinstance(flag, (bool, np.bool_)):
            raise InputError(f"{name} must be True or False, got {flag!r}")
    have = [v.sensors is not None and v.sensors.imu is not None and v.sensors.pose is not None for v in reps]
    use_sensors = all(have) if sensors is None else bool(sensors)
    imu_every = pose_every = 1
    D = 0
    pose_dt = dt
    if use_sensors:
        if not all(have):
            raise InputError(f"sensors=True needs an IMU and a pose sensor on every vehicle ({reps[have.index(False)].name!r} "
                             "lacks one); add [sensors.imu] and [sensors.pose] or pass sensors=False")
        s0 = vs[0].sensors
        if any((v.sensors.imu.rate_hz, v.sensors.pose.rate_hz, v.sensors.pose.latency)
               != (s0.imu.rate_hz, s0.pose.rate_hz, s0.pose.latency) for v in reps):
            raise InputError("every vehicle of a batch needs the same IMU rate, pose rate and latency; split the batch")
        imu_every = every(s0.imu.rate_hz, "sensors.imu.rate_hz")
        pose_every = every(s0.pose.rate_hz, "sensors.pose.rate_hz")
        pose_dt = 1.0 / s0.pose.rate_hz
        D = int(math.ceil(s0.pose.latency / dt - 1e-9))
    winds = [Wind() if w is None else w for w in (wind if isinstance(wind, (list, tuple)) else [wind])]
    if len(winds) not in (1, B) or not all(isinstance(w, Wind) for w in winds):
        raise InputError(f"wind must be a tiltcopter.plant.Wind, None for still air, or a list of {B} of them "
                         f"(one per vehicle)")
    # one filter per distinct wind; vehicles beyond the first filter's get their own fields in P
    made = {}
    filts = [made[w] if w in made else made.setdefault(w, _wind_filter(w, dt)) for w in winds]
    filts = filts * B if len(filts) == 1 else filts
    filt = filts[0]
    wind_on = any(w.turbulence != "none" or w.ramp_time > 0 for w in winds)

    if x0 is None:
        x0 = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    X0 = _per_vehicle(x0, B, k.NX, "x0")
    if np.any(np.abs(np.linalg.norm(X0[:, 3:7], axis=1) - 1) > 1e-6):
        raise InputError("x0's quaternion q_WB (entries 3-6) must have unit norm")
    # the logs (every field of every vehicle at every sample) and the references dominate memory
    n_log_est = n_steps // log_every + 1
    C_est = chunk_width(B)
    log_fields = 13 + 6 * N + 4 * N + k.NMEAS + k.NREF + k.NWR
    check_memory(8.0 * (-(-B // C_est) * C_est * n_log_est * log_fields * 2 + 3 * (n_steps + 1)),
                 f"simulating {B} vehicle(s) for {n_steps} steps with {n_log_est} logged samples",
                 "fly fewer vehicles at once, a shorter t_final or a lower log_rate")
    rt, ref = reference_rows(reference, reference_times, B, X0)
    if not np.all(np.isfinite(ref)):
        raise InputError("the reference holds NaN or infinite values; give finite rows")
    qn = np.linalg.norm(ref[..., 9:13], axis=-1)
    if np.any(np.abs(qn - 1) > 1e-6):
        raise InputError(f"the reference quaternions q_WB must have unit norm; one has norm {qn.flat[np.argmax(np.abs(qn - 1))]:.6g}")
    check_memory(8.0 * ref.size * 3, f"a reference of {ref.shape[1]} rows for {B} vehicle(s)",
                 "give fewer reference rows")
    Kr = ref.shape[1]
    if rt.shape != (Kr,) or not np.all(np.isfinite(rt)) or rt[0] != 0 or np.any(np.diff(rt) <= 0):
        raise InputError(f"reference_times must be ({Kr},) finite, increasing seconds starting at 0, got shape {rt.shape}")
    ref_idx = np.searchsorted(rt, np.arange(n_steps + 1) * dt + 1e-9 * dt, side="right") - 1
    if seeds is None:
        seed_list = list(range(B))
    else:
        seed_list = [seeds] * B if np.ndim(seeds) == 0 else list(seeds)
        if len(seed_list) != B:
            raise InputError(f"seeds must be one int or {B} ints, got {len(seed_list)}")

    from ..plant.faults import TOLD, fault_events, fault_lists

    # one array per distinct list (every vehicle's list is one object), none for the empty ones
    none, made_ev = np.zeros((0, 3)), {}
    events = [none if not f else made_ev[id(f)] if id(f) in made_ev else made_ev.setdefault(id(f), fault_events(f, N, dt))
              for f in fault_lists(faults, B)]
    n_ev = max(len(e) for e in events)
    C = chunk_width(B)
    tag = tag_of(C, N)
    tables = TablePack()
    bodies = _MEMO["bodies"].get(vs, (), lambda: body_arrays(vs))

    def pack():
        return pack_parameters(vs, cfgs, groups, chunk=C, bodies=bodies, pids=None if pids is None else pids(bodies),
                               gyroscopic=gyroscopic, sensors=use_sensors, noise=noise, wind_filter=filt, tables=tables)
    if any(r.aero is not None and r.aero.model == "table" for r in reps):
        P = pack()      # its rows hold where this run's TablePack put the tables
    else:
        P = _MEMO["rows"].get(vs + cfgs + [filt], (C, bool(gyroscopic), use_sensors, bool(noise)), pack)
    TAB = tables.array()
    if TAB.size > k.TAB_PLUGS:
        TAB[0] = float(plugins.address("tables", C, rotor_slots(N)))
    if moving_mass:
        TAB[1] = float(plugins.address("mass", C, rotor_slots(N)))
    if np.any(P[:, k.V_RDRAG * C:(k.V_CP + 3) * C] != 0.0):     # chunk_mode's MODE_AERO
        TAB[2] = float(plugins.address("aero", C, rotor_slots(N)))
    dob = P[:, k.V_DOB * C:(k.V_DOB + 1) * C] > 0.5
    if np.any(dob & ((P[:, k.V_DOBM * C:(k.V_DOBM + 1) * C] < 1.0) | (P[:, k.V_DOBA * C:(k.V_DOBA + 1) * C] < 1.0))):
        TAB[3] = float(plugins.address("torque", C, rotor_slots(N)))    # the torque estimate's rotors' torques
    if any(f is not filt for f in filts):
        _wind_rows(P, C, filts)
    z0, held = _MEMO["rest"].get(vs, (), lambda: initial_states(vs, X0, groups, bodies[0]))
    z0[:, :13] = X0
    Z = to_chunks(widen(z0, 13, N), C, align=True)
    NZ = 13 + 6 * N
    NU = 4 * rotor_slots(N)
    U0 = np.concatenate([widen(held, 0, N), np.array([f.mean_W for f in filts])], axis=1)
    U = to_chunks(U0, C, align=True)
    nc = Z.shape[0]
    S = aligned_zeros((nc, k.NPID * C))
    Y = aligned_zeros((nc, k.y_fields(D) * C))
    keys = stream_key_rows(seed_list)
    KEY = to_chunks(keys, C, dtype=np.uint64, align=True)
    bias0 = np.zeros((B, k.bias_fields(C)))    # biases, the IMU sample's normals, scratch (kernels)
    if C == 1:
        bias0[:, [k.BIAS_IMU_AT, k.BIAS_POSE_AT]] = -1.0     # no blocks of draws yet
    XW0 = np.zeros((B, 5))
    if use_sensors and noise:
        n6 = np.empty((B, 6))
        normals_of_nb(keys[:, 0], 0, n6)
        on = np.array([(r.sensors.imu.gyro_turn_on_bias, r.sensors.imu.accel_turn_on_bias) for r in groups[0]])[groups[1]]
        bias0[:, :3], bias0[:, 3:6] = on[:, 0:1] * n6[:, :3], on[:, 1:2] * n6[:, 3:]
    if wind_on:
        n5 = np.empty((B, 5))
        normals_of_nb(keys[:, 2], 0, n5)
        for b, f in enumerate(filts):
            XW0[b] = wind_initial_state(f, n5[b])
            U0[b, NU:] = wind_velocity_W(XW0[b], f, 0.0)
        U = to_chunks(U0, C, align=True)
    BIAS, XW = to_chunks(bias0, C, align=True), to_chunks(XW0, C, align=True)
    RING = to_chunks(np.tile(X0[:, 0:7], (1, D + 1)), C, align=True)
    REFT = aligned(np.stack([to_chunks(ref[:, j, :], C) for j in range(Kr)], axis=1))
    n_log = n_steps // log_every + 1
    LZ, LU, LY, LR, LW = (np.full((nc, C, n_log, F), np.nan) for F in (NZ, 4 * N, k.NMEAS, k.NREF, k.NWR))
    status = np.zeros((nc, C), dtype=np.int64)
    t_exit = np.full((nc, C), np.nan)
    Xinit = to_chunks(X0, C)
    if isinstance(ground_z, str):
        ground_z = float(X0[:, 2].min()) - GROUND_BELOW_START
    limits = np.array([-np.inf if ground_z is None else float(ground_z), bound, max_speed, max_rate])
    opt = np.array([ctl_every, imu_every, pose_every, D, log_every, int(use_sensors), int(wind_on), int(gyroscopic),
                    method, int(servo_reaction), int(moving_mass), 0, 0], dtype=np.int64)
    opt = np.concatenate([opt, leaf_addresses(C, N)])
    if method == k.PAPER:
        opt[k.PLUG_PAPER] = plugins.address("paper", C, rotor_slots(N))
    # a rotor can be out (told, or a detector on) in a vehicle that allocates from the present state then
    told = any(np.any(e[:, 2] == TOLD) for e in made_ev.values())
    can_out = told or np.any(P[:, k.V_FDET * C:(k.V_FDET + 1) * C] > 0.0)
    if method == k.EXACT and np.any(P[:, k.V_FPRES * C:(k.V_FPRES + 1) * C] > 0.5) and can_out:
        opt[k.PLUG_FAULTS] = plugins.address("faults", C, rotor_slots(N))
    if can_out and TAB[3] == 0.0 and np.any(dob & (P[:, k.V_FDOBA * C:(k.V_FDOBA + 1) * C] < 1.0)):
        TAB[3] = float(plugins.address("torque", C, rotor_slots(N)))    # the shortfall once out needs them
    par = (B >= 128) if parallel is None else bool(parallel)
    threads = min(nc, _n_threads()) if par else 1
    # each chunk's fields from a cache line's start (a memo's copy of P is not: the copy aligns it)
    arrays = [aligned(a) for a in (Z, P, U, S, Y, BIAS, XW, RING, KEY, REFT)]
    Z, P, U, S, Y, BIAS, XW, RING, KEY, REFT = arrays
    # the faults (the kernels change P and Z at their steps); rows of step -1 pad the shorter lists
    ev = np.full((B, n_ev, 3), -1.0)
    for b, e in enumerate(events if n_ev else ()):
        ev[b, :len(e)] = e
    EV = np.ascontiguousarray(np.stack([to_chunks(ev[:, j, :], C) for j in range(n_ev)], axis=1)) if n_ev else \
        np.zeros((nc, 0, 3 * C))
    logs = [LZ, LU, LY, LR, LW, Xinit, status, t_exit]

    def run(k0, k1, presensed, ctl_on):
        if threads == 1:
            return k.run_serial(tag, *arrays, ref_idx, k0, k1, n_steps, presensed, ctl_on, opt, dt, pose_dt, *logs[:5],
                                *logs[5:], limits, TAB, EV)
        edges = np.linspace(0, nc, threads + 1).astype(int)

        def part(j):
            sl = slice(edges[j], edges[j + 1])
            return k.run_serial(tag, *(a[sl] for a in arrays), ref_idx, k0, k1, n_steps, presensed, ctl_on, opt, dt,
                                pose_dt, *(a[sl] for a in logs), limits, TAB, EV[sl])
        return sum(_pool(threads).map(part, range(threads)))

    def finish() -> SimulationResult:
        t_exit[status == k.RUNNING] = n_steps * dt
        status[status == k.RUNNING] = k.FINISHED
        t = np.arange(n_log) * log_every * dt
        exits, stat = t_exit.reshape(-1)[:B].copy(), status.reshape(-1)[:B].copy()    # vehicle c C + b
        # the logs are vehicle-major: per vehicle, a reshape; samples after a vehicle's exit go NaN in place
        z, u, y, r, w = (a.reshape((nc * C,) + a.shape[2:])[:B] for a in (LZ, LU, LY, LR, LW))
        late = t[None, :] > exits[:, None] + 1e-12
        if late.any():
            for a in (z, u, y, r, w):
                a[late] = np.nan
        wl = _wind_log(filts, keys[:, 2], XW0, n_steps, log_every, dt, wind_on)
        wl[late] = np.nan
        return SimulationResult(t=t, status=stat, exit_time=exits, state=z[..., :13], servo=z[..., 13:13 + 4 * N],
                                motor=z[..., 13 + 4 * N:], commands=u, measurement=y, reference=r, wrench=w, wind=wl)

    if builtin:
        run(0, n_steps, False, True)
        return finish()
    # in place: y and U are read and written by compiled code, one call per update on one thread
    y = np.empty((B, k.NX))
    k.py_sense(tag, 0, Z, P, Y, BIAS, RING, KEY, opt, pose_dt, y)

    def advance(k0: int, u: np.ndarray) -> int:
        """The commands ``u`` (B, 3N) held from step ``k0`` for one control period; the vehicles still running."""
        k1 = min(k0 + ctl_every, n_steps)
        if threads == 1:
            return k.py_cycle(tag, u, *arrays, ref_idx, k0, k1, n_steps, opt, dt, pose_dt, *logs, limits, TAB, EV, y)
        k.py_command(tag, u, Z, P, U)
        alive = run(k0, k1, True, False)
        if alive > 0 and k0 + ctl_every <= n_steps:
            k.py_sense(tag, k0 + ctl_every, Z, P, Y, BIAS, RING, KEY, opt, pose_dt, y)
        return alive

    NS = rotor_slots(N)

    def plant() -> np.ndarray:
        """(B, 13 + 6 NS): every vehicle's plant state now (``Z`` is ``(chunk, field, lane)`` in memory)."""
        return Z.reshape(nc, 13 + 6 * NS, C).transpose(0, 2, 1).reshape(nc * C, 13 + 6 * NS)[:B]

    def actuators() -> np.ndarray:
        """(B, 3N): the plant's alpha, beta, omega now."""
        z = plant()
        return np.concatenate([z[:, 13:13 + N], z[:, 13 + 2 * NS:13 + 2 * NS + N], z[:, 13 + 4 * NS:13 + 4 * NS + N]],
                              axis=1)

    allocate = _allocating(vs, groups, alloc_cfgs, ctl_every * dt, N)
    flight = Flight(B, N, dt, ctl_every, n_steps, y, status, advance, finish, ref, ref_idx, actuators, allocate,
                    lambda: plant()[:, :13])
    if controller is _STEPPED:
        return flight
    extra = _controller_inputs(controller)
    while not flight.done:
        kw = {name: getattr(flight, name) for name in extra}
        flight.command(controller(flight.t, flight.measurement, **kw))
    return flight.result()


def _controller_inputs(controller) -> tuple[str, ...]:
    """The optional inputs (``reference``, ``actuators``) that ``controller`` takes by name."""
    import inspect
    try:
        params = inspect.signature(controller).parameters.values()
    except (TypeError, ValueError):
        return ()
    if any(p.kind == p.VAR_KEYWORD for p in params):
        return "reference", "actuators"
    names = {p.name for p in params if p.kind in (p.KEYWORD_ONLY, p.POSITIONAL_OR_KEYWORD)}
    return tuple(n for n in ("reference", "actuators") if n in names)


def _allocating(vs, groups, configs, period: float, N: int):
    """``allocate(wrench (B, 6), actuators (B, 3N), running (B,)) -> (B, 3N)`` rotor commands by
    each vehicle's allocator (one built per distinct vehicle and configuration, on first use)."""
    made: dict = {}

    def allocate(w: np.ndarray, act: np.ndarray, running: np.ndarray) -> np.ndarray:
        from ..control.allocation import make_allocator
        from ..control.config import AllocationConfig, AllocationMethod
        out = np.nan_to_num(act, nan=0.0, posinf=0.0, neginf=0.0)
        keys: dict = {}
        for b in np.flatnonzero(running):
            keys.setdefault((int(groups[1][b]), id(configs[b])), []).append(b)
        for (g, _), idx in keys.items():
            key = (g, id(configs[idx[0]]))
            if key not in made:
                cfg = configs[idx[0]] or AllocationConfig(method=AllocationMethod.EXACT)
                made[key] = (make_allocator(groups[0][g], cfg, period=period), configs[idx[0]])
            a = made[key][0].allocate(w[idx, :3], w[idx, 3:], act[idx, :N], act[idx, N:2 * N], act[idx, 2 * N:])
            out[idx] = np.concatenate([a.alpha, a.beta, a.omega], axis=-1).reshape(len(idx), 3 * N)
        return out
    return allocate


@dataclass(frozen=True)
class BodyWrench:
    """A Python controller's (or ``Flight.command``'s) demand of a body force and torque, which
    the flight's allocator (``gains.allocation``) turns into rotor commands."""

    F_B: np.ndarray
    """N, body axes, (3,) for every vehicle or (B, 3)."""
    M_B: np.ndarray
    """N m, body axes, about the centre of mass, (3,) or (B, 3)."""


@dataclass(frozen=True)
class RotorCommands:
    """Rotor commands by name, the same as the array ``(alpha, beta, omega)`` (``Flight.command``)."""

    alpha: np.ndarray
    """rad, (N,) or (B, N): the alpha servos' commands."""
    beta: np.ndarray
    """rad, (N,) or (B, N): the beta servos' commands."""
    omega: np.ndarray
    """rad/s, (N,) or (B, N): the motors' speed commands (through the E block)."""


_STEPPED = object()      # ``controller`` of a flight the caller steps (``start_flight``)


class Flight:
    """A flight advanced one control period at a time by its caller, who gives each command:
    the Python-controller path of ``simulate`` turned inside out (``start_flight``), for
    reinforcement-learning environments and other loops that own the control step.

    ``t`` (s), ``measurement`` (B, 13), ``reference`` (B, 19) and ``actuators`` (B, 3N) are
    what a Python controller receives for the next command (``simulate``'s ``controller``; a
    stopped vehicle's measurement is its last before it stopped, its ``actuators`` and ``state``
    are not defined);
    ``command(u)`` holds ``u`` over one control period: rotor commands ((3N,) or (B, 3N)
    array of alpha, beta, omega per rotor, or ``RotorCommands``) or a ``BodyWrench``, allocated
    at ``actuators`` by the flight's allocator; ``status`` (B,) is each vehicle's
    ``ExitStatus`` so far; ``done`` once every vehicle stopped or the flight reached
    ``t_final``; ``result()`` the ``SimulationResult`` of what was flown (the same as
    ``simulate`` with a controller that gave the same commands)."""

    def __init__(self, B, N, dt, ctl_every, n_steps, y, status, advance, finish, ref=None, ref_idx=None,
                 actuators=None, allocate=None, state=None):
        self.n_vehicles, self.n_arms, self.dt, self.period = B, N, dt, ctl_every * dt
        self._every, self._n, self._y, self._status = ctl_every, n_steps, y, status
        self._advance, self._finish, self._k, self._alive, self._result = advance, finish, 0, B, None
        self._ref, self._ref_idx, self._actuators, self._allocate, self._state = ref, ref_idx, actuators, allocate, state

    @property
    def state(self) -> np.ndarray:
        """(B, 13): the true rigid-body state at ``t`` (``p_W, q_WB, v_B, omega_B``), for rewards and
        checks a controller must not see (it gets ``measurement``)."""
        return self._state().copy()

    @property
    def reference(self) -> np.ndarray:
        """(B, 19): the reference row in force at ``t`` (``p_W, v_W, a_W, q_WB, omega_B, domega_B``)."""
        return self._ref[:, self._ref_idx[min(self._k, self._n)], :].copy()

    @property
    def actuators(self) -> np.ndarray:
        """(B, 3N): the plant's servo angles alpha, beta (rad) and motor speeds omega (rad/s) at ``t``."""
        return self._actuators()

    @property
    def t(self) -> float:
        return self._k * self.dt

    @property
    def measurement(self) -> np.ndarray:
        return self._y.copy()

    @property
    def status(self) -> np.ndarray:
        return self._status.reshape(-1)[:self.n_vehicles].copy()

    @property
    def done(self) -> bool:
        return self._alive == 0 or self._k > self._n

    def command(self, u) -> None:
        if self.done:
            raise InputError(f"the flight is over at t = {self.t:g} s; start another")
        B, N = self.n_vehicles, self.n_arms
        if isinstance(u, BodyWrench):
            w = np.concatenate([np.broadcast_to(_wrench_part(u.F_B, B, "F_B"), (B, 3)),
                                np.broadcast_to(_wrench_part(u.M_B, B, "M_B"), (B, 3))], axis=1)
            running = self._status.reshape(-1)[:B] == k.RUNNING
            u = self._allocate(w, self._actuators(), running)
        elif isinstance(u, RotorCommands):
            parts = [_floats(x, f"RotorCommands.{n}") for n, x in (("alpha", u.alpha), ("beta", u.beta),
                                                                    ("omega", u.omega))]
            if any(p.shape not in ((N,), (B, N)) for p in parts):
                raise InputError(f"RotorCommands' alpha, beta and omega must each be ({N},) or ({B}, {N}), got "
                                 f"shapes {[p.shape for p in parts]}")
            u = np.concatenate([np.broadcast_to(p, (B, N)) for p in parts], axis=1)
        u = _floats(u, "the controller's commands")
        if u.shape not in ((3 * N,), (B, 3 * N)):
            raise InputError(f"the controller must return ({3 * N},) or ({B}, {3 * N}) commands "
                             f"(alpha, beta, omega per rotor), a RotorCommands or a BodyWrench, got shape {u.shape}")
        before = self._y.copy()
        self._alive = self._advance(self._k, np.ascontiguousarray(u.reshape(-1, 3 * N)))
        self._k += self._every
        # a stopped vehicle keeps its last measurement (alone its flight senses no more; in a
        # batch its lane is sensed on), so that a vehicle's measurements do not depend on its batch
        stopped = self.status != k.RUNNING
        self._y[stopped] = before[stopped]

    def result(self) -> SimulationResult:
        if self._result is None:
            self._result = self._finish()
        return self._result


def _wrench_part(x, B: int, name: str) -> np.ndarray:
    a = _floats(x, f"BodyWrench.{name}")
    if a.shape not in ((3,), (B, 3)) or not np.all(np.isfinite(a)):
        raise InputError(f"BodyWrench.{name} must be finite with shape (3,) or ({B}, 3), got shape {a.shape}")
    return a


_FLOWN: set = set()      # (chunk width, rotor slots, built-in controller) flown in this process


def _wind_log(filts, keys, XW0, n_steps: int, log_every: int, dt: float, wind_on: bool) -> np.ndarray:
    """The wind of every logged step (B, T, 3), m/s: the kernels' turbulence recursion replayed
    from the same draws (``wind_advance``: normals ``5 (k + 1) ..`` of each vehicle's wind stream)."""
    B, T = len(filts), n_steps // log_every + 1
    out = np.empty((B, T, 3))
    if not wind_on:
        out[:] = np.array([f.mean_W for f in filts])[:, None, :]
        return out
    Phi, Gam = np.array([f.Phi for f in filts]), np.array([f.Gamma for f in filts])
    RC = np.array([f.R_WA @ f.C for f in filts])
    mean = np.array([f.mean_W for f in filts])
    ramp = np.array([f.ramp_time for f in filts])
    x, n5 = XW0.copy(), np.empty((B, 5))
    for kk in range(0, n_steps + 1):
        if kk % log_every == 0:
            r = np.where(ramp > 0, np.minimum(kk * dt / np.where(ramp > 0, ramp, 1.0), 1.0), 1.0)
            out[:, kk // log_every] = r[:, None] * mean + np.einsum("bij,bj->bi", RC, x)
        if kk == n_steps:
            break
        normals_of_nb(keys, 5 * (kk + 1), n5)
        x = np.einsum("bij,bj->bi", Phi, x) + np.einsum("bij,bj->bi", Gam, n5)
    return out


def _wind_rows(P: np.ndarray, C: int, filts) -> None:
    """Each vehicle's own wind filter into its chunk of ``P`` (``batch._wind_fields``'s fields)."""
    from .batch import _wind_fields
    row = np.zeros(k.NV)
    for b, f in enumerate(filts):
        _wind_fields(row, f)
        c, j = divmod(b, C)
        for lo, n in ((k.V_WMEAN, 3), (k.V_PHI, 25), (k.V_GAM, 25), (k.V_RC, 15), (k.V_WRAMP, 1)):
            P[c, lo * C + j:(lo + n) * C + j:C] = row[lo:lo + n]


@wraps(_simulate)
def simulate(vehicles, t_final, *args, **kwargs) -> SimulationResult:
    from ..vehicle import Vehicle
    from .compiling import compile_notice, mark_ready, start_helper

    vs = [vehicles] if isinstance(vehicles, Vehicle) else vehicles
    try:
        key = (chunk_width(len(vs)), rotor_slots(vs[0].n_arms), kwargs.get("controller") is None)
    except (TypeError, IndexError, AttributeError):
        key = None
    if key is None or key in _FLOWN:
        return _simulate(vehicles, t_final, *args, **kwargs)
    start_helper(key[0], vs[0].n_arms)
    with compile_notice():
        out = _simulate(vehicles, t_final, *args, **kwargs)
    _FLOWN.add(key)
    mark_ready(key[0], key[1])
    return out


simulate.__name__ = simulate.__qualname__ = "simulate"


def start_flight(vehicles, t_final, **kwargs) -> Flight:
    """A ``Flight`` its caller advances one control period at a time: ``simulate``'s arguments
    (``control_rate`` the rate of the commands) without ``controller``, which the caller is.

    >>> f = start_flight(Vehicle.from_preset("double-tilt"), 1.0, control_rate=250.0)  # doctest: +SKIP
    >>> while not f.done:                                                             # doctest: +SKIP
    ...     f.command(my_policy(f.t, f.measurement))
    >>> f.result().state                                                              # doctest: +SKIP
    """
    if "controller" in kwargs:
        raise InputError("start_flight takes no controller: its caller gives each command (Flight.command)")
    return simulate(vehicles, t_final, controller=_STEPPED, **kwargs)
