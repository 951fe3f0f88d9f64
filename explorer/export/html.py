"""``.html``: a standalone, fully offline WebGL scene in one file.

pyvista's ``Plotter.export_html`` needs trame (``trame-pyvista``, not a dependency here), so
this is a small viewer of its own: no ``src``, ``href`` or ``import`` of anything outside the
file, every byte embedded. The scene (camera 1's frame) sits in a
``<script type="application/json" id="explorer-scene">`` block as base64 arrays:
``points`` (M, 3) float32 little-endian, the valid points; ``colors`` (M, 3) uint8;
``lines`` (2 S, 3) float32, the end points of the camera frusta's segments (metric
reconstructions only); ``triangles`` (3 T, 3) float32 and ``triangle_colors`` (3 T, 3) uint8,
the planes' fans, drawn translucent. Drag to rotate, wheel to zoom; the first view is
an oblique one onto the scene. A lost WebGL context (a GPU reset, a loaded machine) is asked
back and the scene drawn again once it is restored. ``window.__drawn`` counts the frames
drawn (set after each), so that a test or a tool waits for a drawn frame, not a fixed delay.
"""

from __future__ import annotations

import base64
import functools
import html
import json
import re
from pathlib import Path

import numpy as np

from explorer.export._scene import FRUSTUM_EDGES, Scene, as_float32, fan_triangles, plane_color, scene
from explorer.export._verify import expect, expect_count, parse_check
from explorer.io import atomic_write_text

_VIEWER = r"""
const data = JSON.parse(document.getElementById("explorer-scene").textContent);
function bytes(b64) {
  const s = atob(b64), u = new Uint8Array(s.length);
  for (let i = 0; i < s.length; i++) u[i] = s.charCodeAt(i);
  return u;
}
const f32 = (b64) => new Float32Array(bytes(b64).buffer);
const canvas = document.getElementById("view");
const gl = canvas.getContext("webgl", { antialias: true });
const vs = "attribute vec3 p; attribute vec3 c; uniform mat4 m; uniform float size; varying vec3 vc;" +
  "void main() { gl_Position = m * vec4(p, 1.0); gl_PointSize = size; vc = c; }";
const fs = "precision mediump float; varying vec3 vc; uniform float alpha;" +
  "void main() { gl_FragColor = vec4(vc, alpha); }";
function shader(type, src) {
  const s = gl.createShader(type); gl.shaderSource(s, src); gl.compileShader(s); return s;
}
function buffer(array) {
  const b = gl.createBuffer(); gl.bindBuffer(gl.ARRAY_BUFFER, b);
  gl.bufferData(gl.ARRAY_BUFFER, array, gl.STATIC_DRAW); return b;
}
function layer(pos, col, mode, alpha) {
  const p = f32(pos), n = p.length / 3;
  const c = col ? bytes(col) : new Uint8Array(3 * n).fill(40);
  return { n: n, p: buffer(p), c: buffer(c), mode: mode, alpha: alpha };
}
let loc = null, layers = [];
function setup() {  // the GPU's side of the scene: again after a lost context is restored
  const prog = gl.createProgram();
  gl.attachShader(prog, shader(gl.VERTEX_SHADER, vs));
  gl.attachShader(prog, shader(gl.FRAGMENT_SHADER, fs));
  gl.linkProgram(prog); gl.useProgram(prog);
  loc = { p: gl.getAttribLocation(prog, "p"), c: gl.getAttribLocation(prog, "c"),
    m: gl.getUniformLocation(prog, "m"), size: gl.getUniformLocation(prog, "size"),
    alpha: gl.getUniformLocation(prog, "alpha") };
  layers = [layer(data.points, data.colors, gl.POINTS, 1.0), layer(data.lines, null, gl.LINES, 1.0),
    layer(data.triangles, data.triangle_colors, gl.TRIANGLES, 0.35)];
}
setup();
function mul(a, b) {
  const r = new Float32Array(16);
  for (let i = 0; i < 4; i++) for (let j = 0; j < 4; j++) {
    let s = 0; for (let k = 0; k < 4; k++) s += a[k * 4 + j] * b[i * 4 + k]; r[i * 4 + j] = s;
  }
  return r;
}
const cols = (...v) => new Float32Array(v);  // column-major
const rotX = (a) => cols(1, 0, 0, 0, 0, Math.cos(a), Math.sin(a), 0, 0, -Math.sin(a), Math.cos(a), 0, 0, 0, 0, 1);
const rotY = (a) => cols(Math.cos(a), 0, -Math.sin(a), 0, 0, 1, 0, 0, Math.sin(a), 0, Math.cos(a), 0, 0, 0, 0, 1);
const shift = (x, y, z) => cols(1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, x, y, z, 1);
const flip = cols(1, 0, 0, 0, 0, -1, 0, 0, 0, 0, -1, 0, 0, 0, 0, 1);  // our +Z forward, +Y down to GL's
function perspective(fovy, aspect, near, far) {
  const f = 1 / Math.tan(fovy / 2), d = near - far;
  return cols(f / aspect, 0, 0, 0, 0, f, 0, 0, 0, 0, (far + near) / d, -1, 0, 0, 2 * far * near / d, 0);
}
const view = { yaw: 0.6, pitch: 0.35, dist: 1.7 * data.radius };  // oblique: depth is visible at once
function draw() {
  if (gl.isContextLost()) return;  // drawn again once it is restored
  const w = canvas.clientWidth, h = canvas.clientHeight;
  canvas.width = w * devicePixelRatio; canvas.height = h * devicePixelRatio;
  gl.viewport(0, 0, canvas.width, canvas.height);
  const [cx, cy, cz] = data.center, r = data.radius;
  let m = mul(flip, shift(-cx, -cy, -cz));
  m = mul(rotY(view.yaw), m); m = mul(rotX(view.pitch), m); m = mul(shift(0, 0, -view.dist), m);
  m = mul(perspective(0.9, w / h, 0.01 * r, view.dist + 10 * r), m);
  gl.clearColor(1, 1, 1, 1); gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
  gl.enable(gl.DEPTH_TEST); gl.enable(gl.BLEND); gl.blendFunc(gl.SRC_ALPHA, gl.ONE_MINUS_SRC_ALPHA);
  gl.uniformMatrix4fv(loc.m, false, m); gl.uniform1f(loc.size, 3.0 * devicePixelRatio);
  for (const l of layers) {
    if (!l.n) continue;
    gl.depthMask(l.alpha === 1.0); gl.uniform1f(loc.alpha, l.alpha);
    gl.bindBuffer(gl.ARRAY_BUFFER, l.p); gl.enableVertexAttribArray(loc.p);
    gl.vertexAttribPointer(loc.p, 3, gl.FLOAT, false, 0, 0);
    gl.bindBuffer(gl.ARRAY_BUFFER, l.c); gl.enableVertexAttribArray(loc.c);
    gl.vertexAttribPointer(loc.c, 3, gl.UNSIGNED_BYTE, true, 0, 0);
    gl.drawArrays(l.mode, 0, l.n);
  }
  gl.depthMask(true);
  window.__drawn = (window.__drawn || 0) + 1;  // frames drawn: a signal for tests and tools
}
let drag = null;
canvas.addEventListener("mousedown", (e) => { drag = [e.clientX, e.clientY]; });
window.addEventListener("mouseup", () => { drag = null; });
window.addEventListener("mousemove", (e) => {
  if (!drag) return;
  view.yaw += 0.01 * (e.clientX - drag[0]); view.pitch += 0.01 * (e.clientY - drag[1]);
  drag = [e.clientX, e.clientY]; draw();
});
canvas.addEventListener("wheel", (e) => { e.preventDefault(); view.dist *= Math.exp(0.001 * e.deltaY); draw(); },
  { passive: false });
window.addEventListener("resize", draw);
// a browser may lose the WebGL context (a GPU reset, a loaded machine): ask for it back, then redraw
canvas.addEventListener("webglcontextlost", (e) => e.preventDefault());
canvas.addEventListener("webglcontextrestored", () => { setup(); draw(); });
draw();
"""

