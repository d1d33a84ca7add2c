"""Figures are written as PNG, PDF or SVG files with the data they are given: the flight against
its reference with the error in a panel of its own, legends on every axis, the phases of the
reference labelled where they are, and the exit of a flight that ended early marked."""

import numpy as np
import pytest

from tiltcopter import figures
from tiltcopter.errors import InputError
from tiltcopter.metrics import tracking_errors
from tiltcopter.model.rotations import euler_to_quat
from tiltcopter.scenario import PaperManoeuvre


def _is_png(p):
    return p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 5000


def _is_pdf(p):
    data = p.read_bytes()
    return data[:5] == b"%PDF-" and b"%%EOF" in data[-64:]


def _is_svg(p):
    import xml.etree.ElementTree as ET

    root = ET.parse(p).getroot()
    return root.tag == "{http://www.w3.org/2000/svg}svg" and len(list(root.iter())) > 100


def _flight(roll_deg=45.0, **manoeuvre):
    """A reference and a noisy 'flight' about it (a state row per reference sample)."""
    ref = PaperManoeuvre(np.radians(roll_deg), **manoeuvre).sample(0.01)
    rng = np.random.default_rng(0)
    st = np.zeros((len(ref.t), 13))
    st[:, 0:3] = ref.p_W + 1e-3 * rng.normal(size=ref.p_W.shape)
    st[:, 3:7] = euler_to_quat(*(ref.rpy + 2e-3 * rng.normal(size=ref.rpy.shape)).T)
    return ref, st


def _by_gid(fig, gid):
    return [a for ax in fig.axes for a in [*ax.lines, *ax.texts, *ax.patches] if a.get_gid() == gid]


def test_time_series_and_sweep_figures(tmp_path):
    ref = PaperManoeuvre(np.radians(45)).sample(0.01)
    rng = np.random.default_rng(0)
    rpy = ref.rpy + 1e-3 * rng.normal(size=ref.rpy.shape)
    p = ref.p_W + 1e-3 * rng.normal(size=ref.p_W.shape)
    assert _is_png(figures.plot_attitude(tmp_path / "fig13.png", ref.t, rpy, ref.rpy, ref.phase))
    assert _is_png(figures.plot_position(tmp_path / "fig14.png", ref.t, p, ref.p_W, ref.phase))
    recs = [
        {"allocator": a, "roll_deg": r, "stable": abs(r) < 60 or a == "exact",
         "max_position_error_m": 1e-3 * (1 + abs(r)), "max_attitude_error_rad": 1e-3,
         **{f"rms_{ph}_{k}": 1e-3 for ph in ("roll", "translate") for k in ("roll", "pitch", "yaw")}}
        for a in ("paper", "exact") for r in range(-90, 91, 5)
    ]
    assert _is_png(figures.plot_rms_sweep(tmp_path / "fig15.png", recs, ("roll", "pitch", "yaw"), "mrad", 1e3))
    assert _is_png(figures.plot_allocator_comparison(tmp_path / "cmp.png", recs))


def test_error_panel_plots_the_computed_error_and_its_maximum():
    ref, st = _flight()
    att, pos = figures.flight_figures(ref, st)
    err = tracking_errors(st[:, 0:3], st[:, 3:7], ref)
    for fig, key, comps in ((pos, "position", ("x", "y", "z")), (att, "attitude", ("roll", "pitch", "yaw"))):
        panel = fig.axes[3]
        (line,) = [ln for ln in panel.lines if ln.get_gid() == "error"]
        assert line.get_label() == f"{key} error"
        np.testing.assert_allclose(line.get_xdata(), ref.t, rtol=0, atol=0)
        np.testing.assert_allclose(line.get_ydata(), 1e3 * err[key], rtol=1e-12, atol=1e-12)   # mm, mrad
        parts = {ln.get_label(): ln.get_ydata() for ln in panel.lines if ln.get_gid() == "error-axis"}
        for c in comps:
            np.testing.assert_allclose(parts[f"{c} error"], 1e3 * err[c], rtol=1e-12, atol=1e-12)
        (mark,) = _by_gid(fig, "max")
        k = int(np.argmax(err[key]))
        assert mark.get_xdata()[0] == ref.t[k] and mark.get_ydata()[0] == pytest.approx(1e3 * err[key].max())
        assert f"max {1e3 * err[key].max():.2f} {'mm' if key == 'position' else 'mrad'}" in mark.get_label()
        assert panel.get_ylabel() == f"error [{'mm' if key == 'position' else 'mrad'}]"
    # the reference rows draw the reference and the flight, in the units of their labels
    np.testing.assert_allclose(att.axes[0].lines[0].get_ydata(), np.degrees(ref.rpy[:, 0]))
    np.testing.assert_allclose(pos.axes[2].lines[1].get_ydata(), st[:, 2])


