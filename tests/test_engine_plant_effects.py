"""The servos' reaction torque and the aerodynamic table in the closed loop: the engine equals the
NumPy reference loop step by step with each on, and each does what its physics says."""

import numpy as np
import pytest

from tiltcopter import Vehicle
from tiltcopter.control.config import AllocationConfig, ControllerConfig
from tiltcopter.engine import ExitStatus, simulate
from tiltcopter.engine import kernels as k
from tiltcopter.engine.batch import TablePack, pack_parameters
from tiltcopter.engine.reference import LoopOptions, reference_loop
from tiltcopter.engine.simulate import reference_rows
from tiltcopter.model.kinematics import rotor_wrench
from tiltcopter.model.rotations import R_X, euler_to_quat, quat_to_rot
from tiltcopter.plant.aero import AeroTable, aero_configuration, interpolate_table, load_aero_table
from tiltcopter.plant.servo import servo_params
from tiltcopter.plant.wind import Wind, wind_filter

RTOL = 1e-10
DT = 1e-3
V = Vehicle.from_preset("double-tilt")
TABLE5 = "rotor-hull-drag.csv"     # over (u, v, w, dx, dy)
TABLE3 = "hull-drag.csv"           # over (u, v, w)
X0 = np.r_[0.0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0]


def with_table(name):
    # the shipped tables hold the rotors' drag themselves (plant.aero.rotor_hull_drag_table)
    return V.replace(aero__model="table", aero__table=name, aero__rotor_drag=0.0, aero__rolling_moment=0.0)


def tilted_ref(roll=0.3):
    return np.r_[0.1, -0.05, 0.3, euler_to_quat(roll, 0.1, 0.0)]


def close(a, b):
    """Equal to RTOL relative to each column's size (a physically zero column against 1e-4 of the array's)."""
    a, b = np.asarray(a), np.asarray(b)
    col = np.nanmax(np.abs(b), axis=tuple(range(b.ndim - 1)), keepdims=True)
    scale = np.maximum(col, 1e-4 * np.nanmax(np.abs(b))) + 1e-300
    np.testing.assert_allclose(a / scale, b / scale, rtol=0, atol=RTOL)


def compare(vehicle, t_final, ref, *, wind=None, seed=5, servo_reaction=True, sensors=True, gyroscopic=True):
    cfg = ControllerConfig.for_vehicle(vehicle, allocation=AllocationConfig(method="exact"))
    r = simulate(vehicle, t_final, reference=ref, gains=cfg, wind=wind, seeds=seed, log_rate=1000,
                 servo_reaction=servo_reaction, sensors=sensors, gyroscopic=gyroscopic)
    n = int(round(t_final / DT))
    s = vehicle.sensors
    opts = LoopOptions(DT, int(round(1 / (cfg.rate * DT))), int(round(1 / (s.imu.rate_hz * DT))),
                       int(round(1 / (s.pose.rate_hz * DT))), int(np.ceil(s.pose.latency / DT - 1e-9)), 1, sensors,
                       True, gyroscopic, (-np.inf, 100.0, 100.0, 100.0), servo_reaction=servo_reaction)
    rt, rows = reference_rows(ref, None, 1, X0[None])
    idx = np.searchsorted(rt, np.arange(n + 1) * DT + 1e-9 * DT, side="right") - 1
    out = reference_loop(vehicle, cfg, opts, n, X0, rows[0, idx], True, seed, wind)
    assert r.status[0] == out["status"] == ExitStatus.FINISHED
    for name in ("state", "servo", "motor", "commands", "measurement", "reference", "wrench"):
        close(getattr(r, name)[0], out[name])
    return r, out


# ---- the compiled table twin --------------------------------------------------------------
def packed(table):
    tables = TablePack()
    o = tables.offset(table)
    assert tables.offset(table) == o          # a shared table is packed once
    return tables.array(), o


@pytest.mark.parametrize("name", [TABLE5, TABLE3])
def test_compiled_table_equals_interpolate_table_inside_and_clamped_outside(name):
    table = load_aero_table(name)
    TAB, o = packed(table)
    rng = np.random.default_rng(2)
    d = 3 + len(table.config_names)
    lo = np.array([g[0] for g in table.grids])
    hi = np.array([g[-1] for g in table.grids])
    # inside, beyond the edges (clamped), and exactly on nodes
    X = np.concatenate([rng.uniform(lo, hi, (300, d)), rng.uniform(lo - 0.5 * (hi - lo), hi + 0.5 * (hi - lo), (100, d)),
                        np.array([[rng.choice(g) for g in table.grids] for _ in range(50)])])
    out = np.empty((X.shape[0], 6))
    k.table_lookup_rows(TAB, o, X, out)
    ref = interpolate_table(table, X[:, :3], X[:, 3:] if d > 3 else None)
    np.testing.assert_allclose(out, ref, rtol=1e-13, atol=1e-13 * np.max(np.abs(ref)))
    assert np.max(np.abs(ref)) > 1.0          # the points reach the table's large values


