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


def compare(vehicle, t_final, faults, *, method="exact", sensors=True, seed=5, faults_config=None, reference=REF,
            disturbance=None):
    cfg = ControllerConfig.for_vehicle(vehicle, allocation=AllocationConfig(method=method), faults=faults_config,
                                       disturbance=disturbance)
    r = simulate(vehicle, t_final, reference=reference, gains=cfg, sensors=sensors, seeds=seed, log_rate=1000,
                 faults=faults)
    n = int(round(t_final / DT))
    s = vehicle.sensors
    opts = LoopOptions(DT, int(round(1 / (cfg.rate * DT))), int(round(1 / (s.imu.rate_hz * DT))),
                       int(round(1 / (s.pose.rate_hz * DT))), int(np.ceil(s.pose.latency / DT - 1e-9)), 1, sensors,
                       True, True, (-np.inf, 100.0, 100.0, 100.0), True)
    rt, rows = reference_rows(reference, None, 1, X0[None])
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


# ---- a failed rotor detected and held (control.config.FaultConfig) -------------------------------
@pytest.mark.parametrize("observer", [False, True], ids=["no-observer", "observer"])
def test_detected_failure_and_the_present_state_allocation_equal_reference(observer):
    """Rotor 2 coasting from 0.05 s of a hover, never told, the detector on (30 rad/s): the loop
    equals the reference step by step with sensors and noise (the detector, the slowed attitude
    gains and the allocation from the present state alike; with the observer, its torque estimate
    and the actuators' shortfall once out, against the torque the allocation was asked for); the
    detector takes out rotor 2 alone, whose speed command is 0 from then on, within 40 ms."""
    from tiltcopter.control.config import DisturbanceConfig, FaultConfig

    dob = DisturbanceConfig(force_time_constant=0.05, torque_time_constant=0.02) if observer else None
    r = compare(V, 0.25, [Fault(2, 0.05, "coast")], faults_config=FaultConfig(speed_deficit=30.0,
                                                                              shortfall_time_constant=0.05),
                reference=np.r_[X0[:7]], disturbance=dob)
    N = V.n_arms
    zero = r.commands[0, :, 2 * N:3 * N] == 0.0
    k_out = int(np.argmax(zero[:, 2]))
    assert 50 < k_out <= 90 and np.all(zero[k_out:, 2]) and not np.any(zero[:, [0, 1, 3]])


def test_actuator_shortfall_once_out_is_against_the_torque_the_allocation_was_asked_for():
    """A rotor out (told) with the observer: the shortfall filters at ``FaultConfig.shortfall_time_constant``
    and, from the step after the first present-state allocation, compares the rotors' torque at the
    actuators with the torque that allocation was asked for (``ControllerState.demand``), not with
    its commands, which hold the out rotor at speed 0 while it still coasts (its share, taken
    from the demand, would be counted twice)."""
    from tiltcopter.control.config import DisturbanceConfig, FaultConfig
    from tiltcopter.control.controller import Controller, Reference
    from tiltcopter.model.kinematics import rotor_forces, rotor_moments

    cfg = ControllerConfig.for_vehicle(V, allocation=AllocationConfig(method="exact"),
                                       disturbance=DisturbanceConfig(force_time_constant=0.2, torque_time_constant=0.2),
                                       faults=FaultConfig(shortfall_time_constant=0.1))
    ctl = Controller(V, cfg, active=[True, False, True, True])
    q = euler_to_quat(0.2, 0.1, 0.0)
    x = np.r_[np.zeros(3), q, np.zeros(6)]
    ref = Reference(np.zeros(3), q)
    s = ctl.initial_state(x, ref, omega=np.full(4, 400.0))
    act = (s.alpha, s.beta, s.omega)
    _, s0 = ctl.step(s, x, ref, actuators=act)
    assert s0.demand is not None and s0.omega[1] == 0.0
    act = (s0.alpha, s0.beta, np.array([s0.omega[0], 380.0, s0.omega[2], 0.9 * s0.omega[3]]))   # rotor 1 coasting
    f_B = rotor_forces(V, *act).sum(axis=0) / V.mass
    _, s1 = ctl.step(s0, x, ref, actuators=act, specific_force=f_B)
    a_A = cfg.faults.shortfall_coefficient(cfg.period)
    assert a_A == pytest.approx(0.1 / 0.104) and cfg.disturbance.actuator_coefficient(cfg.period) == 1.0
    M_rot = rotor_moments(V, *act).sum(axis=0)
    np.testing.assert_allclose(s1.dob[15:18], (1.0 - a_A) * (M_rot - s0.demand), rtol=1e-12, atol=1e-15)
    wrong = (1.0 - a_A) * (M_rot - rotor_moments(V, s0.alpha, s0.beta, s0.omega).sum(axis=0))
    assert np.linalg.norm(s1.dob[15:18] - wrong) > 1e-3        # the coasting rotor's torque, not counted again


