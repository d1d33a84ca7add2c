"""The NumPy reference closed loop: plant (``tiltcopter.plant``), sensors and the reference
``Controller``, one vehicle, stepped exactly as the engine steps it.  It defines the loop;
the compiled engine is its twin and is tested against it step by step.

Plant state ``z`` (13 + 6N): the rigid body ``x`` (13), then per rotor ``alpha``, ``alpha_dot``,
``beta``, ``beta_dot`` (servos, rad and rad/s), ``omega`` (rad/s) and ``current`` (A).  Inputs
held over a plant step: servo commands ``alpha_cmd``, ``beta_cmd`` (rad), the speed reference
``omega_ref`` (rad/s, for speed-lag and ideal motors), the voltage (V, DC motors, from the E
block ``plant.esc.speed_to_voltage`` at the control rate) and the wind ``v_wind_W`` (m/s).

``dz/dt``: servos ``plant.servo.servo_derivative``; motors ``speed_derivative`` (quasi-static
current), ``motor_derivative`` (dynamic) or ``speed_lag_derivative``; the wrench
``model.kinematics.rotor_wrench`` at the servo angles and motor speeds with
``omega_dot = domega/dt`` (the spinning part's inertia reaction) and, with ``gyroscopic``, the
body rate and the joints' rates ``dalpha/dt``, ``dbeta/dt`` of the stage, plus ``plant.aero.aero_wrench`` of the
airspeed and body rate (a table with configuration axes at ``plant.aero.aero_configuration`` of the stage's
servo angles) and, with rotor drag, ``plant.aero.rotor_drag_wrench`` at the stage's angles and speeds; with ``servo_reaction``, plus the servos' reaction torque
``plant.servo.servo_reaction_torque`` of the joint accelerations ``servo_acceleration`` (at the
stage's angles, rates and held commands), the stage's joint rates and body rate; the rigid body ``model.rigid_body.state_derivative``, or
with ``moving_mass`` the body with its moving parts ``model.mass.moving_state_derivative`` at the
stage's joint angles, rates and accelerations (no servo reaction added: the parts' terms are it).
After each RK4 step: quaternion normalised, ``servo_project``,
``motor_project``.

Step ``k`` (``t = k dt``), in order (the wind ``v_wind_W`` of the turbulence state,
``plant.wind``, is set first; normals ``5(k+1)..`` of the wind stream step it after the plant):

1. pose sensor, when ``k % pose_every == 0`` (sample ``j``): measures the state of step
   ``max(k - D, 0)``, ``D = ceil(latency / dt)``, with normals ``6j..6j+5`` of the pose stream
   (``plant.sensors.pose_measure``); the velocity estimate is the difference of the last two
   pose samples over the pose period (0 at the first);
2. IMU, when ``k % imu_every == 0`` (sample ``j``): ``plant.sensors.imu_measure`` of the body
   rate and the specific force (``specific_force`` of the plant derivative, at the inputs held
   after step 3: the sample is first used at step ``k + 1``) with normals ``6 + 12j ..`` of the
   IMU stream, biases from normals ``0..5`` at the start;
2b. estimator, with sensors and ``config.estimator.enabled``: ``control.estimator.DelayEstimator``
   with the gyro of step 2, the accelerometer sample before step 2's and the pose of step 1
   when one was taken; its ``(p, q, v_W)`` replace ``(p_meas, q_meas, v_hat_W)`` below;
3. controller, when ``k % ctl_every == 0``: ``Controller.step`` on the measurement
   ``y = (p_meas, q_meas, R(q_meas)^T v_hat_W, gyro)`` (the true state with sensors off), the
   reference of step ``k``, the plant's servo angles and motor speeds and, for the disturbance
   observer, the accelerometer sample before step 2's less the estimator's bias estimate (the
   true specific force of step ``k - 1`` with sensors off), and with ``moving_mass`` the joints'
   rate states for the moving parts' feed-forward; ``omega_ref`` through
   the E block gives the voltage; at ``k = 0`` the PIDs start from ``initial_state(e(y_0))``;
   ideal joints and motors take the new commands at once (``servo_project``, ``motor_project``
   of the ideal parts: a command holds from its own step on, the limit of a fast servo, not one
   step ``dt`` later), and the step's accelerometer sample (step 2) sees them;
4. log (``k % log_every == 0``), RK4 step, projection, envelope check.

Before step 1, the faults of step ``k`` (``plant.faults``, rows of ``fault_events``): a motor
coasting (``enabled=False`` in ``plant.motor`` and the E block), braking (0 V), a servo stuck
(its travel and rate limit 0 from its angle then), the allocator told (``Controller.active``).

Random draws come from ``engine.random`` (counter-based, seeded per vehicle).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..control.controller import Controller, Reference
from ..control.estimator import DelayEstimator
from ..model.kinematics import rotor_wrench_unchecked as rotor_wrench
from ..model.mass import check_parts, moving_state_derivative
from ..model.rigid_body import state_derivative
from ..model.rotations import quat_to_rot
from ..plant.aero import (CONFIG_AXES, TABLE, aero_configuration, aero_params, aero_wrench, airspeed_B,
                          rotor_drag_wrench)
from ..plant.esc import speed_to_voltage
from ..plant.motor import (DC, LAG, motor_derivative, motor_params, motor_project, propeller_load,
                           speed_derivative, speed_lag_derivative, steady_state_voltage)
from ..plant.motor import IDEAL as IDEAL_MOTOR
from ..plant.sensors import (STREAM_IMU, STREAM_POSE, STREAM_WIND, ImuParams, PoseParams, imu_measure,
                             pose_measure, specific_force)
from ..plant.servo import (IDEAL, servo_acceleration, servo_derivative, servo_params, servo_project,
                           servo_reaction_torque)
from ..plant.wind import Wind, wind_filter, wind_initial_state, wind_step, wind_velocity_W
from .random import normals, stream_key

__all__ = ["LoopOptions", "reference_loop", "initial_plant_state", "NREF", "RUNNING", "FINISHED", "DIVERGED",
           "NON_FINITE", "HIT_GROUND", "LEFT_BOUNDS"]

NREF = 19
"""Reference row: p_W (3, m), v_W (3, m/s), a_W (3, m/s^2), q_WB (4), omega_B (3, rad/s), domega_B (3, rad/s^2)."""
RUNNING, FINISHED, DIVERGED, NON_FINITE, HIT_GROUND, LEFT_BOUNDS = 0, 1, 2, 3, 4, 5


@dataclass(frozen=True)
class LoopOptions:
    """Rates and switches of the loop, shared by every vehicle of a batch."""

    dt: float
    ctl_every: int
    imu_every: int
    pose_every: int
    pose_delay: int
    """``D``: steps between a pose's capture and its delivery."""
    log_every: int
    sensors: bool
    noise: bool
    gyroscopic: bool
    limits: tuple[float, float, float, float]
    """ground_z (m), bound (m), max_speed (m/s), max_rate (rad/s)."""
    servo_reaction: bool = True
    """Apply the servos' reaction torque on the body (``simulate``'s default too)."""
    moving_mass: bool = False
    """The configuration-dependent mass distribution (``model.mass``; it supersedes ``servo_reaction``)."""