def test_compiled_table_with_one_configuration_axis_is_multilinear():
    """A 4-axis table over (u, v, w, dy) whose values are multilinear: the twin reproduces them
    exactly between nodes, after another table in the same pack (offsets)."""
    g = np.array([-2.0, 0.5, 3.0])
    c = np.array([-0.4, 0.1, 0.6])
    U, Vv, W, DY = np.meshgrid(g, g, g, c, indexing="ij")

    def f(u, v, w, dy):
        return np.stack([u - 2 * v, u * v * w * dy, 3 * dy, w * dy, v, np.ones_like(u)], -1)

    table = AeroTable(g, g, g, f(U, Vv, W, DY), config_names=("dy",), config_grids=(c,))
    tables = TablePack()
    tables.offset(load_aero_table(TABLE3))
    o = tables.offset(table)
    assert o > 0
    X = np.random.default_rng(3).uniform([-2, -2, -2, -0.4], [3, 3, 3, 0.6], (200, 4))
    out = np.empty((200, 6))
    k.table_lookup_rows(tables.array(), o, X, out)
    np.testing.assert_allclose(out, f(*X.T), rtol=1e-12, atol=1e-12)


# ---- agreement with the reference loop ------------------------------------------------------
def test_loop_with_configuration_table_equals_reference_in_turbulence():
    wind = Wind(mean_W=(3.0, -1.5, 0.5), turbulence="dryden")
    compare(with_table(TABLE5), 0.2, tilted_ref(), wind=wind, seed=4)


def test_loop_with_servo_reaction_equals_reference():
    r, _ = compare(V, 0.2, tilted_ref(0.4), servo_reaction=True, gyroscopic=True, seed=9)
    assert np.max(np.abs(r.servo[0, :, 4:8])) > 0.1     # the servos move, so the torque is exercised


def test_loop_with_both_effects_without_sensors_equals_reference():
    compare(with_table(TABLE3), 0.15, tilted_ref(), wind=Wind(mean_W=(5.0, 0.0, 0.0)), servo_reaction=True,
            sensors=False)


def test_batch_of_different_tables_equals_single_runs():
    """Vehicles with two tables and linear drag in one batch (chunks of 8, each mixing them): each equals its own run."""
    vs = [with_table(TABLE5), V, with_table(TABLE3)] * 12
    wind = Wind(mean_W=(4.0, 2.0, 0.0))
    ref = tilted_ref()
    many = simulate(vs, 0.1, reference=np.tile(ref, (len(vs), 1)), seeds=np.zeros(len(vs), dtype=int), wind=wind,
                    servo_reaction=True)
    for j in (30, 34, 35):
        one = simulate(vs[j], 0.1, reference=ref, seeds=0, wind=wind, servo_reaction=True)
        for name in ("state", "servo", "motor", "wrench"):
            np.testing.assert_allclose(getattr(many, name)[j], getattr(one, name)[0], rtol=RTOL, atol=1e-12)
    # the three aerodynamic models give three different wrenches
    F = many.wrench[:3, -1, :3]
    assert np.min([np.linalg.norm(F[a] - F[b]) for a, b in ((0, 1), (1, 2), (0, 2))]) > 1e-3


