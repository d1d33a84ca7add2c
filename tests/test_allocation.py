"""Allocation: every allocator reproduces the wrenches it can reach, through the model."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tiltcopter import Vehicle, rotor_wrench
from tiltcopter.model.kinematics import thrust_direction
from tiltcopter.control import AllocationConfig, ConstrainedAllocator, ExactAllocator, PaperAllocator
from tiltcopter.control.allocation import RotorGeometry, recover_rotor

PRESETS = ["double-tilt", "single-tilt", "traditional", "hummingbird", "crazyflie"]
VEHICLES = {name: Vehicle.from_preset(name) for name in PRESETS}
# a frame whose levers depend on the angles: L and l off the x axis
SKEWED = VEHICLES["double-tilt"].replace(arms__L=(0.17, 0.02, -0.03), arms__l=(0.03, 0.01, 0.02))
EXACT = {name: ExactAllocator(v) for name, v in VEHICLES.items()}
PAPER = {name: PaperAllocator(v) for name, v in VEHICLES.items()}
FREE = {name: ConstrainedAllocator(v, AllocationConfig(servo_rate=math.inf, max_iterations=30))
        for name, v in VEHICLES.items()}
SETTINGS = settings(max_examples=25, deadline=None)


def random_state(v, rng, active):
    """Angles inside the limits and positive speeds; off rotors stopped."""
    A = v.arrays
    a = rng.uniform(A.alpha_min + 0.2, A.alpha_max - 0.2) if A.alpha_tilt.any() else A.alpha_fixed.copy()
    b = rng.uniform(A.beta_min + 0.2, A.beta_max - 0.2) if A.beta_tilt.any() else A.beta_fixed.copy()
    a = np.where(A.alpha_tilt, a, A.alpha_fixed)
    b = np.where(A.beta_tilt, b, A.beta_fixed)
    w = rng.uniform(0.3, 0.8, v.n_arms) * A.max_speed * active
    return a, b, w


def wrench_error(v, alloc, F, M):
    F2, M2 = rotor_wrench(v, alloc.alpha, alloc.beta, alloc.omega)
    return max(np.abs(F2 - F).max(), np.abs(M2 - M).max())


masks = st.lists(st.booleans(), min_size=4, max_size=4).filter(lambda m: sum(m) >= 3)


@SETTINGS
@given(seed=st.integers(0, 2**31), name=st.sampled_from(PRESETS), mask=masks)
def test_exact_reproduces_reachable_wrench(seed, name, mask):
    v = VEHICLES[name]
    rng = np.random.default_rng(seed)
    active = np.array(mask)
    a, b, w = random_state(v, rng, active)
    F, M = rotor_wrench(v, a, b, w)
    a0, b0, _ = random_state(v, rng, active)
    r = EXACT[name].allocate(F, M, a0, b0, active=active)
    assert wrench_error(v, r, F, M) < 1e-9
    assert np.all(r.omega[~active] == 0)
    # its own report of the wrench is the model's
    np.testing.assert_allclose(r.force_B, F, atol=1e-9)


@SETTINGS
@given(seed=st.integers(0, 2**31))
def test_exact_fixed_point_for_angle_dependent_levers(seed):
    rng = np.random.default_rng(seed)
    active = np.ones(4, dtype=bool)
    a, b, w = random_state(SKEWED, rng, active)
    F, M = rotor_wrench(SKEWED, a, b, w)
    r = ExactAllocator(SKEWED).allocate(F, M, a + 0.1, b - 0.1)
    assert wrench_error(SKEWED, r, F, M) < 1e-9


@SETTINGS
@given(seed=st.integers(0, 2**31), name=st.sampled_from(["double-tilt", "traditional", "hummingbird", "crazyflie"]),
       mask=masks)
def test_paper_reproduces_wrench_of_parallel_rotors(seed, name, mask):
    """Reachable for the paper's method: rotors parallel to the total force (fixed rotors: any thrusts).

    (A single-tilt vehicle's reachable set is a fixed point of its direction rule, not sampled here.)
    """
    v = VEHICLES[name]
    g = RotorGeometry(v)
    rng = np.random.default_rng(seed)
    active = np.array(mask)
    u = rng.normal(size=3)
    u[2] = abs(u[2]) + 0.5
    u /= np.linalg.norm(u)
    a, b = g.angles(np.full(4, np.pi / 2), np.full(4, np.pi / 2))
    for i in range(4):
        E = g.basis[i]
        t = E @ (E.T @ (g.R_BA[i].T @ u))
        a[i], b[i], _ = recover_rotor(g, i, t / np.linalg.norm(t), a[i], b[i])
    w = rng.uniform(0.3, 0.8, 4) * v.arrays.max_speed * active
    F, M = rotor_wrench(v, a, b, w)
    if np.linalg.norm(F) < 1e-6:
        return
    r = PAPER[name].allocate(F, M, np.full(4, 1.4), np.full(4, 1.7), active=active)
    if name in ("double-tilt",) and active.all():
        # parallel rotors along F: the paper's four equations are square and regular here
        d = thrust_direction(v, r.alpha, r.beta) * np.sign(r.thrust)[:, None]
        np.testing.assert_allclose(d, np.broadcast_to(F / np.linalg.norm(F), (4, 3)), atol=1e-12)
    assert wrench_error(v, r, F, M) < 1e-9


@SETTINGS
@given(seed=st.integers(0, 2**31), name=st.sampled_from(PRESETS), mask=masks)
def test_constrained_reproduces_reachable_wrench(seed, name, mask):
    v = VEHICLES[name]
    rng = np.random.default_rng(seed)
    active = np.array(mask)
    a, b, w = random_state(v, rng, active)
    F, M = rotor_wrench(v, a, b, w)
    a0, b0, w0 = random_state(v, rng, active)
    r = FREE[name].allocate(F, M, a0, b0, w0, active=active)
    assert r.within_limits
    assert wrench_error(v, r, F, M) < 1e-9


@SETTINGS
@given(seed=st.integers(0, 2**31))
def test_constrained_reaches_within_one_rate_limited_step(seed):
    v = VEHICLES["double-tilt"]
    alloc = ConstrainedAllocator(v, AllocationConfig(servo_rate=10.0), period=0.01)
    rng = np.random.default_rng(seed)
    active = np.ones(4, dtype=bool)
    a0, b0, w0 = random_state(v, rng, active)
    # a target state 0.05 rad away at most: inside the 0.1 rad the servos can move
    a1, b1 = a0 + rng.uniform(-0.05, 0.05, 4), b0 + rng.uniform(-0.05, 0.05, 4)
    w1 = w0 * rng.uniform(0.9, 1.1, 4)
    F, M = rotor_wrench(v, a1, b1, w1)
    r = alloc.allocate(F, M, a0, b0, w0)
    assert wrench_error(v, r, F, M) < 1e-9
    assert np.all(np.abs(r.alpha - a0) <= 0.1 + 1e-12) and np.all(np.abs(r.beta - b0) <= 0.1 + 1e-12)


wrench_values = st.one_of(st.floats(-1e3, 1e3), st.sampled_from([0.0, math.inf, -math.inf, 1e300, -1e300]))


@settings(max_examples=40, deadline=None)
@given(F=st.lists(wrench_values, min_size=3, max_size=3), M=st.lists(wrench_values, min_size=3, max_size=3),
       name=st.sampled_from(["double-tilt", "single-tilt", "traditional"]),
       mask=st.lists(st.booleans(), min_size=4, max_size=4), seed=st.integers(0, 2**31),
       rate=st.sampled_from([0.5, 10.0, math.inf]))
def test_constrained_never_violates_a_limit_nor_returns_nan(F, M, name, mask, seed, rate):
    v = VEHICLES[name]
    A = v.arrays
    rng = np.random.default_rng(seed)
    # current state may lie anywhere, even outside the limits
    a0 = rng.uniform(-1.0, 4.0, 4)
    b0 = rng.uniform(-1.0, 4.0, 4)
    w0 = rng.uniform(-900, 900, 4)
    active = np.array(mask)
    dt = 0.004
    r = ConstrainedAllocator(v, AllocationConfig(servo_rate=rate)).allocate(F, M, a0, b0, w0, active=active, period=dt)
    for x in (r.alpha, r.beta, r.omega, r.thrust, r.force_B, r.moment_B):
        assert np.all(np.isfinite(x))
    tol = 1e-12
    assert np.all(r.omega >= -tol) and np.all(r.omega <= A.max_speed * (1 + 1e-12))
    assert np.all(r.omega[~active] == 0)
    for x, x0, lo, hi, tilt in ((r.alpha, a0, A.alpha_min, A.alpha_max, A.alpha_tilt),
                                (r.beta, b0, A.beta_min, A.beta_max, A.beta_tilt)):
        assert np.all(x[tilt] >= lo[tilt] - tol) and np.all(x[tilt] <= hi[tilt] + tol)
        moved = np.abs(x - np.clip(x0, lo, hi))
        assert np.all(moved[tilt] <= rate * dt + tol)
        assert np.all(moved[tilt & ~active] <= tol)
    assert r.within_limits


def test_constrained_priority_serves_torque_and_vertical_force_first():
    v = VEHICLES["double-tilt"]
    alloc = ConstrainedAllocator(v, AllocationConfig(servo_rate=math.inf, max_iterations=50))
    # far more horizontal force than the rotors can give, with a small torque and the weight
    F = np.array([1e3, 0.0, v.weight])
    M = np.array([0.05, -0.03, 0.02])
    r = alloc.allocate(F, M, np.full(4, np.pi / 2), np.full(4, np.pi / 2), np.full(4, 400.0))
    assert r.within_limits
    np.testing.assert_allclose(r.moment_B, M, atol=1e-4)
    np.testing.assert_allclose(r.force_B[2], v.weight, rtol=1e-4)
    # the horizontal force it gives up is the rest of the rotors' capacity: every rotor at full thrust
    np.testing.assert_allclose(r.thrust, v.arrays.k * v.arrays.max_speed**2, rtol=1e-3)


def test_three_rotors_hold_the_double_tilt_hover():
    """Paper Sec. 3.2: with one rotor off the other three still hold the vehicle."""
    v = VEHICLES["double-tilt"]
    F, M = np.array([0.0, 0.0, v.weight]), np.zeros(3)
    rest = np.full(4, np.pi / 2)
    for off in range(4):
        active = np.arange(4) != off
        r = FREE["double-tilt"].allocate(F, M, rest, rest, np.full(4, 500.0), active=active)
        assert r.within_limits and r.omega[off] == 0
        assert wrench_error(v, r, F, M) < 1e-9
        e = EXACT["double-tilt"].allocate(F, M, rest, rest, active=active)
        assert wrench_error(v, e, F, M) < 1e-9


def test_zero_force_keeps_angles_and_arm_axis_thrust_keeps_alpha():
    v = VEHICLES["double-tilt"]
    g = RotorGeometry(v)
    assert recover_rotor(g, 0, np.zeros(3), 0.7, 1.1) == (0.7, 1.1, 0.0)
    # thrust along -x of the arm frame (beta = 0): alpha undefined, kept
    a, b, T = recover_rotor(g, 0, np.array([-2.0, 0.0, 0.0]), 0.7, 0.2)
    assert (a, T) == (0.7, 2.0) and abs(b) < 1e-15
    # a zero wrench stops the rotors and holds the angles
    a0, b0 = np.array([0.3, 1.0, 2.0, 2.5]), np.array([1.2, 0.4, 1.9, 2.2])
    for alloc in (EXACT["double-tilt"], FREE["double-tilt"]):
        r = alloc.allocate(np.zeros(3), np.zeros(3), a0, b0)
        np.testing.assert_array_equal(r.omega, 0.0)
        np.testing.assert_allclose(r.alpha, a0, atol=1e-12)
        np.testing.assert_allclose(r.beta, b0, atol=1e-12)


def test_angle_wrap_takes_the_nearest_equivalent():
    wide = VEHICLES["double-tilt"].replace(arms__alpha__min=-10.0, arms__alpha__max=10.0,
                                           arms__beta__min=-10.0, arms__beta__max=10.0)
    g = RotorGeometry(wide)
    f = np.array([0.0, 1.0, 1.0])  # alpha = pi/4, beta = pi/2 up to 2 pi
    a, b, T = recover_rotor(g, 0, f, 2 * np.pi + 0.6, np.pi / 2 + 0.1)
    np.testing.assert_allclose([a, b, T], [2 * np.pi + np.pi / 4, np.pi / 2, math.sqrt(2)], atol=1e-12)
    # near the other branch (a + pi, -b) that one is taken
    a, b, T = recover_rotor(g, 0, f, np.pi / 4 + np.pi - 0.1, -np.pi / 2 + 0.1)
    np.testing.assert_allclose([a, b, T], [np.pi / 4 + np.pi, -np.pi / 2, math.sqrt(2)], atol=1e-12)
    # inside [0, pi] limits only the first branch is allowed, however near the other is
    g0 = RotorGeometry(VEHICLES["double-tilt"])
    a, b, _ = recover_rotor(g0, 0, f, np.pi, 0.0)
    np.testing.assert_allclose([a, b], [np.pi / 4, np.pi / 2], atol=1e-12)


def test_bidirectional_rotor_reverses_rather_than_leaving_its_limits():
    v = VEHICLES["double-tilt"].replace(arms__rotor__bidirectional=True)
    g = RotorGeometry(v)
    # a downward force in the arm frame: with [0, pi] limits only reversed thrust reaches it
    a, b, T = recover_rotor(g, 0, np.array([0.0, 0.0, -3.0]), np.pi / 2, np.pi / 2)
    np.testing.assert_allclose([a, b, T], [np.pi / 2, np.pi / 2, -3.0], atol=1e-12)


def test_jacobian_matches_finite_differences():
    alloc = ConstrainedAllocator(SKEWED)
    g = alloc.geo
    rng = np.random.default_rng(3)
    x = np.concatenate([rng.uniform(0.3, 2.8, 8), rng.uniform(1.0, 6.0, 4)])
    J = g.jacobian(x)
    h = 1e-6
    Jn = np.empty_like(J)
    for j in range(12):
        xp, xm = x.copy(), x.copy()
        xp[j] += h
        xm[j] -= h
        wp = np.concatenate(g.wrench(xp[:4], xp[4:8], xp[8:]))
        wm = np.concatenate(g.wrench(xm[:4], xm[4:8], xm[8:]))
        Jn[:, j] = (wp - wm) / (2 * h)
    np.testing.assert_allclose(J, Jn, atol=1e-7)
    # and the geometry's wrench is the model's
    F, M = rotor_wrench(SKEWED, x[:4], x[4:8], np.sqrt(x[8:] / SKEWED.arrays.k))
    np.testing.assert_allclose(np.concatenate(g.wrench(x[:4], x[4:8], x[8:])), np.concatenate([F, M]), atol=1e-12)


def test_batched_equals_single():
    v = VEHICLES["double-tilt"]
    rng = np.random.default_rng(5)
    F = rng.normal(size=(3, 3)) + [0, 0, 9.81]
    M = 0.05 * rng.normal(size=(3, 3))
    a0 = np.full((3, 4), np.pi / 2)
    for alloc in (EXACT["double-tilt"], PAPER["double-tilt"], FREE["double-tilt"]):
        batch = alloc.allocate(F, M, a0, a0, np.full((3, 4), 400.0))
        for k in range(3):
            one = alloc.allocate(F[k], M[k], a0[k], a0[k], np.full(4, 400.0))
            np.testing.assert_array_equal(batch.omega[k], one.omega)
            np.testing.assert_array_equal(batch.alpha[k], one.alpha)


def test_unreachable_wrench_is_least_squares_for_traditional():
    """A traditional quadrotor cannot make a sideways force: exact gives the best it can."""
    v = VEHICLES["traditional"]
    r = EXACT["traditional"].allocate([1.0, 0.0, v.weight], np.zeros(3), np.full(4, 1.0), np.full(4, 1.0))
    np.testing.assert_allclose(r.force_B, [0.0, 0.0, v.weight], atol=1e-12)
    np.testing.assert_allclose(r.alpha, np.pi / 2)


def test_bad_input_is_refused_with_a_message():
    alloc = EXACT["double-tilt"]
    rest = np.full(4, np.pi / 2)
    with pytest.raises(ValueError, match="F_B must end in an axis of 3"):
        alloc.allocate(np.zeros(2), np.zeros(3), rest, rest)
    with pytest.raises(ValueError, match="alpha must end in an axis of 4"):
        alloc.allocate(np.zeros(3), np.zeros(3), np.zeros(3), rest)
    with pytest.raises(ValueError, match="NaN"):
        alloc.allocate([np.nan, 0, 0], np.zeros(3), rest, rest)
    with pytest.raises(ValueError, match="finite wrench"):
        alloc.allocate([np.inf, 0, 0], np.zeros(3), rest, rest)
    with pytest.raises(ValueError, match="active must hold 4"):
        alloc.allocate(np.zeros(3), np.zeros(3), rest, rest, active=[True, False])
    with pytest.raises(ValueError, match="rotor_weights lists 2"):
        ExactAllocator(VEHICLES["double-tilt"], AllocationConfig(rotor_weights=(1.0, 2.0)))
    cone = VEHICLES["single-tilt"].replace(arms__beta__fixed=1.2)
    with pytest.raises(ValueError, match="cone"):
        ExactAllocator(cone)


def test_rotor_weights_shift_effort():
    """min sum w_i |f_i|^2: a heavier weight on a rotor takes force off it (closed form for two pairs)."""
    v = VEHICLES["double-tilt"]
    rest = np.full(4, np.pi / 2)
    F = np.array([0.0, 0.0, v.weight])
    base = EXACT["double-tilt"].allocate(F, np.zeros(3), rest, rest)
    heavy = ExactAllocator(v, AllocationConfig(rotor_weights=(4.0, 1.0, 4.0, 1.0))).allocate(F, np.zeros(3), rest, rest)
    assert wrench_error(v, heavy, F, np.zeros(3)) < 1e-9
    assert np.all(heavy.thrust[[0, 2]] < base.thrust[[0, 2]])


@SETTINGS
@given(seed=st.integers(0, 2**31), name=st.sampled_from(["double-tilt", "single-tilt", "traditional", "crazyflie"]),
       mask=masks, scale=st.sampled_from([1.0, 3.0, 10.0]))
def test_exact_and_paper_never_command_outside_travel_or_speed_cap(seed, name, mask, scale):
    """Wrenches up to ten times the vehicle's weight in any direction: the exact and paper
    allocators clip the rotors that would leave their travel or exceed the speed cap and solve
    the rest again, so every command is within the limits and no rotor switched off turns."""
    v = VEHICLES[name]
    rng = np.random.default_rng(seed)
    active = np.array(mask)
    a0, b0, _ = random_state(v, rng, active)
    F = rng.normal(0, scale * v.weight, 3) + [0, 0, v.weight]
    M = rng.normal(0, scale * v.weight * 0.05, 3)
    for alloc in (EXACT[name], PAPER[name]):
        r = alloc.allocate(F, M, a0, b0, active=active)
        assert r.within_limits and np.all(r.omega[~active] == 0)
        assert np.all(np.abs(r.omega) <= v.arrays.max_speed * (1 + 1e-12))


def test_saturating_demand_is_served_by_the_other_rotors():
    """A torque beyond what the rotors' min-norm split can give within the speed cap: the rotors
    that saturate are held at the cap and the rest solved again for what is left, so the wrench
    is met more closely than by clipping each rotor's speed alone."""
    v = VEHICLES["double-tilt"]
    alloc = EXACT["double-tilt"]
    g = alloc.geo
    a0 = b0 = np.full(4, np.pi / 2)
    F, M = np.array([0.0, 0.0, 2.2 * v.weight]), np.array([0.4, 0.0, 0.0])
    r = alloc.allocate(F, M, a0, b0)
    z = alloc._solver(alloc._rest_lever, np.ones(4, dtype=bool), np.arange(4)) @ np.r_[F, M]
    raw = [recover_rotor(g, i, z[3 * i:3 * i + 3], a0[i], b0[i]) for i in range(4)]
    T_raw = np.array([t for _, _, t in raw])
    assert np.any(T_raw > g.thrust_max) and r.within_limits and np.any(np.isclose(r.thrust, g.thrust_max))
    clipped = np.minimum(T_raw, g.thrust_max)
    F1, M1 = g.wrench(np.array([a for a, _, _ in raw]), np.array([b for _, b, _ in raw]), clipped)
    err_clip = np.linalg.norm(np.r_[F1 - F, (M1 - M) / g.l_ref])
    err = np.linalg.norm(np.r_[r.force_B - F, (r.moment_B - M) / g.l_ref])
    assert err < 0.5 * err_clip
