"""The engine against the NumPy reference closed loop: step by step, batched equal to single, closed loop."""

import numpy as np
import pytest

from tiltcopter import Vehicle
from tiltcopter.control.allocation import ExactAllocator, PaperAllocator
from tiltcopter.control.config import AllocationConfig, ControllerConfig
from tiltcopter.engine import COLUMNS, ExitStatus, simulate
from tiltcopter.engine import kernels as k
from tiltcopter.engine.batch import pack_parameters, rotor_slots, tag_of, to_chunks
from tiltcopter.engine.random import normals, stream_key
from tiltcopter.engine.reference import LoopOptions, reference_loop
from tiltcopter.engine.simulate import reference_rows
from tiltcopter.model.rotations import euler_to_quat
from tiltcopter.plant.wind import Wind, wind_filter
from tiltcopter.scenario import PaperManoeuvre

RTOL = 1e-10
DT = 1e-3
V = Vehicle.from_preset("double-tilt")
X0 = np.r_[0.0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0]


def tilted_ref(roll=0.3):
    return np.r_[0.1, -0.05, 0.3, euler_to_quat(roll, 0.1, 0.0)]


def close(a, b):
    """Equal to RTOL relative to each column's size; a column that is physically zero (a
    roll-only manoeuvre's yaw rate) is measured against 1e-4 of the array's size."""
    a, b = np.asarray(a), np.asarray(b)
    col = np.nanmax(np.abs(b), axis=tuple(range(b.ndim - 1)), keepdims=True)
    scale = np.maximum(col, 1e-4 * np.nanmax(np.abs(b))) + 1e-300
    np.testing.assert_allclose(a / scale, b / scale, rtol=0, atol=RTOL)


def compare(vehicle, t_final, ref, *, method="exact", sensors=True, noise=True, wind=None, seed=5, ctl_rate=250.0,
            gyroscopic=True, servo_reaction=True, x0=X0, disturbance=None, moving_mass=False, estimator=None):
    cfg = ControllerConfig.for_vehicle(vehicle, allocation=AllocationConfig(method=method), rate=ctl_rate,
                                       disturbance=disturbance, estimator=estimator)
    r = simulate(vehicle, t_final, reference=ref, gains=cfg, sensors=sensors, noise=noise, wind=wind, seeds=seed,
                 log_rate=1000, gyroscopic=gyroscopic, servo_reaction=servo_reaction, x0=x0, moving_mass=moving_mass)
    n = int(round(t_final / DT))
    s = vehicle.sensors
    opts = LoopOptions(DT, int(round(1 / (ctl_rate * DT))), int(round(1 / (s.imu.rate_hz * DT))),
                       int(round(1 / (s.pose.rate_hz * DT))), int(np.ceil(s.pose.latency / DT - 1e-9)), 1, sensors,
                       noise, gyroscopic, (-np.inf, 100.0, 100.0, 100.0), servo_reaction, moving_mass)
    rt, rows = reference_rows(ref, None, 1, np.asarray(x0)[None])
    idx = np.searchsorted(rt, np.arange(n + 1) * DT + 1e-9 * DT, side="right") - 1
    out = reference_loop(vehicle, cfg, opts, n, x0, rows[0, idx], True, seed, wind)
    assert r.status[0] == out["status"] == ExitStatus.FINISHED
    for name in ("state", "servo", "motor", "commands", "measurement", "reference", "wrench"):
        close(getattr(r, name)[0], out[name])
    return r


def test_counter_normals_compiled_equal_numpy_and_are_standard():
    key = stream_key(11, 2)
    a = normals(key, 0, 20000)
    assert abs(a.mean()) < 4 / np.sqrt(a.size) and abs(a.var() - 1) < 5 * np.sqrt(2 / a.size)
    # block draws are the same numbers whatever the start: draw i depends on i alone
    np.testing.assert_array_equal(normals(key, 100, 50), a[100:150])
    assert stream_key(11, 2) != stream_key(11, 1) != stream_key(12, 1)


