// The WebGL viewer of explorer's standalone .html export (explorer/export/html.py embeds this
// file in the page, after the scene's JSON block). A classic script, strict, no imports.
"use strict";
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