def _manoeuvre_batch():
    """The paper's manoeuvre (9 s), one batch: fault-free flights at 0, 30 and 55 deg (two seeds
    each, with and without the disturbance observer), and five failures, never told or told, each
    flown with the failed-rotor handling (detector at 30 rad/s, the present-state allocation, the
    slowed attitude gains) and without it (the exact allocation of the demand with the healthy
    gains once the rotor is out)."""
    from tiltcopter.control.config import DisturbanceConfig, FaultConfig
    from tiltcopter.scenario import PaperManoeuvre

    refs = {roll: PaperManoeuvre(np.radians(roll)).sample(DT) for roll in (0.0, 30.0, 55.0)}
    dob = DisturbanceConfig(force_time_constant=0.2, torque_time_constant=0.2)
    on = FaultConfig(speed_deficit=30.0)
    off = FaultConfig(speed_deficit=30.0, present_state=False, attitude_slowdown=1.0)
    cfg = {(d, f): ControllerConfig.for_vehicle(V, allocation=AllocationConfig(method="exact"),
                                                disturbance=dob if d else DisturbanceConfig(), faults=f)
           for d in (True, False) for f in (on, off)}
    cases = [(55.0, 1, 0.5, None), (55.0, 0, 2.5, None), (55.0, 3, 4.5, None), (0.0, 2, 5.5, None), (55.0, 2, 6.5, 0.05)]
    rows = [(roll, None, None, None, d, on) for roll in refs for d in (True, False) for _ in range(2)]
    rows += [(roll, i, t, told, True, f) for f in (on, off) for roll, i, t, told in cases]
    faults = [[] if i is None else [Fault(i, t, "coast", told_after=told)] for _, i, t, told, _, _ in rows]
    x0 = np.r_[refs[0.0].p_W[0], 0.0, 0.0, 0.0, 1.0, np.zeros(6)]
    r = simulate([V] * len(rows), 9.0, reference=[refs[row[0]] for row in rows], x0=x0, ground_z=0.0,
                 gains=[cfg[(d, f)] for *_, d, f in rows], faults=faults, seeds=list(range(10, 10 + len(rows))),
                 log_rate=1000)
    return rows, r, on


@pytest.fixture(scope="module")
def manoeuvre_batch():
    return _manoeuvre_batch()


def test_a_failed_rotor_is_detected_within_40_ms_and_no_healthy_rotor_ever(manoeuvre_batch):
    """The detector (30 rad/s of speed deficit; a healthy motor's stays below 8 rad/s over the
    manoeuvre with noisy sensors) takes the failed rotor out within 40 ms of its failure and
    nothing else: no rotor of a fault-free flight, at any roll, with or without the observer."""
    from tiltcopter.metrics import attitude_error_angle

    rows, r, on = manoeuvre_batch
    N = V.n_arms
    for b, (roll, i, t, told, _, f) in enumerate(rows):
        zero = r.commands[b, :, 2 * N:3 * N] == 0.0
        if f is not on:
            continue
        if i is None:
            assert not np.any(zero), (roll, b)
            att = attitude_error_angle(r.state[b, :, 3:7], r.reference[b, :, 9:13])
            assert r.status[b] == ExitStatus.FINISHED and np.max(att) < 0.01
            continue
        k = int(np.argmax(zero[:, i]))
        assert np.all(zero[k:, i]) and not np.any(np.delete(zero, i, axis=1))
        assert 0.0 < r.t[k] - t <= (told if told is not None else 0.04) + 1e-9


