"""The 3D replay page: its data match the flight; in headless Chromium it plays in flight time at any
frame rate and in real time, fills the window, follows or frames the vehicle, and draws the vehicle,
its thrusts to scale, obstacles, the contact, a world triad and a scale bar."""

import io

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


def _chromium_page(tmp_path, html_file, viewport, init_script=None, query=""):
    """A headless Chromium page on ``html_file`` (Debian's chromium, driven by playwright)."""
    from playwright.sync_api import sync_playwright

    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    assert exe, "the replay test needs Debian's chromium (apt-get install chromium)"
    pw = sync_playwright().start()
    browser = pw.chromium.launch(executable_path=exe, args=["--no-sandbox", "--disable-gpu"])
    page = browser.new_page(viewport=viewport)
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    if init_script:
        page.add_init_script(init_script)
    page.goto(html_file.as_uri() + query)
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
        assert abs(float(page.get_attribute("body", "data-time")) - 3.0) <= 0.1 * 3.0
        assert float(page.get_attribute("body", "data-time")) == pytest.approx(page.evaluate("clock"), abs=1e-4)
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
  for (let j = 0; j < n; j++) vehiclePoints(j).forEach(p => pts.push(p));
  D.path.forEach(p => pts.push(p));
  const q = pts.map(proj);
  return {w: cv.width, h: cv.height, cw: cv.clientWidth, ch: cv.clientHeight, dpr: devicePixelRatio,
          x0: Math.min(...q.map(v => v[0])), x1: Math.max(...q.map(v => v[0])),
          y0: Math.min(...q.map(v => v[1])), y1: Math.max(...q.map(v => v[1]))};
}"""


def test_canvas_fills_the_window_and_keeps_the_vehicle_in_view(tmp_path):
    """With the whole-scene camera, at every sample, every view angle tried and two window sizes
    the vehicle's box, rotor rings and thrust arrows project inside the canvas, which follows the
    window's size."""
    t, x, a, b = long_flight()
    page_file = write_replay(tmp_path / "r.html", replay_data(V, t, x, a, b, x[:, 0:3]), title="fit")
    page, close = _chromium_page(tmp_path, page_file, {"width": 900, "height": 600})
    try:
        page.select_option("#camera", "scene")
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


def test_autoplay_plays_in_real_time(tmp_path):
    """``?autoplay=1`` starts playing at once; with the display's own frames (no driving), the
    playback time on ``<body data-time>`` advances as the wall clock does, within 10 %."""
    t, x, a, b = long_flight()
    page_file = write_replay(tmp_path / "r.html", replay_data(V, t, x, a, b, x[:, 0:3]), title="auto")
    page, close = _chromium_page(tmp_path, page_file, {"width": 900, "height": 600}, query="?autoplay=1")
    try:
        page.wait_for_timeout(300)
        w0, p0 = page.evaluate("[performance.now(), +document.body.dataset.time]")
        page.wait_for_timeout(2500)
        w1, p1 = page.evaluate("[performance.now(), +document.body.dataset.time]")
        assert page.evaluate("playing")
        assert abs((p1 - p0) - (w1 - w0) / 1000) <= 0.1 * (w1 - w0) / 1000, (p1 - p0, (w1 - w0) / 1000)
    finally:
        close()


def _pixels(png: bytes):
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)


def _near(img, rgb, box=None, tol=40):
    """How many pixels of ``img`` (inside ``box`` = x0, y0, x1, y1) are within ``tol`` of ``rgb``."""
    if box is not None:
        x0, y0, x1, y1 = (int(round(v)) for v in box)
        img = img[max(0, y0):max(0, y1), max(0, x0):max(0, x1)]
    return int(np.sum(np.all(np.abs(img - np.array(rgb)) <= tol, axis=-1)))


BODY_BOX = """j => { const q = vehiclePoints(j).slice(0, 8).map(proj), d = devicePixelRatio;
  return [Math.min(...q.map(v => v[0])) / d, Math.min(...q.map(v => v[1])) / d,
          Math.max(...q.map(v => v[0])) / d, Math.max(...q.map(v => v[1])) / d]; }"""


def _seek(page, j):
    page.fill("#t", str(j))
    page.dispatch_event("#t", "input")


def test_screenshots_show_the_vehicle_drawn_and_moving(tmp_path):
    """On screenshots (whole-scene camera) the body's dark edges lie inside its projected box at
    the first sample and at a late one, 1 m away; the first box is empty of them at the late time."""
    t, x, a, b = long_flight()
    page_file = write_replay(tmp_path / "r.html", replay_data(V, t, x, a, b, x[:, 0:3]), title="shots")
    page, close = _chromium_page(tmp_path, page_file, {"width": 900, "height": 600})
    try:
        page.select_option("#camera", "scene")
        canvas = page.locator("#c")
        top = page.evaluate("cv.getBoundingClientRect().top")
        _seek(page, 0)
        box0 = np.array(page.evaluate(f"({BODY_BOX})(0)")) - [0, top, 0, top]
        shot0 = _pixels(canvas.screenshot())
        last = page.evaluate("n - 1")
        _seek(page, last)
        box1 = np.array(page.evaluate(f"({BODY_BOX})({last})")) - [0, top, 0, top]
        shot1 = _pixels(canvas.screenshot())
        dark = (51, 51, 51)
        assert box1[0] > box0[2] or box1[2] < box0[0] or box1[1] > box0[3] or box1[3] < box0[1]   # apart
        assert _near(shot0, dark, box0, 25) > 20 and _near(shot1, dark, box1, 25) > 20
        assert _near(shot1, dark, box0, 25) < 0.2 * _near(shot0, dark, box0, 25)
    finally:
        close()


