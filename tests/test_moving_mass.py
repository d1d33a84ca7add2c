"""The configuration-dependent mass distribution (``model.mass``, ``moving_mass``) against the
independent multibody model (``multibody.py``): random vehicles whose joints move parts with
their centres off the joint axes and unequal principal inertias, random tilts, tilt rates and
accelerations, rotor speeds and accelerations and body states.  The NumPy model and the
compiled derivative (one vehicle, a chunk of 8) agree with it to round-off; without the moving
mass distribution, or without its moving centre of mass or its inertia's rate of change, they
do not."""

import numpy as np
import pytest

from multibody import ArmTree, Part, body_acceleration, mass_properties, preset_parts
from test_multibody import compiled_acceleration, random_motion, random_state, relative_error
from tiltcopter import Vehicle
from tiltcopter.model import mass as mm
from tiltcopter.model.kinematics import rotor_wrench
from tiltcopter.model.rigid_body import state_derivative
from tiltcopter.model.rotations import R_X, R_Y, R_Z, quat_to_rot
from tiltcopter.plant.servo import servo_params, servo_reaction_torque
from tiltcopter.vehicle import MovingPart

BASE = Vehicle.from_preset("double-tilt")
ROUND_OFF = 1e-12


def random_parts_setup(rng, n_arms=4):
    """``(vehicle, body part, arm trees)``: per arm an alpha link and a beta link (or a massive
    rotor) with random masses, centres anywhere and principal inertias along their frames; the
    spinning part's ``I_s`` in the beta part's inertia about x."""
    arms_model, trees = [], []
    for i in range(n_arms):
        az = i * 2 * np.pi / n_arms + rng.uniform(-0.3, 0.3)
        rpy = rng.uniform(-0.3, 0.3, 3)
        offset, L = rng.uniform(-0.04, 0.04, 3), rng.uniform(-0.15, 0.2, 3)
        l = rng.uniform(-0.05, 0.05, 3)  # noqa: E741
        spin = int(rng.choice([-1, 1]))
        I_p, I_m = rng.uniform(1e-5, 5e-5), rng.uniform(2e-6, 1e-5)
        I_s = I_p + I_m
        m_a, c_a = rng.uniform(0.01, 0.06), rng.uniform(-0.1, 0.1, 3)
        I_a = np.sort(rng.uniform(1e-6, 3e-5, 3))
        I_a = rng.permutation(np.r_[I_a[:2], min(I_a[2], I_a[0] + I_a[1])])
        if rng.random() < 0.5:       # the beta link massive and off-centre, the rotor only its spin
            m_b, c_b = rng.uniform(0.02, 0.08), rng.uniform(-0.05, 0.05, 3)
            I_b = rng.uniform(1e-5, 2e-5, 3)
            beta_link = Part(m_b, tuple(c_b), np.diag(I_b))
            rotor = Part(0.0, (0.0, 0.0, 0.0), np.diag([I_s, I_s / 2, I_s / 2]))
            part_b = MovingPart(mass=m_b, position=tuple(c_b - l), inertia=tuple(I_b + [I_s, I_s / 2, I_s / 2]))
        else:                        # a massive rotor with its centre on its axis
            m_r, s = rng.uniform(0.02, 0.08), rng.uniform(-0.02, 0.02)
            I_t = rng.uniform(0.6, 1.0) * I_s
            beta_link, rotor = Part(), Part(m_r, (s, 0.0, 0.0), np.diag([I_s, I_t, I_t]))
            part_b = MovingPart(mass=m_r, position=(s, 0.0, 0.0), inertia=(I_s, I_t, I_t))
        a = BASE.arms[0]
        servo = dict(order=2, cutoff_hz=float(rng.uniform(3, 8)), damping=float(rng.uniform(0.5, 1.0)), rate_limit=1e3)
        joint = dict(tilt=True, min=-7.0, max=7.0, fixed=float(rng.uniform(1.0, 2.0)))
        arms_model.append(a.model_copy(update=dict(
            azimuth=float(az), rotation_rpy=tuple(rpy), offset=tuple(offset), L=tuple(L), l=tuple(l),
            alpha=a.alpha.model_copy(update=dict(**joint, servo=a.alpha.servo.model_copy(update=servo),
                                                 part=MovingPart(mass=m_a, position=tuple(c_a), inertia=tuple(I_a)))),
            beta=a.beta.model_copy(update=dict(**joint, servo=a.beta.servo.model_copy(update=servo), part=part_b)),
            rotor=a.rotor.model_copy(update=dict(spin=spin, inertia=I_p, motor=a.rotor.motor.model_copy(
                update=dict(rotor_inertia=I_m)))))))
        R_BA = R_Z(az) @ R_Z(rpy[2]) @ R_Y(rpy[1]) @ R_X(rpy[0])
        trees.append(ArmTree(R_BA, offset, L, l, spin, a.rotor.k, a.rotor.b,
                             alpha_link=Part(m_a, tuple(c_a), np.diag(I_a)), beta_link=beta_link, rotor=rotor))
    rest_a = np.array([a.alpha.fixed for a in arms_model])
    rest_b = np.array([a.beta.fixed for a in arms_model])
    m_arms, c_arms, _ = mass_properties(Part(), trees, rest_a, rest_b)
    m_body = rng.uniform(0.5, 1.5)
    Q = R_Z(rng.uniform(-1, 1)) @ R_X(rng.uniform(-1, 1))
    Ixy = rng.uniform(0.006, 0.015, 2)
    J0 = np.diag(np.r_[Ixy, Ixy.sum() * rng.uniform(0.6, 0.95)])
    body = Part(m_body, tuple(-m_arms * c_arms / m_body), Q @ J0 @ Q.T)
    m, c, J = mass_properties(body, trees, rest_a, rest_b)
    assert np.allclose(c, 0.0, atol=1e-15)
    v = BASE.replace(aero=None).model_copy(update=dict(
        arms=tuple(arms_model), body=BASE.body.model_copy(update=dict(mass=m, inertia=tuple(map(tuple, J))))))
    return Vehicle.model_validate(v.model_dump()), body, trees