def test_one_rotor_lost_is_held_within_35_mrad_where_the_exact_allocation_loses_it(manoeuvre_batch):
    """Five failures of the 55 and 0 deg manoeuvres (rolling, holding, along the line; detected or
    told after 50 ms): with the failed-rotor handling every vehicle finishes, its attitude error
    after the failure within 35 mrad (27 mrad at worst here, with the joints overdriven and the
    gains slowed to 0.65; 30 at 0.6; 39 with the joints commanded to the targets themselves;
    benchmarks/faults.py's 64 failures, detected, 28 mrad)
    and its position error within 30 mm; with the exact allocation of the demand and the healthy
    gains once the rotor is out, some are lost."""
    from tiltcopter.metrics import attitude_error_angle

    rows, r, on = manoeuvre_batch
    held, other = [], []
    for b, (roll, i, t, told, _, f) in enumerate(rows):
        if i is None:
            continue
        att = attitude_error_angle(r.state[b, :, 3:7], r.reference[b, :, 9:13])
        pos = np.linalg.norm(r.state[b, :, 0:3] - r.reference[b, :, 0:3], axis=1)
        ok = r.status[b] == ExitStatus.FINISHED and np.nanmax(att[r.t >= t]) <= 0.035
        (held if f is on else other).append((ok, np.nanmax(pos)))
        if f is on:
            assert ok and np.nanmax(pos) < 0.03, (roll, i, t, np.nanmax(att[r.t >= t]))
    assert len(held) == len(other) == 5 and sum(ok for ok, _ in other) <= 3


def test_stuck_servo_detected_by_its_angle_deficit_and_its_speed_held_equal_reference():
    """Rotor 2's alpha servo stuck at 0.02 s of a step of 0.1 m sideways (which the rotors' tilts
    make), never told, the detector's angle deficit at 0.05 rad: the loop equals the reference step
    by step with sensors and noise (the detector, its joints' angles of the update before, taking
    rotor 2 out; its speed command held from then on; the others' joints overdriven by the
    present-state allocation); before, its speed command moved, and the others' do after."""
    from tiltcopter.control.config import FaultConfig

    r = compare(V, 0.25, [Fault(2, 0.02, "stuck-alpha")], reference=np.r_[0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 1.0],
                faults_config=FaultConfig(speed_deficit=30.0, angle_deficit=0.05))
    N = V.n_arms
    w = r.commands[0, :, 2 * N:3 * N]
    held = np.flatnonzero(np.diff(w[:, 2]) != 0.0)[-1] + 1       # the last step its command changed
    assert 20 <= held < 40 and w[held, 2] > 400.0 and np.ptp(w[:held, 2]) > 0.1
    assert np.all(np.ptp(w[held:, [0, 1, 3]], axis=0) > 1.0) and np.all(w > 0.0)
    # out from the update after: its angles commanded where they are (the present-state allocation's)
    assert np.all(r.commands[0, held + 4:, 2] == r.servo[0, held + 4:, 2])