def test_sincos_matches_libm():
    x = np.concatenate([np.linspace(-50, 50, 20001), [0.0, np.pi / 2, np.pi, -np.pi, 1e5 + 0.3]])
    s, c = np.empty_like(x), np.empty_like(x)
    k.sincos_array(x, s, c)
    np.testing.assert_allclose(s, np.sin(x), rtol=0, atol=4.5e-16)
    np.testing.assert_allclose(c, np.cos(x), rtol=0, atol=4.5e-16)


def test_series_forms_match_the_closed_forms():
    """The stage increment's sine and cosine (|d| <= SMALL_TURN), the rotation-vector exponential
    and the lead coefficients."""
    from tiltcopter.control.estimator import rotvec_exp

    rng = np.random.default_rng(4)
    for d in np.r_[np.linspace(-k.SMALL_TURN, k.SMALL_TURN, 2001), 0.0, 1e-9]:
        s, c = k._sincos_small(d)
        assert abs(s - np.sin(d)) <= 2.3e-17 + np.spacing(abs(np.sin(d))) and abs(c - np.cos(d)) <= 1.2e-16
    for scale in (1e-4, 0.3, 1.0, 1.5):
        for r in rng.normal(size=(200, 3)) * scale:
            th = np.linalg.norm(r)
            np.testing.assert_allclose(k._rotvec_exp(*r), rotvec_exp(r), rtol=0, atol=5e-16)
            s, c = k._lead_coeffs(*r)
            assert abs(s - np.sin(th) / th) <= 5e-16 and abs(c - 2 * np.sin(th / 2) ** 2 / th ** 2) <= 5e-16


def test_atan2_matches_libm_within_two_ulp():
    rng = np.random.default_rng(1)
    n = 200_000
    edge = np.array([0.0, -0.0, 1.0, -1.0, 1e-300, 3.0])
    y = np.concatenate([rng.standard_normal(n) * 10.0 ** rng.uniform(-8, 8, n), np.repeat(edge, 6),
                        np.linspace(-1, 1, 2001), np.ones(2001)])
    x = np.concatenate([rng.standard_normal(n) * 10.0 ** rng.uniform(-8, 8, n), np.tile(edge, 6),
                        np.ones(2001), np.linspace(-1, 1, 2001)])
    out = np.empty_like(x)
    k.atan2_array(y, x, out)
    ref = np.arctan2(y, x)
    assert np.all(np.signbit(out) == np.signbit(ref))
    assert np.max(np.abs(out - ref) / np.spacing(np.maximum(np.abs(ref), 1e-300))) <= 2.0


def test_full_loop_equals_reference_step_by_step_with_sensors_and_noise():
    compare(V, 0.25, tilted_ref())


def test_full_loop_equals_reference_with_turbulence_and_without_the_moving_parts_torques():
    """The paper's plant (no gyroscopic torque, no servo reaction); the other tests fly the default."""
    wind = Wind(mean_W=(2.0, -1.0, 0.0), turbulence="dryden")
    compare(V, 0.15, tilted_ref(0.2), wind=wind, gyroscopic=False, servo_reaction=False, seed=3)


def test_aerodynamic_moments_in_turbulence_equal_reference():
    """The rotors' drag at their hubs and rolling moments (double-tilt-aero), the hull's drag at a
    centre of pressure off the centre of mass, the drag fed forward in the rotors' planes, in a
    turbulent mean wind with noisy sensors: the engine equals the reference step by step."""
    va = Vehicle.from_preset("double-tilt-aero").replace(aero__centre_of_pressure=(0.01, -0.02, 0.03))
    wind = Wind(mean_W=(8.0, -3.0, 0.5), turbulence="dryden")
    ref = PaperManoeuvre(np.radians(30)).sample(DT)
    compare(va, 0.2, ref, wind=wind, seed=7)


