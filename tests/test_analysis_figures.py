"""Figures of the analyses (Figs. 5, 8, 11): the plotted data against the paper's closed forms
and the model, and the files the CLI writes."""

import json

import numpy as np
import pytest

from tiltcopter.errors import InputError
import tiltcopter as tc
from tiltcopter import figures
from tiltcopter.cli import main
from tiltcopter.efficiency import fig5_data, hover_map, momentum_power, opposed_force
from tiltcopter.passage import (paper_min_cone_height, paper_width_bound, section_outline, tunnel_section,
                                window_figure_data)

DT, ST, TR = (tc.Vehicle.from_preset(n) for n in ("double-tilt", "single-tilt", "traditional"))
L, LX, D, LAM, LB = 0.17, 0.03, 0.2, 0.07, 0.1          # the presets' frame (double-tilt.toml)
MG = 9.81


def _png(p):
    return p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 5000


@pytest.fixture(scope="module")
def d5():
    return fig5_data(roll_deg=np.arange(0.0, 61.0, 10.0), tilt_deg=(0.0, 20.0, 40.0, 60.0))


def test_fig5_curves_are_eq25_solved(d5):
    for k, b in enumerate(np.radians(d5["tilt_deg"])):
        for j, phi in enumerate(np.radians(d5["roll_deg"])):
            # Eq. (25) as a 2x2 linear system in (F_T1, F_T2), solved here independently
            F1, F2 = np.linalg.solve([[2 * np.sin(phi + b), 2 * np.cos(phi)], [2 * np.cos(phi + b), -2 * np.sin(phi)]],
                                     [MG, 0.0])
            assert d5["F_T"][k, j] == pytest.approx(2 * abs(F1) + 2 * abs(F2), rel=1e-12)
            assert d5["F_H"][k, j] == pytest.approx(2 * abs(F1) * np.cos(phi + b), abs=1e-12)
    np.testing.assert_array_equal(d5["double_F_T"], MG)
    np.testing.assert_array_equal(d5["double_F_H"], 0.0)


def test_eq25_configuration_hovers_the_single_tilt_model():
    """Eq. (25)'s forces on the single-tilt preset (alpha = beta on arm 0, pi - beta on arm 2,
    arms 1 and 3 fixed) give the model's force m g straight up."""
    phi, b = np.radians(35.0), np.radians(25.0)
    h = tc.efficiency.single_tilt_hover(phi, b, mass=ST.mass, gravity=ST.gravity)
    alpha = np.array([b, np.pi / 2, np.pi - b, np.pi / 2])
    T = np.array([h.F_T1, h.F_T2, h.F_T1, h.F_T2])
    omega = np.sqrt(T / ST.arms[0].rotor.k)
    F_B, _ = tc.rotor_wrench(ST, alpha, np.full(4, np.pi / 2), omega)
    R = tc.model.rotations.quat_to_rot(tc.model.rotations.euler_to_quat(phi, 0.0, 0.0))
    np.testing.assert_allclose(R @ F_B, [0, 0, ST.weight], atol=1e-12)
    # Eq. (26)'s F_H: the tilted pair's horizontal push, which the fixed pair's cancels
    fh = opposed_force(ST, phi, 0, 0, alpha, np.full(4, np.pi / 2), T)
    assert fh == pytest.approx(2 * h.F_T1 * np.cos(phi + b), rel=1e-12) and fh == pytest.approx(h.F_H, rel=1e-12)
    assert fh == pytest.approx(2 * h.F_T2 * np.sin(phi), rel=1e-12)


def test_fig5_exact_trim_beside_eq25(d5):
    r = d5["roll_deg"]
    assert np.all(np.isfinite(d5["trim_F_T"]))
    assert np.all(d5["trim_F_T"] >= ST.weight - 1e-9)
    assert np.all(d5["trim_F_T"][r > 0] > ST.weight * 1.001)       # tilted: more thrust than the weight
    # Eq. (25) leaves out the drag torques the trim balances: the least powers agree within 1 %
    tilted = r >= 10
    np.testing.assert_allclose(d5["trim_power_W"][tilted], d5["eq25_best_power_W"][tilted], rtol=0.01)
    # level: all four rotors at m g / 4 by momentum theory
    assert d5["trim_power_W"][0] == pytest.approx(float(momentum_power(np.full(4, ST.weight / 4), D)), rel=1e-6)


def test_hover_maps_per_architecture():
    grid = [-40.0, 0.0, 40.0]
    m_dt, m_st, m_tr = (hover_map(v, grid, grid) for v in (DT, ST, TR))
    assert m_dt["feasible"].all()
    np.testing.assert_allclose(m_dt["thrust_to_weight"], 1.0, rtol=1e-6)
    np.testing.assert_allclose(m_dt["power_W"], float(momentum_power(np.full(4, DT.weight / 4), D)), rtol=1e-6)
    assert m_tr["feasible"].sum() == 1 and m_tr["feasible"][1, 1]
    assert np.isnan(m_tr["power_W"][0, 0])
    assert m_st["feasible"].all() and m_st["thrust_to_weight"][1, 1] == pytest.approx(1.0, rel=1e-6)
    off = np.ones((3, 3), bool)
    off[1, 1] = False
    assert np.all(m_st["thrust_to_weight"][off] > 1.01)
    with pytest.raises(InputError, match="roll_deg"):
        hover_map(DT, [np.nan], grid)


