"""The disturbance observer (``control.controller``, ``DisturbanceConfig``) and the integrators'
authority limits: the estimate of a constant force and torque, and a step of mean wind."""

import math

import numpy as np
import pytest

from tiltcopter import Vehicle
from tiltcopter.control.config import (AllocationConfig, ControllerConfig, DisturbanceConfig, PIDGains,
                                       default_pid_arrays, thrust_max)
from tiltcopter.control.controller import Controller, Reference
from tiltcopter.engine import simulate
from tiltcopter.model.kinematics import rotor_forces, rotor_moments
from tiltcopter.model.rotations import euler_to_quat, quat_to_rot
from tiltcopter.plant.wind import Wind

V = Vehicle.from_preset("double-tilt")
TAU = 0.05
EXACT = AllocationConfig(method="exact")


def settling_steps(a: float, fraction: float = 0.02) -> int:
    """Updates until a first-order filter ``d = a d + (1 - a) u`` on a constant is within ``fraction``."""
    return math.ceil(math.log(fraction) / math.log(a))


def cascade_settling_steps(a: float, fraction: float = 0.02) -> int:
    """Updates until two equal first-order stages on a constant (``1 - a^n - n (1 - a) a^n``) are within ``fraction``."""
    n = 1
    while a ** n + n * (1.0 - a) * a ** n > fraction:
        n += 1
    return n


def hold_flight(ctl, n_steps, F_ext, M_ext, *, rng=None, servo_lag=0.0):
    """A body held at a tilted hover pose under a constant external force (world) and torque
    (body): the accelerometer reads ``(F_rot + R^T F_ext) / m`` and the gyro integrates
    ``J dw/dt = M_rot + M_ext - w x J w``, the rotors' torque averaged over the step.  The
    actuators reach each command at once, or with ``servo_lag`` (s) as a first-order lag.  With
    ``rng`` the gyro and accelerometer carry the preset's white noise at its IMU rate and the
    gyro its turn-on bias.  Returns the estimates ``d_W``, ``d_M`` per update (n_steps - 1, 3)."""
    T = ctl.config.period
    imu = V.sensors.imu
    s_g, s_a = imu.gyro_noise_density * math.sqrt(imu.rate_hz), imu.accel_noise_density * math.sqrt(imu.rate_hz)
    q = euler_to_quat(0.4, -0.2, 0.3)
    R = quat_to_rot(q)
    ref = Reference(np.zeros(3), q)
    J, Jinv = V.arrays.J, V.arrays.J_inv
    w = np.zeros(3)
    bias = np.array([1.0, -1.0, 0.5]) * imu.gyro_turn_on_bias if rng is not None else np.zeros(3)
    x = np.r_[np.zeros(3), q, np.zeros(3), w]
    state = ctl.initial_state(x, ref)
    alloc, state = ctl.step(state, x, ref)
    act = (alloc.alpha, alloc.beta, alloc.omega)
    k = 1.0 - math.exp(-T / servo_lag) if servo_lag > 0 else 1.0
    M_act = rotor_moments(V, *act).sum(axis=0)
    d_W, d_M = [], []
    for _ in range(1, n_steps):
        new = tuple(p + k * (c - p) for p, c in zip(act, (alloc.alpha, alloc.beta, alloc.omega)))
        M_new = rotor_moments(V, *new).sum(axis=0)
        w = w + T * (Jinv @ (0.5 * (M_act + M_new) + M_ext - np.cross(w, J @ w)))
        act, M_act = new, M_new
        f_B = (rotor_forces(V, *act).sum(axis=0) + R.T @ F_ext) / V.mass
        gyro = w.copy()
        if rng is not None:
            gyro = gyro + bias + s_g * rng.standard_normal(3)
            f_B = f_B + s_a * rng.standard_normal(3)
        x = np.r_[np.zeros(3), q, np.zeros(3), gyro]
        alloc, state = ctl.step(state, x, ref, actuators=act, specific_force=f_B)
        d_W.append(state.dob[0:3].copy())
        d_M.append(state.dob[3:6].copy())
    return np.array(d_W), np.array(d_M)


F_EXT, M_EXT = np.array([1.5, -2.0, 0.8]), np.array([0.03, -0.02, 0.01])