def test_disturbance_observer_force_and_torque_in_a_ramping_wind_equal_reference():
    """The observer's force and torque parts (the default estimates only the force) with noisy
    sensors, a mean wind ramping in and turbulence: the engine equals the reference step by step."""
    from tiltcopter.control.config import DisturbanceConfig

    wind = Wind(mean_W=(6.0, -3.0, 0.0), turbulence="dryden", ramp_time=0.1)
    r = compare(V, 0.2, tilted_ref(0.2), wind=wind, seed=11,
                disturbance=DisturbanceConfig(force_time_constant=0.02, torque_time_constant=0.03))
    assert np.max(np.abs(r.commands[0, -1] - r.commands[0, 0])) > 0.01


def test_accelerometer_bias_schedule_and_torque_estimate_equal_reference():
    """The estimator's accelerometer-bias gain decaying (over 0.05 s here, so that it moves within
    the flight) and every observer part (the actuators' shortfall at 50 ms, so that it moves too),
    noisy sensors and turbulence on the aerodynamic preset (wind torques): the engine equals the
    reference step by step."""
    from tiltcopter.control.config import DisturbanceConfig, EstimatorConfig

    est = EstimatorConfig(**{**EstimatorConfig.tuned().model_dump(), "accel_bias_settled_gain": 5e-3,
                             "accel_bias_settle_time": 0.05})
    wind = Wind(mean_W=(6.0, -3.0, 0.0), turbulence="dryden", ramp_time=0.1)
    compare(Vehicle.from_preset("double-tilt-aero"), 0.2, tilted_ref(0.2), wind=wind, seed=13, estimator=est,
            disturbance=DisturbanceConfig(force_time_constant=0.008, torque_time_constant=0.02,
                                          actuator_time_constant=0.05))


def test_paper_allocator_loop_equals_reference_along_the_manoeuvre():
    ref = PaperManoeuvre(np.radians(30)).sample(DT)
    compare(V, 0.2, ref, method="paper", noise=False)


def test_tracking_terms_loop_equals_reference_in_the_translation_with_noise():
    """Lead (rolling body), drag feed-forward (moving reference) and the estimator with noise and
    turn-on biases: the engine equals the reference loop step by step."""
    from tiltcopter.scenario import Reference as Track
    from tiltcopter.model.rotations import quat_to_rot

    cfg = ControllerConfig.for_vehicle(V, allocation=AllocationConfig(method="exact"))
    assert cfg.lead_time > 0 and cfg.drag_feedforward and cfg.estimator.enabled
    full = PaperManoeuvre(np.radians(55), roll_time=1.0, hold_time=0.05, move_time=1.0).sample(DT)
    j = int(round(0.95 / DT))          # mid-roll: the roll rate is falling and the line starts soon after
    cut = Track(full.t[j:] - full.t[j], full.p_W[j:], full.v_W[j:], full.a_W[j:], full.q_WB[j:], full.omega_B[j:],
                full.rpy[j:], full.phase[j:], full.phases)
    x0 = np.r_[cut.p_W[0], cut.q_WB[0], quat_to_rot(cut.q_WB[0]).T @ cut.v_W[0], cut.omega_B[0]]
    r = compare(V, 0.25, cut, x0=x0, seed=7)
    assert np.max(np.abs(r.reference[0, :, 3:6])) > 0.05 and np.max(np.abs(r.state[0, :, 10])) > 0.05


@pytest.mark.parametrize("latency", [0.035, 0.004], ids=["several-samples-late", "within-a-sample"])
def test_estimator_with_other_pose_latencies_equals_reference(latency):
    """The compiled estimator corrects only the ring entries read again (a later sample's step
    and the present): with a latency of several sample periods that is most of the ring, with
    one below the period only the present; either way the loop equals the reference's, which
    corrects every entry since the sample."""
    compare(V.replace(sensors__pose__latency=latency), 0.25, tilted_ref())


