"""The model-based tracking terms: latency-compensating estimator, servo-lag lead, drag feed-forward."""

import math

import numpy as np
import pytest

from tiltcopter import Vehicle
from tiltcopter.control.allocation import ExactAllocator
from tiltcopter.control.config import AllocationConfig, ControllerConfig, EstimatorConfig, servo_lag
from tiltcopter.control.controller import Controller, Reference, lead_rotate
from tiltcopter.control.estimator import DelayEstimator, rotvec_exp, rotvec_log
from tiltcopter.engine import simulate
from tiltcopter.model.kinematics import rotor_wrench
from tiltcopter.model.rotations import euler_to_quat, quat_mul, quat_to_rot
from tiltcopter.plant.aero import aero_params, aero_wrench
from tiltcopter.scenario import PaperManoeuvre

V = Vehicle.from_preset("double-tilt")
G = V.arrays.gravity
EXACT = AllocationConfig(method="exact")


def angle(q1, q2):
    """Angle (rad) between attitudes, rows (..., 4)."""
    d = np.abs(np.sum(np.asarray(q1) * np.asarray(q2), axis=-1))
    return 2 * np.arccos(np.clip(d, 0, 1))


def test_defaults_follow_the_vehicle_and_a_bare_config_has_no_terms():
    cfg = ControllerConfig.for_vehicle(V)
    assert cfg.lead_time == pytest.approx(1 / (2 * math.pi * 5.0))          # 5 Hz first-order servos
    assert servo_lag(Vehicle.from_preset("traditional")) == 0.0           # no tilting joints
    assert cfg.drag_feedforward and cfg.estimator.enabled
    bare = ControllerConfig(position=cfg.position, attitude=cfg.attitude)
    assert bare.lead_time == 0 and not bare.drag_feedforward and not bare.estimator.enabled
    with pytest.raises(ValueError, match="attitude_gain"):
        EstimatorConfig(attitude_gain=1.5)
    with pytest.raises(ValueError, match="lead_time"):
        ControllerConfig.for_vehicle(V, lead_time=-0.01)


def test_rotation_vector_exp_and_log_are_inverse():
    rng = np.random.default_rng(0)
    for r in rng.normal(0, 1.0, (50, 3)):
        r = r * min(1.0, 3.0 / np.linalg.norm(r))       # angles below pi: the log's range
        q = rotvec_exp(r)
        assert abs(np.linalg.norm(q) - 1) < 1e-14
        np.testing.assert_allclose(rotvec_log(q), r, atol=1e-12)
        np.testing.assert_allclose(rotvec_log(-q), r, atol=1e-12)      # either sign of q


def constant_acceleration_roll(estimator_config, n_steps, acc=2.0, dt=1e-3, pose_every=10, D=10):
    """Feed an estimator the sensors of a roll at constant angular acceleration ``acc`` (rad/s^2)
    from rest, hovering in place, noise-free; returns (true q, estimated q, raw delayed q)."""
    est = DelayEstimator(estimator_config, dt, pose_every, D, G)
    true_q, est_q, raw_q = [], [], []
    held = None
    f_prev = None
    for k in range(n_steps):
        t = k * dt
        q = euler_to_quat(0.5 * acc * t * t, 0.0, 0.0)
        gyro = np.array([acc * t, 0.0, 0.0])
        pose = None
        if k % pose_every == 0:
            tc = max(k - D, 0) * dt
            pose = (np.zeros(3), euler_to_quat(0.5 * acc * tc * tc, 0.0, 0.0))
            held = pose[1]
        p, qe, v = est.update(k, gyro, f_prev, pose)
        f_prev = quat_to_rot(q).T @ np.array([0.0, 0.0, G])      # specific force at rest: gravity's reaction
        true_q.append(q)
        est_q.append(qe)
        raw_q.append(held)
    return np.array(true_q), np.array(est_q), np.array(raw_q)


def test_estimator_attitude_leads_the_delayed_pose_during_a_constant_acceleration_roll():
    acc, dt, n = 2.0, 1e-3, 400
    cfg = EstimatorConfig(enabled=True)                                 # plain latency compensation
    tq, eq, rq = constant_acceleration_roll(cfg, n, acc, dt)
    t = np.arange(n) * dt
    age_max = 20 * dt                                                   # 10 ms latency + the 10 ms hold
    err = angle(eq, tq)
    # gyro integration (trapezoid) over the sample's age: within O(latency^2 * acceleration)
    assert np.max(err) < 0.05 * acc * age_max ** 2
    # the raw delayed sample lags by rate x age (at least the 10 ms latency)
    late = t > 0.1
    assert np.all(angle(rq, tq)[late] > 0.9 * acc * t[late] * 10 * dt)
    # the complementary filter with bias estimation tracks as well when nothing is biased
    tq2, eq2, _ = constant_acceleration_roll(EstimatorConfig.tuned(), n, acc, dt)
    assert np.max(angle(eq2, tq2)) < 0.05 * acc * age_max ** 2