def test_every_axis_has_a_legend_naming_flight_and_reference():
    ref, st = _flight()
    for fig in figures.flight_figures(ref, st, "a flight"):
        assert len(fig.axes) == 4
        for ax in fig.axes[:3]:
            names = [t.get_text() for t in ax.get_legend().get_texts()]
            assert names[:2] == ["reference", "flight"]
        names = [t.get_text() for t in fig.axes[3].get_legend().get_texts()]
        assert names[0] in ("position error", "attitude error") and names[-1].startswith("max ")


def test_phases_are_labelled_where_the_reference_has_them():
    """Times not the defaults: the labels follow the manoeuvre (roll, translation, hold)."""
    kw = dict(roll_time=1.5, hold_time=0.5, move_time=3.0, settle_time=1.5)
    ref, st = _flight(30.0, **kw)
    spans = figures.phase_spans(ref)
    assert [s[0] for s in spans] == ["roll", "translation", "hold"]
    np.testing.assert_allclose([s[1:] for s in spans], [(0.0, 2.0), (2.0, 5.0), (5.0, 6.5)], atol=1e-9)
    fig = figures.attitude_figure(ref, st)
    labels = {t.get_text(): t.get_position()[0] for t in fig.axes[0].texts if t.get_gid() == "phase"}
    assert labels == pytest.approx({"roll": 1.0, "translation": 3.5, "hold": 5.75})
    changes = sorted({ln.get_xdata()[0] for ln in _by_gid(fig, "phase") if hasattr(ln, "get_xdata")})
    assert changes == pytest.approx([2.0, 5.0])
    # the default manoeuvre: phases at 3 and 7 s
    assert [s[1] for s in figures.phase_spans(PaperManoeuvre(0.5).sample(0.01))] == pytest.approx([0.0, 3.0, 7.0])


def test_exit_marked_exactly_when_the_flight_ended_early():
    ref, st = _flight()
    for fig in figures.flight_figures(ref, st, status="finished", exit_time=9.0):
        assert _by_gid(fig, "exit") == []
    early = st.copy()
    early[412:] = np.nan                                   # the log stops where the flight did
    for fig in figures.flight_figures(ref, early, status="hit_ground", exit_time=4.115):
        marks = _by_gid(fig, "exit")
        text = [a.get_text() for a in marks if hasattr(a, "get_text")]
        assert text == ["hit_ground at 4.12 s"]
        crosses = [a for a in marks if hasattr(a, "get_marker") and a.get_marker() == "x"]
        assert len(crosses) == 4 and all(c.get_xdata()[0] == ref.t[411] for c in crosses)
        lines = [a for a in marks if hasattr(a, "get_marker") and a.get_marker() != "x"]
        assert len(lines) == 4 and all(ln.get_xdata()[0] == 4.115 for ln in lines)
        assert "exit: hit_ground" in [t.get_text() for t in fig.axes[0].get_legend().get_texts()]


@pytest.mark.parametrize("fmt, check", [("png", _is_png), ("pdf", _is_pdf), ("svg", _is_svg)])
def test_flight_figures_in_each_format(tmp_path, fmt, check):
    ref, st = _flight()
    a, p = figures.plot_flight(tmp_path / "attitude.png", tmp_path / "position.png", ref, st, "t", fmt=fmt)
    assert (a.name, p.name) == (f"attitude.{fmt}", f"position.{fmt}") and check(a) and check(p)
    assert sorted(f.name for f in tmp_path.iterdir()) == sorted([a.name, p.name])     # no temporary left
    if fmt != "png":                                   # no date inside: the same figure, the same bytes
        again = figures.plot_flight(tmp_path / "b.png", tmp_path / "c.png", ref, st, "t", fmt=fmt)[0]
        assert again.read_bytes() == a.read_bytes()
    with pytest.raises(InputError, match="figure format 'jpeg'"):
        figures.plot_flight(tmp_path / "a", tmp_path / "p", ref, st, fmt="jpeg")


def test_decimation_keeps_every_extreme():
    t = np.linspace(0.0, 60.0, 60001)
    rng = np.random.default_rng(1)
    y = np.sin(t) + 0.1 * rng.normal(size=t.size)
    y[12345], y[40000] = 5.0, -4.0                         # a spike each way
    td, yd = figures.decimate(t, y, 1000)
    assert len(td) <= 1002 and np.all(np.diff(td) > 0)
    idx = np.searchsorted(t, td)
    assert np.array_equal(t[idx], td) and np.array_equal(y[idx], yd)      # samples of the series, not new ones
    assert yd.max() == 5.0 and yd.min() == -4.0 and td[0] == 0.0 and td[-1] == 60.0
    for a, b in zip(np.linspace(0, 60001, 501).astype(int)[:-1], np.linspace(0, 60001, 501).astype(int)[1:]):
        inside = (td >= t[a]) & (td <= t[b - 1])
        assert yd[inside].max() == y[a:b].max() and yd[inside].min() == y[a:b].min()
    assert figures.decimate(t[:50], y[:50], 1000)[1] is not None and len(figures.decimate(t[:50], y[:50])[0]) == 50