def test_loop_without_sensors_equals_reference():
    compare(V, 0.15, tilted_ref(), sensors=False)


@pytest.mark.parametrize("vehicle", [Vehicle.from_preset("single-tilt"), V.replace(arms__rotor__bidirectional=True)],
                         ids=["single-tilt", "bidirectional"])
def test_rotor_by_rotor_allocation_loop_equals_reference(vehicle):
    """Rotors other than two tilting joints and a one-way motor take the vehicle-by-vehicle path."""
    compare(vehicle, 0.15, tilted_ref(0.05))


def test_servos_that_turn_far_within_a_stage_take_full_sines_and_cosines():
    """RK4 stages take the servo angles' sines and cosines by angle addition from the step's
    while no angle moves more than ``SMALL_TURN`` (rad) within a stage; servos without a rate limit and
    a 300 Hz cutoff move farther when the tilted reference is commanded, and the loop still
    equals the reference step by step (the far stages in full, the rest by addition)."""
    fast = V.replace(arms__alpha__servo__rate_limit=None, arms__alpha__servo__cutoff_hz=300.0,
                     arms__beta__servo__rate_limit=None, arms__beta__servo__cutoff_hz=300.0)
    r = compare(fast, 0.1, tilted_ref(0.4))
    N = fast.n_arms
    wc = 2 * np.pi * 300.0
    stage = DT / 2 * wc * np.abs(r.commands[0][:, :2 * N] - r.servo[0][:, np.r_[0:N, 2 * N:3 * N]])
    assert np.max(stage) > 2 * k.SMALL_TURN and np.median(stage) < k.SMALL_TURN


@pytest.mark.parametrize("method", ["exact", "paper"])
@pytest.mark.parametrize("vehicle", [V, Vehicle.from_preset("single-tilt")], ids=["double-tilt", "single-tilt"])
def test_compiled_allocation_equals_the_allocators(method, vehicle):
    """One control update from random states: the allocator twin gives the reference's angles and
    speeds, for wrenches within reach, beyond the servos' travel and the speed cap (clipped and
    solved again) and with a rotor switched off (its weight column 0), each case several times."""
    rng = np.random.default_rng(4)
    cfg = ControllerConfig.for_vehicle(vehicle, allocation=AllocationConfig(method=method))
    alloc = (ExactAllocator if method == "exact" else PaperAllocator)(vehicle, cfg.allocation)
    rows = pack_parameters([vehicle], [cfg], gyroscopic=False, sensors=False, noise=False,
                           wind_filter=wind_filter(Wind(), DT))
    N = vehicle.n_arms
    NS = rotor_slots(N)
    SW = np.zeros(k.sw_fields(NS))
    saturated = off = 0
    for j in range(60):
        active = np.ones(N, dtype=bool)
        if j % 3 == 1:
            active[rng.integers(N)] = False
        scale = (3.0, 15.0, 40.0)[j % 3]
        w6 = np.r_[rng.normal(0, scale, 3) + [0, 0, 9.81], rng.normal(0, scale / 10, 3)]
        a0, b0 = rng.uniform(0.1, 3.0, N), rng.uniform(0.1, 3.0, N)
        P = to_chunks(rows, 1)[0]
        P[k.NV + k.R_WCOL * NS + np.flatnonzero(~active)] = 0.0
        oa, ob, oT = np.empty(N), np.empty(N), np.empty(N)
        (k.allocate_exact if method == "exact" else k.allocate_paper)(P, NS, N, 1, 0, w6, a0, b0, oa, ob, oT, SW)
        ref = alloc.allocate(w6[:3], w6[3:], a0, b0, np.zeros(N), active=active)
        free = alloc.allocate(w6[:3], w6[3:], a0, b0, np.zeros(N))
        saturated += bool(active.all() and not alloc.geo.within_limits(*_unlimited(alloc, w6, a0, b0), active))
        off += not active.all()
        assert ref.within_limits and np.all(ref.omega[~active] == 0) and free.within_limits
        np.testing.assert_allclose(oa, ref.alpha, rtol=RTOL, atol=RTOL)
        np.testing.assert_allclose(ob, ref.beta, rtol=RTOL, atol=RTOL)
        np.testing.assert_allclose(oT, ref.thrust, rtol=RTOL, atol=RTOL * 10)
    assert saturated >= 15 and off == 20


