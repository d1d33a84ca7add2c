"""Numerical faults are contained: bad references and limits refused, a fall is not a finished flight,
and a vehicle that goes non-finite or diverges stops with its reason and time, the others untouched."""

import numpy as np
import pytest

import tiltcopter as tc
from tiltcopter.engine import ExitStatus
from tiltcopter.errors import InputError
from tiltcopter.metrics import json_record
from tiltcopter.sweep import paper_setup, roll_sweep

V = tc.Vehicle.from_preset("double-tilt")
HOVER = np.r_[0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]


@pytest.mark.parametrize("kw, match", [
    (dict(reference=np.r_[np.nan, HOVER[1:]]), "reference"),
    (dict(reference=np.r_[HOVER[:3], 0.0, 0.0, 0.0, 0.0]), "unit norm"),
    (dict(reference=np.r_[HOVER[:3], 0.0, 0.0, 0.0, 2.0]), "unit norm"),
    (dict(reference=np.stack([HOVER] * 3)[None], reference_times=[0.0, 0.2, 0.1]), "increasing"),
    (dict(reference=np.stack([HOVER] * 3)[None], reference_times=[0.0, np.nan, 0.3]), "finite"),
    (dict(reference=np.stack([HOVER] * 2)[None], reference_times=[0.0, np.inf]), "finite"),
    (dict(bound=np.nan), "bound"),
    (dict(max_speed=np.nan), "max_speed"),
    (dict(max_rate=-1.0), "max_rate"),
    (dict(ground_z=np.nan), "ground_z"),
    (dict(dt="x"), "dt"),
])
def test_bad_references_and_limits_refused(kw, match):
    with pytest.raises(InputError, match=match):
        tc.simulate(V, 0.1, x0=np.r_[HOVER, np.zeros(6)], **kw)


def test_t_final_not_finite_refused():
    for t in (np.inf, np.nan, -1.0, "soon"):
        with pytest.raises(InputError, match="t_final"):
            tc.simulate(V, t)


def test_a_fall_is_not_a_finished_flight():
    heavy = V.replace(body__mass=3.0, body__inertia=((0.03, 0, 0), (0, 0.03, 0), (0, 0, 0.05)))  # weight > thrust
    (rec,) = roll_sweep(heavy, [0.0], [paper_setup()], noise=False)
    assert rec["status"] == "hit_ground" and rec["stable"] is False and rec["exit_time_s"] < 9.0
    out = json_record(rec)
    assert out["max_position_error_m"] is None and "hit_ground" in out["null_reasons"]["max_position_error_m"]


def _hover(t, y):
    w = np.sqrt(V.weight / 4 / V.arrays.k[0])
    return np.tile(np.r_[np.full(8, np.pi / 2), np.full(4, w)], (len(y), 1))


def test_a_failing_vehicle_stops_with_reason_and_time_and_leaves_the_others_bit_identical():
    x0 = np.r_[HOVER, np.zeros(6)]
    alone = tc.simulate(V, 0.5, x0=x0, controller=_hover, control_rate=250, sensors=False, seeds=[7])

    def nan_for_second(t, y):
        u = _hover(t, y)
        if t >= 0.2:
            u[1] = np.nan
        return u

    both = tc.simulate([V, V], 0.5, x0=x0, controller=nan_for_second, control_rate=250, sensors=False, seeds=[7, 8])
    status, t_exit = both.exit_status(1)
    assert status in (ExitStatus.NON_FINITE, ExitStatus.DIVERGED) and 0.2 <= t_exit < 0.5
    assert both.exit_status(0) == (ExitStatus.FINISHED, 0.5)
    assert np.isnan(both.state[1, -1]).all() and np.isfinite(both.state[1, both.t <= t_exit - 1e-9]).all()
    for f in ("state", "servo", "motor", "commands", "wrench"):
        assert np.array_equal(getattr(both, f)[0], getattr(alone, f)[0], equal_nan=True), f

    spin = np.r_[HOVER, 0.0, 0.0, 0.0, 80.0, 0.0, 0.0]       # past max_rate at once
    mixed = tc.simulate([V, V], 0.5, x0=np.stack([x0, spin]), controller=_hover, control_rate=250, sensors=False,
                        seeds=[7, 8], max_rate=50.0)
    assert mixed.exit_status(1)[0] == ExitStatus.DIVERGED and mixed.exit_status(1)[1] < 0.05
    assert np.array_equal(mixed.state[0], alone.state[0], equal_nan=True)


def test_a_step_too_large_for_a_dynamic_motor_current_is_refused_not_flown():
    v = V.replace(arms__rotor__motor__current="dynamic")          # L/R = 0.27 ms: RK4 needs dt < 0.75 ms
    x0 = np.r_[HOVER, np.zeros(6)]
    with pytest.raises(InputError, match="too large for a dynamic motor current"):
        tc.simulate(v, 0.1, x0=x0)
    res = tc.simulate(v, 0.1, x0=x0, dt=2.5e-4)
    assert res.exit_status(0) == (ExitStatus.FINISHED, 0.1) and np.isfinite(res.state[0]).all()


def _spin_down(t, y):
    """Rotors vertical and commanded to stop: the vehicle falls."""
    return np.tile(np.r_[np.full(8, np.pi / 2), np.zeros(4)], (len(y), 1))


def test_simulate_alone_does_not_report_a_fall_as_finished():
    x0 = np.r_[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, np.zeros(6)]
    fall = tc.simulate(V, 3.0, x0=x0, controller=_spin_down, control_rate=250, sensors=False)
    assert fall.status[0] == ExitStatus.HIT_GROUND
    # it cannot reach the ground (1 m below the start) sooner than in free fall from rest
    assert np.sqrt(2 * 1.0 / V.gravity) <= fall.exit_time[0] < 3.0
    logged = np.isfinite(fall.state[0, :, 2])
    assert np.all(fall.state[0, logged, 2] >= -1.0)
    # the documented way out of the ground: the same fall, flown to the end
    through = tc.simulate(V, 3.0, x0=x0, controller=_spin_down, control_rate=250, sensors=False, ground_z=None)
    assert through.status[0] == ExitStatus.FINISHED and through.state[0, -1, 2] < -5.0
    # the ground lies below the lowest start: the same fall from 10 m up stops after the same time
    high = tc.simulate(V, 3.0, x0=np.r_[0.0, 0.0, 10.0, x0[3:]], controller=_spin_down, control_rate=250,
                       sensors=False)
    assert high.status[0] == ExitStatus.HIT_GROUND and high.exit_time[0] == fall.exit_time[0]


def test_the_default_ground_leaves_a_flight_above_it_bit_identical():
    x0 = np.r_[HOVER, np.zeros(6)]
    ref = np.r_[0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 1.0]          # a descent of 0.5 m: stays above the ground
    a = tc.simulate(V, 1.0, x0=x0, reference=ref, seeds=[3])
    b = tc.simulate(V, 1.0, x0=x0, reference=ref, seeds=[3], ground_z=None)
    assert a.status[0] == b.status[0] == ExitStatus.FINISHED
    for name in ("state", "servo", "motor", "commands", "measurement", "reference", "wrench"):
        assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), name


def test_a_ground_that_is_not_a_height_is_refused():
    for bad in ("floor", True, np.inf):
        with pytest.raises(InputError, match="ground_z.*below_start"):
            tc.simulate(V, 0.1, ground_z=bad)