def test_estimate_equals_a_constant_force_and_torque_within_its_settling_time():
    """Without noise the force estimate follows the first-order filter's closed form
    ``(1 - a^n) F_ext`` and the torque estimate the second-order one ``(1 - a^n - n (1 - a) a^n)
    M_ext``; each is within 2 % after its settling time (force: ``ceil(ln 0.02 / ln a)`` periods,
    0.204 s at 50 ms; torque: 0.304 s at 50 ms a stage, 250 Hz), and not a period earlier."""
    cfg = ControllerConfig.for_vehicle(V, allocation=EXACT,
                                       disturbance=DisturbanceConfig(force_time_constant=TAU, torque_time_constant=TAU))
    ctl = Controller(V, cfg)
    T = cfg.period
    a_F, a_M = cfg.disturbance.coefficients(T)
    assert a_F == pytest.approx(TAU / (TAU + T)) and a_M == a_F
    n_F, n_M = settling_steps(a_F), cascade_settling_steps(a_M)
    assert n_F * T == pytest.approx(0.204) and n_M * T == pytest.approx(0.304)
    d_W, d_M = hold_flight(ctl, 3 * n_M, F_EXT, M_EXT)
    n = np.arange(1, len(d_W) + 1)[:, None]
    np.testing.assert_allclose(d_W, (1.0 - a_F ** n) * F_EXT, rtol=1e-9, atol=1e-12)
    # the residual: the body's w x J w, taken at the step's end by the estimate and at its start by
    # this plant
    np.testing.assert_allclose(d_M, (1.0 - a_M ** n - n * (1.0 - a_M) * a_M ** n) * M_EXT, rtol=0, atol=5e-6)
    errs_F = np.linalg.norm(d_W - F_EXT, axis=1) / np.linalg.norm(F_EXT)
    errs_M = np.linalg.norm(d_M - M_EXT, axis=1) / np.linalg.norm(M_EXT)
    assert errs_F[n_F - 2] > 0.02 >= errs_F[n_F - 1] and max(errs_F[n_F - 1:]) <= 0.02
    assert errs_M[n_M - 2] > 0.02 >= errs_M[n_M - 1] and max(errs_M[n_M - 1:]) <= 0.02
    assert errs_M[-1] < 1e-3


@pytest.mark.parametrize("servo_lag", [0.0, 1.0 / (2 * np.pi * 5.0)], ids=["ideal", "lagging"])
def test_torque_estimate_holds_with_noisy_sensors_and_lagging_actuators(servo_lag):
    """With the preset's gyro and accelerometer noise (and the gyro's turn-on bias), and the
    actuators lagging as the preset's 5 Hz servos: once settled (0.128 s for the tuned torque
    filter, 20 ms a stage) the torque estimate stays within 5 standard deviations of its filtered
    noise (closed form below: 1.8 mN m about z) of the applied torque, and its mean over 2 s within
    2 %; the force estimate likewise.  Measured against the commanded torque instead (the
    observer before), the actuators' lag closed a loop that integrated the gyro's noise."""
    tau = 0.02
    cfg = ControllerConfig.for_vehicle(V, allocation=EXACT,
                                       disturbance=DisturbanceConfig(force_time_constant=tau, torque_time_constant=tau))
    ctl = Controller(V, cfg)
    T = cfg.period
    a = tau / (tau + T)
    n_M = cascade_settling_steps(a)
    assert n_M * T == pytest.approx(0.128)
    imu = V.sensors.imu
    s_g, s_a = imu.gyro_noise_density * math.sqrt(imu.rate_hz), imu.accel_noise_density * math.sqrt(imu.rate_hz)
    # the torque estimate's noise: the gyro's difference J (n_k - n_k-1) / T through both stages
    h, m1, d = [], 0.0, 0.0
    for u in [1.0, -1.0] + [0.0] * 2000:
        m1 = a * m1 + (1.0 - a) * u
        d = a * d + (1.0 - a) * m1
        h.append(d)
    sig_M = np.max(np.diag(V.arrays.J)) / T * s_g * math.sqrt(np.sum(np.square(h)))
    sig_F = V.mass * s_a * math.sqrt((1.0 - a) / (1.0 + a))
    assert 0.5e-3 < sig_M < 2e-3
    d_W, d_M = hold_flight(ctl, n_M + 500, F_EXT, M_EXT, rng=np.random.default_rng(5), servo_lag=servo_lag)
    late_M, late_F = d_M[n_M - 1:], d_W[n_M - 1:]
    assert np.max(np.abs(late_M - M_EXT)) < 5 * sig_M + 0.02 * np.max(np.abs(M_EXT))
    assert np.max(np.abs(late_F - F_EXT)) < 5 * sig_F + 0.02 * np.max(np.abs(F_EXT))
    np.testing.assert_allclose(late_M.mean(axis=0), M_EXT, rtol=0, atol=0.02 * np.linalg.norm(M_EXT))
    np.testing.assert_allclose(late_F.mean(axis=0), F_EXT, rtol=0, atol=0.02 * np.linalg.norm(F_EXT))
    # not flat: the noise is there
    assert np.std(late_M[:, 0]) > 0.2 * sig_M