def test_estimator_removes_a_gyro_bias_and_settles_on_the_pose():
    """At rest with a constant gyro bias: the filter estimates it, attitude error decays to 0."""
    bias = np.array([8.7e-3, -5e-3, 3e-3])
    est = DelayEstimator(EstimatorConfig.tuned(), 1e-3, 10, 10, G)
    q0 = euler_to_quat(0.3, -0.2, 0.5)
    f = quat_to_rot(q0).T @ np.array([0.0, 0.0, G])
    errs = []
    for k in range(6000):
        p, q, v = est.update(k, bias, f, (np.ones(3), q0) if k % 10 == 0 else None)
        errs.append(angle(q, q0))
    np.testing.assert_allclose(est.b_g, bias, rtol=1e-3)
    assert errs[-1] < 1e-6 and max(errs[:200]) > 1e-4   # the bias showed before it was learnt
    np.testing.assert_allclose(p, 1.0, atol=1e-6)
    np.testing.assert_allclose(v, 0.0, atol=1e-6)


def test_accelerometer_bias_gain_decays_to_its_settled_value():
    """With ``accel_bias_settled_gain`` the bias step at a pose sample at time t is the constant-gain
    filter's with ``K_s + (K_ba - K_s) exp(-t / t_s)``: the same estimator state stepped once by
    both gives the same bias; without a schedule the gain is ``K_ba`` bit for bit; and an
    accelerometer bias is still found at rest."""
    import copy

    tuned = EstimatorConfig.tuned()
    sched = EstimatorConfig(**{**tuned.model_dump(), "accel_bias_settled_gain": 5e-3, "accel_bias_settle_time": 0.3})
    assert tuned.accel_bias_schedule == (tuned.accel_bias_gain, 1.0)
    bias = np.array([0.15, -0.1, 0.05])
    q0 = euler_to_quat(0.3, -0.2, 0.5)
    f = quat_to_rot(q0).T @ np.array([0.0, 0.0, G]) + bias
    rng = np.random.default_rng(3)
    est = DelayEstimator(sched, 1e-3, 10, 10, G)
    plain = DelayEstimator(tuned, 1e-3, 10, 10, G)
    for k in range(6000):
        pose = (np.ones(3) + 5e-5 * rng.standard_normal(3), q0) if k % 10 == 0 else None
        if k % 10 == 0 and k in (10, 300, 900, 3000):
            gain = 5e-3 + (tuned.accel_bias_gain - 5e-3) * math.exp(-(k * 1e-3) / 0.3)
            twin = copy.deepcopy(est)
            twin.config = EstimatorConfig(**{**tuned.model_dump(), "accel_bias_gain": gain})
            twin.update(k, np.zeros(3), f, pose)
            est.update(k, np.zeros(3), f, pose)
            np.testing.assert_allclose(est.b_a, twin.b_a, rtol=1e-14, atol=1e-15)
        else:
            est.update(k, np.zeros(3), f, pose)
        plain.update(k, np.zeros(3), f, pose)
    np.testing.assert_allclose(est.b_a, bias, atol=0.01)
    ref = DelayEstimator(tuned.model_copy(update={"accel_bias_settled_gain": tuned.accel_bias_gain}), 1e-3, 10, 10, G)
    rng = np.random.default_rng(3)
    for k in range(6000):
        ref.update(k, np.zeros(3), f, (np.ones(3) + 5e-5 * rng.standard_normal(3), q0) if k % 10 == 0 else None)
    assert np.array_equal(ref.b_a, plain.b_a) and not np.array_equal(est.b_a, plain.b_a)