def _failures_55_deg():
    """Braking motors and stuck servos of the 55 deg manoeuvre that the handling of a rotor out
    without its new parts loses (a 5 s batch): braking flown with the joints' overdrive and the
    reaction feed-forward and with neither (``joint_overdrive`` 5 or 1, ``reaction_feedforward``);
    stuck servos with and without the angle deficit."""
    from tiltcopter.control.config import DisturbanceConfig, FaultConfig
    from tiltcopter.scenario import PaperManoeuvre

    ref = PaperManoeuvre(np.radians(55.0)).sample(DT)
    dob = DisturbanceConfig(force_time_constant=0.2, torque_time_constant=0.2)

    def cfg(**kw):
        return ControllerConfig.for_vehicle(V, allocation=AllocationConfig(method="exact"), disturbance=dob,
                                            faults=FaultConfig(speed_deficit=30.0, **kw))

    brake = {"both": dict(joint_overdrive=5.0), "neither": dict(joint_overdrive=1.0, reaction_feedforward=False)}
    stuck = {"both": dict(angle_deficit=0.2), "neither": dict(angle_deficit=None)}
    cases = [(Fault(1, 1.5, "brake"), brake), (Fault(3, 2.5, "brake"), brake),
             (Fault(0, 0.5, "stuck-alpha"), stuck), (Fault(1, 0.5, "stuck-beta"), stuck)]
    rows = [(f, "brake" if opts is brake else "stuck", on) for f, opts in cases for on in opts]
    gains = [cfg(**(brake if kind == "brake" else stuck)[on]) for _, kind, on in rows]
    x0 = np.r_[ref.p_W[0], 0.0, 0.0, 0.0, 1.0, np.zeros(6)]
    r = simulate([V] * len(rows), 5.0, reference=[ref] * len(rows), x0=x0, ground_z=0.0, gains=gains,
                 faults=[[f] for f, _, _ in rows], seeds=list(range(40, 40 + len(rows))))
    return rows, r


def test_braking_motor_and_stuck_servo_at_55_deg_are_held_where_the_handling_without_them_loses_them():
    """55 deg: two braking motors that tumble with neither the joints' overdrive nor the reaction
    feed-forward fly with both, the attitude error after the failure within 200 mrad (the braked
    rotor stops in some 80 ms: its spin's momentum, 0.02 N m s, and the others' spin-up reach the
    body as a yaw impulse the servos meet only at their rate limit: 168 and 152 mrad here; with
    neither 403 mrad and a crash); two servos stuck early in the roll, which tumble or crash
    untreated, are held within 30 mrad (their rotors out for the angle deficit, their speed held
    and their drag torque fed forward: 27 and 18 mrad here, 26 at worst of the benchmark's 64
    stuck servos; untreated 1.2 rad and a crash)."""
    from tiltcopter.metrics import attitude_error_angle

    rows, r = _failures_55_deg()
    for b, (f, kind, on) in enumerate(rows):
        att = attitude_error_angle(r.state[b, :, 3:7], r.reference[b, :, 9:13])
        peak = np.nanmax(att[r.t >= f.time])
        if on != "neither":
            assert r.status[b] == ExitStatus.FINISHED and peak <= (0.2 if kind == "brake" else 0.03), (f, on, peak)
        else:
            assert r.status[b] == ExitStatus.HIT_GROUND or peak > 0.3, (f, peak, r.status[b])


