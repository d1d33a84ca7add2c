"""Playback of the replay page in headless Chromium (Debian's chromium, driven by playwright):
for display rates of 30, 60 and 144 Hz (animation frames driven at that rate) and at the
browser's own rate in real time, how much flight time 3 s of display plays at 1x, from the
page's ``<body data-time>``; the ratio to the display time should be 1.
Run: ``python benchmarks/replay_playback.py``."""

import json
import shutil
import tempfile
from pathlib import Path

import numpy as np

import tiltcopter as tc
from tiltcopter.model.rotations import euler_to_quat
from tiltcopter.replay import replay_data, write_replay

FRAMES = """
window.__frames = []; window.__ts = 0;
window.requestAnimationFrame = cb => { window.__frames.push(cb); return window.__frames.length; };
window.__run = (n, hz) => { for (let i = 0; i < n; i++) { const cbs = window.__frames; window.__frames = [];
  window.__ts += 1000 / hz; cbs.forEach(cb => cb(window.__ts)); } };
"""


def main():
    from playwright.sync_api import sync_playwright

    v = tc.Vehicle.from_preset("double-tilt")
    T = 2000
    t = np.linspace(0, 9.0, T)
    x = np.zeros((T, 13))
    x[:, 0], x[:, 2] = np.clip(t - 3, 0, 1), 1.0
    x[:, 3:7] = euler_to_quat(np.deg2rad(45) * np.clip(t / 2, 0, 1), 0 * t, 0 * t)
    a = np.full((T, 4), np.pi / 2)
    out = {}
    with tempfile.TemporaryDirectory() as d, sync_playwright() as pw:
        page_file = write_replay(Path(d) / "r.html", replay_data(v, t, x, a, a, x[:, 0:3]))
        browser = pw.chromium.launch(executable_path=shutil.which("chromium"), args=["--no-sandbox", "--disable-gpu"])
        for hz in (30, 60, 144):
            page = browser.new_page(viewport={"width": 900, "height": 600})
            page.add_init_script(FRAMES)
            page.goto(page_file.as_uri())
            page.click("#play")
            page.evaluate(f"window.__run({3 * hz}, {hz})")
            played = float(page.get_attribute("body", "data-time"))
            out[f"{hz}_hz"] = played / 3.0
            print(f"{hz:4d} Hz display: 3 s of frames played {played:.4f} s of flight (ratio {played / 3.0:.4f})")
            page.close()
        page = browser.new_page(viewport={"width": 900, "height": 600})
        page.goto(page_file.as_uri() + "?autoplay=1")
        page.wait_for_timeout(300)
        w0, p0 = page.evaluate("[performance.now(), +document.body.dataset.time]")
        page.wait_for_timeout(3000)
        w1, p1 = page.evaluate("[performance.now(), +document.body.dataset.time]")
        out["real_time"] = (p1 - p0) / ((w1 - w0) / 1000)
        print(f"browser's own frames, real time: {(w1 - w0) / 1000:.3f} s of wall time played {p1 - p0:.4f} s "
              f"(ratio {out['real_time']:.4f})")
        browser.close()
    print(json.dumps(out))


if __name__ == "__main__":
    main()