def test_engine_estimate_tracks_the_true_state_in_the_manoeuvre_and_raw_samples_lag():
    """Closed loop, noise off: what the controller sees (logged measurement) against the truth."""
    ref = PaperManoeuvre(math.radians(55)).sample(1e-3)
    x0 = np.r_[ref.p_W[0], ref.q_WB[0], np.zeros(6)]
    on = ControllerConfig.for_vehicle(V, allocation=EXACT)
    off = on.model_copy(update={"estimator": EstimatorConfig()})
    r = simulate([V, V], 2.0, x0=x0, reference=[ref, ref], gains=[on, off], noise=False, log_rate=1000)
    q_true = r.state[:, :, 3:7]
    e_on, e_off = angle(r.measurement[0, :, 3:7], q_true[0]), angle(r.measurement[1, :, 3:7], q_true[1])
    w = np.abs(r.state[1, :, 10])
    assert np.max(e_on) < 1e-4
    # raw: the pose is 10-20 ms old, so it lags by about the roll rate times its age
    mid = (r.t > 0.5) & (r.t < 1.5)
    assert np.all(e_off[mid] > 0.8 * w[mid] * 0.010)
    assert np.max(e_off) > 100 * np.max(e_on)
    p_on = np.linalg.norm(r.measurement[0, :, 0:3] - r.state[0, :, 0:3], axis=1)
    assert np.max(p_on) < 2e-5


def test_python_controller_sees_the_estimate():
    """A Python controller gets the latency-compensated pose: with noise off it is the present
    position within microns, while the vehicle (at 90 % of hover thrust) sinks ever faster."""
    w0 = np.sqrt(V.weight / (4 * V.arrays.k[0]))
    seen = []

    def ctl(t, y):
        seen.append(y[0, :3].copy())
        return np.r_[np.full(8, np.pi / 2), np.full(4, math.sqrt(0.9) * w0)]

    r = simulate(V, 1.0, controller=ctl, control_rate=100, noise=False, log_rate=100)
    p = r.state[0, :101, :3]
    drift = np.linalg.norm(p[-1] - p[-3]) / 0.02          # m/s at the end
    assert drift > 0.5
    err = np.linalg.norm(np.array(seen) - p, axis=1)
    assert np.max(err) < 0.01 * drift * 0.015               # far below the raw lag, speed x 15 ms


@pytest.mark.parametrize("tau", [0.02, 0.032, 0.05])
def test_lead_force_lands_on_the_world_force_after_a_first_order_servo_lag(tau):
    """Body rolling at a constant rate, world force fixed (m g up): the body-frame command goes
    through a first-order lag of time constant tau.  With the lead the lagged force points along
    the world force to O((w tau)^3); without it, it trails by atan(w tau)."""
    w = 1.5
    out = {}
    for lead in (tau, 0.0):
        cfg = ControllerConfig.for_vehicle(V, allocation=EXACT, lead_time=lead)
        ctl = Controller(V, cfg)
        dt = 1e-4
        F = None
        for j in range(int(round(15 * tau / dt))):
            q = euler_to_quat(w * j * dt, 0.0, 0.0)
            x = np.r_[0.0, 0, 0, q, 0, 0, 0, w, 0, 0]
            st = ctl.initial_state(x, Reference(np.zeros(3), q))
            F_cmd, _, _ = ctl.wrench(st, x, Reference(np.zeros(3), q))
            F = F_cmd.copy() if F is None else F
            F_W = quat_to_rot(q) @ F                                         # the lagged force now
            F = F + (1.0 - math.exp(-dt / tau)) * (F_cmd - F)                # the servo lag
        out[lead] = math.atan2(abs(F_W[1]), F_W[2])
    wt = w * tau
    # w tau - atan(w tau) ~ (w tau)^3 / 3, plus half a step of the held command's delay
    assert out[tau] < 0.4 * wt ** 3 + 0.6 * w * dt
    assert out[0.0] == pytest.approx(math.atan(wt), rel=0.02)


def test_lead_rotate_is_the_transpose_of_the_matrix_exponential():
    from scipy.linalg import expm

    from tiltcopter.model.rotations import skew
    rng = np.random.default_rng(3)
    for _ in range(20):
        u, f = rng.normal(0, 0.5, 3), rng.normal(0, 3, 3)
        np.testing.assert_allclose(lead_rotate(f, u), expm(skew(u)).T @ f, atol=1e-13)
    np.testing.assert_array_equal(lead_rotate(f, np.zeros(3)), f)