def quiet_imu(p: ImuParams) -> ImuParams:
    return ImuParams(p.dt, 0.0, 0.0, p.gyro_tau, 0.0, 0.0, 0.0, p.accel_tau, 0.0)


def initial_plant_state(vehicle, x0, parts=None) -> tuple[np.ndarray, np.ndarray]:
    """Default start ``(z0 (13 + 6N,), held inputs (4N,))``: servos at rest, motors at the speed
    ``sqrt(m g / (N k))`` (rotors' thrust equal to the weight when they point up), quasi-static.
    ``parts``: its ``(servo alpha, servo beta, motor)`` params, when already packed."""
    A = vehicle.arrays
    N = vehicle.n_arms
    sa, sb, mp = parts if parts is not None else (servo_params(vehicle, "alpha"), servo_params(vehicle, "beta"),
                                                   motor_params(vehicle))
    w0 = np.sqrt(vehicle.weight / (N * A.k))
    ta, tda = servo_project(A.alpha_fixed, np.zeros(N), A.alpha_fixed, sa)
    tb, tdb = servo_project(A.beta_fixed, np.zeros(N), A.beta_fixed, sb)
    volt = np.where(mp.kind == DC, np.clip(steady_state_voltage(w0, mp), mp.V_min, mp.V_s), 0.0)
    w, cur = motor_project(w0, np.zeros(N), volt, w0, mp)
    cur = np.where(mp.dynamic & (mp.kind == DC), (volt - mp.K_e * w) / mp.R, cur)
    z = np.concatenate([np.asarray(x0, dtype=float), ta, tda, tb, tdb, w, cur])
    return z, np.concatenate([A.alpha_fixed, A.beta_fixed, w0, volt])


