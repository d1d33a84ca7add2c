"""The model's body accelerations against an independent multibody model (``multibody.py``):
Newton-Euler of the tree body - alpha link - beta link - rotor, for random geometry, tilts,
tilt rates and accelerations, rotor speeds and accelerations and body rates.

The model keeps the body's mass distribution constant, so it is exact for moving parts whose
mass distribution does not change with the angles: centres of mass on the joint axes (or no
mass), inertia the same about every axis.  For those the NumPy model and the compiled
derivative agree with the multibody model to round-off, and each moving-part effect is
needed for it (dropping one gives errors a million times larger).  For the preset's real parts
(off-axis masses, flat inertias) the difference is the constant-inertia approximation, bounded
here as the vehicle's docs state."""

import numpy as np
import pytest

from multibody import ArmTree, Part, body_acceleration, mass_properties
from tiltcopter import Vehicle
from tiltcopter.engine import kernels as k
from tiltcopter.engine import plugins
from tiltcopter.engine.batch import pack_parameters, rotor_slots, tag_of, to_chunks, widen
from tiltcopter.model.kinematics import rotor_wrench
from tiltcopter.model.rigid_body import state_derivative
from tiltcopter.model.rotations import R_X, R_Y, R_Z, euler_to_quat, quat_to_rot
from tiltcopter.plant.servo import servo_params, servo_reaction_torque
from tiltcopter.plant.wind import Wind, wind_filter

BASE = Vehicle.from_preset("double-tilt")
ROUND_OFF = 1e-12      # relative to the size of the accelerations


def iso(I):
    return I * np.eye(3)


def random_setup(rng, n_arms=4, general_L=False):
    """A random vehicle with invariant moving parts: ``(vehicle, body part, arm trees)``.

    Alpha links' centres of mass on the alpha axis, beta links' at the motor joint (on the alpha
    axis when L runs along it; massless otherwise), massless rotors; all inertias isotropic.
    The model's spinning inertia is the propeller's plus the motor's rotor; the servos' inertias
    are everything they turn, about their axes."""
    m_body = rng.uniform(0.5, 1.5)
    arms_model, trees = [], []
    for i in range(n_arms):
        az = i * 2 * np.pi / n_arms + rng.uniform(-0.3, 0.3)
        rpy = rng.uniform(-0.3, 0.3, 3)
        offset = rng.uniform(-0.04, 0.04, 3)
        L = rng.uniform(-0.1, 0.1, 3) if general_L else np.r_[rng.uniform(0.1, 0.25), 0.0, 0.0]
        l = rng.uniform(-0.05, 0.05, 3)  # noqa: E741
        spin = int(rng.choice([-1, 1]))
        I_p, I_m = rng.uniform(1e-5, 5e-5), rng.uniform(2e-6, 1e-5)
        I_al, I_bl = rng.uniform(1e-6, 4e-5), rng.uniform(1e-6, 4e-5)
        m_a, m_b = rng.uniform(0.01, 0.06), (0.0 if general_L else rng.uniform(0.02, 0.08))
        I_s = I_p + I_m
        a = BASE.arms[0]
        servo = dict(order=2, cutoff_hz=float(rng.uniform(3, 8)), damping=float(rng.uniform(0.5, 1.0)),
                     rate_limit=1e3)
        joint = dict(tilt=True, min=-7.0, max=7.0, fixed=np.pi / 2)
        arms_model.append(a.model_copy(update=dict(
            azimuth=float(az), rotation_rpy=tuple(rpy), offset=tuple(offset), L=tuple(L), l=tuple(l),
            alpha=a.alpha.model_copy(update=dict(**joint, servo=a.alpha.servo.model_copy(
                update=dict(**servo, inertia=I_al + I_bl + I_s)))),
            beta=a.beta.model_copy(update=dict(**joint, servo=a.beta.servo.model_copy(
                update=dict(**servo, inertia=I_bl + I_s)))),
            rotor=a.rotor.model_copy(update=dict(spin=spin, inertia=I_p, motor=a.rotor.motor.model_copy(
                update=dict(rotor_inertia=I_m)))))))
        R_BA = R_Z(az) @ R_Z(rpy[2]) @ R_Y(rpy[1]) @ R_X(rpy[0])
        trees.append(ArmTree(R_BA, offset, L, l, spin, a.rotor.k, a.rotor.b,
                             alpha_link=Part(m_a, (rng.uniform(0.0, 0.1), 0.0, 0.0), iso(I_al)),
                             beta_link=Part(m_b, (0.0, 0.0, 0.0), iso(I_bl)),
                             rotor=Part(0.0, (0.0, 0.0, 0.0), iso(I_s))))
    # the body's own centre of mass where it puts the vehicle's at the origin of B
    rest = np.full(n_arms, np.pi / 2)
    m_arms, c_arms, _ = mass_properties(Part(0.0, (0, 0, 0), np.zeros((3, 3))), trees, rest, rest)
    Q = R_Z(rng.uniform(-1, 1)) @ R_X(rng.uniform(-1, 1))
    Ixy = rng.uniform(0.006, 0.015, 2)
    J0 = np.diag(np.r_[Ixy, Ixy.sum() * rng.uniform(0.6, 0.95)])     # a rigid body's: triangle inequality
    body = Part(m_body, tuple(-m_arms * c_arms / m_body), Q @ J0 @ Q.T)
    m, c, J = mass_properties(body, trees, rest, rest)
    assert np.allclose(c, 0.0, atol=1e-15)
    v = BASE.replace(aero=None).model_copy(update=dict(
        arms=tuple(arms_model), body=BASE.body.model_copy(update=dict(mass=m, inertia=tuple(map(tuple, J))))))
    return Vehicle.model_validate(v.model_dump()), body, trees