def test_actuator_shortfall_is_the_rotors_torque_at_the_actuators_against_the_last_command():
    """``actuator_time_constant``: one update from a zero estimate gives ``(1 - a_A) (M_rot(actuators)
    - M_rot(last commands))``, added to the torque subtracted from the wrench; a rotor that lags
    its command (here at 80 % of the commanded speed) is seen as that torque."""
    cfg = ControllerConfig.for_vehicle(V, allocation=EXACT, disturbance=DisturbanceConfig(actuator_time_constant=0.2))
    assert cfg.disturbance.enabled and cfg.disturbance.actuator_coefficient(cfg.period) == pytest.approx(0.2 / 0.204)
    ctl = Controller(V, cfg)
    q = euler_to_quat(0.2, 0.1, 0.0)
    x = np.r_[np.zeros(3), q, np.zeros(6)]
    ref = Reference(np.zeros(3), q)
    _, s0 = ctl.step(ctl.initial_state(x, ref), x, ref)
    act = (s0.alpha, s0.beta, s0.omega * np.array([1.0, 0.8, 1.0, 1.0]))
    f_B = rotor_forces(V, *act).sum(axis=0) / V.mass
    _, s1 = ctl.step(s0, x, ref, actuators=act, specific_force=f_B)
    a_A = cfg.disturbance.actuator_coefficient(cfg.period)
    short = (1.0 - a_A) * (rotor_moments(V, *act).sum(axis=0) - rotor_moments(V, s0.alpha, s0.beta, s0.omega).sum(axis=0))
    np.testing.assert_allclose(s1.dob[15:18], short, rtol=1e-12, atol=1e-15)
    assert np.linalg.norm(short) > 1e-4 and np.all(s1.dob[3:6] == 0.0)       # no torque estimate
    d_W, d_M = ctl.disturbance(s0, x, ref, f_B, act)
    np.testing.assert_allclose(d_M, short, rtol=1e-12, atol=1e-15)


def test_observer_off_leaves_the_wrench_as_without_it():
    """``DisturbanceConfig()`` (the bare default) estimates nothing: the same commands as a
    controller given no specific force at all."""
    cfg = ControllerConfig.for_vehicle(V, allocation=EXACT, disturbance=DisturbanceConfig())
    assert not cfg.disturbance.enabled and cfg.disturbance.coefficients(cfg.period) == (1.0, 1.0)
    ctl = Controller(V, cfg)
    x = np.r_[0.01, 0, 0, euler_to_quat(0.3, 0, 0), np.zeros(6)]
    ref = Reference(np.zeros(3), euler_to_quat(0.3, 0, 0))
    s = ctl.initial_state(x, ref)
    a1, s1 = ctl.step(s, x, ref, specific_force=np.array([3.0, 1.0, 9.0]))
    a2, s2 = ctl.step(s, x, ref)
    assert s1.dob is None and np.array_equal(a1.omega, a2.omega) and np.array_equal(a1.alpha, a2.alpha)


def test_integrator_limits_are_the_actuators_authority():
    """Position: the thrust margin ``sum k w_max^2 - m g``; attitude: two rotors' share of it at the
    mean lever; none for a vehicle whose rotors cannot lift it."""
    T = thrust_max(V)
    assert T == pytest.approx(float(np.sum(V.arrays.k * V.arrays.max_speed ** 2)))
    cfg = ControllerConfig.for_vehicle(V)
    from tiltcopter.control.config import mean_lever
    np.testing.assert_allclose(cfg.position.integral_limit, [T - V.weight] * 3)
    np.testing.assert_allclose(cfg.attitude.integral_limit, [2 * (T - V.weight) * mean_lever(V) / 4] * 3)
    *_, lim = default_pid_arrays(np.array([10.0]), np.ones((1, 3)), np.array([98.1]), np.array([0.2]),
                                 np.array([50.0]), np.array([4]))
    assert np.all(lim == 0.0)