def reference_loop(vehicle, config, opts: LoopOptions, n_steps: int, x0, ref_rows, ff: bool, seed: int,
                   wind: Wind | None = None, faults=None) -> dict:
    """Fly one vehicle ``n_steps`` plant steps (module docstring); ``ref_rows`` (n_steps + 1, 19) per step.

    Returns per log sample: ``state`` (T, 13), ``servo`` (T, 4N), ``motor`` (T, 2N),
    ``commands`` (T, 4N: alpha_cmd, beta_cmd, omega_ref, voltage), ``measurement`` (T, 16:
    p, q, gyro, accel, v_hat_W; the estimate's p, q, v_W with the estimator on), ``reference``
    (T, 19), ``wrench`` (T, 6), and ``status``,
    ``exit_time``.  ``faults``: rows ``(step, rotor, code)`` of ``plant.faults.fault_events``.
    """
    A = vehicle.arrays
    N = vehicle.n_arms
    dt = opts.dt
    sa, sb, mp, ap = servo_params(vehicle, "alpha"), servo_params(vehicle, "beta"), motor_params(vehicle), aero_params(vehicle)
    if opts.moving_mass:
        check_parts(vehicle)
    ctl = Controller(vehicle, config, moving_mass=opts.moving_mass)
    filt = wind_filter(wind if wind is not None else Wind(), dt)
    keys = {s: stream_key(seed, s) for s in (STREAM_IMU, STREAM_POSE, STREAM_WIND)}
    est = None
    if opts.sensors:
        sens = vehicle.sensors
        imu = ImuParams.of(sens.imu)
        pose = PoseParams(1.0 / sens.pose.rate_hz, sens.pose.latency, sens.pose.position_noise,
                          sens.pose.attitude_noise)
        if not opts.noise:
            imu, pose = quiet_imu(imu), PoseParams(pose.dt, pose.latency, 0.0, 0.0)
        bg, ba = imu.gyro_turn_on_bias * normals(keys[STREAM_IMU], 0, 3), \
            imu.accel_turn_on_bias * normals(keys[STREAM_IMU], 3, 3)
        est = (DelayEstimator(ctl.config.estimator, dt, opts.pose_every, opts.pose_delay, A.gravity)
               if ctl.config.estimator.enabled else None)
    xw = wind_initial_state(filt, normals(keys[STREAM_WIND], 0, 5))
    is_dc, is_lag = mp.kind == DC, mp.kind == LAG
    # the table's configuration axes, as columns of aero_configuration
    picked = [CONFIG_AXES.index(n) for n in ap.table.config_names] if ap.kind == TABLE else []

    from ..plant.faults import FAULT_KINDS, TOLD

    events = [] if faults is None else [(int(r[0]), int(r[1]), int(r[2])) for r in np.asarray(faults).reshape(-1, 3)]
    on = np.ones(N, dtype=bool)        # the ESC's bridge (coasting: off)
    zero_v = np.zeros(N, dtype=bool)   # 0 V applied (coasting or braking)

    def f(z, u):
        x = z[:13]
        ta, tda, tb, tdb, w, cur = z[13:].reshape(6, N)
        dta, ddta = servo_derivative(ta, tda, u[:N], sa)
        dtb, ddtb = servo_derivative(tb, tdb, u[N:2 * N], sb)
        volt, wref, wind_W = u[3 * N:4 * N], u[2 * N:3 * N], u[4 * N:]
        load = propeller_load(w, mp.b)
        dw_dyn, di_dyn = motor_derivative(w, cur, volt, load, mp, on)
        dw = np.where(is_dc, np.where(mp.dynamic, dw_dyn, speed_derivative(w, volt, load, mp, on)),
                      np.where(is_lag, speed_lag_derivative(w, wref, mp, on), 0.0))
        di = np.where(is_dc & mp.dynamic, di_dyn, 0.0)
        # the joints' rates at the stage (dtheta/dt) turn the rotors' momentum: the gyroscopic tilt-rate part
        F, M = rotor_wrench(vehicle, ta, tb, w, dw, omega_B=x[10:13], alpha_dot=dta, beta_dot=dtb,
                            gyroscopic=opts.gyroscopic)
        config = aero_configuration(vehicle, ta, tb)[picked] if picked else None
        v_air = airspeed_B(x[7:10], x[3:7], wind_W)
        Fa, Ma = aero_wrench(v_air, ap, config, omega_B=x[10:13])
        F, M = F + Fa, M + Ma
        if ap.rotor_drag or ap.rolling_moment:
            Fr, Mr = rotor_drag_wrench(vehicle, ta, tb, w, v_air, x[10:13], ap)
            F, M = F + Fr, M + Mr
        if opts.moving_mass:
            # the parts' own inertial terms are the servos' whole reaction (model.mass)
            dx = moving_state_derivative(vehicle, x, F, M, ta, tb, dta, dtb, servo_acceleration(ta, tda, u[:N], sa),
                                         servo_acceleration(tb, tdb, u[N:2 * N], sb))
            return np.concatenate([dx, dta, ddta, dtb, ddtb, dw, di]), np.concatenate([F, M])
        if opts.servo_reaction:
            M = M + servo_reaction_torque(A.R_BA, ta, servo_acceleration(ta, tda, u[:N], sa),
                                          servo_acceleration(tb, tdb, u[N:2 * N], sb), sa.inertia, sb.inertia,
                                          alpha_dot=dta, beta_dot=dtb, omega_B=x[10:13])
        dx = state_derivative(x, F, M, A.mass, A.J, A.J_inv, A.gravity)
        return np.concatenate([dx, dta, ddta, dtb, ddtb, dw, di]), np.concatenate([F, M])

    ideal_a, ideal_b, ideal_m = sa.kind == IDEAL, sb.kind == IDEAL, mp.kind == IDEAL_MOTOR
    any_ideal = bool(np.any(ideal_a) or np.any(ideal_b) or np.any(ideal_m))

    def hold_ideal(z, u):
        """``servo_project`` / ``motor_project`` of the ideal parts at the held commands ``u``."""
        z = z.copy()
        for s, p, ideal in ((0, sa, ideal_a), (1, sb, ideal_b)):
            th, td = servo_project(z[13 + 2 * s * N:13 + (2 * s + 1) * N], z[13 + (2 * s + 1) * N:13 + (2 * s + 2) * N],
                                   u[s * N:(s + 1) * N], p)
            z[13 + 2 * s * N:13 + (2 * s + 1) * N] = np.where(ideal, th, z[13 + 2 * s * N:13 + (2 * s + 1) * N])
            z[13 + (2 * s + 1) * N:13 + (2 * s + 2) * N] = np.where(ideal, td, z[13 + (2 * s + 1) * N:13 + (2 * s + 2) * N])
        w, cur = motor_project(z[13 + 4 * N:13 + 5 * N], z[13 + 5 * N:], u[3 * N:4 * N], u[2 * N:3 * N], mp)
        z[13 + 4 * N:13 + 5 * N] = np.where(ideal_m, w, z[13 + 4 * N:13 + 5 * N])
        z[13 + 5 * N:] = np.where(ideal_m, cur, z[13 + 5 * N:])
        return z

    z, held = initial_plant_state(vehicle, x0)
    u = np.concatenate([held, np.zeros(3)])
    T = n_steps // opts.log_every + 1
    out = {name: np.full((T, n), np.nan) for name, n in (
        ("state", 13), ("servo", 4 * N), ("motor", 2 * N), ("commands", 4 * N), ("measurement", 16),
        ("reference", NREF), ("wrench", 6))}
    D = opts.pose_delay
    hist = []
    p_m = q_m = p_prev = None
    v_hat = np.zeros(3)
    gyro = accel = None
    f_prev = None
    state = None
    status, t_exit = RUNNING, n_steps * dt
    ground, bound, vmax, wmax = opts.limits
    for k in range(n_steps + 1):
        for step, i, code in events:
            if step != k:
                continue
            if code == FAULT_KINDS["coast"]:
                on[i] = False
                z[13 + 5 * N + i] = 0.0
            if code in (FAULT_KINDS["coast"], FAULT_KINDS["brake"]):
                zero_v[i] = True
                on[i] = on[i] and bool(is_dc[i])      # a speed lag's or ideal motor's reference: 0
            if code in (FAULT_KINDS["stuck-alpha"], FAULT_KINDS["stuck-beta"]):
                j = 0 if code == FAULT_KINDS["stuck-alpha"] else 1
                sp = sa if j == 0 else sb
                th = float(z[13 + 2 * j * N + i])
                lim = [np.array(a, dtype=float) for a in (sp.rate_limit, sp.theta_min, sp.theta_max)]
                for a, v in zip(lim, (0.0, th, th)):
                    a[i] = v
                sp = replace(sp, rate_limit=lim[0], theta_min=lim[1], theta_max=lim[2])
                sa, sb = (sp, sb) if j == 0 else (sa, sp)
                z[13 + (2 * j + 1) * N + i] = 0.0
            if code == TOLD:
                act = np.ones(N, dtype=bool) if ctl.active is None else ctl.active.copy()
                act[i] = False
                ctl.active = act
        x = z[:13]
        u[4 * N:] = wind_velocity_W(xw, filt, k * dt)
        hist.append(x[:7].copy())
        if opts.sensors:
            accel_before = accel
            if k % opts.pose_every == 0:
                j = k // opts.pose_every
                src = hist[max(k - D, 0)]
                p_m, q_m = pose_measure(src[:3], src[3:7], normals(keys[STREAM_POSE], 6 * j, 6), pose)
                v_hat = np.zeros(3) if p_prev is None else (p_m - p_prev) / pose.dt
                p_prev = p_m
            imu_at = None
            if k % opts.imu_every == 0:
                j = k // opts.imu_every
                # the gyro now; the accelerometer after the controller (step 3b)
                imu_at = (bg, ba, normals(keys[STREAM_IMU], 6 + 12 * j, 12))
                gyro, _, bg, ba = imu_measure(x[10:13], np.zeros(3), *imu_at, imu)
            p_y, q_y, v_y = p_m, q_m, v_hat
            if est is not None:
                p_y, q_y, v_y = est.update(k, gyro, accel_before, (p_m, q_m) if k % opts.pose_every == 0 else None)
            y = np.concatenate([p_y, q_y, quat_to_rot(q_y).T @ v_y, gyro])
            f_ctl = None if accel_before is None else accel_before - (est.b_a if est is not None else 0.0)
        else:
            y = x
            f_ctl = f_prev
        r = ref_rows[k]
        reference = Reference(r[0:3], r[9:13], *((r[3:6], r[6:9], r[13:16], r[16:19]) if ff else ()))
        if k % opts.ctl_every == 0:
            if k == 0:
                state = ctl.initial_state(y, reference)
            ta, tb, w = z[13:13 + N], z[13 + 2 * N:13 + 3 * N], z[13 + 4 * N:13 + 5 * N]
            alloc, state = ctl.step(state, y, reference, actuators=(ta, tb, w), specific_force=f_ctl,
                                    joint_rates=(z[13 + N:13 + 2 * N], z[13 + 3 * N:13 + 4 * N]))
            volt = np.where(is_dc & ~zero_v, speed_to_voltage(alloc.omega, w, mp), 0.0)
            u[:4 * N] = np.concatenate([alloc.alpha, alloc.beta, alloc.omega, volt])
            if any_ideal:
                # ideal parts take the command from its step on; the accelerometer of this step sees them
                z = hold_ideal(z, u)
        # 3b. the specific force of the inputs now held (of the servo commands too, with moving_mass)
        if opts.sensors:
            if imu_at is not None:
                dz, _ = f(z, u)
                _, accel, _, _ = imu_measure(x[10:13], specific_force(x, dz[:13], A.gravity), *imu_at, imu)
            meas = np.concatenate([p_y, q_y, gyro, accel, v_y])
        else:
            dz, _ = f(z, u)
            meas = np.concatenate([x[:7], x[10:13], specific_force(x, dz[:13], A.gravity),
                                   quat_to_rot(x[3:7]) @ x[7:10]])
            f_prev = meas[10:13]
        if k % opts.log_every == 0:
            _, wr = f(z, u)
            row = k // opts.log_every
            out["state"][row], out["servo"][row], out["motor"][row] = x, z[13:13 + 4 * N], z[13 + 4 * N:]
            out["commands"][row], out["measurement"][row], out["reference"][row] = u[:4 * N], meas, r
            out["wrench"][row] = wr
        if k == n_steps:
            break
        k1, _ = f(z, u)
        k2, _ = f(z + dt / 2 * k1, u)
        k3, _ = f(z + dt / 2 * k2, u)
        k4, _ = f(z + dt * k3, u)
        z = z + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        z[3:7] /= np.linalg.norm(z[3:7])
        ta, tda = servo_project(z[13:13 + N], z[13 + N:13 + 2 * N], u[:N], sa)
        tb, tdb = servo_project(z[13 + 2 * N:13 + 3 * N], z[13 + 3 * N:13 + 4 * N], u[N:2 * N], sb)
        w, cur = motor_project(z[13 + 4 * N:13 + 5 * N], z[13 + 5 * N:], u[3 * N:4 * N], u[2 * N:3 * N], mp, on)
        z = np.concatenate([z[:13], ta, tda, tb, tdb, w, cur])
        xw = wind_step(xw, normals(keys[STREAM_WIND], 5 * (k + 1), 5), filt)
        x = z[:13]
        if not np.all(np.isfinite(z)):
            status = NON_FINITE
        elif x[7:10] @ x[7:10] > vmax * vmax or x[10:13] @ x[10:13] > wmax * wmax:
            status = DIVERGED
        elif x[2] < ground:
            status = HIT_GROUND
        elif np.max(np.abs(x[:3] - np.asarray(x0, dtype=float)[:3])) > bound:
            status = LEFT_BOUNDS
        if status != RUNNING:
            t_exit = (k + 1) * dt
            break
    out["status"] = FINISHED if status == RUNNING else status
    out["exit_time"] = t_exit
    return out
