"""Aerodynamics: the shipped table is exact at its nodes and linear between them; linear drag; airspeed."""

from importlib import resources

import numpy as np
import pytest

import tiltcopter as tc
from tiltcopter.model.rotations import euler_to_quat, quat_to_rot
from tiltcopter.plant import (aero_params, aero_wrench, airspeed_B, hull_drag_table, interpolate_table,
                              linear_drag, load_aero_table)


def _raw():
    """The shipped file read independently of the code under test: (rows (n, 9), grids)."""
    text = resources.files("tiltcopter").joinpath("data", "hull-drag.csv").read_text()
    data = np.loadtxt([ln for ln in text.splitlines() if not ln.startswith("#")][1:], delimiter=",")
    return data, [np.unique(data[:, k]) for k in range(3)]


def test_table_is_exact_at_every_node():
    data, _ = _raw()
    table = load_aero_table("hull-drag.csv")
    out = interpolate_table(table, data[:, :3])
    assert np.array_equal(out, data[:, 3:])


def test_table_is_trilinear_between_nodes():
    data, (gu, gv, gw) = _raw()
    lookup = {tuple(r[:3]): r[3:] for r in data}
    table = load_aero_table("hull-drag.csv")
    rng = np.random.default_rng(0)
    for _ in range(200):
        i, j, k = (rng.integers(0, g.size - 1) for g in (gu, gv, gw))
        t = rng.uniform(0, 1, 3)
        q = np.array([gu[i] + t[0] * (gu[i + 1] - gu[i]), gv[j] + t[1] * (gv[j + 1] - gv[j]),
                      gw[k] + t[2] * (gw[k + 1] - gw[k])])
        expected = np.zeros(6)
        for a in (0, 1):
            for b in (0, 1):
                for c in (0, 1):
                    wgt = (t[0] if a else 1 - t[0]) * (t[1] if b else 1 - t[1]) * (t[2] if c else 1 - t[2])
                    expected += wgt * lookup[(gu[i + a], gv[j + b], gw[k + c])]
        assert np.allclose(interpolate_table(table, q), expected, rtol=1e-12, atol=1e-12)
    # along one axis inside one cell the value is an affine function: zero second differences
    s = np.linspace(gu[3], gu[4], 7)
    line = interpolate_table(table, np.stack([s, np.full(7, 1.3), np.full(7, -0.7)], axis=1))
    assert np.allclose(np.diff(line, 2, axis=0), 0.0, atol=1e-12)


def test_outside_the_table_its_edge_values_hold():
    table = load_aero_table("hull-drag.csv")
    inside = interpolate_table(table, np.array([20.0, -3.0, 20.0]))
    outside = interpolate_table(table, np.array([35.0, -3.0, 1e3]))
    assert np.array_equal(inside, outside)
    assert np.array_equal(interpolate_table(table, np.array([-1e9, 0.0, 0.0])),
                          interpolate_table(table, np.array([-20.0, 0.0, 0.0])))


def test_shipped_table_is_its_documented_formula():
    v = tc.Vehicle.from_preset("double-tilt")
    table = load_aero_table("hull-drag.csv")
    f = hull_drag_table(v.body.size, table.u)
    assert np.allclose(f.values, table.values, rtol=1e-15, atol=0)
    # and the formula: F_x = -rho C_d (s_y s_z) u |u| / 2 at u = 8 m/s
    F = interpolate_table(table, np.array([8.0, 0.0, 0.0]))
    assert F[0] == pytest.approx(-0.5 * 1.225 * 1.05 * 0.1 * 0.12 * 64.0, rel=1e-14)
    assert "Hoerner" in table.source


def test_linear_drag_and_airspeed_in_wind():
    v = tc.Vehicle.from_preset("double-tilt")
    p = aero_params(v)
    q = euler_to_quat(0.3, -0.2, 1.1)
    wind_W = np.array([3.0, -1.0, 0.5])
    # a vehicle at rest in the wind feels the wind's direction, in body axes
    va = airspeed_B(np.zeros(3), q, wind_W)
    assert np.allclose(va, -quat_to_rot(q).T @ wind_W)
    F, M = aero_wrench(va, p)
    D = np.array(v.aero.linear_drag)
    assert np.allclose(F, D * (quat_to_rot(q).T @ wind_W)) and np.all(M == 0)
    # moving with the wind: no airspeed, no drag
    v_B = quat_to_rot(q).T @ wind_W
    assert np.allclose(aero_wrench(airspeed_B(v_B, q, wind_W), p)[0], 0.0, atol=1e-15)
    assert np.array_equal(linear_drag(np.ones((5, 3)), D), -np.broadcast_to(D, (5, 3)))


def test_table_model_from_a_description_and_batch(tmp_path):
    v = tc.Vehicle.from_preset("double-tilt").replace(aero={"model": "table", "table": "hull-drag.csv"})
    p = aero_params(v)
    x = np.random.default_rng(1).uniform(-25, 25, (4, 6, 3))
    F, M = aero_wrench(x, p)
    for i in range(4):
        Fi, Mi = aero_wrench(x[i], p)
        assert np.array_equal(Fi, F[i]) and np.array_equal(Mi, M[i])
    assert np.all(F * x <= 0)  # drag opposes the airspeed on every axis
    with pytest.raises(tc.DescriptionError, match="table"):
        tc.Vehicle.from_preset("double-tilt").replace(aero={"model": "table"})
    assert aero_params(tc.Vehicle.from_preset("crazyflie")).kind == 0


def test_a_table_with_torques_from_a_file(tmp_path):
    g = np.array([-1.0, 0.0, 2.0])
    rows = ["# synthetic", "u,v,w,Fx,Fy,Fz,Mx,My,Mz"]
    for u in g[::-1]:  # any row order
        for v in g:
            for w in g:
                rows.append(",".join(str(x) for x in (u, v, w, u, v, w, u * v, v * w, 3.0)))
    f = tmp_path / "t.csv"
    f.write_text("\n".join(rows))
    table = load_aero_table(str(f))
    out = interpolate_table(table, np.array([0.5, 1.0, -0.5]))
    # force affine in each coordinate: exact; u*v is bilinear: exact too
    assert np.allclose(out, [0.5, 1.0, -0.5, 0.5, -0.5, 3.0], atol=1e-15)


@pytest.mark.parametrize("rows, match", [
    (["u,v,w,Fx,Fy,Fz,Mx,My"], "header"),
    (["u,v,w,Fx,Fy,Fz,Mx,My,Mz", "0,0,0,1,1,1,0,0,0", "1,0,0,1,1,1,0,0,0", "0,1,0,1,1,1,0,0,0"], "grid"),
    (["u,v,w,Fx,Fy,Fz,Mx,My,Mz", "0,0,0,1,1,1,0,0,x"], "line 2 holds a cell that is not a number"),
])
def test_bad_tables_refused(tmp_path, rows, match):
    f = tmp_path / "bad.csv"
    f.write_text("\n".join(rows))
    with pytest.raises(ValueError, match=match):
        load_aero_table(str(f))
    with pytest.raises(ValueError, match="no such file"):
        load_aero_table("no-such-table.csv")
