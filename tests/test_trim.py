"""Trim: least-power hover at an attitude (paper Sec. 2.4), or the reason there is none."""

import math

import numpy as np
import pytest

import tiltcopter
from tiltcopter import Vehicle, rotor_wrench
from tiltcopter.control import TrimConfig

V = {name: Vehicle.from_preset(name) for name in ("double-tilt", "single-tilt", "traditional")}


def momentum_power(v, thrusts):
    d = np.array([a.rotor.diameter for a in v.arms])
    return float(np.sum(np.abs(thrusts) ** 1.5 / np.sqrt(2 * 1.225 * np.pi * d**2 / 4)))


def check_hovers(v, r, roll, pitch, yaw):
    """The result's inputs, through the model, balance gravity at that attitude."""
    R = tiltcopter.model.rotations.quat_to_rot(tiltcopter.model.rotations.euler_to_quat(roll, pitch, yaw))
    F, M = rotor_wrench(v, r.alpha, r.beta, r.omega)
    np.testing.assert_allclose(F, v.weight * R[2, :], atol=1e-9)
    np.testing.assert_allclose(M, 0.0, atol=1e-9)
    A = v.arrays
    assert np.all((r.alpha >= A.alpha_min - 1e-12) & (r.alpha <= A.alpha_max + 1e-12))
    assert np.all((r.beta >= A.beta_min - 1e-12) & (r.beta <= A.beta_max + 1e-12))
    assert np.all((r.omega >= 0) & (r.omega <= A.max_speed))


def test_traditional_level_hover_is_mg_over_four_per_rotor():
    v = V["traditional"]
    r = tiltcopter.trim(v, 0.0, 0.0, 0.0)
    assert r.feasible
    np.testing.assert_allclose(r.thrust, v.weight / 4, rtol=1e-9)
    np.testing.assert_allclose(r.omega, math.sqrt(v.weight / 4 / v.arrays.k[0]), rtol=1e-9)
    check_hovers(v, r, 0.0, 0.0, 0.0)


@pytest.mark.parametrize("roll_deg, pitch_deg, yaw_deg", [(45, 0, 0), (-30, 20, 70), (0, 60, -10)])
def test_double_tilt_hovers_tilted_with_total_thrust_mg(roll_deg, pitch_deg, yaw_deg):
    """Sec. 2.4: every rotor along gravity, so total thrust equals the weight and power is level-hover power."""
    v = V["double-tilt"]
    angles = [math.radians(x) for x in (roll_deg, pitch_deg, yaw_deg)]
    r = tiltcopter.trim(v, *angles)
    assert r.feasible
    np.testing.assert_allclose(r.total_thrust, v.weight, rtol=1e-7)
    # equal thrusts minimise sum T^1.5 at a given sum: the global optimum in closed form
    np.testing.assert_allclose(r.power, momentum_power(v, np.full(4, v.weight / 4)), rtol=1e-7)
    np.testing.assert_allclose(r.power, momentum_power(v, r.thrust), rtol=1e-12)
    check_hovers(v, r, *angles)


def test_single_tilt_at_roll_30_pays_extra_thrust():
    """Sec. 2.4: the rotors that cannot tilt into the roll fight the others, so total thrust > mg."""
    v = V["single-tilt"]
    roll = math.radians(30)
    r = tiltcopter.trim(v, roll, 0.0, 0.0)
    assert r.feasible
    check_hovers(v, r, roll, 0.0, 0.0)
    assert r.total_thrust > 1.01 * v.weight
    # yet less than holding the whole roll with the two tilting rotors alone (beta = 90 - phi, F_T2 = 0)
    # would need with the torque they then cannot balance: bounded by the weight over cos(roll)
    assert r.total_thrust < v.weight / math.cos(roll)


def test_traditional_cannot_hover_tilted_and_reports_the_residual():
    v = V["traditional"]
    roll = math.radians(10)
    r = tiltcopter.trim(v, roll, 0.0, 0.0)
    assert not r.feasible
    assert "no hover" in r.message
    # thrust stays along body z; vertical force is served first (the documented priority), so
    # sum T = m g / cos(roll) and the net force left is horizontal, m g tan(roll)
    R = tiltcopter.model.rotations.quat_to_rot(tiltcopter.model.rotations.euler_to_quat(roll, 0.0, 0.0))
    net_W = R @ r.residual_force
    np.testing.assert_allclose(net_W[2], 0.0, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(net_W), v.weight * math.tan(roll), rtol=1e-6)
    np.testing.assert_allclose(r.total_thrust, v.weight / math.cos(roll), rtol=1e-6)
    np.testing.assert_allclose(r.residual_torque, 0.0, atol=1e-9)
    for x in (r.alpha, r.beta, r.omega):
        assert np.all(np.isfinite(x))


def test_double_tilt_upside_down_is_out_of_its_joint_limits():
    """With both joints in [0, 180] deg a rotor cannot thrust below its arm plane."""
    v = V["double-tilt"]
    r = tiltcopter.trim(v, math.radians(120), 0.0, 0.0)
    assert not r.feasible
    wide = v.replace(arms__alpha__min=-math.pi, arms__alpha__max=2 * math.pi)
    r2 = tiltcopter.trim(wide, math.radians(120), 0.0, 0.0)
    assert r2.feasible
    np.testing.assert_allclose(r2.total_thrust, wide.weight, rtol=1e-7)


