"""Way-point scenarios at any attitude, and the rolled tunnel of Sec. 3.1 flown per architecture
against the exact geometry."""

import numpy as np
import pytest

from tiltcopter.errors import InputError
import tiltcopter as tc
from tiltcopter.engine.simulate import ExitStatus
from tiltcopter.flight import fly, tunnel_geometry, tunnel_sweep
from tiltcopter.model.rotations import euler_to_quat, quat_mul, quat_to_rot
from tiltcopter.scenario import RolledTunnel, Waypoint, WaypointScenario

DT, ST, TR = (tc.Vehicle.from_preset(n) for n in ("double-tilt", "single-tilt", "traditional"))


def _same_rotation(q1, q2):
    return np.allclose(quat_to_rot(q1), quat_to_rot(q2), atol=1e-9)


def test_waypoints_at_any_attitude_with_rates_and_accelerations_filled_in():
    sc = WaypointScenario((Waypoint((0, 0, 1)),
                           Waypoint((0.4, -0.2, 1.3), rpy=(0.6, -0.4, 1.2)),
                           Waypoint((0.4, -0.2, 1.3), rpy=(-0.5, 0.3, -2.5), duration=3.0, phase="turn"),
                           Waypoint((0.0, 0.3, 1.0), rpy=(0.0, 0.0, 0.0))), max_speed=0.4, max_rate=0.8)
    dt = 1e-3
    r = sc.sample(dt)
    tk = sc.times()
    for w, t in zip(sc.waypoints, tk):
        j = int(round(t / dt))
        assert _same_rotation(r.q_WB[j], w.quaternion) and np.allclose(r.p_W[j], w.p_W, atol=1e-12)
    # the rates are the derivatives of the poses: body rate from q, velocity and acceleration from p
    dq = np.gradient(r.q_WB, r.t, axis=0)
    w_num = 2 * quat_mul(r.q_WB * [-1, -1, -1, 1], dq)[:, :3]
    inner = slice(2, -2)
    np.testing.assert_allclose(r.omega_B[inner], w_num[inner], atol=2e-5)
    np.testing.assert_allclose(r.domega_B[inner], np.gradient(r.omega_B, r.t, axis=0)[inner], atol=2e-3)
    np.testing.assert_allclose(r.v_W[inner], np.gradient(r.p_W, r.t, axis=0)[inner], atol=1e-5)
    np.testing.assert_allclose(r.a_W[inner], np.gradient(r.v_W, r.t, axis=0)[inner], atol=1e-3)
    # minimum-jerk timing: each free segment's time from the closed-form peaks (15/8 of the mean
    # speed, 10/sqrt(3) of distance / T^2), the binding limit met and none exceeded
    d = sc.durations()
    assert d[1] == 3.0
    for k in (0, 2):
        A, B = sc.waypoints[k], sc.waypoints[k + 1]
        dp = np.linalg.norm(np.subtract(B.p_W, A.p_W))
        Ra, Rb = quat_to_rot(A.quaternion), quat_to_rot(B.quaternion)
        th = np.arccos(np.clip((np.trace(Ra.T @ Rb) - 1) / 2, -1, 1))
        expect = max(0.5, 15 / 8 * dp / 0.4, np.sqrt(10 / np.sqrt(3) * dp / 1.0), 15 / 8 * th / 0.8,
                     np.sqrt(10 / np.sqrt(3) * th / 2.0))
        assert d[k] == pytest.approx(expect, rel=1e-9)
        seg = (r.t >= tk[k]) & (r.t <= tk[k + 1])
        peak_v, peak_w = np.max(np.linalg.norm(r.v_W[seg], axis=1)), np.max(np.linalg.norm(r.omega_B[seg], axis=1))
        assert peak_v <= 0.4 + 1e-6 and peak_w <= 0.8 + 1e-6
        assert max(peak_v / 0.4, peak_w / 0.8) == pytest.approx(1.0, abs=1e-4) or d[k] > max(
            15 / 8 * dp / 0.4, 15 / 8 * th / 0.8)
    assert r.phases == ("move", "turn") and r.phase[-1] == 0 and r.phase[int(round(tk[2] / dt)) - 1] == 1
    with pytest.raises(InputError, match="two or more"):
        WaypointScenario((Waypoint((0, 0, 0)),))
    with pytest.raises(InputError, match="q_WB"):
        Waypoint((0, 0, 0), q_WB=(0, 0, 0, 2))