def test_fig8_sections_against_closed_forms():
    g = [0.0, 30.0, 45.0, 90.0]
    tr, dt = tunnel_section(TR, g), tunnel_section(DT, g)
    level_height = max(LX, 0.06) + max(LAM, 0.06)                # rotor top or hull, apex or hull (m)
    # a traditional quadrotor stays level: at 0 and 90 deg the tunnel sees its width and height swapped
    np.testing.assert_array_equal(tr["parallel"], [True, False, False, False])
    assert tr["width"][0] == pytest.approx(np.sqrt(2) * L + D) and tr["height"][0] == pytest.approx(level_height)
    assert tr["width"][3] == pytest.approx(level_height) and tr["height"][3] == pytest.approx(np.sqrt(2) * L + D)
    assert dt["parallel"].all()
    assert dt["width"][0] == pytest.approx(np.sqrt(2) * L + D) and dt["height"][0] == pytest.approx(level_height)
    assert np.all(dt["width"] <= paper_width_bound(L, LX, D, LAM) + 1e-12)
    # rolled 45 deg, the double-tilt vehicle fits a flatter section than the level one
    assert dt["height"][2] < 0.16 < tr["height"][2]
    # the drawn outlines span exactly the computed occupancy (cone rims sampled at 256 points)
    gr = np.radians(45.0)
    side, up = np.array([0, np.cos(gr), np.sin(gr)]), np.array([0, -np.sin(gr), np.cos(gr)])
    polys = section_outline(DT, dt["alpha"][2], dt["beta"][2], dt["rpy"][2], side, up, n=256)
    allp = np.vstack(polys)
    assert np.ptp(allp[:, 0]) == pytest.approx(dt["width"][2], abs=1e-4)
    assert np.ptp(allp[:, 1]) == pytest.approx(dt["height"][2], abs=1e-4)
    assert np.ptp(allp[:, 0]) <= dt["width"][2] + 1e-12


def test_fig11_window_data():
    w = window_figure_data(DT)
    hc = np.hypot(LX + LAM, D / 2)
    assert w["lowest_extent"] == pytest.approx(paper_min_cone_height(LX, D, LAM), rel=1e-9)
    assert w["lowest_extent"] == pytest.approx(min(LX + LAM, D**2 / (2 * hc)))
    assert w["profile"][180] == pytest.approx(D)                      # across the axis: the disc's diameter
    assert w["profile"][0] == pytest.approx(LX + LAM)                 # along the axis: rim to apex
    assert w["eq33"] == pytest.approx(np.hypot(L, LB) + D * LAM / hc)
    assert w["eq31"] == pytest.approx(np.sqrt(2) * L + 2 * max(np.hypot(LX, D / 2), LAM))
    # the folded rotor's cone in the top view is as wide across the window as its lowest profile
    folded = w["top_view"][1]
    assert np.ptp(folded[:, 1]) == pytest.approx(LX + LAM, abs=1e-9)


def test_cli_writes_the_analysis_run_folders(tmp_path):
    assert main(["efficiency", "--out", str(tmp_path / "eff"), "--roll-step-deg", "30", "--map-step-deg", "30",
                 "--map-max-deg", "30"]) == 0
    data = json.loads((tmp_path / "eff" / "efficiency.json").read_text())
    assert _png(tmp_path / "eff" / "fig5.png") and _png(tmp_path / "eff" / "hover-maps.png")
    F_T = np.array(data["fig5"]["F_T"])
    phi, b = np.radians(data["fig5"]["roll_deg"])[None, :], np.radians(data["fig5"]["tilt_deg"])[:, None]
    np.testing.assert_allclose(F_T, MG * (np.abs(np.sin(phi)) + np.abs(np.cos(phi + b))) / np.cos(b), rtol=1e-12)
    maps = {m["vehicle"]: m for m in data["maps"]}
    assert maps["traditional"]["power_W"][0][0] is None and maps["double-tilt"]["feasible"][0][0]
    assert main(["passage", "--width", "0.5", "--height", "0.3", "--out", str(tmp_path / "pas")]) == 0
    assert _png(tmp_path / "pas" / "fig8-tunnel-section.png") and _png(tmp_path / "pas" / "fig11-window.png")
    assert _png(tmp_path / "pas" / "fig11-window-plan.png")
    pas = json.loads((tmp_path / "pas" / "passage.json").read_text())
    assert pas["fit"]["fits"] and len(pas["sections"]) == 3
    plan = pas["window_plan"]
    assert plan["passes"] and plan["width"] == 0.43 and min(plan["clearance"]) > 0 and max(plan["folded"]) == 3
    assert main(["efficiency", "--out", str(tmp_path / "x"), "--map-step-deg", "0"]) == 2


def test_figures_from_python(tmp_path):
    out = figures.passage_figures(tmp_path, [DT, TR], [0.0, 45.0, 90.0])
    assert _png(out["fig8-tunnel-section.png"]) and _png(out["fig11-window.png"])