def test_three_rotors_hold_the_double_tilt():
    """Paper Sec. 3.2: one rotor off, the other three hold the hover within the limits."""
    v = V["double-tilt"]
    r = tiltcopter.trim(v, 0.0, 0.0, 0.0, config=TrimConfig(active=(True, True, False, True)))
    assert r.feasible and r.omega[2] == 0
    check_hovers(v, r, 0.0, 0.0, 0.0)
    # with one rotor fewer, the power can only grow
    assert r.power > tiltcopter.trim(v, 0.0, 0.0, 0.0).power


def test_bad_angles_refused():
    with pytest.raises(ValueError, match="roll must be a finite angle"):
        tiltcopter.trim(V["double-tilt"], math.nan, 0.0, 0.0)
    with pytest.raises(ValueError, match="active must list 4"):
        tiltcopter.trim(V["double-tilt"], 0.0, 0.0, 0.0, config=TrimConfig(active=(True,)))


def test_binding_joint_limits_still_hover_at_a_power_cost():
    """alpha limited to [0, 100] deg: at roll -20 deg the x-arm rotors cannot lean far enough."""
    v = V["double-tilt"].replace(arms__alpha__max=math.radians(100))
    roll = math.radians(-20)
    r = tiltcopter.trim(v, roll, 0.0, 0.0)
    assert r.feasible
    assert "angle limits active" in r.message
    check_hovers(v, r, roll, 0.0, 0.0)
    assert np.max(r.alpha) > math.radians(100) - 1e-9  # a limit binds
    free = tiltcopter.trim(V["double-tilt"], roll, 0.0, 0.0)
    assert r.power > free.power * (1 + 1e-6)


def test_trim_reports_its_servo_and_thrust_margins():
    """Level hover: every rotor lifts a quarter of the weight, so the thrust margin is
    ``k w_max^2 - m g / 4`` (closed form) and the joints sit away from their stops; at a roll of
    90 deg trim is feasible only with a joint on its stop: no servo margin left."""
    v = Vehicle.from_preset("double-tilt")
    level = tiltcopter.trim(v, 0.0, 0.0)
    k, w_max = float(v.arrays.k[0]), float(v.arrays.max_speed[0])
    assert level.feasible
    assert level.thrust_margin == pytest.approx(k * w_max ** 2 - v.weight / 4, rel=1e-6)
    assert level.servo_margin > 0.1
    edge = tiltcopter.trim(v, math.radians(90.0), 0.0)
    assert edge.feasible and abs(edge.servo_margin) < 1e-6 < level.servo_margin
    assert np.isfinite(edge.thrust_margin) and edge.thrust_margin > 0


@pytest.mark.parametrize("roll_deg", [30.0, -70.0, 85.0])
def test_servo_margin_of_a_pure_roll_is_the_travel_left_past_the_roll(roll_deg):
    """Double tilt at roll phi: every rotor along gravity, so the joints of the rotors on the
    roll axis turn by phi from their rest (pi/2, travel 0..pi): margin ``pi/2 - |phi|`` exactly;
    the total thrust margin is ``N k w_max^2 - m g`` at any attitude (the thrust is m g)."""
    v = Vehicle.from_preset("double-tilt")
    r = tiltcopter.trim(v, math.radians(roll_deg), 0.0)
    assert r.feasible
    assert r.servo_margin == pytest.approx(math.radians(90.0 - abs(roll_deg)), abs=1e-7)
    assert r.servo_margins.shape == (4,) and r.servo_margin == np.min(r.servo_margins)
    k, w_max = float(v.arrays.k[0]), float(v.arrays.max_speed[0])
    assert r.total_thrust_margin == pytest.approx(4 * k * w_max ** 2 - v.weight, rel=1e-7)
    assert r.servo_rate_margin == 5.5116                       # the HS-311's rate: a hover needs none of it
    assert r.has_margin() is (90.0 - abs(roll_deg) >= 5.0)     # 85 deg: exactly the 5 deg threshold


def test_margin_threshold_refuses_with_the_reason():
    v = Vehicle.from_preset("double-tilt")
    r = tiltcopter.trim(v, math.radians(88.0), 0.0)
    assert r.feasible and not r.has_margin()
    assert "servo travel margin 2.00 deg" in r.margin_reason() and "below 5 deg" in r.margin_reason()
    assert r.has_margin(servo=math.radians(1.0))
    # a thrust threshold above what the rotors have left refuses even level hover, naming the rotor
    level = tiltcopter.trim(v, 0.0, 0.0)
    assert level.has_margin() and level.margin_reason() == ""
    too_much = level.thrust_margin / level.weight_per_rotor + 0.01
    assert not level.has_margin(thrust=too_much) and "thrust margin 3.551 N" in level.margin_reason(thrust=too_much)
    trad = tiltcopter.trim(V["traditional"], 0.0, 0.0)
    assert trad.servo_margin == math.inf and trad.servo_rate_margin == math.inf and trad.has_margin()
