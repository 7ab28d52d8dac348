"""The arm in motion: a self-contained HTML fragment (inline SVG + JavaScript, no network, no files).

:func:`animation_frames` samples the run's ``/scara/joint_states`` (at most ``max_frames`` frames,
the last sample always included) and places every frame with the robot's own kinematics
(:func:`scara_common.kinematics.forward_kinematics`, :func:`~scara_common.kinematics.elbow_position`,
link lengths a1, a2 of the robot file); the desired arm is the plan (desired states interpolated
to the same stamps, :func:`scara_design.rundata.desired_at`). :func:`animation_html` draws them:

- top view (x right, y up, mm, the A axis at the origin): both links, the tool with its yaw
  (phi = A + B + W, the W joint) as a tick, the desired arm as a grey ghost, the TCP trace
  desired (dashed) and actual (up to the shown frame), the reachable annulus;
- Z: a gauge of the quill stroke d3 (mm, down), actual bar and desired mark;
- a time slider, play / pause, playback speed, and a readout of t, the joints and the TCP error.

For tests and links the page reads its URL fragment: ``#frame=K`` shows frame K, ``#play`` starts
playing. The SVG root carries ``data-frame`` and ``data-t`` (s) of the frame on screen; every
element's coordinates are in mm of the robot's base frame (the y flip is one SVG transform).
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
from scara_common.kinematics import elbow_position, forward_kinematics

from scara_design.rundata import RunData, desired_at

__all__ = ["MAX_FRAMES", "animation_frames", "animation_html"]

MAX_FRAMES = 800


def _frame_index(n: int, max_frames: int) -> np.ndarray:
    step = max(1, math.ceil(n / max_frames))
    idx = np.arange(0, n, step)
    return idx if not n or idx[-1] == n - 1 else np.append(idx, n - 1)


def _arm_mm(params, q: np.ndarray) -> list[list[float]]:
    """[elbow x, elbow y, tool x, tool y] in mm of each joint vector (N, 4)."""
    out = []
    for row in q:
        ex, ey = elbow_position(params, row)
        x, y, _, _ = forward_kinematics(params, row)
        out.append([round(ex * 1e3, 3), round(ey * 1e3, 3), round(x * 1e3, 3), round(y * 1e3, 3)])
    return out


def animation_frames(run: RunData, max_frames: int = MAX_FRAMES) -> dict[str, Any]:
    """The frames the page plays (JSON-ready): times s, arms mm, Z mm, W and yaw deg, TCP error mm."""
    p = run.params
    idx = _frame_index(len(run.t_joint), max_frames)
    t = run.t_joint[idx]
    q = run.q[idx]
    q_des = desired_at(run, t)[0] if len(run.t_des) else q
    act, des = _arm_mm(p, q), _arm_mm(p, q_des)
    pose = np.array([forward_kinematics(p, row) for row in q]).reshape(-1, 4)
    pose_des = np.array([forward_kinematics(p, row) for row in q_des]).reshape(-1, 4)
    err = np.linalg.norm(pose[:, :3] - pose_des[:, :3], axis=1) * 1e3 if len(q) else np.zeros(0)
    deg = 180.0 / math.pi
    zlim = [p.joints[2].lower * 1e3, p.joints[2].upper * 1e3]
    return {
        "t": [round(float(x), 6) for x in t],
        "act": act,
        "des": des,
        "z": [round(float(x) * 1e3, 4) for x in q[:, 2]],
        "zdes": [round(float(x) * 1e3, 4) for x in q_des[:, 2]],
        "joints": [[round(float(r[0]) * deg, 4), round(float(r[1]) * deg, 4), round(float(r[2]) * 1e3, 4),
                    round(float(r[3]) * deg, 4)] for r in q],
        "yaw": [round(float(x) * deg, 4) for x in pose[:, 3]],
        "err": [round(float(x), 5) for x in err],
        "a1": p.a1_m * 1e3,
        "a2": p.a2_m * 1e3,
        "zlim": zlim,
    }


_CSS = """
#scara-anim{display:flex;gap:1em;align-items:flex-start;flex-wrap:wrap}
#scara-anim svg{background:#fbfbfb;border:1px solid #ddd}
#scara-anim .ctl{margin:0.4em 0;font-size:0.9em}
#scara-readout{font-family:monospace;font-size:0.85em;white-space:pre}
"""

_JS = r"""
(function(){
const D = JSON.parse(document.getElementById('scara-data').textContent);
const N = D.t.length, el = id => document.getElementById(id), root = el('scara-top');
const YAW_MM = 0.12 * (D.a1 + D.a2);
let k = 0, timer = null, simT = 0, last = null;
function line(id, x1, y1, x2, y2){ const e = el(id); e.setAttribute('x1', x1); e.setAttribute('y1', y1);
  e.setAttribute('x2', x2); e.setAttribute('y2', y2); }
function dot(id, x, y){ const e = el(id); e.setAttribute('cx', x); e.setAttribute('cy', y); }
function trace(arr, n){ const s = []; for (let i = 0; i <= n; i++) s.push(arr[i][2] + ',' + arr[i][3]);
  return s.join(' '); }
function draw(i){
  k = Math.max(0, Math.min(N - 1, i|0));
  const a = D.act[k], d = D.des[k], yaw = D.yaw[k] * Math.PI / 180, j = D.joints[k];
  line('des_link1', 0, 0, d[0], d[1]); line('des_link2', d[0], d[1], d[2], d[3]); dot('des_tool', d[2], d[3]);
  line('link1', 0, 0, a[0], a[1]); line('link2', a[0], a[1], a[2], a[3]);
  dot('elbow', a[0], a[1]); dot('tool', a[2], a[3]);
  line('yaw', a[2], a[3], a[2] + YAW_MM * Math.cos(yaw), a[3] + YAW_MM * Math.sin(yaw));
  el('trace_act').setAttribute('points', trace(D.act, k));
  const zb = el('zbar'); zb.setAttribute('height', Math.max(0, D.z[k] - D.zlim[0]));
  line('zdes', -4, D.zdes[k], 34, D.zdes[k]);
  el('slider').value = k; el('slider').setAttribute('value', k);
  root.dataset.frame = k; root.dataset.t = D.t[k];
  el('scara-readout').textContent =
    't = ' + D.t[k].toFixed(4) + ' s   frame ' + k + ' / ' + (N - 1) + '\n' +
    'A ' + j[0].toFixed(3) + ' deg   B ' + j[1].toFixed(3) + ' deg   Z ' + j[2].toFixed(3) + ' mm   W ' +
    j[3].toFixed(3) + ' deg\n' +
    'tool (' + a[2].toFixed(2) + ', ' + a[3].toFixed(2) + ') mm   yaw ' + D.yaw[k].toFixed(2) + ' deg   ' +
    'TCP error |desired - actual| ' + D.err[k].toFixed(4) + ' mm';
}
function stop(){ if (timer !== null) { clearInterval(timer); timer = null; } el('play').textContent = 'play'; }
function tick(){
  const now = performance.now(); simT += (now - last) / 1000 * parseFloat(el('speed').value); last = now;
  let i = k; while (i + 1 < N && D.t[i + 1] <= simT) i++;
  draw(i); if (i >= N - 1) stop();
}
function play(){
  if (timer !== null) { stop(); return; }
  if (k >= N - 1) k = 0;
  simT = D.t[k]; last = performance.now(); timer = setInterval(tick, 20); el('play').textContent = 'pause';
}
el('slider').max = N - 1;
el('slider').addEventListener('input', e => { stop(); draw(parseInt(e.target.value, 10)); });
el('play').addEventListener('click', play);
el('trace_des').setAttribute('points', trace(D.des, N - 1));
const h = location.hash, m = /frame=(\d+)/.exec(h);
draw(m ? parseInt(m[1], 10) : 0);
if (/play/.test(h)) play();
})();
"""


def animation_html(run: RunData, max_frames: int = MAX_FRAMES) -> str:
    """The animation as one HTML fragment (style, SVG, controls, data and script inline)."""
    if not len(run.t_joint):
        return "<p>(no joint states recorded: nothing to animate)</p>"
    d = animation_frames(run, max_frames)
    reach = d["a1"] + d["a2"]
    inner = abs(d["a1"] - d["a2"])
    m = reach * 1.08
    z0, z1 = d["zlim"]
    data = json.dumps(d, separators=(",", ":")).replace("</", "<\\/")
    link_w = 0.05 * reach
    return f"""<style>{_CSS}</style>
