"""The 3D replay page: its data match the flight; in headless Chromium it plays in flight time at any
frame rate, fills the window and keeps the vehicle in view."""

import json
import re
import shutil
import subprocess

import numpy as np
import pytest

import tiltcopter as tc
from tiltcopter.model.kinematics import rotor_position
from tiltcopter.model.rotations import euler_to_quat
from tiltcopter.replay import replay_data, write_replay

V = tc.Vehicle.from_preset("double-tilt")


def flight(T=50):
    t = np.linspace(0, 2, T)
    q = euler_to_quat(np.linspace(0, 0.8, T), 0 * t, 0 * t)
    x = np.zeros((T, 13))
    x[:, 0] = np.linspace(0, 1, T)
    x[:, 2] = 1.0
    x[:, 3:7] = q
    alpha = np.full((T, 4), np.pi / 2) + np.linspace(0, 0.3, T)[:, None]
    beta = np.full((T, 4), np.pi / 2)
    return t, x, alpha, beta


def test_replay_data_matches_the_flight():
    t, x, a, b = flight()
    d = replay_data(V, t, x, a, b, reference_p_W=x[:, 0:3])
    assert len(d["t"]) == len(d["p"]) == len(d["rotor"]) == 50
    r = np.array(d["rotor"]) - np.array(d["p"])[:, None, :]
    np.testing.assert_allclose(np.linalg.norm(r, axis=-1), np.linalg.norm(rotor_position(V, a, b), axis=-1), atol=2e-5)
    np.testing.assert_allclose(np.linalg.norm(np.array(d["axis"]), axis=-1), 1.0, atol=2e-5)
    with pytest.raises(ValueError, match="finite"):
        replay_data(V, t, np.full_like(x, np.nan), a, b)


def _chromium_page(tmp_path, html_file, viewport, init_script=None):
    """A headless Chromium page on ``html_file`` (Debian's chromium, driven by playwright)."""
    from playwright.sync_api import sync_playwright

    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    assert exe, "the replay test needs Debian's chromium (apt-get install chromium)"
    pw = sync_playwright().start()
    browser = pw.chromium.launch(executable_path=exe, args=["--no-sandbox", "--disable-gpu"])
    page = browser.new_page(viewport=viewport)
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    if init_script:
        page.add_init_script(init_script)
    page.goto(html_file.as_uri())
    page.wait_for_load_state("load")

    def close():
        browser.close()
        pw.stop()
        assert not errors, errors
    return page, close


# animation frames driven by the test at a chosen rate instead of the display's
FRAMES = """
window.__frames = []; window.__ts = 0;
window.requestAnimationFrame = cb => { window.__frames.push(cb); return window.__frames.length; };
window.__run = (n, hz) => { for (let i = 0; i < n; i++) { const cbs = window.__frames; window.__frames = [];
  window.__ts += 1000 / hz; cbs.forEach(cb => cb(window.__ts)); } };
"""


def long_flight(T=2000, seconds=9.0):
    t = np.linspace(0, seconds, T)
    q = euler_to_quat(np.deg2rad(45) * np.clip(t / 2, 0, 1), 0 * t, 0 * t)
    x = np.zeros((T, 13))
    x[:, 0], x[:, 1], x[:, 2] = np.clip(t - 3, 0, 1), 0.5 * np.clip(t - 3, 0, 1), 1.0
    x[:, 3:7] = q
    a = np.full((T, 4), np.pi / 2) + 0.4 * np.sin(t)[:, None]
    return t, x, a, np.full((T, 4), np.pi / 2)


@pytest.mark.parametrize("hz", [30, 60, 144, 240])
def test_play_keeps_flight_time_at_any_frame_rate(tmp_path, hz):
    """3 s of frames play 3 s of flight at 1x, 2 s play 0.5 s at 0.25x: samples 13.5 ms apart are
    longer than a frame at 144 and 240 Hz, where the old page stood still, and shorter at 30 Hz,
    where it dropped each frame's remainder."""
    t, x, a, b = long_flight()
    page_file = write_replay(tmp_path / "r.html", replay_data(V, t, x, a, b, x[:, 0:3]), title="rate")
    page, close = _chromium_page(tmp_path, page_file, {"width": 900, "height": 600}, FRAMES)
    try:
        page.click("#play")
        page.evaluate(f"window.__run({3 * hz}, {hz})")
        # within a sample's spacing and the first frame (which starts the clock)
        tol = page.evaluate("D.t[1] - D.t[0]") + 1 / hz + 1e-9
        assert abs(page.evaluate("D.t[k]") - 3.0) <= tol
        assert page.evaluate("playing") and page.text_content("#play") == "pause"
        page.select_option("#speed", "0.25")
        page.evaluate(f"window.__run({2 * hz}, {hz})")
        assert abs(page.evaluate("D.t[k]") - 3.5) <= tol
        page.select_option("#speed", "4")
        page.evaluate(f"window.__run({3 * hz}, {hz})")      # runs past the end: stops on the last sample
        assert page.evaluate("k") == page.evaluate("n - 1") and not page.evaluate("playing")
    finally:
        close()