@pytest.mark.parametrize("drag_ff", [True, False])
def test_drag_feedforward_balances_steady_translation_with_a_zero_integrator(drag_ff):
    """On the reference, moving at constant velocity, with a zero PID state: the allocated
    rotors plus the drag at that airspeed and gravity balance exactly (nothing for the
    integrator to take up) with the feed-forward; without it the residual is the drag."""
    cfg = ControllerConfig.for_vehicle(V, allocation=EXACT, drag_feedforward=drag_ff)
    ctl = Controller(V, cfg)
    q = euler_to_quat(0.6, 0.0, 0.0)
    v_W = np.array([0.4, -0.3, 0.2])
    R = quat_to_rot(q)
    x = np.r_[0.0, 0.0, 1.0, q, R.T @ v_W, 0.0, 0.0, 0.0]
    ref = Reference(x[:3], q, v_W, np.zeros(3), np.zeros(3), np.zeros(3))
    st = ctl.initial_state(x, ref)
    alloc, st2 = ctl.step(st, x, ref)
    F, M = rotor_wrench(V, alloc.alpha, alloc.beta, alloc.omega)
    Fa, _ = aero_wrench(R.T @ v_W, aero_params(V))
    residual = R @ (F + Fa) + np.array([0.0, 0.0, -V.weight])
    drag_W = R @ (np.asarray(V.aero.linear_drag) * (R.T @ v_W))
    assert np.linalg.norm(drag_W) > 0.1
    if drag_ff:
        np.testing.assert_allclose(residual, 0.0, atol=1e-9)
    else:
        np.testing.assert_allclose(residual, -drag_W, atol=1e-9)
    np.testing.assert_allclose(M, 0.0, atol=1e-9)
    assert np.all(np.abs(st2.pid[0:6]) < 1e-15)   # on the reference the integrator gets nothing


def test_tracking_terms_beat_the_issue_targets_at_55_deg_with_noise():
    """The issue's bound: at 55 deg, with servos, DC motors and noisy sensors, max position
    error <= 5 mm and attitude error <= 15 mrad over the whole manoeuvre; without the terms
    the same flight misses the position bound."""
    from tiltcopter.sweep import roll_sweep, tuned_setup

    rec = roll_sweep(rolls_deg=[55.0, -80.0], setups=[tuned_setup("exact")], noise=True)
    r55, r80 = rec
    assert r55["stable"] and r80["stable"]
    assert r55["max_position_error_m"] <= 5e-3 and r55["max_attitude_error_rad"] <= 15e-3
    ref = PaperManoeuvre(math.radians(55)).sample(1e-3)
    x0 = np.r_[ref.p_W[0], ref.q_WB[0], np.zeros(6)]
    plain = ControllerConfig.for_vehicle(V, allocation=EXACT, lead_time=0.0, drag_feedforward=False,
                                         estimator=EstimatorConfig())
    r = simulate(V, PaperManoeuvre(math.radians(55)).duration, x0=x0, reference=ref, gains=plain, seeds=0,
                 bound=10.0, max_rate=50.0)
    p_err = np.max(np.linalg.norm(r.state[0, :, :3] - ref.p_W[::10][:r.t.size], axis=1))
    assert p_err > 5e-3


@pytest.mark.parametrize("spin", [3.0, 1500.0], ids=["near", "far"])
def test_chunk_estimator_equals_each_vehicle_alone(spin):
    """A chunk's estimator (in loops across vehicles) equals the one-vehicle estimator of each, bit
    for bit (one answer), between pose samples and at one, slow and fast turning."""
    from tiltcopter.engine import kernels as k
    from tiltcopter.engine.batch import tag_of

    C, N, D, pe, dt = 8, 4, 10, 10, 1e-3
    rng = np.random.default_rng(3)
    nY = k.y_fields(D)
    Y = rng.normal(size=(nY, C)) * 0.1
    unit = lambda q: q / np.linalg.norm(q, axis=0)
    for f in [3, k.Y_EQ] + [k.Y_ERING + 10 * r + 3 for r in range(D + 1)]:
        Y[f:f + 4] = unit(rng.normal(size=(4, C)))
    Y[k.Y_EK] = 0.0
    Y[7:10, 3] = Y[k.Y_EW:k.Y_EW + 3, 3] = spin / np.sqrt(3)
    Y[k.Y_EBG:k.Y_EBG + 3, 3] = 0.0
    assert (np.linalg.norm(Y[7:10, 3]) * dt > 1.0) == (spin > 1000)
    P = np.zeros((k.NV + k.NR * N, C))
    P[k.V_EST], P[k.V_G] = 1.0, 9.81
    P[[k.V_KQ, k.V_KPOS, k.V_KVEL, k.V_KBG, k.V_KBA]] = [[0.3], [0.2], [0.1], [0.05], [0.02]]
    for kk in (25, 30):                       # between pose samples, at one
        Yc = Y.reshape(-1).copy()
        k.estimate(tag_of(C, N), kk, P.reshape(-1), Yc, D, pe, dt, np.zeros(k.bias_fields(C) * C))
        for b in range(C):
            Y1 = Y[:, b].copy()
            k.estimate(tag_of(1, N), kk, P[:, b].copy(), Y1, D, pe, dt, np.zeros(k.bias_fields(1)))
            assert np.array_equal(Yc.reshape(nY, C)[:, b], Y1)