<div id="scara-anim">
<div>
<svg id="scara-top" width="560" height="560" viewBox="{-m:.1f} {-m:.1f} {2 * m:.1f} {2 * m:.1f}"
 xmlns="http://www.w3.org/2000/svg" data-frame="0" data-t="0">
<g transform="scale(1,-1)">
<circle cx="0" cy="0" r="{reach:.3f}" fill="none" stroke="#ccc" stroke-dasharray="8 6"/>
<circle cx="0" cy="0" r="{inner:.3f}" fill="none" stroke="#ccc" stroke-dasharray="8 6"/>
<line x1="{-m:.1f}" y1="0" x2="{m:.1f}" y2="0" stroke="#eee"/><line x1="0" y1="{-m:.1f}" x2="0" y2="{m:.1f}"
 stroke="#eee"/>
<polyline id="trace_des" fill="none" stroke="#999" stroke-width="{0.006 * reach:.2f}" stroke-dasharray="10 8"/>
<polyline id="trace_act" fill="none" stroke="#1f77b4" stroke-width="{0.006 * reach:.2f}"/>
<line id="des_link1" stroke="#bbb" stroke-opacity="0.6" stroke-width="{link_w:.1f}" stroke-linecap="round"/>
<line id="des_link2" stroke="#bbb" stroke-opacity="0.6" stroke-width="{0.7 * link_w:.1f}" stroke-linecap="round"/>
<circle id="des_tool" r="{0.02 * reach:.1f}" fill="none" stroke="#888"/>
<line id="link1" stroke="#4c72b0" stroke-width="{link_w:.1f}" stroke-linecap="round"/>
<line id="link2" stroke="#55a868" stroke-width="{0.7 * link_w:.1f}" stroke-linecap="round"/>
<circle cx="0" cy="0" r="{0.04 * reach:.1f}" fill="#333"/>
<circle id="elbow" r="{0.03 * reach:.1f}" fill="#333"/>
<circle id="tool" r="{0.022 * reach:.1f}" fill="#c44e52"/>
<line id="yaw" stroke="#c44e52" stroke-width="{0.012 * reach:.1f}" stroke-linecap="round"/>
</g>
<text x="{-m + 10:.0f}" y="{-m + 30:.0f}" font-size="{0.035 * reach:.0f}" fill="#555">top view, mm
 (grey: desired arm; dashed: desired TCP path; blue: actual)</text>