_PAGE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>html, body {{ margin: 0; height: 100%; font-family: sans-serif; }}
canvas {{ display: block; width: 100%; height: 100%; }}
#info {{ position: absolute; left: 8px; top: 6px; color: #333; }}</style>
</head>
<body>
<div id="info">{title}: {count} points, drag to rotate, wheel to zoom</div>
<canvas id="view"></canvas>
<script type="application/json" id="explorer-scene">{data}</script>
<script>{viewer}</script>
</body>
</html>
"""


_SCENE = re.compile(rb'<script type="application/json" id="explorer-scene">(.*?)</script>', re.S)


def _b64(a: np.ndarray, dtype) -> str:
    a = as_float32(a) if dtype == np.float32 else a
    return base64.b64encode(np.ascontiguousarray(a, dtype=np.dtype(dtype).newbyteorder("<")).tobytes()).decode("ascii")


def scene_arrays(s: Scene) -> dict:
    """The arrays the page embeds (see the module's docstring), before encoding."""
    lines = [cam.frustum[FRUSTUM_EDGES].reshape(-1, 3) for cam in s.cameras]
    tris, tri_colors = [], []
    for i, plane in enumerate(p for p in s.planes if len(p.polygon) >= 3):
        t = np.asarray(plane.polygon, float)[fan_triangles(len(plane.polygon))].reshape(-1, 3)
        tris.append(t)
        tri_colors.append(np.tile(plane_color(i), (len(t), 1)))
    return {
        "points": s.points,
        "colors": s.colors,
        "lines": np.vstack(lines) if lines else np.zeros((0, 3)),
        "triangles": np.vstack(tris) if tris else np.zeros((0, 3)),
        "triangle_colors": np.vstack(tri_colors) if tri_colors else np.zeros((0, 3), np.uint8),
    }


def html_text(recon) -> str:
    """The standalone page of ``recon`` (see the module's docstring)."""
    s = scene(recon)
    arrays = scene_arrays(s)
    everything = np.vstack([arrays["points"], arrays["lines"], arrays["triangles"]])
    lo, hi = everything.min(axis=0), everything.max(axis=0)
    data = {k: _b64(a, np.uint8 if "color" in k else np.float32) for k, a in arrays.items()}
    data.update(center=((lo + hi) / 2).tolist(), radius=max(float(np.linalg.norm(hi - lo)) / 2, 1e-9))
    title = html.escape(str(recon.source.get("pair", "reconstruction")))
    return _PAGE.format(title=title, count=len(s.points), data=json.dumps(data), viewer=_VIEWER)


@parse_check
def check(data: bytes, n: int) -> None:
    """A ValueError unless ``data`` is a whole page (it ends with ``</html>``) embedding ``n`` points."""
    expect(data.endswith(b"</html>\n"), "the page does not end with </html> (truncated)")
    block = _SCENE.search(data)
    expect(block is not None, "the page has no scene block")
    points = base64.b64decode(json.loads(block.group(1))["points"], validate=True)
    expect_count(len(points) // 12, n, "the page")


def write(recon, path) -> Path:
    """Write :func:`html_text` of ``recon`` to ``path``."""
    n = len(scene(recon).points)
    return atomic_write_text(path, html_text(recon), check=functools.partial(check, n=n))
