"""Obstacles: the exact (GJK) part-to-box distances against brute-force sampling, constructed
hits and near-misses for every part, and contacts cut out of a simulated flight."""

import numpy as np
import pytest

from tiltcopter.errors import InputError
import tiltcopter as tc
from tiltcopter.engine.simulate import ExitStatus
from tiltcopter.obstacles import (Box, Scene, Tunnel, Window, check_flight, clearance, part_distances, part_name,
                                  point_box_distance, vehicle_parts)

V = tc.Vehicle.from_preset("double-tilt")
UP = np.full(4, np.pi / 2)
LEVEL = np.array([0.0, 0.0, 0.0, 1.0])


def _unit(x):
    return x / np.linalg.norm(x)


def _sample_part(kind, row, rng, n=6000):
    """Points of a part (its surface and inside): the brute-force picture of its geometry."""
    if kind == 0:
        R, h = row[3:12].reshape(3, 3), row[12:15]
        u = rng.uniform(-1, 1, (n, 3))
        m = n // 3
        u[np.arange(m), rng.integers(0, 3, m)] = np.sign(rng.uniform(-1, 1, m))        # faces
        k = rng.integers(0, 3, m)
        u[m + np.arange(m), k] = np.sign(rng.uniform(-1, 1, m))                        # edges
        u[m + np.arange(m), (k + 1) % 3] = np.sign(rng.uniform(-1, 1, m))
        return row[0:3] + (u * h) @ R.T
    if kind == 1:
        s = np.linspace(0, 1, n)[:, None]
        return row[0:3] * (1 - s) + row[3:6] * s
    base, a, r, h = row[0:3], row[3:6], row[6], row[7]
    u = _unit(np.cross(a, [0.3, 0.5, 0.8]))
    w = np.cross(a, u)
    s = np.sqrt(rng.uniform(0, 1, n))
    s[: n // 3] = 1.0                                      # the disc and its rim
    rho = np.where(np.arange(n) < n // 6, 1.0, rng.uniform(0, 1, n))
    rho[n // 3:] = 1.0                                     # the lateral surface
    th = rng.uniform(0, 2 * np.pi, n)
    return (base - h * a) + (s * h)[:, None] * a + (s * r * rho)[:, None] * (np.outer(np.cos(th), u)
                                                                           + np.outer(np.sin(th), w))


def test_exact_distances_against_brute_force_sampling():
    rng = np.random.default_rng(0)
    checked = {0: 0, 1: 0, 2: 0}
    for trial in range(6):
        alpha, beta = rng.uniform(0, np.pi, 4), rng.uniform(0, np.pi, 4)
        q = _unit(rng.normal(size=4))
        box = Box(tuple(rng.uniform(-0.3, 0.3, 3)), tuple(rng.uniform(0.03, 0.25, 3)), tuple(rng.uniform(-3, 3, 3)))
        kinds, rows, _ = vehicle_parts(V, [0, 0, 0], q, alpha, beta)
        d = part_distances(V, Scene((box,)), [0, 0, 0], q, alpha, beta)[0, :, 0]
        for p, kind in enumerate(kinds):
            pts = _sample_part(kind, rows[0, p], rng)
            brute = point_box_distance(pts, box).min()
            assert brute >= d[p] - 1e-9, (trial, p)               # no point of the part is nearer than GJK says
            assert brute <= d[p] + 4e-3, (trial, p)               # and dense samples come close to it
            checked[kind] += 1
            if d[p] == 0.0:
                assert brute <= 4e-3
    assert min(checked.values()) >= 6


def test_distance_is_the_gap_for_separated_and_zero_for_overlapping_boxes():
    # the hull alone against a box beside it: the gap along x, then overlap
    for gap, expect in ((0.013, 0.013), (-0.004, 0.0)):
        box = Box((0.05 + gap + 0.05, 0.0, 0.0), (0.1, 0.02, 0.02), name="slab")
        d = part_distances(V, Scene((box,)), [0, 0, 0], LEVEL, UP, UP)[0, 0, 0]
        assert d == pytest.approx(expect, abs=1e-9)


def _arm(i):
    c, s = np.cos(i * np.pi / 2), np.sin(i * np.pi / 2)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _probe(part, i, eps):
    """A small box ``eps`` m from one part of the level vehicle (negative: overlapping it)."""
    R = _arm(i)
    if part == "hull":
        return Box((0.0, 0.0, 0.06 + eps + 0.02), (0.04, 0.04, 0.04), name="probe")
    if part == "arm":          # under the arm between the hull and the rotor's cone
        return Box(tuple(R @ [0.075, 0.0, -eps - 0.005]), (0.01, 0.01, 0.01), (0, 0, i * np.pi / 2), "probe")
    return Box(tuple(R @ [0.23, 0.0, 0.03 + eps + 0.005]), (0.01, 0.01, 0.01), (0, 0, i * np.pi / 2), "probe")


@pytest.mark.parametrize("eps", [0.002, -0.002])
def test_constructed_hits_and_near_misses_for_every_part(eps):
    cases = [("hull", 0)] + [(k, i) for k in ("arm", "rotor") for i in range(4)]
    for part, i in cases:
        c = clearance(V, Scene((Box((5, 5, 5), (0.1, 0.1, 0.1), name="far"), _probe(part, i, eps))),
                      [0, 0, 0], LEVEL, UP, UP)
        assert part_name(int(c.part[0]), 4) == ("hull" if part == "hull" else f"{part} {i}")
        assert c.obstacle[0] == 1
        assert c.distance[0] == pytest.approx(max(eps, 0.0), abs=1e-9)


def test_tunnel_and_window_walls_where_they_should_be():
    t = Tunnel((1.0, 2.0, 0.5), length=2.0, width=0.5, height=0.2, rpy=(np.pi / 4, 0.1, 0.3))
    w = Window((0.0, 0.0, 1.0), width=0.3, height=0.25, rpy=(0.2, 0.0, 0.5))
    for obj, half_w, half_h in ((t, 0.25, 0.1), (w, 0.15, 0.125)):
        R = tc.model.rotations.quat_to_rot(tc.model.rotations.euler_to_quat(*obj.rpy))
        sc = Scene((obj,))
        boxes = [Box(tuple(b[0:3]), tuple(2 * b[12:15]), tuple(tc.model.rotations.quat_to_euler(
            _quat_of(b[3:12].reshape(3, 3))))) for b in sc.boxes]
        for local, gap in (((0, half_w - 0.01, 0), 0.01), ((0, 0, -half_h + 0.003), 0.003),
                           ((0, half_w + 0.001, 0), 0.0)):
            pt = np.asarray(obj.center) + R @ np.asarray(local, float)
            assert min(point_box_distance(pt, b) for b in boxes) == pytest.approx(gap, abs=1e-12)
    with pytest.raises(InputError, match="frame"):
        Window((0, 0, 0), 1.0, 0.5, frame=0.8)
    with pytest.raises(InputError, match="Box.size"):
        Box((0, 0, 0), (0.1, -0.1, 0.1))
    with pytest.raises(InputError, match="Tunnel.width"):
        Tunnel((0, 0, 0), 1.0, 0.0, 0.2)


def _quat_of(R):
    from scipy.spatial.transform import Rotation
    return Rotation.from_matrix(R).as_quat()


def test_contact_is_an_exit_status_with_time_part_and_obstacle():
    # two hovering vehicles: one 3 mm under a plate, one placed 2 mm into it
    x0 = np.zeros((2, 13))
    x0[:, 6] = 1.0
    x0[1, 2] = 0.005
    plate = Box((0.0, 0.0, 0.06 + 0.003 + 0.01), (0.4, 0.4, 0.02), name="ceiling")
    res = tc.simulate([V, V], 0.3, x0=x0, sensors=False, log_rate=1000.0)
    out, contacts, least = check_flight(res, V, Scene((Box((3, 0, 0), (1, 1, 1)), plate)))
    assert out.exit_status(0) == (ExitStatus.FINISHED, pytest.approx(0.3))
    assert contacts[0] is None and least[0] == pytest.approx(0.003, abs=2e-4)
    assert out.exit_status(1) == (ExitStatus.CONTACT, 0.0)
    assert contacts[1].part == "hull" and contacts[1].obstacle == "ceiling 1" and contacts[1].time == 0.0
    assert least[1] == 0.0 and np.all(np.isnan(out.state[1, 1:])) and np.all(np.isfinite(out.state[0]))


def test_clearance_without_obstacles_is_infinite_and_names_nothing():
    import numpy as np

    from tiltcopter import Vehicle
    from tiltcopter.obstacles import Scene, clearance

    v = Vehicle.from_preset("double-tilt")
    A = v.arrays
    c = clearance(v, Scene(()), np.zeros((3, 3)), np.tile([0.0, 0.0, 0.0, 1.0], (3, 1)),
                  np.tile(A.alpha_fixed, (3, 1)), np.tile(A.beta_fixed, (3, 1)))
    assert np.all(np.isinf(c.distance)) and np.all(c.part == -1) and np.all(c.obstacle == -1)
