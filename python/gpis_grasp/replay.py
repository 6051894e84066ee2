"""A self-contained HTML replay of a grasp run: one file, no network, a small canvas renderer.

The trajectory (robot chains, object pose, touches per frame), the object's mesh, the GPIS
estimate's zero level set at a few moments and the table go into the page as JSON; the inline
script projects them with a perspective camera (drag to orbit, wheel to zoom, a slider and a play
button to scrub). Colours: table brown, object blue, robot grey/orange, GPIS estimate green, touches red.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["object_mesh", "write_replay"]

BACKGROUND = "#f4f4f0"


def object_mesh(obj: Any, segments: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (V, 3) and triangles (F, 3) of the object in its body frame (centre of mass)."""
    return obj.mesh(segments)


_TEMPLATE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>gpis-grasp replay</title>
<style>
body{margin:0;background:__BG__;font-family:sans-serif;color:#222}
#bar{position:fixed;left:0;right:0;bottom:0;padding:8px;background:rgba(255,255,255,.85);display:flex;gap:10px;align-items:center}
#slider{flex:1} #info{position:fixed;left:10px;top:8px;font-size:14px;white-space:pre}
#key{position:fixed;right:10px;top:8px;font-size:13px;line-height:1.5;background:rgba(255,255,255,.85);padding:4px 8px}
#key i{display:inline-block;width:12px;height:12px;margin-right:5px;vertical-align:-1px}
canvas{display:block}
</style></head><body>
<canvas id="c"></canvas>
<div id="info"></div>
<div id="key"><i style="background:#285ac8"></i>object<br><i style="background:#28aa46;opacity:.6"></i>shape estimate<br><i style="background:#6b6b6b"></i>arm<br><i style="background:#e07b00"></i>fingers<br><i style="background:#d01010;border-radius:6px"></i>touches used<br><span style="color:#666">drag: orbit, wheel: zoom</span></div>
<div id="bar"><button id="play">pause</button><input id="slider" type="range" min="0" value="0"><span id="time"></span></div>
<script id="data" type="application/json">__DATA__</script>
<script>
"use strict";
const D = JSON.parse(document.getElementById("data").textContent);
const cv = document.getElementById("c"), ctx = cv.getContext("2d");
const slider = document.getElementById("slider"), info = document.getElementById("info");
slider.max = D.frames.length - 1;
let frame = 0, playing = true, az = -0.9, el = 0.45, dist = 1.6;
const target = D.target;
function resize(){ cv.width = window.innerWidth; cv.height = window.innerHeight; draw(); }
function view(){
  const ca = Math.cos(az), sa = Math.sin(az), ce = Math.cos(el), se = Math.sin(el);
  const eye = [target[0] + dist*ce*ca, target[1] + dist*ce*sa, target[2] + dist*se];
  let f = [target[0]-eye[0], target[1]-eye[1], target[2]-eye[2]];
  const n = Math.hypot(...f); f = f.map(x => x/n);
  let r = [f[1], -f[0], 0]; const rn = Math.hypot(...r); r = r.map(x => x/rn);
  const u = [r[1]*f[2]-r[2]*f[1], r[2]*f[0]-r[0]*f[2], r[0]*f[1]-r[1]*f[0]];
  return {eye, f, r, u};
}
function project(V, p){
  const d = [p[0]-V.eye[0], p[1]-V.eye[1], p[2]-V.eye[2]];
  const z = d[0]*V.f[0]+d[1]*V.f[1]+d[2]*V.f[2];
  const x = d[0]*V.r[0]+d[1]*V.r[1]+d[2]*V.r[2];
  const y = d[0]*V.u[0]+d[1]*V.u[1]+d[2]*V.u[2];
  const s = 0.9*Math.min(cv.width, cv.height)/Math.max(z, 1e-3);
  return [cv.width/2 + s*x, cv.height/2 - s*y, z];
}
function xform(T, v){ return [T[0][0]*v[0]+T[0][1]*v[1]+T[0][2]*v[2]+T[0][3],
  T[1][0]*v[0]+T[1][1]*v[1]+T[1][2]*v[2]+T[1][3], T[2][0]*v[0]+T[2][1]*v[1]+T[2][2]*v[2]+T[2][3]]; }
function shade(rgb, k){ return "rgba(" + rgb.map(c => Math.round(c*k)).join(",") + ",1)"; }
function tris(V, verts, faces, rgb, alpha, out){
  const P = verts.map(p => project(V, p));
  for (const f of faces){
    const a = verts[f[0]], b = verts[f[1]], c = verts[f[2]];
    const e1 = [b[0]-a[0], b[1]-a[1], b[2]-a[2]], e2 = [c[0]-a[0], c[1]-a[1], c[2]-a[2]];
    let nrm = [e1[1]*e2[2]-e1[2]*e2[1], e1[2]*e2[0]-e1[0]*e2[2], e1[0]*e2[1]-e1[1]*e2[0]];
    const nn = Math.hypot(...nrm) || 1; nrm = nrm.map(x => x/nn);
    const light = 0.55 + 0.45*Math.abs(nrm[0]*0.3 + nrm[1]*(-0.5) + nrm[2]*0.8);
    out.push({z: (P[f[0]][2]+P[f[1]][2]+P[f[2]][2])/3, pts: [P[f[0]], P[f[1]], P[f[2]]], rgb, k: light, alpha});
  }
}
function draw(){
  if (!D.frames.length) return;
  const F = D.frames[frame], V = view();
  ctx.fillStyle = "__BG__"; ctx.fillRect(0, 0, cv.width, cv.height);
  const polys = [];
  tris(V, D.table.verts, D.table.faces, [150, 105, 60], 1.0, polys);
  tris(V, D.object.verts.map(v => xform(F.object, v)), D.object.faces, [40, 90, 200], 1.0, polys);
  const est = D.estimates.filter(e => e.t <= F.t + 1e-9).pop();
  if (est) tris(V, est.verts, est.faces, [40, 170, 70], 0.45, polys);
  polys.sort((a, b) => b.z - a.z);
  for (const p of polys){
    ctx.beginPath(); ctx.moveTo(p.pts[0][0], p.pts[0][1]); ctx.lineTo(p.pts[1][0], p.pts[1][1]); ctx.lineTo(p.pts[2][0], p.pts[2][1]); ctx.closePath();
    ctx.globalAlpha = p.alpha; ctx.fillStyle = shade(p.rgb, p.k); ctx.fill();
    // opaque faces: an outline in their own colour closes the anti-aliasing seams between them
    if (p.alpha === 1.0){ ctx.strokeStyle = ctx.fillStyle; ctx.lineWidth = 0.7; ctx.stroke(); }
  }
  ctx.globalAlpha = 1.0;
  D.chains.forEach((chain, ci) => {
    ctx.strokeStyle = ci === 0 ? "#6b6b6b" : "#e07b00"; ctx.lineWidth = ci === 0 ? 10 : 5; ctx.lineCap = "round";
    ctx.beginPath();
    chain.forEach((name, k) => { const p = project(V, F.links[name]); if (k === 0) ctx.moveTo(p[0], p[1]); else ctx.lineTo(p[0], p[1]); });
    ctx.stroke();
  });
  ctx.fillStyle = "#d01010";
  for (const t of F.touches){ const p = project(V, t); ctx.beginPath(); ctx.arc(p[0], p[1], 4, 0, 2*Math.PI); ctx.fill(); }
  info.textContent = D.title + "\\n" + "t = " + F.t.toFixed(2) + " s  (" + F.tag + ")" + (est ? "\\nshape estimate: " + est.label : "");
  slider.value = frame; document.getElementById("time").textContent = F.t.toFixed(2) + " s";
}
let drag = null;
cv.addEventListener("mousedown", e => { drag = [e.clientX, e.clientY]; });
window.addEventListener("mouseup", () => { drag = null; });
window.addEventListener("mousemove", e => { if (!drag) return; az -= 0.01*(e.clientX-drag[0]); el = Math.max(-1.4, Math.min(1.4, el + 0.01*(e.clientY-drag[1]))); drag = [e.clientX, e.clientY]; draw(); });
cv.addEventListener("wheel", e => { dist *= Math.exp(0.001*e.deltaY); draw(); e.preventDefault(); }, {passive: false});
slider.addEventListener("input", () => { frame = +slider.value; draw(); });
document.getElementById("play").addEventListener("click", e => { playing = !playing; e.target.textContent = playing ? "pause" : "play"; });
window.addEventListener("resize", resize);
const start = new URLSearchParams(location.search).get("frame");
if (start !== null){ frame = Math.min(D.frames.length - 1, +start); playing = false; }
resize();
setInterval(() => { if (playing){ frame = (frame + 1) % D.frames.length; draw(); } }, 1000*D.frame_dt);
</script></body></html>
"""


def _r(a: Any, digits: int = 4) -> Any:
    return np.round(np.asarray(a, dtype=float), digits).tolist()


def write_replay(
    path: str | Path,
    snapshots: list[dict],
    obj: Any,
    estimates: list[dict],
    title: str,
    chains: tuple[tuple[str, ...], ...],
    table: tuple[np.ndarray, np.ndarray],
    target: np.ndarray,
) -> Path:
    """Writes the replay page. snapshots: dicts with t, tag, links (name -> (3,)), object (4, 4),
    touches (K, 3); estimates: dicts with t, label, verts (V, 3), faces (F, 3) in world."""
    ov, of = object_mesh(obj)
    frames = sorted(snapshots, key=lambda s: s["t"])
    data = {
        "title": title,
        "frame_dt": 0.1,
        "target": _r(target),
        "chains": [list(c) for c in chains],
        "frames": [
            {
                "t": float(s["t"]),
                "tag": s["tag"],
                "object": _r(s["object"]),
                "links": {k: _r(v) for k, v in s["links"].items()},
                "touches": _r(np.reshape(s["touches"], (-1, 3))),
            }
            for s in frames
        ],
        "object": {"verts": _r(ov), "faces": np.asarray(of, dtype=int).tolist()},
        "estimates": [
            {
                "t": float(e["t"]),
                "label": e["label"],
                "verts": _r(e["verts"]),
                "faces": np.asarray(e["faces"], dtype=int).tolist(),
            }
            for e in sorted(estimates, key=lambda e: e["t"])
        ],
        "table": {"verts": _r(table[0]), "faces": np.asarray(table[1], dtype=int).tolist()},
    }
    blob = json.dumps(data, separators=(",", ":")).replace("</", "<\\/")
    html = _TEMPLATE.replace("__BG__", BACKGROUND).replace("__DATA__", blob)
    path = Path(path)
    path.write_text(html, encoding="utf-8")
    return path