@pytest.mark.parametrize("observer", [True, False], ids=["observer", "integrator-only"])
def test_a_step_of_mean_wind_is_rejected_to_zero_steady_error(observer):
    """A hover at rest hit at t = 0 by 10 m/s of mean wind (a 4.65 N drag step, above the old
    integrator cap of m g / 4 = 2.45 N, which left (4.65 - 2.45) / 12 = 0.18 m): the position
    error returns to zero, with the observer (and no integrator at all) as with the integrator
    alone (the next test compares their peaks)."""
    pos = ControllerConfig.for_vehicle(V, allocation=EXACT).position
    dist = DisturbanceConfig(force_time_constant=0.03) if observer else DisturbanceConfig()
    cfg = ControllerConfig.for_vehicle(V, allocation=EXACT, disturbance=dist)
    if observer:
        cfg = cfg.model_copy(update={"position": PIDGains(kp=pos.kp, ki=(0.0, 0.0, 0.0), kd=pos.kd, tau=pos.tau,
                                                          integral_limit=pos.integral_limit)})
    ref = np.r_[0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    x0 = np.r_[ref, np.zeros(6)]
    r = simulate(V, 8.0, x0=x0, reference=ref, gains=cfg, sensors=False, wind=Wind(mean_W=(10.0, 0.0, 0.0)))
    e = np.linalg.norm(r.state[0, :, :3] - ref[:3], axis=1)
    assert r.status[0] == 1
    assert e[-1] < 2e-4 and np.max(e[-100:]) < 5e-4
    assert np.max(e) > 5e-3         # the step was felt
    assert np.max(e) < 0.5


def test_observer_peak_in_the_wind_step_is_below_the_integrators():
    ref = np.r_[0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    x0 = np.r_[ref, np.zeros(6)]
    peaks = []
    for dist in (DisturbanceConfig(force_time_constant=0.03), DisturbanceConfig()):
        cfg = ControllerConfig.for_vehicle(V, allocation=EXACT, disturbance=dist)
        r = simulate(V, 3.0, x0=x0, reference=ref, gains=cfg, sensors=False, wind=Wind(mean_W=(10.0, 0.0, 0.0)))
        peaks.append(np.max(np.linalg.norm(r.state[0, :, :3] - ref[:3], axis=1)))
    assert peaks[0] < 0.5 * peaks[1]


def test_the_wind_set_up_is_the_observer_at_twice_the_position_bandwidth():
    from tiltcopter.control.config import WIND_ACCEL_BIAS_GAIN, EstimatorConfig

    cfg = ControllerConfig.for_wind(V, allocation=EXACT)
    assert cfg.disturbance == DisturbanceConfig.tuned() and cfg.disturbance.enabled
    tuned = EstimatorConfig.tuned()
    assert cfg.estimator.accel_bias_gain == tuned.accel_bias_gain
    assert cfg.estimator.accel_bias_schedule == (WIND_ACCEL_BIAS_GAIN, 1.0) and WIND_ACCEL_BIAS_GAIN < tuned.accel_bias_gain
    assert ControllerConfig.for_vehicle(V).estimator == tuned and cfg.estimator == EstimatorConfig.for_wind()
    from tiltcopter.sweep import wind_setup
    assert wind_setup().config(V) == cfg
    ref = ControllerConfig.for_vehicle(V, allocation=EXACT, position_bandwidth=4.0)
    assert cfg.position == ref.position and cfg.attitude == ref.attitude
    assert not ControllerConfig.for_vehicle(V).disturbance.enabled


def test_the_wind_set_up_with_a_torque_estimate_flies_the_manoeuvre_with_noisy_sensors():
    """The compiled loop, noisy sensors, the paper's 55 deg manoeuvre, ``for_wind`` (its torque
    estimate on, 20 ms a stage), in calm air and in moderate turbulence (W20 = 30 kt): every
    flight finishes within millimetres (benchmarks/wind.py has the 8 seeds of every level); the
    torque estimate against the commanded torque ended such a flight metres off."""
    from tiltcopter.metrics import attitude_error_angle
    from tiltcopter.scenario import PaperManoeuvre

    cfg = ControllerConfig.for_wind(V, allocation=EXACT)
    assert cfg.disturbance.torque_time_constant == 0.02
    ref = PaperManoeuvre(np.radians(55.0)).sample(1e-3)
    x0 = np.r_[ref.p_W[0], ref.q_WB[0], np.zeros(6)]
    winds = [None, None, Wind(turbulence="dryden", intensity="moderate"), Wind(turbulence="dryden", intensity="moderate")]
    r = simulate([V] * 4, float(ref.t[-1]), x0=x0, reference=[ref] * 4, gains=cfg, seeds=[0, 1, 2, 3], wind=winds)
    assert list(r.status) == [1] * 4
    for b in range(4):
        e = np.linalg.norm(r.state[b, :, :3] - r.reference[b, :, :3], axis=1)
        assert np.max(e) < 0.01
        assert np.max(attitude_error_angle(r.state[b, :, 3:7], r.reference[b, :, 9:13])) < 0.02
