"""Aerodynamic moments in wind: the rotors' drag at their hubs (in each rotor's tilted plane)
and rolling moment, and the hull's drag at its centre of pressure, in the reference plant and
the compiled derivative, against closed forms; and wind reaching the attitude through them."""

import numpy as np
import pytest

from tiltcopter import Vehicle, simulate
from tiltcopter.engine import kernels as k, plugins
from tiltcopter.engine.batch import pack_parameters, rotor_slots, tag_of, to_chunks, widen
from tiltcopter.errors import InputError
from tiltcopter.model.kinematics import rotor_position, thrust_direction
from tiltcopter.model.rotations import euler_to_quat
from tiltcopter.plant.aero import aero_params, aero_wrench, hover_drag, rotor_drag_wrench
from tiltcopter.plant.wind import Wind, wind_filter

V = Vehicle.from_preset("double-tilt-aero")
LAM, MU = V.aero.rotor_drag, V.aero.rolling_moment
W0 = 540.0  # rad/s, every rotor


def compiled_wrench(vehicle, x, alpha, beta, omega, wind_W):
    """``(F_B, M_B, domega/dt)`` of the compiled ``derivative`` (rotors, drag, moments) for one
    vehicle, the servos at rest and the motors at 0 V."""
    N = vehicle.n_arms
    z = np.r_[x, alpha, np.zeros(N), beta, np.zeros(N), omega, np.zeros(N)][None]
    u = np.r_[alpha, beta, omega, np.zeros(N), wind_W][None]
    P = pack_parameters([vehicle], [None], chunk=1, gyroscopic=False, sensors=False, noise=False,
                        wind_filter=wind_filter(Wind(), 1e-3))
    Z = to_chunks(widen(z, 13, N), 1)[0]
    U = to_chunks(np.concatenate([widen(u[:, :4 * N], 0, N), u[:, 4 * N:]], axis=1), 1)[0]
    tag, NM = tag_of(1, N), rotor_slots(N)
    mode = k.chunk_mode(tag, P[0], False, False, 1e-3)
    K, WR = np.zeros_like(Z), np.zeros(6)
    k.derivative(tag, Z, P[0], U, K, WR, np.zeros(k.fr_fields(NM, 1)), np.zeros(6 * NM), mode,
                 plugins.table_head(1, NM, aero=True))
    return WR[:3].copy(), WR[3:].copy(), K[13 + 4 * NM:13 + 4 * NM + N].copy()


def still(q=(0.0, 0.0, 0.0, 1.0), omega_B=(0.0, 0.0, 0.0)):
    return np.r_[0.0, 0, 1, q, 0, 0, 0, omega_B]


def rest(vehicle):
    A = vehicle.arrays
    return A.alpha_fixed.copy(), A.beta_fixed.copy()