def test_present_fit_is_the_weighted_least_squares_and_present_solve_the_weighted_minimum_norm():
    """``present_fit`` with no thrust at a bound equals the weighted least-squares solution
    (torque and force along up weighted ``pw``), with one at its bound the rest fit what it leaves;
    ``present_solve`` equals ``M^-1 A^T (A M^-1 A^T)^-1 r`` for ``M_i = d d^T + turn (I - d d^T)``;
    ``coast_wrench`` is a rotor's force and its lever's moment, without its drag torque."""
    from tiltcopter.control import allocation as al

    g = al.RotorGeometry(V)
    n = g.n
    lever = g.levers(g.alpha_fixed, g.beta_fixed)
    geo = al.limit_geometry(g, lever).tolist()
    rng = np.random.default_rng(4)
    s = 1.0 / g.l_ref
    for trial in range(20):
        a = np.radians(rng.uniform(40, 140, n))
        b = np.radians(rng.uniform(40, 140, n))
        wc2 = [1.0] * n
        if trial % 2:
            wc2[trial % n] = 0.0
        u = rng.normal(size=3)
        u /= np.linalg.norm(u)
        pw = 20.0
        cols = np.stack([np.r_[g.R_BA[i] @ al._direction(a[i], b[i]),
                               s * np.cross(lever[i], g.R_BA[i] @ al._direction(a[i], b[i]))
                               + s * g.c[i] * g.R_BA[i] @ al._direction(a[i], b[i])] for i in range(n)], axis=1)
        on = np.array(wc2) > 0
        Q = np.zeros((6, 6))
        Q[:3, :3] = np.eye(3) + (pw - 1.0) * np.outer(u, u)
        Q[3:, 3:] = pw * np.eye(3)
        T_mid = np.full(n, 2.0)
        w = np.concatenate([cols[:3] @ T_mid, cols[3:] @ T_mid / s]) + 0.3 * rng.normal(size=6)
        Sw = np.r_[w[:3], s * w[3:]]
        T, W = [0.0] * n, [0.0] * al.pf_fields(n)
        al.present_fit(geo, n, wc2, a.tolist(), b.tolist(), *u, pw, s, w.tolist(), T, W)
        T = np.array(T)
        x = np.linalg.lstsq(Q @ cols[:, on], Q @ Sw, rcond=None)[0]
        if np.all((x >= 0) & (x <= g.thrust_max[on])):
            np.testing.assert_allclose(T[on], x, rtol=1e-6, atol=1e-6)
        else:
            hit = on & ((T <= 0.0) | (T >= g.thrust_max))
            assert hit.any() and np.all((T >= 0) & (T <= g.thrust_max))
            free = on & ~hit
            rest = Sw - cols[:, hit] @ T[hit]
            y = np.linalg.lstsq(Q @ cols[:, free], Q @ rest, rcond=None)[0]
            if np.all((y >= 0) & (y <= g.thrust_max[free])):
                np.testing.assert_allclose(T[free], y, rtol=1e-6, atol=1e-6)
        assert np.all(T[~on] == 0.0)
        # the turn-weighted minimum norm, in the arm frames
        turn = 25.0
        F, W48 = [0.0] * (3 * n), [0.0] * 48
        al.present_solve(geo, n, wc2, a.tolist(), b.tolist(), turn, s, Sw.tolist(), W48, F)
        A = np.zeros((6, 3 * n))
        Minv = np.zeros((3 * n, 3 * n))
        for i in range(n):
            R = g.R_BA[i]
            A[:3, 3 * i:3 * i + 3] = R
            A[3:, 3 * i:3 * i + 3] = s * (np.cross(lever[i][:, None].T, R.T).T + g.c[i] * R)
            d = al._direction(a[i], b[i])
            Minv[3 * i:3 * i + 3, 3 * i:3 * i + 3] = wc2[i] * (np.outer(d, d) + (np.eye(3) - np.outer(d, d)) / turn)
        z = Minv @ A.T @ np.linalg.solve(A @ Minv @ A.T, Sw)
        np.testing.assert_allclose(F, z, rtol=1e-9, atol=1e-9 * np.max(np.abs(z)))
        np.testing.assert_allclose(A @ np.array(F), Sw, atol=1e-9)
        # a coasting rotor's wrench
        wl = w.tolist()
        Tc = [0.0] * n
        Tc[0] = 1.7
        al.coast_wrench(geo, n, [0.0] + [1.0] * (n - 1), a.tolist(), b.tolist(), Tc, wl)
        F0 = 1.7 * g.R_BA[0] @ al._direction(a[0], b[0])
        np.testing.assert_allclose(w - np.array(wl), np.r_[F0, np.cross(lever[0], F0)], atol=1e-14)