# ---- physics ------------------------------------------------------------------------------
@pytest.mark.parametrize("joint, rotor", [("alpha", 0), ("beta", 1)])
def test_servo_step_gives_the_body_minus_I_theta_ddot_about_the_joint_axis(joint, rotor):
    """A step of one servo command from rest: at t = 0 the reaction torque is -I theta_ddot
    about the joint axis with theta_ddot = -w_c^2 (c - theta) (first-order servo), and over the
    first step the body rate changes by J^-1 (I w_c dtheta) times that axis (the RK4 stages of
    theta_ddot = -w_c dtheta/dt sum to -w_c dtheta)."""
    A = V.arrays
    N = V.n_arms
    w0 = np.sqrt(V.weight / (N * A.k[0]))
    step = 0.1
    cmd = np.r_[A.alpha_fixed, A.beta_fixed, np.full(N, w0)]
    j = (0 if joint == "alpha" else N) + rotor
    cmd[j] += step

    def run(on):
        # the reaction alone: the rotors' gyroscopic torque and their drag's damping of the body
        # rate (plant.aero) off in both runs
        return simulate(V.replace(aero__rotor_drag=0.0, aero__rolling_moment=0.0), 0.002,
                        controller=lambda t, y: cmd, sensors=False, log_rate=1000, servo_reaction=on,
                        gyroscopic=False)

    on, off = run(True), run(False)
    sp = servo_params(V, joint)
    assert sp.kind[rotor] == 1 and sp.inertia[rotor] > 0
    w_c, inertia = sp.omega_c[rotor], sp.inertia[rotor]
    a0 = A.alpha_fixed[rotor]
    axis = A.R_BA[rotor] @ (np.r_[1.0, 0, 0] if joint == "alpha" else R_X(a0 - np.pi / 2) @ np.r_[0.0, 1, 0])
    theta_ddot = -w_c ** 2 * step
    np.testing.assert_allclose(on.wrench[0, 0, 3:] - off.wrench[0, 0, 3:], -inertia * theta_ddot * axis,
                               rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(on.wrench[0, 0, :3], off.wrench[0, 0, :3], rtol=0, atol=0)   # no force
    servo_col = (0 if joint == "alpha" else 2 * N) + rotor
    d_theta = on.servo[0, 1, servo_col] - on.servo[0, 0, servo_col]
    assert d_theta > 0.5 * w_c * step * DT
    d_omega = on.state[0, 1, 10:13] - off.state[0, 1, 10:13]
    # to the coupling omega x J omega with the rate the thrust change starts (1e-8 of it)
    np.testing.assert_allclose(d_omega, A.J_inv @ (inertia * w_c * d_theta * axis), rtol=1e-6,
                               atol=1e-6 * np.abs(d_omega).max())
    assert np.abs(d_omega).max() > 1e-4


def test_steady_hover_in_wind_meets_the_table_drag():
    """Holding station in a constant wind, the rotors' force (from the logged servo angles and
    motor speeds through the kinematics) plus the table's value at the airspeed -R^T wind and the
    rotors' configuration balances the weight, and the table's drag is not small against the
    residual."""
    vehicle = with_table(TABLE5)
    wind = np.array([6.0, -3.0, 0.0])
    ref = np.r_[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
    r = simulate(vehicle, 8.0, reference=ref, sensors=False, wind=Wind(mean_W=tuple(wind)), log_rate=50)
    assert r.status[0] == ExitStatus.FINISHED
    last = r.t > 7.5
    x = r.state[0, last]
    assert np.max(np.abs(x[:, 7:10])) < 1e-3 and np.max(np.abs(x[:, :3])) < 0.05   # at rest, in place
    N = vehicle.n_arms
    alpha, beta = r.servo[0, last, :N], r.servo[0, last, 2 * N:3 * N]
    omega = r.motor[0, last, :N]
    F_rot, M_rot = rotor_wrench(vehicle, alpha, beta, omega)
    R = quat_to_rot(x[:, 3:7])
    v_air = -np.einsum("tji,j->ti", R, wind)
    config = aero_configuration(vehicle, alpha, beta)
    assert np.min(np.abs(config)) > 0.03            # level body, rotors tilted into the wind: off the dx, dy = 0 nodes
    table = interpolate_table(load_aero_table(TABLE5), v_air, config)
    weight_B = np.einsum("tji,j->ti", R, np.r_[0.0, 0.0, vehicle.weight])
    residual = F_rot + table[:, :3] - weight_B
    drag = np.linalg.norm(table[:, :3], axis=1)
    assert np.min(drag) > 0.3
    assert np.max(np.abs(residual)) < 1e-3 * np.min(drag)
    # and the torques balance too (the table's torque from the rotors' drag at their centres)
    assert np.max(np.abs(table[:, 3:])) > 0.01
    assert np.max(np.abs(M_rot + table[:, 3:])) < 1e-3 * np.max(np.abs(table[:, 3:]))


def test_table_vehicle_needs_a_table_pack():
    with pytest.raises(ValueError, match="tables=TablePack"):
        pack_parameters([with_table(TABLE3)], [None], gyroscopic=False, sensors=False, noise=False,
                        wind_filter=wind_filter(Wind(), DT))