def model_acceleration(v, x, m, *, moving=True, centre=True, inertia_rate=True):
    """The NumPy model's ``(a_O, domega_B)``, every effect on (``moving=False``: the constant mass
    distribution with the servos' reaction of the parts' inertias about their axes at rest);
    ``centre=False`` keeps S at rest, ``inertia_rate=False`` drops the parts' relative motion."""
    A = v.arrays
    F, M = rotor_wrench(v, m["alpha"], m["beta"], m["omega"], m["omega_dot"], omega_B=x[10:13],
                        alpha_dot=m["alpha_dot"], beta_dot=m["beta_dot"], gyroscopic=True)
    g_B = -v.gravity * quat_to_rot(x[3:7])[2]
    if not moving:
        sa, sb = servo_params(v, "alpha"), servo_params(v, "beta")
        M = M + servo_reaction_torque(A.R_BA, m["alpha"], m["alpha_ddot"], m["beta_ddot"], sa.inertia, sb.inertia,
                                      alpha_dot=m["alpha_dot"], beta_dot=m["beta_dot"], omega_B=x[10:13])
        dx = state_derivative(x, F, M, A.mass, A.J, A.J_inv, A.gravity)
        return dx[7:10] + np.cross(x[10:13], x[7:10]), dx[10:13]
    if not centre:
        return mm.moving_acceleration(v.replace(arms__alpha__part__mass=0.0, arms__beta__part__mass=0.0), x[10:13],
                                      g_B, F, M, m["alpha"], m["beta"], m["alpha_dot"], m["beta_dot"],
                                      m["alpha_ddot"], m["beta_ddot"])
    if not inertia_rate:
        z = np.zeros(v.n_arms)
        return mm.moving_acceleration(v, x[10:13], g_B, F, M, m["alpha"], m["beta"], z, z, z, z)
    return mm.moving_acceleration(v, x[10:13], g_B, F, M, m["alpha"], m["beta"], m["alpha_dot"], m["beta_dot"],
                                  m["alpha_ddot"], m["beta_ddot"])


def multibody(body, trees, v, x, m):
    return body_acceleration(body, trees, quat_to_rot(x[3:7]), x[10:13], v.gravity, m["alpha"], m["beta"],
                             m["alpha_dot"], m["beta_dot"], m["alpha_ddot"], m["beta_ddot"], m["omega"], m["omega_dot"])