def random_motion(rng, N):
    return dict(
        alpha=rng.uniform(0.0, np.pi, N), beta=rng.uniform(0.0, np.pi, N),
        alpha_dot=rng.uniform(-6, 6, N), beta_dot=rng.uniform(-6, 6, N),
        alpha_ddot=rng.uniform(-300, 300, N), beta_ddot=rng.uniform(-300, 300, N),
        omega=rng.uniform(200, 800, N) * rng.choice([-1, 1], N), omega_dot=rng.uniform(-3e4, 3e4, N))


def random_state(rng):
    return np.r_[rng.normal(size=3), euler_to_quat(*rng.uniform(-1, 1, 3)), rng.normal(size=3),
                 rng.normal(scale=2.0, size=3)]


def model_acceleration(v, x, m, *, spin=True, tilt_rate=True, body_rate=True, reaction=True, coupling=True):
    """The NumPy model's ``(a_O, domega_B)``, with effects optionally dropped."""
    A = v.arrays
    sa, sb = servo_params(v, "alpha"), servo_params(v, "beta")
    w_B = x[10:13]
    omega_dot = m["omega_dot"] if reaction else 0.0
    F, M = rotor_wrench(v, m["alpha"], m["beta"], m["omega"], omega_dot, omega_B=w_B if body_rate else None,
                        alpha_dot=m["alpha_dot"] if tilt_rate else None, beta_dot=m["beta_dot"] if tilt_rate else None,
                        gyroscopic=spin)
    rates = dict(alpha_dot=m["alpha_dot"], beta_dot=m["beta_dot"], omega_B=w_B) if coupling else {}
    M = M + servo_reaction_torque(A.R_BA, m["alpha"], m["alpha_ddot"], m["beta_ddot"], sa.inertia, sb.inertia, **rates)
    dx = state_derivative(x, F, M, A.mass, A.J, A.J_inv, A.gravity)
    return dx[7:10] + np.cross(w_B, x[7:10]), dx[10:13]


def multibody_acceleration(v, body, trees, x, m):
    return body_acceleration(body, trees, quat_to_rot(x[3:7]), x[10:13], v.gravity, m["alpha"], m["beta"],
                             m["alpha_dot"], m["beta_dot"], m["alpha_ddot"], m["beta_ddot"], m["omega"],
                             m["omega_dot"])


def relative_error(a, b):
    """Largest difference over the size of the accelerations, linear and angular apart."""
    return max(np.max(np.abs(a[j] - b[j])) / np.max(np.abs(b[j])) for j in range(2))