def test_tilt_with_acceleration_points_the_thrust_along_a_plus_g():
    sc = WaypointScenario((Waypoint((0, 0, 1), rpy=(0, 0, 0.7)), Waypoint((1.0, 0.5, 1.2), rpy=(0, 0, 0.7))),
                          tilt_with_acceleration=True)
    r = sc.sample(1e-3)
    f = r.a_W + [0, 0, 9.81]
    z_B = quat_to_rot(r.q_WB)[:, :, 2]
    np.testing.assert_allclose(z_B, f / np.linalg.norm(f, axis=1, keepdims=True), atol=1e-12)
    assert np.max(np.abs(r.rpy[:, :2])) > 0.01


@pytest.fixture(scope="module")
def rolled():
    """One batch: the 45 deg rolled tunnel (0.5 x 0.2 m) flown parallel to its walls."""
    tunnels = [RolledTunnel(0.5, 0.2).centred_for(v) for v in (DT, ST, TR)]
    return tunnels, fly([DT, ST, TR], [t.scenario() for t in tunnels])


def test_double_tilt_passes_the_rolled_tunnel(rolled):
    tunnels, out = rolled
    assert out.passed[0] and out.status(0)[0] == ExitStatus.FINISHED and out.contacts[0] is None
    geo = tunnel_geometry(DT, tunnels[0])
    # its hover cross-section leaves (0.2 - 0.152) / 2 = 24 mm each side; flown, within 5 mm of that
    assert 0.019 < out.least_clearance[0] <= (0.2 - geo["height"]) / 2 + 1e-9
    assert out.final_error[0] < 0.005


def test_single_tilt_passes_with_less_margin(rolled):
    tunnels, out = rolled
    geo = tunnel_geometry(ST, tunnels[1])
    assert geo["hover_feasible"] and geo["height"] > tunnel_geometry(DT, tunnels[0])["height"]
    assert out.passed[1] and 0.005 < out.least_clearance[1] < out.least_clearance[0]


def test_traditional_cannot_hold_the_attitude_and_does_not_pass(rolled):
    tunnels, out = rolled
    geo = tunnel_geometry(TR, tunnels[2])
    assert not geo["hover_feasible"] and "no hover" in geo["message"]
    # it falls out of the tunnel: onto simulate's default ground, or out of bounds, or into a wall
    assert not out.passed[2] and out.status(2)[0] in (ExitStatus.HIT_GROUND, ExitStatus.LEFT_BOUNDS, ExitStatus.CONTACT)
    # flown level, as it can, its section (0.311 m across a 45 deg tunnel) hits the 0.2 m tunnel
    level = RolledTunnel(0.5, 0.2, attitude="level").centred_for(TR)
    assert tunnel_geometry(TR, level)["height"] > 0.3
    lv = fly(TR, level.scenario(), controller="cascade")
    assert lv.status(0)[0] == ExitStatus.CONTACT and lv.contacts[0].part.startswith("rotor")
    assert lv.contacts[0].obstacle in ("tunnel 0", "mouth 1")


def test_narrowest_height_brackets_the_exact_geometry():
    geo = tunnel_geometry(DT, RolledTunnel(0.6, 0.6).centred_for(DT))["height"]
    r = tunnel_sweep(DT, [geo - 0.006, geo + 0.012], dimension="height", other=0.6)
    assert r["passed"].tolist() == [False, True] and r["narrowest"] == pytest.approx(geo + 0.012)
    assert r["status"][0] == "CONTACT"