</svg>
<div class="ctl"><button id="play" type="button">play</button>
<input id="slider" type="range" min="0" max="0" step="1" value="0" style="width:380px">
<select id="speed"><option value="1">1x</option><option value="0.25" selected>0.25x</option>
<option value="0.05">0.05x</option></select></div>
<div id="scara-readout"></div>
</div>
<div><svg id="scara-z" width="110" height="300" viewBox="-30 {z0 - 12:.1f} 90 {z1 - z0 + 30:.1f}"
 xmlns="http://www.w3.org/2000/svg">
<rect x="0" y="{z0:.1f}" width="30" height="{z1 - z0:.1f}" fill="#eee" stroke="#999"/>
<rect id="zbar" x="4" y="{z0:.1f}" width="22" height="0" fill="#8172b2"/>
<line id="zdes" stroke="#222" stroke-width="1.5" stroke-dasharray="3 2"/>
<text x="-28" y="{z0 - 3:.1f}" font-size="8">Z {z0:g}</text><text x="-28" y="{z1 + 10:.1f}" font-size="8">
{z1:g} mm</text><text x="34" y="{(z0 + z1) / 2:.1f}" font-size="7">d3 down</text>
</svg></div>
</div>
<script type="application/json" id="scara-data">{data}</script>
<script>{_JS}</script>
"""
