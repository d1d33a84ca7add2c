"""A self-contained 3D replay page of a flight (the paper's Fig. 17), with no dependency.

The page embeds the flight as JSON (time, body pose, rotor centres and thrust directions in
the world, the reference path) and draws it on a canvas with a small perspective projection:
the body box, the arms, each rotor's disk and thrust axis, the path flown and the reference.
A slider and a play button step through the samples; the mouse turns the view.
"""

from __future__ import annotations

import html
import re
from pathlib import Path

import numpy as np

from .errors import InputError
from .files import dumps, write_text
from .model.kinematics import rotor_position, thrust_direction
from .model.rotations import quat_to_rot

__all__ = ["replay_data", "write_replay"]


def replay_data(vehicle, t, state, alpha, beta, reference_p_W=None, *, max_frames: int = 600) -> dict:
    """Frames for the page: per sample the body position (m), ``R_WB`` (row-major), rotor
    centres and thrust directions in the world.  ``state`` (T, 13); ``alpha``, ``beta`` (T, N) rad."""
    t = np.asarray(t, dtype=float)
    state = np.asarray(state, dtype=float)
    ok = np.all(np.isfinite(state), axis=1)
    idx = np.flatnonzero(ok)
    if idx.size == 0:
        raise InputError("the flight has no finite sample to replay")
    idx = idx[np.unique(np.linspace(0, idx.size - 1, min(max_frames, idx.size)).round().astype(int))]
    R = quat_to_rot(state[idx, 3:7])
    p = state[idx, 0:3]
    r_B = rotor_position(vehicle, np.asarray(alpha)[idx], np.asarray(beta)[idx])
    d_B = thrust_direction(vehicle, np.asarray(alpha)[idx], np.asarray(beta)[idx])
    r_W = p[:, None, :] + np.einsum("tij,tnj->tni", R, r_B)
    d_W = np.einsum("tij,tnj->tni", R, d_B)
    rnd = lambda a: np.round(a, 5).tolist()  # noqa: E731 - compact JSON
    data = {
        "t": rnd(t[idx]), "p": rnd(p), "R": rnd(R.reshape(len(idx), 9)), "rotor": rnd(r_W), "axis": rnd(d_W),
        "radius": [a.rotor.diameter / 2 for a in vehicle.arms], "box": list(vehicle.body.size),
        "path": rnd(state[ok][:, 0:3][:: max(1, int(ok.sum() // 2000))]),
        "reference": None if reference_p_W is None else rnd(np.asarray(reference_p_W)[:: max(1, len(t) // 2000)]),
        "name": vehicle.name,
    }
    return data


def _script_json(data: dict) -> str:
    """JSON safe inside a ``<script>`` element: strict (no NaN), and no ``<``, ``>`` or ``&``
    left that could end the element or open a comment, whatever the strings hold."""
    text = dumps(data, separators=(",", ":"))
    return text.replace("<", "\\u003c").replace(">", "\\u003e").replace("&", "\\u0026")


def write_replay(path, data: dict, title: str = "tiltcopter replay") -> Path:
    """Write the page to ``path`` (HTML, atomically) and return it.  ``title`` and every string
    of ``data`` (the vehicle's name) are escaped: text on the page, never markup or script."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    parts = {"TITLE": html.escape(str(title), quote=True), "DATA": _script_json(data)}
    page = re.sub(r"__(TITLE|DATA)__", lambda m: parts[m.group(1)], _PAGE)   # one pass: no part is re-read
    return write_text(path, page)


_PAGE = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>__TITLE__</title>
<style>body{font-family:sans-serif;margin:0;background:#fafafa}#bar{padding:6px 10px;display:flex;gap:10px;
align-items:center}canvas{display:block;background:#fff;border-top:1px solid #ddd}#t{width:50%}</style></head>
<body><div id="bar"><b>__TITLE__</b><button id="play">play</button><input id="t" type="range" min="0" value="0">
<span id="label"></span></div><canvas id="c" width="960" height="640"></canvas>
<script id="flight" type="application/json">__DATA__</script>
<script>
const D = JSON.parse(document.getElementById('flight').textContent);
const cv = document.getElementById('c'), g = cv.getContext('2d');
const slider = document.getElementById('t'), label = document.getElementById('label');
slider.max = D.t.length - 1;
let az = -0.9, el = 0.45, k = 0, playing = false, drag = null;
const all = D.path.concat(D.reference || []);
const lo = [0, 1, 2].map(i => Math.min(...all.map(p => p[i]))), hi = [0, 1, 2].map(i => Math.max(...all.map(p => p[i])));
const mid = lo.map((l, i) => (l + hi[i]) / 2);
const span = Math.max(0.6, ...hi.map((h, i) => h - lo[i]));
function proj(p) {
  const x = p[0] - mid[0], y = p[1] - mid[1], z = p[2] - mid[2];
  const ca = Math.cos(az), sa = Math.sin(az), ce = Math.cos(el), se = Math.sin(el);
  const xr = ca * x - sa * y, yr = sa * x + ca * y;
  const depth = ce * yr + se * z, up = -se * yr + ce * z;
  const f = 2.2 * span, s = 520 / span * f / (f + depth);
  return [cv.width / 2 + s * xr, cv.height / 2 - s * up];
}
function line(pts, color, w) {
  g.strokeStyle = color; g.lineWidth = w || 1; g.beginPath();
  pts.forEach((p, i) => { const q = proj(p); i ? g.lineTo(q[0], q[1]) : g.moveTo(q[0], q[1]); }); g.stroke();
}
function add(a, b, s) { return [a[0] + s * b[0], a[1] + s * b[1], a[2] + s * b[2]]; }
function cross(a, b) { return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]; }
function unit(a) { const n = Math.hypot(...a) || 1; return a.map(v => v / n); }
function draw() {
  g.clearRect(0, 0, cv.width, cv.height);
  const floor = lo[2] - 0.2;
  for (let i = -5; i <= 5; i++) {
    line([[mid[0] + i * span / 5, mid[1] - span, floor], [mid[0] + i * span / 5, mid[1] + span, floor]], '#eee');
    line([[mid[0] - span, mid[1] + i * span / 5, floor], [mid[0] + span, mid[1] + i * span / 5, floor]], '#eee');
  }
  if (D.reference) line(D.reference, '#d33', 1.5);
  line(D.path, '#38c', 1);
  const p = D.p[k], R = D.R[k];
  const col = j => [R[j], R[3 + j], R[6 + j]];
  const h = D.box.map(v => v / 2), ex = col(0), ey = col(1), ez = col(2);
  const corner = (sx, sy, sz) => add(add(add(p, ex, sx * h[0]), ey, sy * h[1]), ez, sz * h[2]);
  for (const [a, b] of [[[-1,-1,-1],[1,-1,-1]],[[1,-1,-1],[1,1,-1]],[[1,1,-1],[-1,1,-1]],[[-1,1,-1],[-1,-1,-1]],
      [[-1,-1,1],[1,-1,1]],[[1,-1,1],[1,1,1]],[[1,1,1],[-1,1,1]],[[-1,1,1],[-1,-1,1]],
      [[-1,-1,-1],[-1,-1,1]],[[1,-1,-1],[1,-1,1]],[[1,1,-1],[1,1,1]],[[-1,1,-1],[-1,1,1]]])
    line([corner(...a), corner(...b)], '#333', 1.5);
  D.rotor[k].forEach((r, i) => {
    const a = D.axis[k][i], u = unit(cross(a, Math.abs(a[2]) < 0.9 ? [0, 0, 1] : [1, 0, 0])), v = cross(a, u);
    line([p, r], '#555', 2);
    const ring = [];
    for (let j = 0; j <= 32; j++) { const th = 2 * Math.PI * j / 32;
      ring.push(add(add(r, u, D.radius[i] * Math.cos(th)), v, D.radius[i] * Math.sin(th))); }
    line(ring, i % 2 ? '#2a2' : '#e80', 1.5);
    line([r, add(r, a, 0.15)], '#a0a', 2);
  });
  label.textContent = `t = ${D.t[k].toFixed(2)} s   p = (${p.map(v => v.toFixed(3)).join(', ')}) m   ${D.name}`;
  slider.value = k;
}
slider.oninput = () => { k = +slider.value; draw(); };
document.getElementById('play').onclick = () => { playing = !playing; if (playing && k >= D.t.length - 1) k = 0; };
cv.onmousedown = e => drag = [e.clientX, e.clientY, az, el];
window.onmouseup = () => drag = null;
cv.onmousemove = e => { if (!drag) return; az = drag[2] + (e.clientX - drag[0]) / 200;
  el = Math.max(-1.5, Math.min(1.5, drag[3] + (e.clientY - drag[1]) / 200)); draw(); };
let last = null;
function tick(ts) {
  if (playing && last !== null) {
    const dt = (ts - last) / 1000; let tt = D.t[k] + dt;
    while (k < D.t.length - 1 && D.t[k + 1] <= tt) k++;
    if (k >= D.t.length - 1) playing = false;
    draw();
  }
  last = ts; requestAnimationFrame(tick);
}
draw(); requestAnimationFrame(tick);
</script></body></html>
"""