PROJECTED = """() => {
  const pts = [];
  for (let j = 0; j < n; j++) {
    const p = D.p[j], R = D.R[j], h = D.box.map(v => v / 2);
    for (const sx of [-1, 1]) for (const sy of [-1, 1]) for (const sz of [-1, 1])
      pts.push(add(add(add(p, [R[0], R[3], R[6]], sx * h[0]), [R[1], R[4], R[7]], sy * h[1]), [R[2], R[5], R[8]], sz * h[2]));
    D.rotor[j].forEach((r, i) => { const ax = D.axis[j][i], u = unit(cross(ax, Math.abs(ax[2]) < 0.9 ? [0, 0, 1] : [1, 0, 0])),
      v = cross(ax, u);
      for (let m = 0; m < 16; m++) { const th = 2 * Math.PI * m / 16;
        pts.push(add(add(r, u, D.radius[i] * Math.cos(th)), v, D.radius[i] * Math.sin(th))); }
      pts.push(add(r, ax, 0.15)); });
  }
  D.path.forEach(p => pts.push(p));
  const q = pts.map(proj);
  return {w: cv.width, h: cv.height, cw: cv.clientWidth, ch: cv.clientHeight, dpr: devicePixelRatio,
          x0: Math.min(...q.map(v => v[0])), x1: Math.max(...q.map(v => v[0])),
          y0: Math.min(...q.map(v => v[1])), y1: Math.max(...q.map(v => v[1]))};
}"""


def test_canvas_fills_the_window_and_keeps_the_vehicle_in_view(tmp_path):
    """At every sample, every view angle tried and two window sizes the vehicle's box, rotor
    rings and thrust axes project inside the canvas, which follows the window's size."""
    t, x, a, b = long_flight()
    page_file = write_replay(tmp_path / "r.html", replay_data(V, t, x, a, b, x[:, 0:3]), title="fit")
    page, close = _chromium_page(tmp_path, page_file, {"width": 900, "height": 600})
    try:
        for size in ({"width": 900, "height": 600}, {"width": 420, "height": 700}):
            page.set_viewport_size(size)
            page.wait_for_timeout(100)
            bar = page.evaluate("document.getElementById('bar').getBoundingClientRect().height")
            for az, el in ((-0.9, 0.45), (0.3, 1.4), (2.0, -1.2)):
                r = page.evaluate(f"(() => {{ az = {az}; el = {el}; fit(); draw(); return ({PROJECTED})(); }})()")
                assert r["cw"] == size["width"] and abs(r["ch"] - (size["height"] - bar)) <= 2
                assert r["w"] == round(r["cw"] * r["dpr"]) and r["h"] == round(r["ch"] * r["dpr"])
                assert 0 <= r["x0"] and r["x1"] <= r["w"] and 0 <= r["y0"] and r["y1"] <= r["h"], r
                # and it is not drawn needlessly small: one direction spans most of the canvas
                assert max((r["x1"] - r["x0"]) / r["w"], (r["y1"] - r["y0"]) / r["h"]) > 0.8, r
    finally:
        close()


def test_slider_shows_the_sample_it_names(tmp_path):
    t, x, a, b = flight()
    page_file = write_replay(tmp_path / "r.html", replay_data(V, t, x, a, b, x[:, 0:3]), title="test")
    page, close = _chromium_page(tmp_path, page_file, {"width": 900, "height": 600})
    try:
        page.fill("#t", "49")
        page.dispatch_event("#t", "input")
        label = page.text_content("#label")
        assert label.startswith("t = 2.00 s") and "double-tilt" in label
        assert page.evaluate("clock") == pytest.approx(2.0)
    finally:
        close()
