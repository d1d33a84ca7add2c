"""A self-contained 3D replay page of a flight (the paper's Fig. 17), with no dependency.

The page embeds the flight as JSON (time, body pose, rotor centres, thrust directions and
thrusts in the world, the reference path, obstacles and the contact, if any) and draws it on a
canvas with a small perspective projection: the body box, the arms, each rotor's disk and its
thrust as an arrow, the path flown and the reference, the obstacles, a world axis triad and a
scale bar.  A slider, a play button and a speed choice step through the samples in flight time
whatever the display's frame rate; the camera follows the vehicle (or frames the whole scene);
the canvas fills the window; dragging turns the view.  For tests and scripts the page shows its
playback time in seconds as ``data-time`` on ``<body>`` and starts playing on ``?autoplay=1``.
"""

from __future__ import annotations

import html
import re
from pathlib import Path

import numpy as np

from .errors import InputError
from .files import dumps, write_text
from .model.kinematics import rotor_position, rotor_thrust, thrust_direction
from .model.rotations import quat_to_rot

__all__ = ["replay_data", "write_replay"]


def replay_data(vehicle, t, state, alpha, beta, reference_p_W=None, *, omega=None, scene=None, contact=None,
                max_frames: int = 600) -> dict:
    """Frames for the page: per sample the body position (m), ``R_WB`` (row-major), rotor
    centres and thrust directions in the world.  ``state`` (T, 13); ``alpha``, ``beta`` (T, N) rad;
    ``omega`` (T, N) rad/s the rotor speeds (thrust arrows to scale: a rotor's share of the
    weight is 0.15 m; without them, unit axes); ``scene`` an ``obstacles.Scene`` or a sequence of
    obstacles; ``contact`` an ``obstacles.Contact`` (or its dict: ``time_s``, ``part``,
    ``obstacle``), marked where the vehicle was at its time."""
    from .obstacles import Scene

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
    if omega is None:
        thrust, per_newton = np.ones((len(idx), vehicle.n_arms)), 0.15
    else:
        w = np.nan_to_num(np.asarray(omega, dtype=float)[idx])
        thrust, per_newton = rotor_thrust(vehicle, w), 0.15 * vehicle.n_arms / vehicle.weight
    if scene is not None and not isinstance(scene, Scene):
        scene = Scene(tuple(scene))
    mark = None
    if contact is not None:
        c = contact if isinstance(contact, dict) else {"time_s": contact.time, "part": contact.part,
                                                        "obstacle": contact.obstacle}
        j = int(np.clip(np.searchsorted(t, float(c["time_s"])), 0, len(t) - 1))
        j = idx[np.argmin(np.abs(idx - j))]
        mark = {"t": float(c["time_s"]), "p": rnd(state[j, 0:3]), "part": str(c["part"]),
                "obstacle": str(c["obstacle"])}
    data = {
        "t": rnd(t[idx]), "p": rnd(p), "R": rnd(R.reshape(len(idx), 9)), "rotor": rnd(r_W), "axis": rnd(d_W),
        "thrust": rnd(thrust), "per_newton": per_newton,
        "radius": [a.rotor.diameter / 2 for a in vehicle.arms], "box": list(vehicle.body.size),
        "path": rnd(state[ok][:, 0:3][:: max(1, int(ok.sum() // 2000))]),
        "reference": None if reference_p_W is None else rnd(np.asarray(reference_p_W)[:: max(1, len(t) // 2000)]),
        "boxes": [] if scene is None else rnd(scene.boxes), "contact": mark,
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
<meta name="viewport" content="width=device-width, initial-scale=1">
<style>html,body{height:100%;margin:0}body{font-family:sans-serif;background:#fafafa;display:flex;flex-direction:column}
#bar{padding:6px 10px;display:flex;gap:10px;align-items:center;flex-wrap:wrap}#t{flex:1;min-width:120px}
#view{flex:1;min-height:0;position:relative}canvas{position:absolute;inset:0;width:100%;height:100%;background:#fff;
border-top:1px solid #ddd}#contact{color:#c00}</style></head>
<body data-time="0"><div id="bar"><b>__TITLE__</b><button id="play">play</button>
<select id="speed" title="playback speed"><option>0.1</option><option>0.25</option><option>0.5</option>
<option selected>1</option><option>2</option><option>4</option></select>
<select id="camera" title="camera"><option value="follow" selected>follow the vehicle</option>
<option value="scene">whole scene</option></select>
<input id="t" type="range" min="0" value="0"><span id="label"></span><span id="contact"></span></div>
<div id="view"><canvas id="c"></canvas></div>
<script id="flight" type="application/json">__DATA__</script>
<script>
const D = JSON.parse(document.getElementById('flight').textContent);
const cv = document.getElementById('c'), g = cv.getContext('2d');
const slider = document.getElementById('t'), label = document.getElementById('label');
const button = document.getElementById('play'), speed = document.getElementById('speed');
const camera = document.getElementById('camera'), contactLabel = document.getElementById('contact');
const n = D.t.length;
slider.max = n - 1;
// k: the sample shown; clock: the flight time played (s), kept apart from the samples so that
// frames shorter than a sample's spacing add up instead of being dropped
let az = -0.9, el = 0.45, k = 0, clock = D.t[0], playing = false, drag = null, scale = 1, cx = 0, cy = 0, last = null;
let bar = null;
function boxCorners(b) {     // an obstacle row: centre (3), R (9, row-major), half sizes (3)
  const out = [];
  for (const sx of [-1, 1]) for (const sy of [-1, 1]) for (const sz of [-1, 1]) {
    const l = [sx * b[12], sy * b[13], sz * b[14]];
    out.push([0, 1, 2].map(i => b[i] + b[3 + 3 * i] * l[0] + b[4 + 3 * i] * l[1] + b[5 + 3 * i] * l[2]));
  }
  return out;
}
const obstacleCorners = D.boxes.map(boxCorners);
const all = D.path.concat(D.reference || [], D.p, ...obstacleCorners);
const lo = [0, 1, 2].map(i => Math.min(...all.map(p => p[i]))), hi = [0, 1, 2].map(i => Math.max(...all.map(p => p[i])));
const mid = lo.map((l, i) => (l + hi[i]) / 2);
const arrow = (j, i) => D.thrust[j][i] * D.per_newton;
const reach = Math.max(...D.rotor.flatMap((rs, j) => rs.map((r, i) => Math.hypot(r[0] - D.p[j][0], r[1] - D.p[j][1],
  r[2] - D.p[j][2]) + Math.max(D.radius[i], arrow(j, i)))), Math.hypot(...D.box) / 2);
const span = Math.max(0.6, ...hi.map((h, i) => h - lo[i] + 2 * reach));
function view(p) {     // [across, up, perspective factor] before the pixel scale
  const x = p[0] - mid[0], y = p[1] - mid[1], z = p[2] - mid[2];
  const ca = Math.cos(az), sa = Math.sin(az), ce = Math.cos(el), se = Math.sin(el);
  const xr = ca * x - sa * y, yr = sa * x + ca * y;
  const depth = ce * yr + se * z, up = -se * yr + ce * z, f = 3 * span;
  return [xr, up, f / (f + depth)];
}
function proj(p) {
  const v = view(p);
  return [cv.width / 2 + scale * (v[2] * v[0] - cx), cv.height / 2 - scale * (v[2] * v[1] - cy)];
}
function vehiclePoints(j) {
  const pts = [];
  const p = D.p[j], R = D.R[j], h = D.box.map(v => v / 2);
  for (const sx of [-1, 1]) for (const sy of [-1, 1]) for (const sz of [-1, 1])
    pts.push(add(add(add(p, [R[0], R[3], R[6]], sx * h[0]), [R[1], R[4], R[7]], sy * h[1]), [R[2], R[5], R[8]], sz * h[2]));
  D.rotor[j].forEach((r, i) => { const [u, v] = disc(D.axis[j][i]);
    for (let m = 0; m < 16; m++) { const th = 2 * Math.PI * m / 16;
      pts.push(add(add(r, u, D.radius[i] * Math.cos(th)), v, D.radius[i] * Math.sin(th))); }
    pts.push(add(r, D.axis[j][i], arrow(j, i))); });
  return pts;
}
function fit() {
  // scene: the largest scale, and the centre, at which the path, the reference, the obstacles and
  // the vehicle at every sample fit; follow: the vehicle at the shown sample, centred, with room
  // for three times its reach around it
  const m = 12 * (window.devicePixelRatio || 1);
  let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity;
  const bound = (p, r) => { const v = view(p);
    x0 = Math.min(x0, v[2] * (v[0] - r)); x1 = Math.max(x1, v[2] * (v[0] + r));
    y0 = Math.min(y0, v[2] * (v[1] - r)); y1 = Math.max(y1, v[2] * (v[1] + r)); };
  if (camera.value === 'follow') {
    const v = view(D.p[k]);
    vehiclePoints(k).forEach(p => bound(p, 0));
    cx = v[2] * v[0]; cy = v[2] * v[1];
    const half = 3 * Math.max(x1 - cx, cx - x0, y1 - cy, cy - y0);
    scale = Math.max(1e-9, Math.min(cv.width - 2 * m, cv.height - 2 * m) / (2 * half));
    return;
  }
  D.path.forEach(p => bound(p, 0)); (D.reference || []).forEach(p => bound(p, 0));
  obstacleCorners.forEach(cs => cs.forEach(p => bound(p, 0)));
  for (let j = 0; j < n; j++) vehiclePoints(j).forEach(p => bound(p, 0));
  cx = (x0 + x1) / 2; cy = (y0 + y1) / 2;
  scale = Math.max(1e-9, Math.min((cv.width - 2 * m) / Math.max(x1 - x0, 1e-9), (cv.height - 2 * m) / Math.max(y1 - y0, 1e-9)));
}
function resize() {
  const dpr = window.devicePixelRatio || 1;
  cv.width = Math.max(1, Math.round(cv.clientWidth * dpr));
  cv.height = Math.max(1, Math.round(cv.clientHeight * dpr));
  fit(); draw();
}
function px(w) { return (w || 1) * (window.devicePixelRatio || 1); }
function line(pts, color, w) {
  g.strokeStyle = color; g.lineWidth = px(w); g.beginPath();
  pts.forEach((p, i) => { const q = proj(p); i ? g.lineTo(q[0], q[1]) : g.moveTo(q[0], q[1]); }); g.stroke();
}
function add(a, b, s) { return [a[0] + s * b[0], a[1] + s * b[1], a[2] + s * b[2]]; }
function cross(a, b) { return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]; }
function unit(a) { const m = Math.hypot(...a) || 1; return a.map(v => v / m); }
function disc(a) { const u = unit(cross(a, Math.abs(a[2]) < 0.9 ? [0, 0, 1] : [1, 0, 0])); return [u, cross(a, u)]; }
const EDGES = [[0, 1], [2, 3], [4, 5], [6, 7], [0, 2], [1, 3], [4, 6], [5, 7], [0, 4], [1, 5], [2, 6], [3, 7]];
function triad() {       // the world axes, turned as the view turns, in the lower left corner
  const o = [px(40), cv.height - px(40)], L = px(28), names = ['x', 'y', 'z'], colors = ['#e41a1c', '#1b9e3b', '#1f3fbf'];
  g.font = `${px(11)}px sans-serif`;
  [[1, 0, 0], [0, 1, 0], [0, 0, 1]].forEach((e, i) => {
    const a = view([mid[0] + e[0], mid[1] + e[1], mid[2] + e[2]]), b = view(mid);
    const d = [a[0] - b[0], a[1] - b[1]];
    g.strokeStyle = colors[i]; g.fillStyle = colors[i]; g.lineWidth = px(2); g.beginPath();
    g.moveTo(o[0], o[1]); g.lineTo(o[0] + L * d[0], o[1] - L * d[1]); g.stroke();
    g.fillText(names[i], o[0] + 1.25 * L * d[0] - px(3), o[1] - 1.25 * L * d[1] + px(4));
  });
}
function scaleBar() {    // a bar of a round length at the scale of the shown vehicle's depth
  const f = view(D.p[k])[2] * scale, target = 0.2 * cv.width / f;
  const steps = [0.001, 0.002, 0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1, 2, 5, 10, 20, 50, 100];
  const len = steps.filter(s => s <= target).pop() || steps[0];
  bar = {m: len, px: len * f};
  const x1 = cv.width - px(20), y = cv.height - px(20);
  g.strokeStyle = '#000'; g.fillStyle = '#000'; g.lineWidth = px(2); g.beginPath();
  g.moveTo(x1 - bar.px, y); g.lineTo(x1, y); g.moveTo(x1 - bar.px, y - px(4)); g.lineTo(x1 - bar.px, y + px(4));
  g.moveTo(x1, y - px(4)); g.lineTo(x1, y + px(4)); g.stroke();
  g.font = `${px(11)}px sans-serif`; g.textAlign = 'center';
  g.fillText(len >= 1 ? `${len} m` : `${Math.round(len * 1000)} mm`, x1 - bar.px / 2, y - px(7));
  g.textAlign = 'start';
}
function draw() {
  if (camera.value === 'follow') fit();
  g.clearRect(0, 0, cv.width, cv.height);
  const floor = lo[2] - 0.2;
  for (let i = -5; i <= 5; i++) {
    line([[mid[0] + i * span / 5, mid[1] - span, floor], [mid[0] + i * span / 5, mid[1] + span, floor]], '#eee');
    line([[mid[0] - span, mid[1] + i * span / 5, floor], [mid[0] + span, mid[1] + i * span / 5, floor]], '#eee');
  }
  obstacleCorners.forEach(cs => EDGES.forEach(([a, b]) => line([cs[a], cs[b]], '#8a6d3b', 1.5)));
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
    const a = D.axis[k][i], [u, v] = disc(a);
    line([p, r], '#555', 2);
    const ring = [];
    for (let j = 0; j <= 32; j++) { const th = 2 * Math.PI * j / 32;
      ring.push(add(add(r, u, D.radius[i] * Math.cos(th)), v, D.radius[i] * Math.sin(th))); }
    line(ring, i % 2 ? '#2a2' : '#e80', 1.5);
    const L = arrow(k, i), tip = add(r, a, L);      // the thrust, to scale, with its head
    line([r, tip], '#a0a', 2);
    line([add(add(tip, a, -0.25 * L), u, 0.1 * L), tip, add(add(tip, a, -0.25 * L), u, -0.1 * L)], '#a0a', 2);
  });
  const C = D.contact, touched = C && clock >= C.t;
  if (touched) {
    const q = proj(C.p);
    g.strokeStyle = '#f00'; g.lineWidth = px(3); g.beginPath(); g.arc(q[0], q[1], px(9), 0, 2 * Math.PI); g.stroke();
  }
  contactLabel.textContent = touched ? `contact at t = ${C.t.toFixed(3)} s: ${C.part} with ${C.obstacle}` : '';
  triad(); scaleBar();
  label.textContent = `t = ${D.t[k].toFixed(2)} s   p = (${p.map(v => v.toFixed(3)).join(', ')}) m   ${D.name}`;
  slider.value = k;
  document.body.dataset.time = clock.toFixed(4);
}
function setPlaying(on) { playing = on; button.textContent = on ? 'pause' : 'play'; last = null; }
slider.oninput = () => { k = +slider.value; clock = D.t[k]; draw(); };
button.onclick = () => {
  if (!playing && k >= n - 1) { k = 0; clock = D.t[0]; }
  setPlaying(!playing);
};
camera.onchange = () => { fit(); draw(); };
cv.onpointerdown = e => { drag = [e.clientX, e.clientY, az, el]; cv.setPointerCapture(e.pointerId); };
cv.onpointerup = () => drag = null;
cv.onpointermove = e => { if (!drag) return; az = drag[2] + (e.clientX - drag[0]) / 200;
  el = Math.max(-1.5, Math.min(1.5, drag[3] + (e.clientY - drag[1]) / 200)); fit(); draw(); };
function tick(ts) {
  if (playing) {
    // a long pause (a hidden tab) resumes where it was instead of jumping ahead
    if (last !== null) clock = Math.min(clock + Math.min(ts - last, 250) / 1000 * +speed.value, D.t[n - 1]);
    while (k < n - 1 && D.t[k + 1] <= clock) k++;
    if (k >= n - 1) setPlaying(false);
    draw();
  }
  if (playing) last = ts;
  requestAnimationFrame(tick);
}
window.addEventListener('resize', resize);
resize();
if (new URLSearchParams(location.search).get('autoplay') === '1') setPlaying(true);
requestAnimationFrame(tick);
</script></body></html>
"""
