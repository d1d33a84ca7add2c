"""The six PIDs and the attitude error: closed forms of the discrete equations."""

import math

import numpy as np
import pytest

from tiltcopter import Vehicle
from tiltcopter.control import ControllerConfig, PIDGains, attitude_error, initial_state, pid_step
from tiltcopter.control.pid import gain_arrays
from tiltcopter.model.rotations import euler_to_quat, quat_mul
import tiltcopter.errors as tc_errors

ONE = np.ones(6)


def test_proportional_and_integral_closed_form():
    e = np.array([0.1, -0.2, 0.3, 0.01, 0.02, -0.03])
    s = initial_state(e)
    dt = 0.01
    for k in range(1, 6):
        u, s = pid_step(s, e, dt, 2 * ONE, 3 * ONE, 0 * ONE, 0.01 * ONE, np.inf * ONE)
        # constant error: u_k = kp e + ki k dt e (backward rectangle), no derivative
        np.testing.assert_allclose(u, 2 * e + 3 * k * dt * e, rtol=1e-13)


def test_integral_clamps_for_anti_windup():
    e = np.full(6, 1.0)
    s = initial_state(e)
    i_max = 0.05 * ONE
    for _ in range(100):
        u, s = pid_step(s, e, 0.01, 0 * ONE, 2 * ONE, 0 * ONE, 0.01 * ONE, i_max)
    np.testing.assert_allclose(u, 2 * 0.05)
    # once the error reverses, the integral unwinds at once rather than after the excess
    u, s = pid_step(s, -e, 0.01, 0 * ONE, 2 * ONE, 0 * ONE, 0.01 * ONE, i_max)
    np.testing.assert_allclose(s[..., 0:6], 0.04)


def test_filtered_derivative_of_a_ramp_converges_to_its_slope():
    dt, tau, slope = 0.004, 0.02, 1.5
    s = initial_state(np.zeros(6))
    a = tau / (tau + dt)
    for k in range(1, 200):
        u, s = pid_step(s, slope * k * dt * ONE, dt, 0 * ONE, 0 * ONE, ONE, tau * ONE, np.inf * ONE)
        # first-order filter of a step in the raw derivative: slope (1 - a^k)
        np.testing.assert_allclose(u, slope * (1 - a**k), rtol=1e-9)


def test_batched_equals_single():
    rng = np.random.default_rng(0)
    e = rng.normal(size=(5, 6))
    s = initial_state(rng.normal(size=(5, 6)))
    u, s2 = pid_step(s, e, 0.01, ONE, ONE, ONE, 0.02 * ONE, ONE)
    for k in range(5):
        uk, sk = pid_step(s[k], e[k], 0.01, ONE, ONE, ONE, 0.02 * ONE, ONE)
        np.testing.assert_array_equal(u[k], uk)
        np.testing.assert_array_equal(s2[k], sk)


def test_attitude_error_is_the_body_rotation_vector_and_has_no_singularity():
    rng = np.random.default_rng(1)
    for q in [euler_to_quat(0.3, math.pi / 2, -0.7), euler_to_quat(2.0, -1.0, 3.0), np.array([0, 0, 0, 1.0])]:
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        theta = 0.8
        dq = np.r_[math.sin(theta / 2) * n, math.cos(theta / 2)]
        q_ref = quat_mul(q, dq)  # the reference is q rotated by theta about body axis n
        np.testing.assert_allclose(attitude_error(q, q_ref), 2 * math.sin(theta / 2) * n, atol=1e-12)
        # the sign of a quaternion does not matter
        np.testing.assert_allclose(attitude_error(-q, q_ref), attitude_error(q, q_ref), atol=1e-12)
        # and past half a turn it goes the shorter way round
        dq = np.r_[math.sin(2.5) * n, math.cos(2.5)]  # rotation by 5 rad = -1.28 rad
        np.testing.assert_allclose(attitude_error(q, quat_mul(q, dq)), -2 * math.sin(2 * math.pi / 2 - 2.5) * n,
                                   atol=1e-12)


def test_default_gains_place_a_triple_pole():
    """Each axis m e'' = -(kd e' + kp e + ki int e): (s + w)^3 for the default gains."""
    v = Vehicle.from_preset("double-tilt")
    cfg = ControllerConfig.for_vehicle(v, position_bandwidth=2.0, attitude_bandwidth=10.0)
    kp, ki, kd, _, i_max = gain_arrays(cfg)
    inertia = np.r_[np.full(3, v.mass), np.diag(v.arrays.J)]
    w = np.r_[np.full(3, 2.0), np.full(3, 10.0)]
    for j in range(6):
        roots = np.roots([inertia[j], kd[j], kp[j], ki[j]])
        np.testing.assert_allclose(roots, -w[j], rtol=1e-4)
    np.testing.assert_allclose(ki * i_max, np.r_[cfg.position.integral_limit, cfg.attitude.integral_limit])


def test_bad_settings_refused():
    with pytest.raises(tc_errors.InputError, match="PIDGains: .*non-negative"):
        PIDGains(kp=(-1, 0, 0), ki=(0, 0, 0), kd=(0, 0, 0), tau=0.01, integral_limit=(1, 1, 1))
    with pytest.raises(ValueError, match="position_bandwidth"):
        ControllerConfig.for_vehicle(Vehicle.from_preset("double-tilt"), position_bandwidth=0.0)
    with pytest.raises(ValueError, match="end in an axis of 6"):
        initial_state(np.zeros(3))
