"""In-flight faults in the compiled loop: the reference loop's twin, batched equal to single,
the physics of a coasting and a braking motor and of a stuck servo, and the recovery."""

import numpy as np
import pytest

from tiltcopter import Vehicle
from tiltcopter.control.config import AllocationConfig, ControllerConfig
from tiltcopter.engine import ExitStatus, simulate
from tiltcopter.engine.reference import LoopOptions, reference_loop
from tiltcopter.engine.simulate import reference_rows
from tiltcopter.errors import InputError
from tiltcopter.model.rotations import euler_to_quat
from tiltcopter.plant.faults import Fault, fault_events

DT = 1e-3
V = Vehicle.from_preset("double-tilt")
X0 = np.r_[0.0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0]
REF = np.r_[0.1, -0.05, 0.3, euler_to_quat(0.3, 0.1, 0.0)]
RTOL = 1e-10


def close(a, b):
    """As test_engine's: equal to RTOL relative to each column's size (1e-4 of the array's for a
    column that is physically zero)."""
    a, b = np.asarray(a), np.asarray(b)
    col = np.nanmax(np.abs(b), axis=tuple(range(b.ndim - 1)), keepdims=True)
    scale = np.maximum(col, 1e-4 * np.nanmax(np.abs(b))) + 1e-300
    np.testing.assert_allclose(a / scale, b / scale, rtol=0, atol=RTOL)


def compare(vehicle, t_final, faults, *, method="exact", sensors=True, seed=5):
    cfg = ControllerConfig.for_vehicle(vehicle, allocation=AllocationConfig(method=method))
    r = simulate(vehicle, t_final, reference=REF, gains=cfg, sensors=sensors, seeds=seed, log_rate=1000,
                 faults=faults)
    n = int(round(t_final / DT))
    s = vehicle.sensors
    opts = LoopOptions(DT, int(round(1 / (cfg.rate * DT))), int(round(1 / (s.imu.rate_hz * DT))),
                       int(round(1 / (s.pose.rate_hz * DT))), int(np.ceil(s.pose.latency / DT - 1e-9)), 1, sensors,
                       True, True, (-np.inf, 100.0, 100.0, 100.0), True)
    rt, rows = reference_rows(REF, None, 1, X0[None])
    idx = np.searchsorted(rt, np.arange(n + 1) * DT + 1e-9 * DT, side="right") - 1
    out = reference_loop(vehicle, cfg, opts, n, X0, rows[0, idx], True, seed, None,
                         fault_events(faults, vehicle.n_arms, DT))
    assert r.status[0] == out["status"] == ExitStatus.FINISHED
    for name in ("state", "servo", "motor", "commands", "measurement", "reference", "wrench"):
        close(getattr(r, name)[0], out[name])
    return r


def test_coasting_rotor_told_to_the_allocator_equals_reference():
    """Rotor 1's ESC off at 0.05 s, the allocator told 0.03 s later: the loop equals the reference
    step by step, with sensors and noise; the rotor gets no voltage (the E block's from its next
    update at 250 Hz on) and, once told, speed 0."""
    r = compare(V, 0.2, [Fault(1, 0.05, "coast", told_after=0.03)])
    N = V.n_arms
    k_fault, k_told = 50, 80
    assert np.all(r.commands[0, k_fault + 2:, 3 * N + 1] == 0.0) and np.all(r.commands[0, :k_fault, 3 * N + 1] > 0)
    assert np.all(r.commands[0, k_told + 1:, 2 * N + 1] == 0.0) and np.all(r.commands[0, k_fault:k_told, 2 * N + 1] > 0)


def test_braking_motor_and_stuck_servo_with_the_paper_allocator_equal_reference():
    """Rotor 0 braking (0 V) and rotor 2's alpha servo stuck, never told, the paper allocator, the
    true state: the loop equals the reference step by step, and the stuck angle does not move."""
    r = compare(V, 0.15, [Fault(0, 0.04, "brake"), Fault(2, 0.02, "stuck-alpha")], method="paper", sensors=False)
    stuck = r.servo[0, 20:, 2]
    assert np.all(stuck == stuck[0]) and np.ptp(r.commands[0, 20:, 2]) > 1e-3


def test_faulty_vehicles_in_a_batch_equal_their_single_flights():
    """Each vehicle of a batch its own faults (and one none): every result equals the vehicle
    flown alone, and the one without faults equals a flight without the faults argument, bit for bit."""
    faults = [[Fault(0, 0.05, "coast", told_after=0.02)], [], [Fault(3, 0.03, "brake"), Fault(1, 0.06, "stuck-beta")],
              [Fault(2, 0.0, "coast")]]
    vs = [V.replace(body__mass=m) for m in (1.0, 1.02, 0.98, 1.01)]
    many = simulate(vs, 0.12, reference=REF, seeds=[3, 4, 5, 6], faults=faults)
    for b in range(4):
        one = simulate(vs[b], 0.12, reference=REF, seeds=3 + b, faults=faults[b])
        for name in ("state", "servo", "motor", "commands"):
            np.testing.assert_array_equal(getattr(many, name)[b], getattr(one, name)[0])
    plain = simulate(vs[1], 0.12, reference=REF, seeds=4)
    for name in ("state", "servo", "motor", "commands", "measurement"):
        np.testing.assert_array_equal(getattr(many, name)[1], getattr(plain, name)[0])