def _unlimited(alloc, w6, a0, b0):
    """The allocation without limits (every rotor, the first pass alone): angles and speeds."""
    from tiltcopter.control.allocation import recover_rotor

    g = alloc.geo
    if isinstance(alloc, ExactAllocator):
        z = alloc._solver(alloc._rest_lever, np.ones(g.n, dtype=bool), np.arange(g.n)) @ w6
        out = [recover_rotor(g, i, g.basis[i] @ z[sum(e.shape[1] for e in g.basis[:i]):][:g.basis[i].shape[1]],
                             a0[i], b0[i]) for i in range(g.n)]
    else:
        lim = alloc._limits
        alloc._limits = lambda *a, **kw: None
        try:
            r = alloc.allocate(w6[:3], w6[3:], a0, b0)
        finally:
            alloc._limits = lim
        out = list(zip(r.alpha, r.beta, r.thrust))
    a, b, T = (np.array(x) for x in zip(*out))
    return a, b, g.speed(T)


def test_vehicle_result_independent_of_batch_size_and_position():
    heavy = V.replace(body__mass=1.1)
    ref = tilted_ref()
    one = simulate(heavy, 0.3, reference=ref, seeds=42)
    refs = np.tile(ref, (43, 1))         # 43: the last chunk is padded
    batch = [V] * 43
    batch[33] = heavy
    seeds = np.arange(43)
    seeds[33] = 42
    many = simulate(batch, 0.3, reference=refs, seeds=seeds)
    for name in ("state", "servo", "motor", "commands", "measurement", "wrench"):
        np.testing.assert_allclose(getattr(many, name)[33], getattr(one, name)[0], rtol=RTOL, atol=1e-12)
    # other seeds give other noise
    assert np.max(np.abs(many.measurement[0] - many.measurement[1])) > 1e-5


def test_default_full_loop_holds_a_tilted_hover():
    roll = 0.35
    ref = tilted_ref(roll)
    r = simulate(V, 4.0, reference=ref, seeds=1)
    assert r.exit_status(0)[0] == ExitStatus.FINISHED
    last = r.t > 3.0
    p = r.state[0, last, :3]
    assert np.max(np.abs(p - ref[:3])) < 0.05
    q = r.state[0, last, 3:7]
    ang = 2 * np.arccos(np.clip(np.abs(np.sum(q * ref[3:7], axis=1)), 0, 1))
    assert np.max(ang) < np.radians(2.0)
    # at rest under the tilt the body force balances gravity: |F_B| = m g within the residual drag and noise
    F = np.linalg.norm(r.wrench[0, last, :3], axis=1)
    assert np.allclose(F, V.weight, rtol=0.03)
    assert np.all(r.motor[0, last, :4] > 0) and np.all(r.motor[0, last, 4:] > 0)   # DC motors draw current