def test_mass_properties_equal_the_multibody_models_at_any_angles():
    rng = np.random.default_rng(5)
    for _ in range(10):
        v, body, trees = random_parts_setup(rng, n_arms=int(rng.integers(3, 7)))
        a, b = rng.uniform(0, np.pi, (2, v.n_arms))
        _, c_ref, J_ref = mass_properties(body, trees, a, b)
        c, J_c, _ = mm.mass_properties(v, a, b)
        np.testing.assert_allclose(c, c_ref, atol=1e-15)
        np.testing.assert_allclose(J_c, J_ref, rtol=1e-12, atol=1e-16)
        c0, _, J0 = mm.mass_properties(v, v.arrays.alpha_fixed, v.arrays.beta_fixed)
        np.testing.assert_allclose(c0, 0.0, atol=1e-16)                 # at rest: the body's J and centre
        np.testing.assert_allclose(J0, v.arrays.J, rtol=1e-13, atol=1e-17)


def test_model_equals_multibody_to_round_off_for_moving_parts():
    rng = np.random.default_rng(181)
    worst = 0.0
    for _ in range(40):
        v, body, trees = random_parts_setup(rng, n_arms=int(rng.integers(3, 7)))
        x, m = random_state(rng), random_motion(rng, v.n_arms)
        worst = max(worst, relative_error(model_acceleration(v, x, m), multibody(body, trees, v, x, m)))
    assert worst < ROUND_OFF


@pytest.mark.parametrize("dropped", ["moving-mass", "moving-centre", "inertia-rate"])
def test_each_part_of_the_moving_mass_distribution_is_needed(dropped):
    rng = np.random.default_rng(9)
    worst = np.inf
    for _ in range(10):
        v, body, trees = random_parts_setup(rng)
        x, m = random_state(rng), random_motion(rng, v.n_arms)
        kw = {"moving-mass": dict(moving=False), "moving-centre": dict(centre=False),
              "inertia-rate": dict(inertia_rate=False)}[dropped]
        worst = min(worst, relative_error(model_acceleration(v, x, m, **kw), multibody(body, trees, v, x, m)))
    assert worst > 1e6 * ROUND_OFF


@pytest.mark.parametrize("B", [1, 8], ids=["one-vehicle", "chunk-of-8"])
def test_compiled_derivative_with_moving_mass_equals_multibody_to_round_off(B):
    rng = np.random.default_rng(40 + B)
    setups = [random_parts_setup(rng) for _ in range(B)]
    xs = [random_state(rng) for _ in range(B)]
    ms = [random_motion(rng, 4) for _ in range(B)]
    got = compiled_acceleration([s[0] for s in setups], xs, ms, moving_mass=True)
    rigid = compiled_acceleration([s[0] for s in setups], xs, ms)
    for (v, body, trees), x, m, (acc, taken), (acc0, _) in zip(setups, xs, ms, got, rigid):
        m = {**m, **taken}
        ref = multibody(body, trees, v, x, m)
        assert relative_error(acc, ref) < ROUND_OFF
        assert relative_error(acc0, ref) > 1e6 * ROUND_OFF     # the mode's own terms make the difference


def test_preset_parts_are_the_multibody_helpers_and_move_the_centre_of_mass():
    """The preset's parts in the vehicle file are the ones the multibody helper builds from the
    datasheets (servo, motor, propeller per arm): the model with them equals the helper's tree at
    the 55 deg trim, where the centre of mass has moved ~7 mm."""
    import tiltcopter as tc

    body, trees, _ = preset_parts(BASE)
    A = BASE.arrays
    np.testing.assert_allclose(A.part_mass, [[0.043, 0.063]] * 4)
    t = tc.trim(BASE, roll=np.radians(55), pitch=0.0, yaw=0.0)
    _, c_ref, J_ref = mass_properties(body, trees, t.alpha, t.beta)
    c, J_c, _ = mm.mass_properties(BASE, t.alpha, t.beta)
    np.testing.assert_allclose(c, c_ref, atol=1e-9)
    np.testing.assert_allclose(J_c, J_ref, rtol=1e-4, atol=1e-9)       # the file's 5-digit inertias
    assert 5e-3 < np.linalg.norm(c) < 1e-2