def test_obstacles_thrust_arrows_and_the_contact_are_drawn(tmp_path):
    """A window in the scene is drawn in its colour; the thrust arrows are to scale (a rotor at
    hover speed, a quarter of the weight, is 0.15 m, and twice the speed four times as long); the
    contact is marked, and named, only from its time on."""
    from tiltcopter.obstacles import Window

    t, x, a, b = long_flight()
    w0 = np.sqrt(V.weight / (V.n_arms * V.arrays.k[0]))
    omega = np.full((len(t), 4), w0)
    omega[:, 1] = 2 * w0
    win = Window((0.5, 0.3, 1.0), 0.6, 0.5, (0.0, 0.0, 0.0), name="window")
    contact = {"time_s": 4.5, "part": "rotor 2", "obstacle": "window 0"}
    data = replay_data(V, t, x, a, b, x[:, 0:3], omega=omega, scene=[win], contact=contact)
    page_file = write_replay(tmp_path / "r.html", data, title="scene")
    page, close = _chromium_page(tmp_path, page_file, {"width": 900, "height": 600})
    try:
        page.select_option("#camera", "scene")
        assert page.evaluate("arrow(0, 0)") == pytest.approx(0.15, rel=1e-4)
        assert page.evaluate("arrow(0, 1)") == pytest.approx(0.6, rel=1e-4)
        canvas = page.locator("#c")
        _seek(page, 0)
        before = _pixels(canvas.screenshot())
        assert _near(before, (0x8a, 0x6d, 0x3b), tol=20) > 100       # the window's frame
        assert page.text_content("#contact") == "" and _near(before, (0xff, 0, 0), tol=12) == 0
        j = page.evaluate("D.t.findIndex(v => v >= 4.5)")
        _seek(page, j + 1)
        after = _pixels(canvas.screenshot())
        assert page.text_content("#contact") == "contact at t = 4.500 s: rotor 2 with window 0"
        assert _near(after, (0xff, 0, 0), tol=12) > 30
    finally:
        close()


def test_follow_camera_centres_the_vehicle_with_a_triad_and_a_true_scale_bar(tmp_path):
    """The default camera keeps the vehicle at the canvas's centre, whole and large, 1 m apart in
    the flight; the scale bar is a round length whose pixels are the projection's own; the world
    triad is drawn in the lower left corner."""
    t, x, a, b = long_flight()
    page_file = write_replay(tmp_path / "r.html", replay_data(V, t, x, a, b, x[:, 0:3]), title="follow")
    page, close = _chromium_page(tmp_path, page_file, {"width": 900, "height": 600})
    try:
        assert page.evaluate("camera.value") == "follow"
        for j in (0, page.evaluate("n - 1")):
            _seek(page, j)
            r = page.evaluate(f"""(() => {{ const c = proj(D.p[{j}]), q = vehiclePoints({j}).map(proj);
              const xs = q.map(v => v[0]), ys = q.map(v => v[1]);
              return {{c, w: cv.width, h: cv.height, x0: Math.min(...xs), x1: Math.max(...xs),
                       y0: Math.min(...ys), y1: Math.max(...ys), bar,
                       f: view(D.p[{j}])[2] * scale, az}}; }})()""")
            assert r["c"][0] == pytest.approx(r["w"] / 2, abs=1) and r["c"][1] == pytest.approx(r["h"] / 2, abs=1)
            assert 0 <= r["x0"] and r["x1"] <= r["w"] and 0 <= r["y0"] and r["y1"] <= r["h"]
            assert max(r["x1"] - r["x0"], r["y1"] - r["y0"]) > 0.25 * min(r["w"], r["h"])
            bar = r["bar"]
            assert bar["m"] in (0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1) and 0.05 * r["w"] < bar["px"] <= 0.2 * r["w"]
            # bar.m metres across the view at the vehicle, projected: bar.px pixels
            d = page.evaluate(f"""(() => {{ const p = D.p[{j}], s = bar.m;
              const q = [p[0] + s * Math.cos(az), p[1] - s * Math.sin(az), p[2]];
              return Math.hypot(proj(q)[0] - proj(p)[0], proj(q)[1] - proj(p)[1]); }})()""")
            assert d == pytest.approx(bar["px"], rel=1e-9)
        corner = _pixels(page.locator("#c").screenshot())
        h = corner.shape[0]
        for rgb in ((0xe4, 0x1a, 0x1c), (0x1b, 0x9e, 0x3b), (0x1f, 0x3f, 0xbf)):
            assert _near(corner, rgb, (0, h - 90, 90, h), tol=20) > 5, rgb
    finally:
        close()