def test_exit_statuses_and_table():
    def falling(t, y):  # half the hover speed: the vehicle falls
        w = 0.5 * np.sqrt(V.weight / (4 * V.arrays.k[0]))
        return np.r_[np.full(8, np.pi / 2), np.full(4, w)]

    # vehicle 0 starts 0.5 m higher and falls on after vehicle 1 has hit the ground
    x0 = np.zeros((2, 13))
    x0[:, 6] = 1.0
    x0[0, 2] = 0.5
    for cut in (False, True):
        r = simulate([V, V] * (4 if cut else 1), 2.0, x0=np.tile(x0, (4 if cut else 1, 1)), controller=falling,
                     control_rate=250, ground_z=-0.5, sensors=False)
        st, t = r.exit_status(1)
        assert st == ExitStatus.HIT_GROUND and 0.2 < t < 2.0
        # free fall at about (3/4) g: z = -0.5 near t = sqrt(2 0.5 / (0.75 g)), within the motors' lag
        assert abs(t - np.sqrt(1.0 / (0.75 * 9.81))) < 0.1
        st0, t0 = r.exit_status(0)
        assert st0 == ExitStatus.HIT_GROUND and t0 > t + 0.05
        tab = r.to_table()
        assert list(tab) == list(r.columns()) == list(COLUMNS)
        assert all(len(v) == r.n_vehicles * r.t.size for v in tab.values())
        for b, tb in ((0, t0), (1, t)):
            mine = tab["vehicle"] == b
            assert np.all(np.isnan(tab["p_z"][mine & (tab["t"] > tb + 1e-9)]))
            assert np.all(np.isfinite(tab["p_z"][mine & (tab["t"] <= tb - 1e-9)]))


def test_python_controller_sees_measurements_and_matches_builtin_commands_path():
    """A Python controller returning the hover command: motors settle on the commanded speed
    (the E block inverts the motor), servos on the commanded angle, under sensor noise."""
    w0 = np.sqrt(V.weight / (4 * V.arrays.k[0]))
    seen = []

    def ctl(t, y):
        seen.append(y.copy())
        return np.r_[np.full(4, 1.4), np.full(4, np.pi / 2), np.full(4, w0)]

    r = simulate(V, 1.0, controller=ctl, control_rate=100, seeds=3)
    assert len(seen) == 101 and seen[0].shape == (1, 13)
    assert np.allclose(r.motor[0, -1, :4], w0, rtol=1e-6)
    assert np.allclose(r.servo[0, -1, :4], 1.4, atol=1e-6)
    # what the controller saw is the pose sensor: noisy, not the true state
    err = np.array(seen)[:, 0, :3] - r.state[0, ::1, :3][:101]
    assert 1e-5 < np.std(err) < 5e-3


def test_bad_input_is_refused_with_a_message():
    with pytest.raises(ValueError, match="t_final"):
        simulate(V, 0.0105)
    with pytest.raises(ValueError, match="reference rows"):
        simulate(V, 0.01, reference=np.zeros(5))
    with pytest.raises(ValueError, match="constrained"):
        simulate(V, 0.01, gains=ControllerConfig.for_vehicle(V))
    with pytest.raises(ValueError, match="seeds"):
        simulate([V, V], 0.01, seeds=[1, 2, 3])
    with pytest.raises(ValueError, match="controller must return"):
        simulate(V, 0.01, controller=lambda t, y: np.zeros(5))


def test_motors_with_coulomb_friction_in_one_vehicle_and_in_a_mixed_chunk_equal_the_reference():
    """Coulomb friction (``tau_c tanh(w / w_s)``) takes loops of its own in the derivative and the
    E block, run only for a chunk where some motor has it: one vehicle equals the reference, and
    in a chunk with motors without it its result equals its own run."""
    rough = V.replace(arms__rotor__motor__friction_torque=2e-3)
    one = compare(rough, 0.15, tilted_ref())
    batch = [V] * 9
    batch[3] = rough
    seeds = np.full(9, 5)
    cfg = ControllerConfig.for_vehicle(rough, allocation=AllocationConfig(method="exact"))
    many = simulate(batch, 0.15, reference=tilted_ref(), gains=cfg, seeds=seeds, log_rate=1000)
    for name in ("state", "servo", "motor", "commands", "wrench"):
        np.testing.assert_allclose(getattr(many, name)[3], getattr(one, name)[0], rtol=RTOL, atol=1e-12)
    # the friction shows: the others' motors need less voltage for the same speed
    assert np.nanmean(many.commands[3, :, 12:16]) > np.nanmean(many.commands[0, :, 12:16]) + 1e-3