def test_present_state_allocation_at_its_own_angles_gives_the_demanded_wrench():
    """Rotor 0 out and coasting: the allocation's thrusts fitted at the angles it chose before
    give, at those angles, exactly the demand less the coasting rotor's wrench (the servos have
    arrived: the fit is the exact allocation there); a bad fault setting is refused with its name."""
    from tiltcopter.control.allocation import ExactAllocator
    from tiltcopter.control.config import FaultConfig

    alloc = ExactAllocator(V, AllocationConfig(method="exact"))
    g = alloc.geo
    act = np.array([False, True, True, True])
    F_B, M_B = np.array([0.4, -0.3, 9.9]), np.array([0.02, -0.05, 0.01])
    a0, b0 = np.full(4, np.pi / 2), np.full(4, np.pi / 2)
    w_coast = np.array([300.0, 0.0, 0.0, 0.0])
    first = alloc.allocate_present(F_B, M_B, a0, b0, w_coast, act, np.array([0.0, 0.0, 1.0]), 30.0, 30.0)
    assert first.within_limits and first.omega[0] == 0.0
    a1, b1 = first.alpha.copy(), first.beta.copy()
    a1[0], b1[0] = a0[0], b0[0]
    again = alloc.allocate_present(F_B, M_B, a1, b1, w_coast, act, np.array([0.0, 0.0, 1.0]), 30.0, 30.0)
    F, M = g.wrench(a1, b1, np.r_[g.k[0] * 300.0 ** 2, again.thrust[1:]])
    F0 = g.k[0] * 300.0 ** 2 * g.R_BA[0] @ np.array([0.0, 0.0, 1.0])
    M -= g.c[0] * F0       # the coasting rotor passes no drag torque to the body
    np.testing.assert_allclose(np.r_[F, M], np.r_[F_B, M_B], atol=1e-6)
    with pytest.raises(InputError, match="speed_deficit"):
        FaultConfig(speed_deficit=-1.0)
    with pytest.raises(InputError, match="attitude_slowdown"):
        FaultConfig(attitude_slowdown=1.5)


def test_braking_motor_reaction_fed_forward_equals_reference_and_counters_its_yaw():
    """Rotor 0 braking from 0.05 s of a hover, never told, the detector and the observer on, its
    motor's reaction fed forward (``FaultConfig.reaction_feedforward``, the default): the loop
    equals the reference step by step with sensors and noise (the spin momenta kept per update, the
    out rotor's momentum rate and drag torque taken from the demand); against the same flight
    without it, the commands are equal up to the update that takes the rotor out and differ after,
    and the yaw rate the braking rotor's momentum gives the body peaks lower (1.38 rad/s against 1.56
    here; with the sign of the feed-forward turned, higher)."""
    from tiltcopter.control.config import DisturbanceConfig, FaultConfig

    dob = DisturbanceConfig(force_time_constant=0.2, torque_time_constant=0.2)
    runs = {}
    for on in (True, False):
        fc = FaultConfig(speed_deficit=30.0, reaction_feedforward=on)
        runs[on] = compare(V, 0.2, [Fault(0, 0.05, "brake")], faults_config=fc, reference=np.r_[X0[:7]],
                           disturbance=dob) if on else simulate(
            V, 0.2, reference=np.r_[X0[:7]], seeds=5, log_rate=1000, faults=[Fault(0, 0.05, "brake")],
            gains=ControllerConfig.for_vehicle(V, allocation=AllocationConfig(method="exact"), faults=fc,
                                               disturbance=dob))
    N = V.n_arms
    k_out = int(np.argmax(runs[True].commands[0, :, 2 * N] == 0.0))
    assert 50 < k_out <= 60
    same = np.all(runs[True].commands[0] == runs[False].commands[0], axis=1)
    assert np.all(same[:k_out]) and not np.any(same[k_out + 4:])
    yaw = {on: np.max(np.abs(runs[on].state[0, :, 12])) for on in runs}
    assert yaw[True] < 0.92 * yaw[False], yaw