def test_rotor_by_rotor_window_in_exact_geometry():
    from tiltcopter.flight import folded_angles, narrowest_window, window_passage
    from tiltcopter.model.kinematics import thrust_direction

    # a folded rotor's axis lies across the window (y_W), within the joints' travel
    for i in range(4):
        a, b = folded_angles(DT, i, np.radians(40))
        al, be = np.full(4, np.pi / 2), np.full(4, np.pi / 2)
        al[i], be[i] = a, b
        d = quat_to_rot(euler_to_quat(0, 0, np.radians(40))) @ thrust_direction(DT, al, be)[i]
        assert abs(abs(d[1]) - 1) < 1e-12 and 0 <= a <= np.pi and 0 <= b <= np.pi
    # unfolded, the narrowest window at 45 deg yaw is Sec. 3.1's sqrt(2) L + d
    r = narrowest_window(DT, 0.5, [np.pi / 4], fold=False, lo=0.40, hi=0.46, step=0.005)
    assert r["width"] == pytest.approx(np.sqrt(2) * 0.17 + 0.2, abs=1e-3)
    # rotor by rotor (each folded and off in turn, the other three hovering), a narrower one passes
    w = window_passage(DT, 0.43, 0.5, np.radians(40), step=0.005)
    assert w["passes"] and all(w["hover_on_three"])
    # two opposite rotors fold, one at a time, with an unfolded stretch between them
    runs = [int(f) for k, f in enumerate(w["folded"]) if k == 0 or f != w["folded"][k - 1]]
    assert runs == [-1, 3, -1, 1, -1]
    assert not window_passage(DT, 0.43, 0.5, np.radians(40), fold=False, step=0.005)["passes"]
    assert np.all(w["clearance"] > 0) and w["clearance"].min() < 0.01


def test_rotor_by_rotor_window_flown():
    """Sec. 3.2 flown: through a 0.42 m window, narrower than the 0.440 m the unfolded vehicle
    needs at any yaw, rotors 3 and 1 switched off, folded and back on in turn."""
    from tiltcopter.flight import fold_intervals, window_flight

    r = window_flight(DT, 0.42, np.radians(37.5))
    out, plan = r["outcome"], r["plan"]
    assert out.passed[0] and out.contacts[0] is None and out.status(0)[0] == ExitStatus.FINISHED
    # a tight passage, and no touch: 0.5 mm of clearance with the rotors' gyroscopic torque and the
    # servos' reaction on (the default plant), 4.7 mm without them
    assert 0 < out.least_clearance[0] < 0.02
    res = out.result
    from tiltcopter.metrics import tracking_errors

    err = tracking_errors(res.state[0, :, :3], res.state[0, :, 3:7], r["reference"].every(10))
    # 57 mrad at most with the default plant: the gyroscopic torque of the three carrying rotors'
    # tilting (the controller does not feed it forward) adds 18 mrad to the paper's plant's 39
    assert err["attitude"].max() < 0.065 and err["position"].max() < 0.03
    assert [s[0] for s in fold_intervals(plan)] == [3, 1]
    for i, t_off, _, t_unfold, _, _ in r["events"]:
        during = (res.t > t_off + 0.3) & (res.t < t_unfold)
        assert np.all(np.abs(res.motor[0, during, i]) < 5.0)              # off while folded
        assert np.all(res.motor[0, during, (i + 2) % 4] > 100.0)          # the opposite one carries
    assert np.all(np.abs(res.motor[0, -50:, :4] - 536) < 20)               # all four back on at the end


def test_changing_rotor_weights_equals_an_allocator_built_with_them():
    from tiltcopter.control.allocation import ExactAllocator
    from tiltcopter.control.config import AllocationConfig, AllocationMethod

    F, M = np.array([0.5, -0.3, 10.0]), np.array([0.02, -0.01, 0.005])
    rest = np.full(4, np.pi / 2)
    alloc = ExactAllocator(DT)
    alloc.allocate(F, M, rest, rest)                     # fills the solver cache with unit weights
    w = (1.0, 1.0, 1.0, 1e3)
    alloc.set_rotor_weights(w)
    fresh = ExactAllocator(DT, AllocationConfig(method=AllocationMethod.EXACT, rotor_weights=w))
    a, b = alloc.allocate(F, M, rest, rest), fresh.allocate(F, M, rest, rest)
    np.testing.assert_array_equal(a.thrust, b.thrust)
    assert abs(a.thrust[3]) < 0.01 * abs(a.thrust[0])
    with pytest.raises(InputError, match="positive"):
        alloc.set_rotor_weights((1.0, 1.0, 0.0, 1.0))