@pytest.mark.parametrize("general_L", [False, True], ids=["massive-links", "general-arm-vector"])
def test_model_equals_multibody_to_round_off_for_invariant_parts(general_L):
    rng = np.random.default_rng(18 + general_L)
    worst = 0.0
    for _ in range(20):
        v, body, trees = random_setup(rng, n_arms=int(rng.integers(3, 7)), general_L=general_L)
        x, m = random_state(rng), random_motion(rng, v.n_arms)
        worst = max(worst, relative_error(model_acceleration(v, x, m), multibody_acceleration(v, body, trees, x, m)))
    assert worst < ROUND_OFF


@pytest.mark.parametrize("dropped", ["motor-rotor-inertia", "tilt-rate", "body-rate", "reaction", "servo-coupling"])
def test_each_moving_part_effect_is_needed(dropped):
    """The multibody model tells each effect apart: without it the error is far above round-off."""
    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(10):
        v, body, trees = random_setup(rng)
        x, m = random_state(rng), random_motion(rng, v.n_arms)
        mb = multibody_acceleration(v, body, trees, x, m)
        if dropped == "motor-rotor-inertia":     # the body feels the propeller's inertia alone
            v = v.replace(arms__rotor__motor__rotor_inertia=0.0)
            got = model_acceleration(v, x, m)
        else:
            flag = {"tilt-rate": "tilt_rate", "body-rate": "body_rate", "reaction": "reaction",
                    "servo-coupling": "coupling"}[dropped]
            got = model_acceleration(v, x, m, **{flag: False})
        worst = max(worst, relative_error(got, mb))
    assert worst > 1e6 * ROUND_OFF


# ---- the compiled derivative ------------------------------------------------------------
def compiled_acceleration(vehicles, xs, ms, moving_mass=False):
    """The compiled ``derivative`` for a chunk of the vehicles (one kernel set for one vehicle,
    the other for 8): servo states and commands and motor voltages set so that the second-order
    servos and the DC motors take the joint and rotor motions ``ms``; returns per vehicle
    ``(a_O, domega_B)`` and the motions the kernel took (rates, accelerations, rotor accelerations);
    ``moving_mass``: in the moving mass distribution's mode."""
    B, N = len(vehicles), vehicles[0].n_arms
    C = 1 if B == 1 else 8
    z, u = np.zeros((B, 13 + 6 * N)), np.zeros((B, 4 * N))
    for j, (v, x, m) in enumerate(zip(vehicles, xs, ms)):
        sa, sb = servo_params(v, "alpha"), servo_params(v, "beta")
        cmd = [m[q] + (m[q + "_ddot"] + 2 * s.zeta * s.omega_n * m[q + "_dot"]) / s.omega_n ** 2
               for q, s in (("alpha", sa), ("beta", sb))]
        w = m["omega"]
        volt = np.array([a.rotor.motor.back_emf_constant * w[i] + a.rotor.motor.resistance * (
            a.rotor.spinning_inertia * m["omega_dot"][i] + a.rotor.motor.viscous_friction * w[i]
            + a.rotor.b * w[i] * abs(w[i])) / a.rotor.motor.torque_constant for i, a in enumerate(v.arms)])
        z[j] = np.r_[x, m["alpha"], m["alpha_dot"], m["beta"], m["beta_dot"], w, np.zeros(N)]
        u[j] = np.r_[cmd[0], cmd[1], w, volt]
    P = pack_parameters(vehicles, [None] * B, chunk=C, gyroscopic=True, sensors=False, noise=False,
                        wind_filter=wind_filter(Wind(), 1e-3))
    Z = to_chunks(widen(z, 13, N), C)[0]
    U = to_chunks(np.concatenate([widen(u, 0, N), np.zeros((B, 3))], axis=1), C)[0]
    tag = tag_of(C, N)
    NM = rotor_slots(N)
    mode = k.chunk_mode(tag, P[0], True, True, 1e-3)
    if moving_mass:      # as run_chunk sets it
        mode = (mode | k.MODE_MASS) & ~k.MODE_REACT
    K, WR = np.zeros_like(Z), np.zeros(6 * C)
    TAB = plugins.table_head(C, NM, mass=moving_mass)
    k.derivative(tag, Z, P[0], U, K, WR, np.zeros(k.fr_fields(NM, C)), np.zeros(k.fw_fields(NM, C)), mode, TAB)
    Kv = K.reshape(-1, C)
    out = []
    for j in range(B):
        f = Kv[:, j]
        x = xs[j]
        a_O = f[7:10] + np.cross(x[10:13], x[7:10])
        taken = dict(alpha_dot=f[13:13 + N], alpha_ddot=f[13 + NM:13 + NM + N], beta_dot=f[13 + 2 * NM:13 + 2 * NM + N],
                     beta_ddot=f[13 + 3 * NM:13 + 3 * NM + N], omega_dot=f[13 + 4 * NM:13 + 4 * NM + N])
        out.append(((a_O, f[10:13]), taken))
    return out