def test_parts_the_body_cannot_hold_are_refused_on_one_line_for_moving_mass():
    """Parts heavier than the vehicle, or whose inertia exceeds the body's, are refused where the
    moving mass distribution would use them; the constant one ignores the parts (a vehicle that
    extends the preset with more arms keeps flying it)."""
    from tiltcopter.engine import simulate
    from tiltcopter.errors import InputError

    for bad, word in ((BASE.replace(arms__beta__part__mass=0.5), "body.mass"),
                      (BASE.replace(arms__alpha__part__position=(0.6, 0.0, 0.0)), "body.inertia")):
        with pytest.raises(InputError, match=word) as e:
            simulate(bad, 0.002, moving_mass=True)
        assert "\n" not in str(e.value)
        assert simulate(bad, 0.002).exit_status(0)[0].name == "FINISHED"


# ---- in flight: the engine's loop against the reference loop ----------------------------
def test_full_loop_with_moving_mass_equals_reference_step_by_step():
    """Sensors, noise and a tilted set-point (the servos swing the parts): the engine's loop
    with the moving mass distribution equals the reference loop's step by step, and differs
    from the loop without it."""
    from test_engine import compare, tilted_ref

    r = compare(BASE, 0.25, tilted_ref(0.4), moving_mass=True)
    r0 = compare(BASE, 0.25, tilted_ref(0.4))
    assert np.max(np.abs(r.state[0, :, 10:13] - r0.state[0, :, 10:13])) > 1e-3      # rad/s


def test_moving_mass_flight_is_the_same_alone_and_in_a_chunk():
    """A vehicle's flight with the moving mass distribution is the same bits alone (one-vehicle
    kernels) and in a batch of 9 (chunks of 8), single-tilt and double-tilt side by side."""
    from tiltcopter.engine import simulate
    from tiltcopter.scenario import PaperManoeuvre

    ref = PaperManoeuvre(np.radians(40)).sample(1e-3)
    single = Vehicle.from_preset("single-tilt")
    fleet = [BASE, single] * 4 + [BASE]
    x0 = np.r_[ref.p_W[0], ref.q_WB[0], np.zeros(6)]
    kw = dict(reference=ref, x0=x0, seeds=np.arange(9) % 2, moving_mass=True)
    batch = simulate(fleet, 0.6, **{**kw, "reference": [ref] * 9})
    for b in (0, 1):
        alone = simulate(fleet[b], 0.6, **{**kw, "seeds": b})
        np.testing.assert_array_equal(batch.state[b], alone.state[0])


def test_one_vehicle_moving_mass_vectorises_across_rotors():
    """The plug-in's loop across one vehicle's rotors is vector code (the body rate read before
    the loop: read inside it, from the scratch the loop writes, the loop stayed scalar and cost
    2.7 times as much), compiled afresh from the kernels' source, and it computes the same bits
    as the cached kernel for both jobs (the plant's and the controller's feed-forward)."""
    import numba as nb
    from test_multibody import pack_parameters, rotor_slots, tag_of, to_chunks, widen
    from tiltcopter.engine import kernels as k
    from tiltcopter.plant.wind import Wind, wind_filter

    rng = np.random.default_rng(7)
    N, NM = BASE.n_arms, rotor_slots(BASE.n_arms)
    P = pack_parameters([BASE], [None], chunk=1, gyroscopic=True, sensors=False, noise=False,
                        wind_filter=wind_filter(Wind(), 1e-3))[0]
    P[k.V_PFF] = 1.0      # the controller's feed-forward on
    q = rng.normal(size=4)
    z = np.r_[rng.normal(size=3), q / np.linalg.norm(q), rng.normal(size=6), rng.uniform(-1, 1, 4 * N),
              rng.uniform(500, 900, N), np.zeros(N)]
    Z = to_chunks(widen(z[None], 13, N), 1)[0]
    U = to_chunks(np.concatenate([widen(rng.uniform(-1, 1, (1, 4 * N)), 0, N), np.zeros((1, 3))], axis=1), 1)[0]
    fresh = nb.njit(**dict(k._LEAF, cache=False))(k.moving_mass.py_func)
    wr = rng.normal(size=6)
    for ctl in (False, True):
        out = []
        for f in (k.moving_mass, fresh):
            K, WR, X = np.zeros_like(Z), wr.copy(), np.zeros(k.fw_fields(NM, 1))
            X[:3] = z[10:13]
            f(tag_of(1, N), Z, P, U, K, WR, X, ctl)
            out.append((K, WR))
        np.testing.assert_array_equal(out[0][0], out[1][0])
        np.testing.assert_array_equal(out[0][1], out[1][1])
        assert np.any(out[0][1] != wr) if ctl else np.any(out[0][0][10:13] != 0.0)
    assert "fmul <" in fresh.inspect_llvm(fresh.signatures[0])      # one vehicle's kernels have no SLP vectoriser


