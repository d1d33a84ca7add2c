"""The reference model against the paper's closed forms and independent constructions."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import tiltcopter as tc
from tiltcopter.model import kinematics as kin
from tiltcopter.model.rotations import R_X, R_Y, R_Z, euler_to_quat, quat_to_euler, quat_to_rot

RNG = np.random.default_rng(7)


def c(x):
    return np.cos(x)


def s(x):
    return np.sin(x)


@pytest.fixture(scope="module")
def double():
    return tc.Vehicle.from_preset("double-tilt")


def general_vehicle(n_arms=5):
    """Arms with all three components of L and l, offsets and non-axisymmetric placement."""
    base = tc.Vehicle.from_preset("double-tilt")
    arms = []
    for i in range(n_arms):
        a = base.arms[i % 4]
        arms.append(a.model_copy(update=dict(
            azimuth=float(RNG.uniform(-np.pi, np.pi)),
            rotation_rpy=tuple(RNG.uniform(-0.3, 0.3, 3)),
            offset=tuple(RNG.uniform(-0.05, 0.05, 3)),
            L=tuple(RNG.uniform(-0.2, 0.2, 3)),
            l=tuple(RNG.uniform(-0.05, 0.05, 3)),
            rotor=a.rotor.model_copy(update=dict(spin=int(RNG.choice([-1, 1])))),
        )))
    return tc.Vehicle(name="general", body=base.body, arms=tuple(arms))


def test_elementary_rotations_match_scipy():
    ang = RNG.uniform(-4, 4, 20)
    for mine, axis in ((R_X, "x"), (R_Y, "y"), (R_Z, "z")):
        np.testing.assert_allclose(mine(ang), Rotation.from_euler(axis, ang[:, None]).as_matrix(), atol=1e-14)


def test_eq7_is_the_composition_of_elementary_rotations():
    a, b = RNG.uniform(-np.pi, np.pi, (2, 50))
    eq7 = np.stack([
        np.stack([-c(b), 0 * a, -s(b)], -1),
        np.stack([c(a) * s(b), s(a), -c(a) * c(b)], -1),
        np.stack([s(a) * s(b), -c(a), -s(a) * c(b)], -1),
    ], -2)
    composed = np.stack([
        Rotation.from_euler("x", ai - np.pi / 2).as_matrix() @ Rotation.from_euler("y", bi - np.pi).as_matrix()
        for ai, bi in zip(a, b)
    ])
    np.testing.assert_allclose(eq7, composed, atol=1e-14)
    np.testing.assert_allclose(kin.rotor_rotation_in_arm(a, b), eq7, atol=1e-14)


def test_eq7_eq8_with_arm_placement(double):
    a, b = RNG.uniform(0, np.pi, (2, 10, 4))
    L, l = double.arms[0].L[0], double.arms[0].l[0]
    R = kin.rotor_rotation(double, a, b)
    r = kin.rotor_position(double, a, b)
    for i in range(4):
        Rb = R_Z(i * np.pi / 2)
        eq8 = np.stack([L - c(b[:, i]) * l, c(a[:, i]) * s(b[:, i]) * l, s(a[:, i]) * s(b[:, i]) * l], -1)
        np.testing.assert_allclose(r[:, i], eq8 @ Rb.T, atol=1e-14)
        np.testing.assert_allclose(R[:, i], Rb @ kin.rotor_rotation_in_arm(a[:, i], b[:, i]), atol=1e-14)


def test_general_offsets_position_from_frame_chain():
    v = general_vehicle()
    A = v.arrays
    a, b = RNG.uniform(-np.pi, np.pi, (2, v.n_arms))
    r = kin.rotor_position(v, a, b)
    for i, arm in enumerate(v.arms):
        rr, pp, yy = arm.rotation_rpy
        R_BA = Rotation.from_euler("z", arm.azimuth) * Rotation.from_euler("ZYX", [yy, pp, rr])
        R_A = R_BA * Rotation.from_euler("x", a[i] - np.pi / 2)
        R_P = R_A * Rotation.from_euler("y", b[i] - np.pi)
        expected = np.array(arm.offset) + R_A.apply(arm.L) + R_P.apply(arm.l)
        np.testing.assert_allclose(r[i], expected, atol=1e-14)
        np.testing.assert_allclose(A.R_BA[i], R_BA.as_matrix(), atol=1e-14)


def test_moment_is_r_cross_f_plus_drag_for_general_offsets():
    v = general_vehicle(6)
    A = v.arrays
    a, b = RNG.uniform(-np.pi, np.pi, (2, 8, v.n_arms))
    w = RNG.uniform(-800, 800, (8, v.n_arms))
    wd = RNG.uniform(-1e4, 1e4, (8, v.n_arms))
    F = kin.rotor_forces(v, a, b, w)
    M = kin.rotor_moments(v, a, b, w, wd)
    d = kin.thrust_direction(v, a, b)
    r = kin.rotor_position(v, a, b)
    drag = A.spin * (A.b * w * np.abs(w) + A.spin_inertia * wd)
    np.testing.assert_allclose(M, np.cross(r, F) + d * drag[..., None], rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(np.linalg.norm(F, axis=-1), A.k * w**2, rtol=1e-12)


def test_eq15_closed_form(double):
    a, b = RNG.uniform(0, np.pi, (2, 30, 4))
    w = RNG.uniform(0, 800, (30, 4))
    A = double.arrays
    FT = A.k * w**2
    M_F = kin.rotor_moments(double, a, b, w) - kin.thrust_direction(double, a, b) * (A.spin * A.b * w**2)[..., None]
    L, l = A.L[0, 0], A.l[0, 0]
    for i in range(4):
        ai, bi = a[:, i], b[:, i]
        eq15 = np.stack([0 * ai, s(ai) * s(bi) * ((c(bi) * l - L) - c(bi) * l),
                         c(ai) * s(bi) * ((L - c(bi) * l) + c(bi) * l)], -1) * FT[:, i, None]
        np.testing.assert_allclose(M_F[:, i], eq15 @ R_Z(i * np.pi / 2).T, rtol=1e-10, atol=1e-13)


def test_single_tilt_recovers_eqs_18_to_20():
    v = tc.Vehicle.from_preset("single-tilt")
    A = v.arrays
    a = RNG.uniform(0, np.pi, (20, 4))
    junk_beta = RNG.uniform(0, np.pi, (20, 4))  # absent joint: ignored
    w = RNG.uniform(0, 800, (20, 4))
    FT, MT = A.k * w**2, A.b * w**2
    F = kin.rotor_forces(v, a, junk_beta, w)
    M = kin.rotor_moments(v, a, junk_beta, w)
    L = A.L[0, 0]
    for i in range(4):
        Rb = R_Z(i * np.pi / 2)
        ai = a[:, i]
        e18 = np.stack([0 * ai, c(ai), s(ai)], -1)
        e19 = np.stack([0 * ai, -L * s(ai), L * c(ai)], -1)
        np.testing.assert_allclose(F[:, i], (e18 * FT[:, i, None]) @ Rb.T, atol=1e-12)
        expected_M = (e19 * FT[:, i, None] + A.spin[i] * e18 * MT[:, i, None]) @ Rb.T
        np.testing.assert_allclose(M[:, i], expected_M, atol=1e-12)


def test_traditional_recovers_eqs_21_to_23():
    v = tc.Vehicle.from_preset("traditional")
    A = v.arrays
    junk = RNG.uniform(0, np.pi, (2, 20, 4))
    w = RNG.uniform(0, 800, (20, 4))
    F = kin.rotor_forces(v, junk[0], junk[1], w)
    M = kin.rotor_moments(v, junk[0], junk[1], w)
    L = A.L[0, 0]
    for i in range(4):
        Rb = R_Z(i * np.pi / 2)
        ez = np.array([0, 0, 1.0])
        np.testing.assert_allclose(F[:, i], np.outer(A.k[i] * w[:, i] ** 2, Rb @ ez), atol=1e-12)
        expected = np.outer(A.k[i] * w[:, i] ** 2, Rb @ [0, -L, 0]) + np.outer(A.spin[i] * A.b[i] * w[:, i] ** 2, Rb @ ez)
        np.testing.assert_allclose(M[:, i], expected, atol=1e-12)


@pytest.mark.parametrize("name", ["traditional", "double-tilt", "hummingbird", "crazyflie"])
def test_hover_with_a_quarter_of_the_weight_per_rotor(name):
    v = tc.Vehicle.from_preset(name)
    A = v.arrays
    w = np.sqrt(v.weight / 4 / A.k)
    half_pi = np.full(4, np.pi / 2)
    F, M = tc.rotor_wrench(v, half_pi, half_pi, w)
    np.testing.assert_allclose(A.k * w**2, v.weight / 4)
    np.testing.assert_allclose(F, [0, 0, v.weight], atol=1e-12 * v.weight)
    np.testing.assert_allclose(M, 0, atol=1e-12 * v.weight)
    x = tc.make_state(p_W=(1, 2, 3))
    dx = tc.model.state_derivative(x, F, M, A.mass, A.J, A.J_inv, A.gravity)
    np.testing.assert_allclose(dx, 0, atol=1e-12)


def test_thrust_reverses_with_speed_and_drag_with_spin(double):
    half_pi = np.full(4, np.pi / 2)
    w = np.array([500.0, 0, 0, 0])
    F1, M1 = tc.rotor_wrench(double, half_pi, half_pi, w)
    F2, M2 = tc.rotor_wrench(double, half_pi, half_pi, -w)
    np.testing.assert_allclose(F2, -F1, atol=1e-14)
    np.testing.assert_allclose(M2, -M1, atol=1e-14)
    wz = np.array([500.0, 0, 0, 0]), np.array([0, 500.0, 0, 0])
    yaw = [tc.rotor_wrench(double, half_pi, half_pi, w)[1][2] for w in wz]
    assert yaw[0] > 0 > yaw[1]  # opposite handedness reacts opposite yaw


def test_gyroscopic_torque():
    v = general_vehicle(4)
    A = v.arrays
    a, b = RNG.uniform(-np.pi, np.pi, (2, 4))
    ad, bd = RNG.uniform(-5, 5, (2, 4))
    w = RNG.uniform(-800, 800, 4)
    omega_B = RNG.normal(size=3)
    base = kin.rotor_moments(v, a, b, w)
    gyro = kin.rotor_moments(v, a, b, w, omega_B=omega_B, alpha_dot=ad, beta_dot=bd, gyroscopic=True) - base

    def h(t):  # rotor angular momenta in B when the joints move at constant rate
        return -(A.spin * A.spin_inertia * w)[:, None] * kin.thrust_direction(v, a + ad * t, b + bd * t)

    eps = 1e-6
    h_dot = (h(eps) - h(-eps)) / (2 * eps)
    np.testing.assert_allclose(gyro, -np.cross(omega_B, h(0.0)) - h_dot, rtol=1e-7, atol=1e-12)


def test_batched_equals_single(double):
    a, b = RNG.uniform(0, np.pi, (2, 3, 5, 4))
    w = RNG.uniform(-800, 800, (3, 5, 4))
    F, M = tc.rotor_wrench(double, a, b, w)
    assert F.shape == M.shape == (3, 5, 3)
    for i in range(3):
        for j in range(5):
            Fs, Ms = tc.rotor_wrench(double, a[i, j], b[i, j], w[i, j])
            np.testing.assert_array_equal(F[i, j], Fs)
            np.testing.assert_array_equal(M[i, j], Ms)


def test_euler_quaternion_round_trip():
    rpy = np.stack([RNG.uniform(-3, 3, 40), RNG.uniform(-1.5, 1.5, 40), RNG.uniform(-3, 3, 40)], -1)
    q = euler_to_quat(*rpy.T)
    np.testing.assert_allclose(quat_to_euler(q), rpy, atol=1e-12)
    np.testing.assert_allclose(quat_to_rot(q), Rotation.from_euler("ZYX", rpy[:, ::-1]).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(q, Rotation.from_euler("ZYX", rpy[:, ::-1]).as_quat() * np.sign(q[:, 3:]) * np.sign(
        Rotation.from_euler("ZYX", rpy[:, ::-1]).as_quat()[:, 3:]), atol=1e-12)