def test_rotor_drag_of_a_uniform_wind_at_the_hubs_closed_form():
    """Level, at rest, rotors vertical at speed w, wind W along world x: every hub meets the air at
    (-W, 0, 0), all in the rotor's plane, so the drag is N lambda w W along x, acting at the hubs
    whose mean height h above the centre of mass gives the moment N h lambda w W about y; the
    rolling moment adds N mu w W about x.  The same in the reference and the compiled plant
    (the wind's part: the wrench less the calm one)."""
    N, W = V.n_arms, 7.0
    a, b = rest(V)
    w = np.full(N, W0)
    r = rotor_position(V, a, b)
    h = r[:, 2].mean()
    assert h > 0.01 and np.allclose(r[:, :2].sum(axis=0), 0.0, atol=1e-15)
    F_cf = np.array([N * LAM * W0 * W, 0.0, 0.0])
    M_cf = np.array([N * MU * W0 * W, N * h * LAM * W0 * W, 0.0])
    F, M = rotor_drag_wrench(V, a, b, w, np.array([-W, 0.0, 0.0]), np.zeros(3), aero_params(V))
    np.testing.assert_allclose(F, F_cf, rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(M, M_cf, rtol=1e-13, atol=1e-15)
    # compiled: the wind's part, with the hull's linear drag at the centre of mass (no moment)
    F1, M1, _ = compiled_wrench(V, still(), a, b, w, [W, 0.0, 0.0])
    F0, M0, _ = compiled_wrench(V, still(), a, b, w, [0.0, 0.0, 0.0])
    D = V.aero.linear_drag[0]
    np.testing.assert_allclose(F1 - F0, F_cf + [D * W, 0, 0], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(M1 - M0, M_cf, rtol=1e-9, atol=1e-12)


def test_rotor_drag_follows_the_tilt_and_the_body_rate():
    """A rotor tilted so that its thrust points along the wind feels no in-plane drag from it; the
    body's rotation adds omega x r at each hub: reference against a per-rotor closed form and the
    compiled plant, at a general attitude, rates, joint angles and a general wind."""
    rng = np.random.default_rng(4)
    N = V.n_arms
    a = np.radians(90 + rng.uniform(-40, 40, N))
    b = np.radians(90 + rng.uniform(-40, 40, N))
    w = rng.uniform(400, 700, N)
    q = euler_to_quat(0.3, -0.2, 0.7)
    om = np.array([0.8, -1.1, 0.5])
    x = np.r_[0.0, 0, 1, q, 1.5, -0.7, 0.3, om]
    wind = np.array([6.0, -4.0, 1.0])
    from tiltcopter.model.rotations import quat_to_rot
    v_air = x[7:10] - quat_to_rot(q).T @ wind
    n, r = thrust_direction(V, a, b), rotor_position(V, a, b)
    F_cf, M_cf = np.zeros(3), np.zeros(3)
    for i in range(N):
        vi = v_air + np.cross(om, r[i])
        perp = vi - (vi @ n[i]) * n[i]
        Fi = -LAM * w[i] * perp
        F_cf += Fi
        M_cf += np.cross(r[i], Fi) - MU * w[i] * perp
    ap = aero_params(V)
    F, M = rotor_drag_wrench(V, a, b, w, v_air, om, ap)
    np.testing.assert_allclose(F, F_cf, rtol=1e-13)
    np.testing.assert_allclose(M, M_cf, rtol=1e-12)
    # at rest every rotor thrusts along body z: an airspeed along z makes no drag, along x it does
    a0, b0 = rest(V)
    F_z, M_z = rotor_drag_wrench(V, a0, b0, w, np.array([0.0, 0.0, 3.0]), np.zeros(3), ap)
    assert np.abs(np.r_[F_z, M_z]).max() < 1e-15
    assert abs(rotor_drag_wrench(V, a0, b0, w, np.array([3.0, 0.0, 0.0]), np.zeros(3), ap)[0][0]) > 0.1
    # compiled: rotors + hull + rotor drag against the reference's parts
    from tiltcopter.model.kinematics import rotor_wrench
    Fc, Mc, dw = compiled_wrench(V, x, a, b, w, wind)
    Fr, Mr = rotor_wrench(V, a, b, w, dw)
    Fh, Mh = aero_wrench(v_air, ap, omega_B=om)
    np.testing.assert_allclose(Fc, Fr + Fh + F, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(Mc, Mr + Mh + M, rtol=1e-10, atol=1e-12)


def test_hull_drag_at_its_centre_of_pressure_closed_form():
    """Linear drag D at r_cp in a wind W along x: F = (D_x W, 0, 0), M = r_cp x F; with a body rate
    the airspeed at r_cp gains omega x r_cp.  Reference and compiled (no rotor drag here)."""
    cp = (0.01, -0.02, 0.04)
    v = V.replace(aero__centre_of_pressure=cp, aero__rotor_drag=0.0, aero__rolling_moment=0.0)
    ap = aero_params(v)
    D, W = np.asarray(v.aero.linear_drag), 5.0
    F, M = aero_wrench(np.array([-W, 0.0, 0.0]), ap)
    np.testing.assert_allclose(F, [D[0] * W, 0, 0], rtol=1e-15)
    np.testing.assert_allclose(M, np.cross(cp, [D[0] * W, 0, 0]), rtol=1e-15)
    om = np.array([0.0, 0.0, 2.0])
    F2, _ = aero_wrench(np.zeros(3), ap, omega_B=om)
    np.testing.assert_allclose(F2, -D * np.cross(om, cp), rtol=1e-15)
    a, b = rest(v)
    w = np.full(v.n_arms, W0)
    F1, M1, _ = compiled_wrench(v, still(), a, b, w, [W, 0.0, 0.0])
    F0, M0, _ = compiled_wrench(v, still(), a, b, w, [0.0, 0.0, 0.0])
    np.testing.assert_allclose(F1 - F0, F, rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(M1 - M0, M, rtol=1e-9, atol=1e-13)


def test_a_table_with_a_centre_of_pressure_is_refused():
    with pytest.raises(InputError, match="centre_of_pressure"):
        V.replace(aero__model="table", aero__table="hull-drag.csv", aero__centre_of_pressure=(0.0, 0.0, 0.1))


def test_hover_drag_is_the_linear_drag_plus_the_rotors_at_hover():
    A = V.arrays
    w_h = np.sqrt(A.mass * A.gravity / (V.n_arms * A.k))
    expect = np.asarray(V.aero.linear_drag) + np.array([1.0, 1.0, 0.0]) * V.n_arms * LAM * w_h[0]
    np.testing.assert_allclose(hover_drag(V), expect, rtol=1e-14)
    # the preset splits Faessler et al.'s identified 0.465 N/(m/s) (double-tilt's) between the hull and the rotors
    np.testing.assert_allclose(hover_drag(V)[:2], Vehicle.from_preset("double-tilt").aero.linear_drag[:2], rtol=1e-5)


def test_wind_reaches_the_attitude_through_the_moments():
    """A hover in a mean wind ramping to 12 m/s (true state, no observer): with the moments the
    attitude error is three times what the same total drag at the centre of mass (no moment,
    the double-tilt preset's 0.465 N/(m/s)) makes."""
    lumped = V.replace(aero__linear_drag=tuple(hover_drag(V)), aero__rotor_drag=0.0, aero__rolling_moment=0.0)
    ref = np.r_[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
    wind = Wind(mean_W=(12.0, 0.0, 0.0), ramp_time=0.3)
    r = simulate([V, lumped], 1.5, reference=ref, sensors=False,
                 wind=wind, log_rate=250.0)
    from tiltcopter.control.pid import attitude_error

    q = r.state[..., 3:7]
    err = np.array([[np.linalg.norm(attitude_error(qi, ref[3:7])) for qi in qs] for qs in q])
    with_moments, without = err[0].max(), err[1].max()
    # measured: 10.8 mrad against 3.4 (the translation's own coupling)
    assert with_moments > 2.5 * without
    assert with_moments - without > 5e-3


def test_the_drag_fed_forward_holds_each_rotor_in_its_plane():
    """``Controller.drag_feedforward``: level, rotors at rest (thrust along body z), a reference
    velocity along x: ``(D_x + N lambda_1 w) v``; along z only the hull's D_z (0); with the
    rotors tilted, each rotor's part is perpendicular to its thrust."""
    from tiltcopter.control.config import ControllerConfig
    from tiltcopter.control.controller import Controller, Reference

    ctl = Controller(V, ControllerConfig.for_vehicle(V, lead_time=0.0))
    x = still()
    a, b = rest(V)
    w = np.full(V.n_arms, W0)
    q = np.array([0.0, 0.0, 0.0, 1.0])
    ff = ctl.drag_feedforward(x, Reference(np.zeros(3), q, v_W=np.array([2.0, 0.0, 0.0])), (a, b, w))
    np.testing.assert_allclose(ff, [(V.aero.linear_drag[0] + V.n_arms * LAM * W0) * 2.0, 0.0, 0.0], rtol=1e-14,
                               atol=1e-15)
    ff_z = ctl.drag_feedforward(x, Reference(np.zeros(3), q, v_W=np.array([0.0, 0.0, 2.0])), (a, b, w))
    np.testing.assert_allclose(ff_z, 0.0, atol=1e-15)
    a1 = a + np.radians([30.0, -20.0, 10.0, 40.0])
    g = np.array([1.0, -2.0, 0.5])
    n = thrust_direction(V, a1, b)
    ff1 = ctl.drag_feedforward(x, Reference(np.zeros(3), q, v_W=g), (a1, b, w))
    expect = np.asarray(V.aero.linear_drag) * g + sum(LAM * W0 * (g - (g @ ni) * ni) for ni in n)
    np.testing.assert_allclose(ff1, expect, rtol=1e-13)