# ---- the controller's feed-forward of the moving parts ------------------------------------
def test_moving_wrench_gives_the_moving_body_the_rigid_bodys_accelerations():
    """``moving_wrench`` inverts ``moving_acceleration`` (itself the multibody model's to
    round-off): under it the body with its moving parts has the accelerations the rigid body has
    under the wrench it was given, for random parts, motions and wrenches; under that wrench
    itself (no feed-forward) it does not."""
    rng = np.random.default_rng(77)
    worst, without = 0.0, np.inf
    for _ in range(20):
        v, _, _ = random_parts_setup(rng, n_arms=int(rng.integers(3, 7)))
        A = v.arrays
        x, m = random_state(rng), random_motion(rng, v.n_arms)
        F, M = rng.normal(scale=10.0, size=3), rng.normal(scale=0.5, size=3)
        w, g_B = x[10:13], -v.gravity * quat_to_rot(x[3:7])[2]
        motion = (m["alpha"], m["beta"], m["alpha_dot"], m["beta_dot"], m["alpha_ddot"], m["beta_ddot"])
        rigid = (g_B + F / A.mass, A.J_inv @ (M - np.cross(w, A.J @ w)))
        F2, M2 = mm.moving_wrench(v, w, F, M, *motion)
        worst = max(worst, relative_error(mm.moving_acceleration(v, w, g_B, F2, M2, *motion), rigid))
        without = min(without, relative_error(mm.moving_acceleration(v, w, g_B, F, M, *motion), rigid))
    assert worst < ROUND_OFF
    assert without > 1e6 * ROUND_OFF


def test_parts_feedforward_in_flight_equals_reference_and_changes_the_flight():
    """The engine's feed-forward (the plug-in's controller job) is the reference controller's:
    ``test_full_loop_with_moving_mass_equals_reference_step_by_step`` flies it (``for_vehicle``
    turns it on); here: it is on there, and turning it off changes the flight."""
    from test_engine import X0, tilted_ref
    from tiltcopter.control.config import AllocationConfig, ControllerConfig
    from tiltcopter.engine import simulate

    on = ControllerConfig.for_vehicle(BASE, allocation=AllocationConfig(method="exact"))
    assert on.parts_feedforward
    kw = dict(reference=tilted_ref(0.4), seeds=5, log_rate=1000, x0=X0, moving_mass=True)
    r = simulate(BASE, 0.25, gains=on, **kw)
    r0 = simulate(BASE, 0.25, gains=on.model_copy(update=dict(parts_feedforward=False)), **kw)
    assert np.max(np.abs(r.commands[0] - r0.commands[0])) > 1e-3
    # with the rigid plant the option does nothing
    rr = simulate(BASE, 0.25, gains=on, **{**kw, "moving_mass": False})
    rr0 = simulate(BASE, 0.25, gains=on.model_copy(update=dict(parts_feedforward=False)), **{**kw, "moving_mass": False})
    np.testing.assert_array_equal(rr.state[0], rr0.state[0])


def test_parts_feedforward_brings_the_manoeuvre_back_to_the_rigid_vehicles_errors():
    """The paper's manoeuvre at 55 deg, sensors and noise on: with the moving mass distribution
    and without the feed-forward the position error is several times the rigid vehicle's (the
    body recoils against the swinging parts); with it, within a quarter of it (both errors)."""
    import dataclasses

    from tiltcopter.sweep import roll_sweep, tuned_setup

    tuned = tuned_setup("exact")
    rigid = roll_sweep(BASE, rolls_deg=[55.0], setups=[tuned])[0]
    ff, off = roll_sweep(BASE, rolls_deg=[55.0], moving_mass=True,
                         setups=[tuned, dataclasses.replace(tuned, name="no-ff", parts_feedforward=False)])
    p, q = "max_position_error_m", "max_attitude_error_rad"
    assert off[p] > 3.0 * rigid[p]
    assert ff[p] < 1.25 * rigid[p] and ff[q] < 1.25 * rigid[q]
    assert ff["stable"] and off["stable"]