def test_coasting_motor_spins_down_on_its_friction_and_drag_alone_and_braking_is_faster():
    """ESC off: ``J dw/dt = -c_v w - b w^2`` (no Coulomb friction on this motor), whose solution
    is ``w = a w0 e^(-a t) / (a + (b/J) w0 (1 - e^(-a t)))``, ``a = c_v / J``; shorted windings
    brake harder (``-K_e w / R`` of current)."""
    A = V.arrays
    m = V.arms[0].rotor.motor
    assert m.friction_torque == 0.0
    t_f = 0.1
    coast = simulate(V, 0.5, reference=REF, faults=[Fault(0, t_f, "coast")], log_rate=1000)
    brake = simulate(V, 0.5, reference=REF, faults=[Fault(0, t_f, "brake")], log_rate=1000)
    N = V.n_arms
    k0 = int(round(t_f / DT))
    w = coast.motor[0, k0:, 0]
    t = coast.t[k0:] - t_f
    J = V.arms[0].rotor.spinning_inertia
    a, c = m.viscous_friction / J, A.b[0] / J
    exact = a * w[0] * np.exp(-a * t) / (a + c * w[0] * (1 - np.exp(-a * t)))
    np.testing.assert_allclose(w, exact, rtol=1e-8)
    assert np.all(coast.motor[0, k0:, N] == 0.0) or np.max(np.abs(coast.motor[0, k0 + 1:, N])) < 1e-250
    wb = brake.motor[0, k0:, 0]
    assert wb[-1] < 0.5 * w[-1] and np.all(brake.motor[0, k0 + 1:, N] < 0)


def test_bad_faults_are_refused_with_a_message():
    with pytest.raises(InputError, match="fault kind"):
        Fault(0, 1.0, "explode")
    with pytest.raises(InputError, match="rotor 7 does not exist"):
        simulate(V, 0.01, faults=[Fault(7, 0.0)])
    with pytest.raises(InputError, match="fault time"):
        Fault(0, -1.0)
    with pytest.raises(InputError, match="list of 2 lists"):
        simulate([V, V], 0.01, faults=[[Fault(0, 0.0)]])


def test_one_rotor_lost_untold_at_55_deg_is_held_by_the_feedback_and_the_observer():
    """Rotor 1 coasting from 2.5 s of the 55 deg manoeuvre (the hold), never told: with the
    disturbance observer (force, torque and the actuators' shortfall, 0.2 s each) the vehicle keeps flying, its attitude
    error within 0.1 rad (benchmarks/faults.py gives the table over rotors and times); without a
    fault the same controller tracks within 10 mrad."""
    from tiltcopter.control.config import DisturbanceConfig
    from tiltcopter.metrics import attitude_error_angle
    from tiltcopter.scenario import PaperManoeuvre

    ref = PaperManoeuvre(np.radians(55.0)).sample(DT)
    x0 = np.r_[ref.p_W[0], 0.0, 0.0, 0.0, 1.0, np.zeros(6)]
    cfg = ControllerConfig.for_vehicle(V, allocation=AllocationConfig(method="exact"),
                                       disturbance=DisturbanceConfig(force_time_constant=0.2, torque_time_constant=0.2,
                                                                     actuator_time_constant=0.2))
    r = simulate([V, V], 4.0, reference=[ref, ref], x0=x0, gains=cfg, ground_z=0.0, seeds=[1, 2],
                 faults=[[Fault(1, 2.5, "coast")], []])
    att = [attitude_error_angle(r.state[b, :, 3:7], r.reference[b, :, 9:13]) for b in range(2)]
    assert list(r.status) == [ExitStatus.FINISHED] * 2
    assert np.max(att[1]) < 0.01
    assert 0.03 < np.max(att[0][r.t >= 2.5]) < 0.1 and np.max(att[0][r.t < 2.5]) < 0.01
    assert np.max(r.motor[0, -1, 1]) < 0.5 * np.max(r.motor[0, 0, 1])     # it coasted down


def test_scenario_file_faults_fly_as_simulate_with_them():
    """``[[faults]]`` in a scenario file: the run equals the roll sweep flown with the same faults."""
    from tiltcopter import scenariofile as sf
    from tiltcopter.sweep import roll_sweep

    d = {"reference": {"kind": "paper", "roll_deg": 30.0, "roll_time": 0.3, "hold_time": 0.1, "move_time": 0.3,
                       "settle_time": 0.1}, "faults": [{"rotor": 2, "time": 0.2, "told_after": 0.05}], "seed": 3}
    run = sf.run_scenario(sf.scenario_from_dict(d))
    with pytest.raises(InputError, match="faults"):
        sf.scenario_from_dict({**d, "faults": [{"rotor": 2, "time": 0.2, "kind": "melt"}]})
    man = dict(roll_time=0.3, hold_time=0.1, move_time=0.3, settle_time=0.1)
    _, res = roll_sweep(V, [30.0], [sf._setup(sf.scenario_from_dict(d).controller, 250.0)], seeds=[3], manoeuvre=man,
                        return_results=True, faults=[Fault(2, 0.2, told_after=0.05)])
    (one,) = res.values()
    np.testing.assert_array_equal(run.result.state, one.state)
    assert np.all(run.result.commands[0, 26:, 2 * V.n_arms + 2] == 0.0)
