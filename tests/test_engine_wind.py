"""Wind in the compiled loop: a wind per vehicle of a batch, and roll_sweep taking wind."""

import numpy as np
import pytest

from tiltcopter import Vehicle
from tiltcopter.engine import simulate
from tiltcopter.plant.wind import Wind
from tiltcopter.sweep import roll_sweep, tuned_setup

V = Vehicle.from_preset("double-tilt")
REF = np.r_[0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
X0 = np.r_[REF, np.zeros(6)]
GUST = Wind(mean_W=(4.0, 1.0, 0.0), turbulence="dryden", ramp_time=0.1)
MODERATE = Wind(turbulence="dryden", intensity="moderate")


def test_each_vehicle_flies_its_own_wind_as_it_would_alone():
    fields = ("state", "servo", "motor", "commands", "measurement", "wrench")
    batch = simulate([V] * 3, 0.3, x0=X0, reference=REF, seeds=[4, 5, 6], wind=[None, GUST, MODERATE])
    for i, w in ((0, None), (1, GUST), (2, MODERATE)):
        alone = simulate(V, 0.3, x0=X0, reference=REF, seeds=4 + i, wind=w)
        for f in fields:
            assert np.array_equal(getattr(batch, f)[i], getattr(alone, f)[0], equal_nan=True), (i, f)
    calm = simulate(V, 0.3, x0=X0, reference=REF, seeds=5)
    assert not np.array_equal(batch.state[1], calm.state[0])


def test_wind_list_of_the_wrong_length_is_refused():
    with pytest.raises(ValueError, match="one per vehicle"):
        simulate([V] * 3, 0.01, x0=X0, reference=REF, wind=[GUST, GUST])


def test_roll_sweep_takes_a_wind_per_set_point():
    short = dict(roll_time=0.4, hold_time=0.1, move_time=0.4, settle_time=0.1)
    kw = dict(rolls_deg=[0.0, 30.0], setups=[tuned_setup("exact")], manoeuvre=short, noise=False)
    calm = roll_sweep(V, **kw)
    windy = roll_sweep(V, wind=[None, Wind(mean_W=(8.0, 0.0, 0.0))], **kw)
    assert windy[0]["max_position_error_m"] == calm[0]["max_position_error_m"]
    assert windy[1]["max_position_error_m"] > calm[1]["max_position_error_m"] + 1e-3


def test_the_result_carries_the_wind_the_plant_flew_in():
    """A ramping mean alone: ``min(t / ramp, 1) mean`` exactly.  In turbulence: the logged wind is
    the one the plant's drag was made of — the aerodynamic force in the logged wrench (less the
    rotors' force at the logged servo angles and motor speeds) equals the hull's and the rotors'
    drag of the airspeed from the logged state and wind."""
    from tiltcopter.model.kinematics import rotor_forces
    from tiltcopter.plant.aero import aero_params, aero_wrench, airspeed_B, rotor_drag_wrench

    ramp = Wind(mean_W=(3.0, -2.0, 0.5), ramp_time=0.2)
    r = simulate([V] * 2, 0.5, x0=X0, reference=REF, seeds=[1, 2], wind=[ramp, GUST], log_rate=100.0)
    assert r.wind.shape == (2, len(r.t), 3)
    np.testing.assert_allclose(r.wind[0], np.minimum(r.t / 0.2, 1.0)[:, None] * np.array([3.0, -2.0, 0.5]),
                               rtol=0, atol=1e-15)
    st, N = r.state[1], V.n_arms
    F_rot = rotor_forces(V, r.servo[1, :, :N], r.servo[1, :, 2 * N:3 * N], r.motor[1, :, :N]).sum(axis=-2)
    v_air, ap = airspeed_B(st[:, 7:10], st[:, 3:7], r.wind[1]), aero_params(V)
    F_aero = aero_wrench(v_air, ap, None, omega_B=st[:, 10:13])[0] + rotor_drag_wrench(
        V, r.servo[1, :, :N], r.servo[1, :, 2 * N:3 * N], r.motor[1, :, :N], v_air, st[:, 10:13], ap)[0]
    np.testing.assert_allclose(r.wrench[1, :, :3] - F_rot, F_aero, rtol=0, atol=1e-9)
    assert np.ptp(r.wind[1, :, 1]) > 0.05       # the gusts vary
