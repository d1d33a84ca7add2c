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
from tiltcopter.model.kinematics import rotor_forces
from tiltcopter.model.rotations import euler_to_quat, quat_to_rot
from tiltcopter.plant.wind import Wind

V = Vehicle.from_preset("double-tilt")
TAU = 0.05
EXACT = AllocationConfig(method="exact")


def settling_steps(a: float, fraction: float = 0.02) -> int:
    """Updates until a first-order filter ``d = a d + (1 - a) u`` on a constant is within ``fraction``."""
    return math.ceil(math.log(fraction) / math.log(a))


def test_estimate_equals_a_constant_force_and_torque_within_its_settling_time():
    """A body held at a tilted hover pose, with ideal actuators (the rotors make the allocated
    forces) under a constant external force (world) and torque (body): the accelerometer reads
    ``(F_rot + R^T F_ext) / m`` and the gyro integrates ``J dw/dt = M + M_ext - w x J w``.  The
    force estimate follows the first-order filter's closed form ``(1 - a^n) F_ext`` exactly; both
    estimates are within 2 % after the filter's settling time ``ceil(ln 0.02 / ln a)`` control
    periods (0.204 s at 50 ms and 250 Hz), and the force estimate not a period earlier."""
    cfg = ControllerConfig.for_vehicle(V, allocation=EXACT,
                                       disturbance=DisturbanceConfig(force_time_constant=TAU, torque_time_constant=TAU))
    ctl = Controller(V, cfg)
    T = cfg.period
    a_F, a_M = cfg.disturbance.coefficients(T)
    assert a_F == pytest.approx(TAU / (TAU + T))
    n_settle = settling_steps(a_F)
    assert n_settle * T == pytest.approx(0.204)
    q = euler_to_quat(0.4, -0.2, 0.3)
    R = quat_to_rot(q)
    F_ext, M_ext = np.array([1.5, -2.0, 0.8]), np.array([0.03, -0.02, 0.01])
    ref = Reference(np.zeros(3), q)
    J, Jinv = V.arrays.J, V.arrays.J_inv
    w = np.zeros(3)
    x = np.r_[np.zeros(3), q, np.zeros(3), w]
    state = ctl.initial_state(x, ref)
    alloc, state = ctl.step(state, x, ref)
    M_prev = state.dob[9:12]
    errs_F, errs_M = [], []
    for n in range(1, 3 * n_settle):
        act = (alloc.alpha, alloc.beta, alloc.omega)
        f_B = (rotor_forces(V, *act).sum(axis=0) + R.T @ F_ext) / V.mass
        w = w + T * (Jinv @ (M_prev + M_ext - np.cross(w, J @ w)))
        x = np.r_[np.zeros(3), q, np.zeros(3), w]
        alloc, state = ctl.step(state, x, ref, actuators=act, specific_force=f_B)
        d_W, d_M, M_prev = state.dob[0:3], state.dob[3:6], state.dob[9:12]
        np.testing.assert_allclose(d_W, (1.0 - a_F ** n) * F_ext, rtol=1e-9, atol=1e-12)
        errs_F.append(np.linalg.norm(d_W - F_ext) / np.linalg.norm(F_ext))
        errs_M.append(np.linalg.norm(d_M - M_ext) / np.linalg.norm(M_ext))
    assert errs_F[n_settle - 2] > 0.02 >= errs_F[n_settle - 1]
    assert max(errs_F[n_settle - 1:]) <= 0.02 and max(errs_M[n_settle - 1:]) <= 0.02
    assert errs_M[-1] < 1e-3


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
    cfg = ControllerConfig.for_wind(V, allocation=EXACT)
    assert cfg.disturbance == DisturbanceConfig.tuned() and cfg.disturbance.enabled
    ref = ControllerConfig.for_vehicle(V, allocation=EXACT, position_bandwidth=4.0)
    assert cfg.position == ref.position and cfg.attitude == ref.attitude
    assert not ControllerConfig.for_vehicle(V).disturbance.enabled