@pytest.mark.parametrize("B", [1, 8], ids=["one-vehicle", "chunk-of-8"])
def test_compiled_derivative_equals_multibody_to_round_off(B):
    rng = np.random.default_rng(30 + B)
    setups = [random_setup(rng) for _ in range(B)]
    vs = [s[0] for s in setups]
    xs = [random_state(rng) for _ in range(B)]
    ms = [random_motion(rng, 4) for _ in range(B)]
    got = compiled_acceleration(vs, xs, ms)
    for (v, body, trees), x, m, (acc, taken) in zip(setups, xs, ms, got):
        for q, val in taken.items():          # the kernel took the motions asked for (to rounding)
            np.testing.assert_allclose(val, m[q], rtol=1e-9)
        m = {**m, **taken}
        assert relative_error(acc, multibody_acceleration(v, body, trees, x, m)) < ROUND_OFF


# ---- the preset's real parts: the constant mass distribution as an approximation ----------
def test_preset_parts_agree_at_rest_and_their_moving_centre_of_mass_is_the_error_at_a_tilt():
    """With the preset's servo, motor and propeller per arm: at the rest angles with the joints
    still, the model equals the multibody model to round-off (the body's inertia holds the parts,
    the spin their axial momentum); at the 55 deg hover trim the moved parts shift the centre of
    mass by ~7 mm, and the vehicle the model trims is not trimmed: it rolls off at
    ``J_c^-1 (F x c)`` about its true centre (the constant-inertia approximation's error)."""
    import tiltcopter as tc
    from multibody import preset_parts

    body, trees, model = preset_parts(BASE)
    rng = np.random.default_rng(3)
    N = model.n_arms
    A = model.arrays
    still = dict(alpha_dot=np.zeros(N), beta_dot=np.zeros(N), alpha_ddot=np.zeros(N), beta_ddot=np.zeros(N))
    for _ in range(10):
        x = random_state(rng)
        m = {**random_motion(rng, N), **still, "alpha": A.alpha_fixed, "beta": A.beta_fixed}
        assert relative_error(model_acceleration(model, x, m), multibody_acceleration(model, body, trees, x, m)) \
            < ROUND_OFF
    t = tc.trim(model, roll=np.radians(55), pitch=0.0, yaw=0.0)
    x = np.r_[0, 0, 0, euler_to_quat(np.radians(55), 0, 0), np.zeros(6)]
    m = dict(alpha=t.alpha, beta=t.beta, omega=t.omega, omega_dot=np.zeros(N), **still)
    a_model = model_acceleration(model, x, m)
    np.testing.assert_allclose(np.concatenate(a_model), 0.0, atol=1e-12)      # the model's trim
    _, c, J_c = mass_properties(body, trees, t.alpha, t.beta)
    assert 5e-3 < np.linalg.norm(c) < 1e-2
    F = rotor_wrench(model, t.alpha, t.beta, t.omega)[0]
    a_O, dw = multibody_acceleration(model, body, trees, x, m)
    np.testing.assert_allclose(dw, np.linalg.solve(J_c, np.cross(F, c)), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(a_O, -np.cross(dw, c), rtol=1e-10, atol=1e-12)  # the centre of mass stays
    assert np.linalg.norm(dw) > 3.0        # rad/s^2: the controller's integrators must take it up
