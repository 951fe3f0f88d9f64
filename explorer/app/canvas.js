// The two-image canvas of explorer's app (an anywidget ES module, no build step).
//
// Everything is in image pixels, origin at the centre of the top-left pixel: a canvas's
// backing store is the image size, and the view transform (zoom s, offset ox, oy, in
// backing pixels) maps an image point x to backing pixel s * (x + 0.5) + ox. Client
// coordinates are mapped with clientLeft / clientWidth (the padding box), not the
// bounding rectangle, so a CSS-scaled canvas still gives exact image pixels.
//
// Python -> JS: left_png / right_png (PNG bytes), sizes [w1, h1, w2, h2] and spec (the row
// width of every layer, colours: explorer/app/overlay.py canvas_spec) as synced traits; the
// overlays as custom messages of explorer/app/overlay_diff.py: per changed layer a splice of
// packed little-endian float32 rows (markers x1 y1 x2 y2 flag residual, segs 9 floats, lines
// and bg_lines side xa ya xb yb r g b, marks side x y kind, shapes and band_lines side xa ya
// xb yb r g b style, dots side x y shape r g b, epi side x y r g b) and the values that
// changed (F, all_lines, caption, fade_markers, selected, selected_kind), with seq, base and
// ack = the id of the last JS event Python handled. A view that is not at a diff's base says
// hello and gets a full message. With F the epipolar lines (of every match, of epi's points,
// of the pointer) are computed and clipped here. Redraws are coalesced into one animation
// frame; each view keeps its still layers cached (the image with the lines as one ImageData,
// the marks and top layers as canvases), so a hover frame is one putImageData, two drawImage
// and a line, and an answer repaints only what it changed: the marks layer inside the tiles its
// sprites and bands touched (the bands copied from a whole paint of their own), the lines of
// matches appended rastered over the cached ones; each to the pixels of a whole paint.
// JS -> Python: model.send({type, ...}) events with an increasing id.
//
// Layout: pure functions at module level (the overlay protocol, derived lines, views, hit tests,
// drawing, loupe) taking the rows, the spec and the view's transform explicitly; render() holds
// the state, the messages, the frame scheduling and the pointer's state machine.

let COLS = null; // the row widths, from the model's spec (one source: overlay.COLUMNS)
// the cached layers of a view, bottom to top, and what each shows (a message changing one of
// these redraws it; a zoom or pan redraws all); lines is an ImageData of the image with the
// lines over it (PAINT.lines), the others transparent canvases
const LAYERS = {
  lines: ["bg_lines", "F", "all_lines", "markers"],
  marks: ["band_lines", "markers", "fade_markers", "shapes", "dots"],
  top: ["lines", "epi", "F", "segs", "selected", "selected_kind", "marks", "caption"],
};
// what the epipolar lines computed here (deriveLines) are computed from
const DERIVED_FROM = ["F", "all_lines", "markers", "epi"];
// events whose answer the user waits for (drawn at once, outside the frame coalescing)
const ANSWERED = new Set(["click", "select", "move", "segment", "key"]);
const FLAG_COLOURS = ["#ffd21f", "#23d160", "#ff3860"]; // not estimated, inlier, outlier
const MAX_PARTIAL = 64; // changed sprites beyond which the marks layer is painted whole
const PICK_CSS_PX = 7, CLICK_CSS_PX = 4, HOVER_MS = 30, LOUPE_CSS_PX = 170, FRAME_FALLBACK_MS = 60;

// lines (side xa ya xb yb r g b) of one side, one path per run of equal colour
function strokeLines(ctx, L, side) {
  if (!L || !L.length) return;
  let colour = "";
  ctx.beginPath();
  for (let i = 0; i < L.length; i += COLS.lines) {
    if (L[i] !== side) continue;
    const col = `rgb(${(L[i + 5] * 255) | 0},${(L[i + 6] * 255) | 0},${(L[i + 7] * 255) | 0})`;
    if (col !== colour) {
      if (colour) ctx.stroke();
      ctx.beginPath();
      ctx.strokeStyle = colour = col;
    }
    ctx.moveTo(L[i + 1], L[i + 2]);
    ctx.lineTo(L[i + 3], L[i + 4]);
  }
  if (colour) ctx.stroke();
}

const rgb = (r, g, b) => `rgb(${(r * 255) | 0},${(g * 255) | 0},${(b * 255) | 0})`;

// shapes (side xa ya xb yb r g b style), one path per run of equal colour and style;
// style 0 solid, 1 thin dashed, 2 thick
function strokeShapes(ctx, L, side, px) {
  if (!L || !L.length) return;
  let key = "";
  const flush = () => {
    if (key) ctx.stroke();
  };
  for (let i = 0; i < L.length; i += COLS.shapes) {
    if (L[i] !== side) continue;
    const style = L[i + 8];
    const k = `${L[i + 5]},${L[i + 6]},${L[i + 7]},${style}`;
    if (k !== key) {
      flush();
      ctx.beginPath();
      ctx.strokeStyle = rgb(L[i + 5], L[i + 6], L[i + 7]);
      ctx.lineWidth = (style === 2 ? 2.6 : style === 1 ? 1.2 : 1.5) * px;
      ctx.setLineDash(style === 1 ? [5 * px, 4 * px] : []);
      key = k;
    }
    ctx.moveTo(L[i + 1], L[i + 2]);
    ctx.lineTo(L[i + 3], L[i + 4]);
  }
  flush();
  ctx.setLineDash([]);
}

// the path of one dot of shape 0 disc, 1 ring, 2 star, 3 x cross, 4 square, 5 diamond at (x, y)
function dotPath(ctx, shape, x, y, px) {
  if (shape === 0) {
    const r = 3.2 * px;
    ctx.moveTo(x + r, y);
    ctx.arc(x, y, r, 0, 2 * Math.PI);
  } else if (shape === 1) {
    const r = 5.5 * px;
    ctx.moveTo(x + r, y);
    ctx.arc(x, y, r, 0, 2 * Math.PI);
  } else if (shape === 2) {
    for (let j = 0; j < 10; j++) {
      const r = (j % 2 ? 3.5 : 9) * px, a = -Math.PI / 2 + (j * Math.PI) / 5;
      if (j === 0) ctx.moveTo(x + r * Math.cos(a), y + r * Math.sin(a));
      else ctx.lineTo(x + r * Math.cos(a), y + r * Math.sin(a));
    }
    ctx.closePath();
  } else if (shape === 3) {
    const q = 4.5 * px;
    ctx.moveTo(x - q, y - q);
    ctx.lineTo(x + q, y + q);
    ctx.moveTo(x - q, y + q);
    ctx.lineTo(x + q, y - q);
  } else if (shape === 4) {
    ctx.rect(x - 2.5 * px, y - 2.5 * px, 5 * px, 5 * px);
  } else {
    const q = 7 * px;
    ctx.moveTo(x, y - q);
    ctx.lineTo(x + q, y);
    ctx.lineTo(x, y + q);
    ctx.lineTo(x - q, y);
    ctx.closePath();
  }
}

// dots (side x y shape r g b) of one side (shapes: dotPath); one path per run of equal shape
// and colour, a dark outline so they read on any image
function drawDots(ctx, D, side, px) {
  if (!D || !D.length) return;
  let key = "", shape = 0;
  const flush = () => {
    if (!key) return;
    if (shape === 0 || shape === 2 || shape === 5) {
      ctx.fill();
      ctx.lineWidth = 0.8 * px;
      ctx.strokeStyle = "rgba(0,0,0,0.85)";
      ctx.stroke();
    } else {
      ctx.lineWidth = 3.4 * px;
      const colour = ctx.strokeStyle;
      ctx.strokeStyle = "rgba(0,0,0,0.7)";
      ctx.stroke();
      ctx.lineWidth = 1.7 * px;
      ctx.strokeStyle = colour;
      ctx.stroke();
    }
  };
  for (let i = 0; i < D.length; i += COLS.dots) {
    if (D[i] !== side) continue;
    const k = `${D[i + 3]},${D[i + 4]},${D[i + 5]},${D[i + 6]}`;
    if (k !== key) {
      flush();
      ctx.beginPath();
      ctx.fillStyle = ctx.strokeStyle = rgb(D[i + 4], D[i + 5], D[i + 6]);
      shape = D[i + 3];
      key = k;
    }
    dotPath(ctx, shape, D[i + 1], D[i + 2], px);
  }
  flush();
}

// thin line rows (side xa ya xb yb r g b) of one side rasterised into `img` (an ImageData of
// the view's backing size, view transform s, ox, oy): one backing pixel wide, not antialiased.
// In software Chromium this is ~5-10x faster than stroking the same lines as Skia hairlines
// (1,000 lines: 2-3 ms against 13-40 ms), and ~50x faster than a stroke a hair wider.
function rasterLines(img, rows, cols, side, s, ox, oy) {
  const W = img.width, H = img.height, u32 = new Uint32Array(img.data.buffer);
  for (let i = 0; i < rows.length; i += cols) {
    if (rows[i] !== side) continue;
    const col = ((255 << 24) | (((rows[i + 7] * 255) & 255) << 16) | (((rows[i + 6] * 255) & 255) << 8) | ((rows[i + 5] * 255) & 255)) >>> 0;
    let x0 = (rows[i + 1] + 0.5) * s + ox, y0 = (rows[i + 2] + 0.5) * s + oy;
    let x1 = (rows[i + 3] + 0.5) * s + ox, y1 = (rows[i + 4] + 0.5) * s + oy;
    // Liang-Barsky: the part inside the backing store
    const dx = x1 - x0, dy = y1 - y0;
    let t0 = 0, t1 = 1, ok = true;
    for (const [p, q] of [[-dx, x0], [dx, W - x0], [-dy, y0], [dy, H - y0]]) {
      if (p === 0) { if (q < 0) ok = false; continue; }
      const t = q / p;
      if (p < 0) t0 = Math.max(t0, t);
      else t1 = Math.min(t1, t);
    }
    if (!ok || t0 > t1) continue;
    [x0, y0, x1, y1] = [x0 + t0 * dx, y0 + t0 * dy, x0 + t1 * dx, y0 + t1 * dy];
    const n = Math.max(1, Math.ceil(Math.max(Math.abs(x1 - x0), Math.abs(y1 - y0))));
    const sx = (x1 - x0) / n, sy = (y1 - y0) / n;
    let x = x0, y = y0;
    for (let k = 0; k <= n; k++, x += sx, y += sy) {
      const xi = Math.floor(x), yi = Math.floor(y);
      if (xi >= 0 && xi < W && yi >= 0 && yi < H) u32[yi * W + xi] = col;
    }
  }
}

// small shapes drawn once into a sprite and stamped with drawImage at whole backing pixels:
// ~10x faster than stroking hundreds of small paths in software Chromium
const SPRITES = new Map();
function sprite(key, size, paint) {
  let sp = SPRITES.get(key);
  if (!sp) {
    sp = document.createElement("canvas");
    sp.width = sp.height = size;
    paint(sp.getContext("2d"), size / 2);
    SPRITES.set(key, sp);
    if (SPRITES.size > 500) SPRITES.delete(SPRITES.keys().next().value);
  }
  return sp;
}

// the side of a sprite in backing pixels: a marker's (cross) or a dot's (k: backing pixels per
// CSS pixel)
const markerSize = (k) => 2 * Math.ceil(6 * k);
const dotSize = (k) => 2 * Math.ceil(12 * k);

// the top-left backing pixel [x, y] of a sprite `size` wide centred on image point (x, y)
// (view transform s, ox, oy): whole pixels
const spriteAt = (x, y, size, s, ox, oy) => [Math.round((x + 0.5) * s + ox) - size / 2, Math.round((y + 0.5) * s + oy) - size / 2];

// dots (side x y shape r g b) of one side stamped as sprites (k: backing pixels per CSS pixel;
// only: a test of a sprite's box x, y, size in backing pixels, null: every dot)
function stampDots(ctx, D, side, k, s, ox, oy, only = null) {
  if (!D || !D.length) return;
  const size = dotSize(k), dc = COLS.dots;
  for (let i = 0; i < D.length; i += dc) {
    if (D[i] !== side) continue;
    const [bx, by] = spriteAt(D[i + 1], D[i + 2], size, s, ox, oy);
    if (only && !only(bx, by, size)) continue;
    const key = `dot ${D[i + 3]} ${D[i + 4]} ${D[i + 5]} ${D[i + 6]} ${size} ${k}`;
    const sp = sprite(key, size, (c, m) => drawDots(c, Float32Array.of(side, m, m, D[i + 3], D[i + 4], D[i + 5], D[i + 6]), side, k));
    ctx.drawImage(sp, bx, by);
  }
}

// endpoints [xa, ya, xb, yb] of the line a x + b y + c = 0 clipped to an image w x h spanning
// [-0.5, w - 0.5] x [-0.5, h - 0.5], or null when it misses it (overlay.clip_lines in Python)
function clipLine(a, b, c, w, h) {
  const x0 = -0.5, x1 = w - 0.5, y0 = -0.5, y1 = h - 0.5, eps = 1e-6 * Math.max(w, h, 1);
  const cand = [[x0, -(a * x0 + c) / b], [x1, -(a * x1 + c) / b], [-(b * y0 + c) / a, y0], [-(b * y1 + c) / a, y1]];
  let lo = null, hi = null, tlo = Infinity, thi = -Infinity, n = 0;
  for (const [x, y] of cand) {
    if (!Number.isFinite(x) || !Number.isFinite(y)) continue;
    if (x < x0 - eps || x > x1 + eps || y < y0 - eps || y > y1 + eps) continue;
    const t = -b * x + a * y; // position along the line
    n++;
    if (t < tlo) { tlo = t; lo = [x, y]; }
    if (t > thi) { thi = t; hi = [x, y]; }
  }
  if (n < 2 || !(Math.hypot(hi[0] - lo[0], hi[1] - lo[1]) > 0)) return null;
  return [lo[0], lo[1], hi[0], hi[1]];
}

// the epipolar line (a, b, c) in the other image of point (x, y) of image `side`:
// F x1 in image 2, F^T x2 in image 1 (x2^T F x1 = 0; F row-major)
function epipolarLine(F, side, x, y) {
  if (side === 1) return [F[0] * x + F[1] * y + F[2], F[3] * x + F[4] * y + F[5], F[6] * x + F[7] * y + F[8]];
  return [F[0] * x + F[3] * y + F[6], F[1] * x + F[4] * y + F[7], F[2] * x + F[5] * y + F[8]];
}

// line rows (side xa ya xb yb r g b) of points `pts` (k-th point at pts[k*stride + off]) of
// image `side`, drawn in the other image of size sizes, in colour rgbOf(k) (null: skipped)
function epipolarRows(F, side, pts, stride, off, sizes, rgbOf) {
  const other = 3 - side, w = sizes[2 * other - 2], h = sizes[2 * other - 1];
  const out = [];
  for (let i = 0, k = 0; i < pts.length; i += stride, k++) {
    const col = rgbOf(k);
    if (!col) continue;
    const [a, b, c] = epipolarLine(F, side, pts[i + off], pts[i + off + 1]);
    const e = clipLine(a, b, c, w, h);
    if (e) out.push(other, e[0], e[1], e[2], e[3], col[0], col[1], col[2]);
  }
  return out;
}

// a layer after a splice: old[:start] + inserted + old[start + deleted:], in rows of cols
function applySplice(old, start, deleted, inserted, cols) {
  const n = old.length / cols;
  if (start < 0 || deleted < 0 || start + deleted > n || inserted.length % cols) return null;
  const out = new Float32Array(old.length - deleted * cols + inserted.length);
  out.set(old.subarray(0, start * cols), 0);
  out.set(inserted, start * cols);
  out.set(old.subarray((start + deleted) * cols), start * cols + inserted.length);
  return out;
}

function bufferFloats(b) {
  if (!b) return new Float32Array(0);
  if (b instanceof ArrayBuffer) return new Float32Array(b.slice(0));
  return new Float32Array(b.buffer.slice(b.byteOffset, b.byteOffset + b.byteLength));
}

const EMPTY = new Float32Array(0);

// ------------------------------------------------------------------ overlays
// the overlay's message protocol (explorer/app/overlay_diff.py) over a view's layers `data`
// (name -> packed rows) and `values`: a diff applies at the view's seq, anything else makes
// the view say hello (again after 2 s) and wait for a full message (base -1). apply returns
// {full, changed: the names of the layers and values it set}, or null when it set nothing
function overlayProtocol(data, values, stats, send) {
  let seq = 0, waitingFull = true, helloAt = 0;
  function hello() {
    waitingFull = true;
    helloAt = performance.now();
    send({ type: "hello" });
  }
  function apply(content, buffers) {
    const full = content.base === -1;
    if (!full && (waitingFull || content.base !== seq)) {
      if (!waitingFull || performance.now() - helloAt > 2000) {
        stats.resyncs++;
        hello();
      }
      return null;
    }
    for (const [name, [start, deleted, k]] of Object.entries(content.layers)) {
      const next = applySplice(full ? EMPTY : data[name], start, deleted, bufferFloats(buffers[k]), COLS[name]);
      if (!next) {
        hello();
        return null;
      }
      data[name] = next;
    }
    if (full) for (const name of Object.keys(COLS)) if (!(name in content.layers)) data[name] = EMPTY;
    Object.assign(values, content.values);
    seq = content.seq;
    waitingFull = false;
    stats.messages++;
    return { full, changed: new Set([...Object.keys(content.layers), ...Object.keys(content.values)]) };
  }
  return { hello, apply, seq: () => seq };
}

// the epipolar line rows (side xa ya xb yb r g b) computed here from F (null: none): `all`,
// of every match's points when allLines (coloured by its flag, spec.flag_rgb), and `epi`, of
// the points of the epi layer; sz the image sizes [w1, h1, w2, h2]
function deriveLines(f, data, allLines, spec, sz) {
  const out = { all: [], epi: [] };
  if (!f) return out;
  const M = data.markers;
  if (allLines && M.length) out.all = matchLines(f, M, 1, spec, sz).concat(matchLines(f, M, 2, spec, sz));
  const E = data.epi, ec = COLS.epi;
  for (let i = 0; i < E.length; i += ec) {
    const col = [E[i + 3], E[i + 4], E[i + 5]];
    out.epi = out.epi.concat(epipolarRows(f, E[i], E.subarray(i + 1, i + 3), 2, 0, sz, () => col));
  }
  return out;
}

// the line rows (side xa ya xb yb r g b) of the points in image `side` of the matches M
// (markers: x1 y1 x2 y2 flag residual) in the other image, coloured by flag (spec.flag_rgb)
function matchLines(f, M, side, spec, sz) {
  const mc = COLS.markers, flagOf = (k) => spec.flag_rgb[M[k * mc + 4]] || spec.flag_rgb[0];
  return epipolarRows(f, side, M, mc, side === 1 ? 0 : 2, sz, flagOf);
}

// the line row of the pointer's point hover {side, x, y} in the other image, or null
function hoverLine(f, hover, sz, colour) {
  if (!f || !hover) return null;
  const row = epipolarRows(f, hover.side, [hover.x, hover.y], 2, 0, sz, () => colour);
  return row.length ? row : null;
}

// what a view shows, counted on the root's dataset d (for tests): lines counts the kernel's,
// the derived ones and the hover line when `hovered`
function writeCounts(d, data, lines, hovered, caption) {
  d.nMatches = String(data.markers.length / COLS.markers);
  d.nSegments = String(data.segs.length / COLS.segs);
  d.nLines = String(
    (data.lines.length + data.bg_lines.length + lines.all.length + lines.epi.length) / COLS.lines + (hovered ? 1 : 0),
  );
  d.nShapes = String(data.shapes.length / COLS.shapes);
  d.nBandLines = String(data.band_lines.length / COLS.band_lines);
  d.nDots = String(data.dots.length / COLS.dots);
  d.caption = caption || "";
}

// the cached layers of view v that show something in `changed` (LAYERS; all when full) are
// redrawn at its next draw
function markStale(v, full, changed) {
  for (const [name, deps] of Object.entries(LAYERS)) if (full || deps.some((d) => changed.has(d))) v.layers[name].ok = false;
}

// layer L painted whole at its next draw (not only where its markers changed)
function forget(L) {
  L.ok = false;
  L.was = null;
}

function invalidate(v) {
  for (const L of Object.values(v.layers)) forget(L);
}

// ------------------------------------------------------------------ views
// one image's view in `root`: its canvas (backing store: the image size), coordinates label,
// loupe and still layers (LAYERS), view transform s, ox, oy (backing pixels)
function makeView(side, root) {
  const wrap = document.createElement("div");
  wrap.className = "ex-view";
  const c = document.createElement("canvas");
  c.className = side === 1 ? "ex-left" : "ex-right";
  c.dataset.side = String(side);
  c.width = 1;
  c.height = 1;
  const label = document.createElement("div");
  label.className = "ex-coords";
  label.textContent = `image ${side}`;
  const loupe = document.createElement("canvas");
  loupe.className = "ex-loupe";
  loupe.width = loupe.height = LOUPE_CSS_PX;
  loupe.style.width = loupe.style.height = `${LOUPE_CSS_PX}px`;
  wrap.appendChild(c);
  wrap.appendChild(label);
  wrap.appendChild(loupe);
  root.appendChild(wrap);
  // the still layers, each redrawn only when what it shows changes (LAYERS)
  const layers = {};
  for (const name of Object.keys(LAYERS)) {
    const canvas = document.createElement("canvas");
    canvas.width = canvas.height = 1;
    layers[name] = { canvas, ctx: canvas.getContext("2d"), ok: false, was: null }; // was: marksInputs
  }
  const bc = document.createElement("canvas");
  const bands = { canvas: bc, ctx: bc.getContext("2d"), was: null }; // see bandsLayer
  const paints = {}; // how often each layer was painted how (renderLayers; for tests)
  return { side, wrap, c, label, loupe, ctx: c.getContext("2d"), layers, bands, paints, bitmap: null, base: null, s: 1, ox: 0, oy: 0 };
}

// the PNG bytes dv (a DataView; none: nothing) as view v's image, its backing store w x h
// (0: the image's size), the view at fit
async function loadImage(v, dv, w, h) {
  if (!dv || !dv.byteLength) return;
  const blob = new Blob([dv], { type: "image/png" });
  v.bitmap = await createImageBitmap(blob);
  v.c.width = w || v.bitmap.width;
  v.c.height = h || v.bitmap.height;
  for (const L of Object.values(v.layers)) {
    L.canvas.width = v.c.width;
    L.canvas.height = v.c.height;
  }
  v.s = 1;
  v.ox = v.oy = 0;
  v.base = null;
  invalidate(v);
}

// backing pixels per CSS pixel of a view
const density = (v) => v.c.width / Math.max(1, v.c.clientWidth);

// the image point {x, y} and backing pixel {bx, by} under a pointer event e in view v
function toImage(v, e) {
  const k = density(v), r = v.c.getBoundingClientRect();
  const bx = (e.clientX - r.left - v.c.clientLeft) * k;
  const by = (e.clientY - r.top - v.c.clientTop) * k;
  return { x: (bx - v.ox) / v.s - 0.5, y: (by - v.oy) / v.s - 0.5, bx, by };
}

// ctx drawing in image coordinates of view v
function imageTransform(v, ctx) {
  ctx.setTransform(v.s, 0, 0, v.s, v.ox, v.oy);
  ctx.translate(0.5, 0.5); // image coordinates: origin at the centre of the top-left pixel
}

// view v zoomed by the wheel's deltaY about backing pixel (bx, by), between fit and 40x
function zoomAt(v, bx, by, deltaY) {
  const f = Math.exp(-deltaY * 0.0015);
  const s = Math.min(40, Math.max(1, v.s * f));
  const g = s / v.s;
  v.ox = bx - (bx - v.ox) * g;
  v.oy = by - (by - v.oy) * g;
  v.s = s;
  if (s === 1) v.ox = v.oy = 0;
  invalidate(v);
}

function resetZoom(v) {
  v.s = 1;
  v.ox = v.oy = 0;
  invalidate(v);
}

// view v centred on image point (x, y): at `zoom` (> 0), else at focusZoom when at fit, else
// at its zoom
function applyFocus(v, x, y, zoom, focusZoom) {
  const s = zoom > 0 ? zoom : v.s <= 1 + 1e-9 ? focusZoom : v.s;
  v.s = Math.min(40, Math.max(1, s));
  v.ox = v.c.width / 2 - (x + 0.5) * v.s;
  v.oy = v.c.height / 2 - (y + 0.5) * v.s;
  invalidate(v);
}

// ------------------------------------------------------------------ hit tests
// the index of the match whose point in image `side` (markers M) is nearest image point
// (x, y), within lim image pixels, or -1
function nearestMarker(M, side, x, y, lim) {
  const mc = COLS.markers, mo = side === 1 ? 0 : 2;
  let best = -1, bd = lim * lim;
  for (let i = 0, k = 0; i < M.length; i += mc, k++) {
    const dx = M[i + mo] - x, dy = M[i + mo + 1] - y, d = dx * dx + dy * dy;
    if (d <= bd) {
      bd = d;
      best = k;
    }
  }
  return best;
}

// the index of the segment pair whose segment in image `side` (segs S) is nearest image
// point (x, y), within lim image pixels, or -1
function nearestSegment(S, side, x, y, lim) {
  const sc = COLS.segs, o = side === 1 ? 0 : 4;
  let best = -1, bd = lim;
  for (let i = 0, k = 0; i < S.length; i += sc, k++) {
    const ax = S[i + o], ay = S[i + o + 1], bx = S[i + o + 2], by = S[i + o + 3];
    const dx = bx - ax, dy = by - ay, L2 = dx * dx + dy * dy || 1;
    const t = Math.max(0, Math.min(1, ((x - ax) * dx + (y - ay) * dy) / L2));
    const d = Math.hypot(ax + t * dx - x, ay + t * dy - y);
    if (d <= bd) {
      bd = d;
      best = k;
    }
  }
  return best;
}

// the coordinates label of view v at image point p, with match m's residual (markers M; m -1:
// none)
function pointerText(v, p, M, m) {
  let text = `image ${v.side}: (${p.x.toFixed(1)}, ${p.y.toFixed(1)})  zoom ${v.s.toFixed(2)}`;
  if (m >= 0) {
    const mc = COLS.markers, r = M[m * mc + 5], f = M[m * mc + 4];
    text += `  |  match ${m}: ` + (r >= 0 ? `residual ${r.toFixed(2)} px, ${f === 1 ? "inlier" : "outlier"}` : "not estimated");
  }
  return text;
}

// the key event e as the kernel's key name (delete, escape, undo, redo), or null
function keyOf(e) {
  const k = e.key;
  if (k === "Delete" || k === "Backspace") return "delete";
  if (k === "Escape") return "escape";
  if ((e.ctrlKey || e.metaKey) && k.toLowerCase() === "z") return e.shiftKey ? "redo" : "undo";
  if ((e.ctrlKey || e.metaKey) && k.toLowerCase() === "y") return "redo";
  return null;
}

// ------------------------------------------------------------------ drawing
// Every function draws into ctx in image coordinates (imageTransform) unless it says so; px is
// one CSS pixel in image pixels, k one CSS pixel in backing pixels.

// segment pairs (segs S) in image `side`, coloured by pair (palette pal) and numbered at the
// middle
function drawSegments(ctx, S, side, px, pal) {
  const sc = COLS.segs, o = side === 1 ? 0 : 4;
  ctx.font = `${11 * px}px sans-serif`;
  ctx.lineJoin = "round";
  for (let i = 0, k = 0; i < S.length; i += sc, k++) {
    const col = pal[k % pal.length], flag = S[i + 8];
    const ax = S[i + o], ay = S[i + o + 1], bx = S[i + o + 2], by = S[i + o + 3];
    ctx.beginPath();
    ctx.moveTo(ax, ay);
    ctx.lineTo(bx, by);
    ctx.setLineDash(flag === 2 ? [5 * px, 4 * px] : []); // an outlier of the homography: dashed
    ctx.lineWidth = 4 * px;
    ctx.strokeStyle = "rgba(0,0,0,0.6)";
    ctx.stroke();
    ctx.lineWidth = 2 * px;
    ctx.strokeStyle = rgb(col[0], col[1], col[2]);
    ctx.stroke();
    // its pair's number at the middle, the same in both images
    const mx = (ax + bx) / 2 + 4 * px, my = (ay + by) / 2 - 4 * px;
    ctx.setLineDash([]);
    ctx.lineWidth = 3 * px;
    ctx.strokeStyle = "rgba(0,0,0,0.85)";
    ctx.strokeText(String(k), mx, my);
    ctx.fillStyle = flag === 2 ? "#ff3860" : rgb(col[0], col[1], col[2]);
    ctx.fillText(String(k), mx, my);
  }
  ctx.setLineDash([]);
}

// match markers M in image `side`: a cross per match, coloured by its inlier flag, faded or
// not (sprites, see stampDots; ctx in backing pixels, view transform s, ox, oy)
// (only: a test of a sprite's box [x, y, size] in backing pixels, null: every marker)
function stampMarkers(ctx, M, side, faded, k, s, ox, oy, only = null) {
  const mc = COLS.markers;
  const size = markerSize(k), r = 4 * k;
  ctx.globalAlpha = faded ? 0.35 : 1;
  for (let i = 0; i < M.length; i += mc) {
    const f = M[i + 4], [bx, by] = markerBox(M, i, side, k, s, ox, oy);
    if (only && !only(bx, by, size)) continue;
    const sp = sprite(`cross ${f} ${size} ${k}`, size, (c, m) => {
      c.lineWidth = 1.5 * k;
      c.strokeStyle = FLAG_COLOURS[f] || FLAG_COLOURS[0];
      c.beginPath();
      c.moveTo(m - r, m);
      c.lineTo(m + r, m);
      c.moveTo(m, m - r);
      c.lineTo(m, m + r);
      c.stroke();
    });
    ctx.drawImage(sp, bx, by);
  }
  ctx.globalAlpha = 1;
}

// the top-left backing pixel [x, y] of the sprite of the marker at row offset i of M in image
// `side` (view transform s, ox, oy)
function markerBox(M, i, side, k, s, ox, oy) {
  const mo = side === 1 ? 0 : 2;
  return spriteAt(M[i + mo], M[i + mo + 1], markerSize(k), s, ox, oy);
}

// the selected match (markers M: a white ring) or segment (segs S: a white band) in image
// `side`; sel its index (-1: none), kind "match" or "segment"
function drawSelection(ctx, M, S, side, px, sel, kind) {
  const mc = COLS.markers, mo = side === 1 ? 0 : 2;
  const sc = COLS.segs, o = side === 1 ? 0 : 4;
  if (sel >= 0 && kind === "match" && sel * mc < M.length) {
    const i = sel * mc;
    ctx.beginPath();
    ctx.arc(M[i + mo], M[i + mo + 1], 7 * px, 0, 2 * Math.PI);
    ctx.lineWidth = 4 * px; // a dark halo under the white ring: visible on white and black
    ctx.strokeStyle = "rgba(0,0,0,0.8)";
    ctx.stroke();
    ctx.lineWidth = 2 * px;
    ctx.strokeStyle = "#ffffff";
    ctx.stroke();
  }
  if (sel >= 0 && kind === "segment" && sel * sc < S.length) {
    const i = sel * sc;
    ctx.beginPath();
    ctx.lineWidth = 5 * px;
    ctx.strokeStyle = "rgba(255,255,255,0.8)";
    ctx.moveTo(S[i + o], S[i + o + 1]);
    ctx.lineTo(S[i + o + 2], S[i + o + 3]);
    ctx.stroke();
  }
}

// marks K (side x y kind) of image `side`
function drawMarks(ctx, K, side, px) {
  const kc = COLS.marks; // 0 pending point, 1 epipole, 2 transferred point
  for (let i = 0; i < K.length; i += kc) {
    if (K[i] !== side) continue;
    const x = K[i + 1], y = K[i + 2], kind = K[i + 3];
    ctx.beginPath();
    ctx.lineWidth = 2 * px;
    if (kind === 0) {
      ctx.arc(x, y, 6 * px, 0, 2 * Math.PI);
      ctx.lineWidth = 4 * px;
      ctx.strokeStyle = "rgba(0,0,0,0.8)";
      ctx.stroke();
      ctx.lineWidth = 2 * px;
      ctx.strokeStyle = "#ffff00";
    } else if (kind === 1) {
      ctx.strokeStyle = "#ff4dff";
      const q = 8 * px;
      ctx.moveTo(x - q, y - q);
      ctx.lineTo(x + q, y + q);
      ctx.moveTo(x - q, y + q);
      ctx.lineTo(x + q, y - q);
    } else {
      ctx.strokeStyle = "#00ffff";
      ctx.rect(x - 5 * px, y - 5 * px, 10 * px, 10 * px);
    }
    ctx.stroke();
  }
}

// the caption (what the planes view shows), fixed on screen whatever the zoom: ctx left in
// backing pixels, of a view `width` backing pixels wide
function drawCaption(ctx, text, k, width) {
  ctx.setTransform(1, 0, 0, 1, 0, 0);
  const fs = Math.round(12 * k);
  ctx.font = `${fs}px sans-serif`;
  const tw = Math.min(width - 8 * k, ctx.measureText(text).width + 10 * k);
  ctx.fillStyle = "rgba(0,0,0,0.7)";
  ctx.fillRect(4 * k, 4 * k, tw, fs + 8 * k);
  ctx.fillStyle = "#ffffff";
  ctx.fillText(text, 9 * k, 4 * k + fs + 1 * k, tw - 10 * k);
}

function clearLayer(v, L) {
  L.ctx.setTransform(1, 0, 0, 1, 0, 0);
  L.ctx.clearRect(0, 0, L.canvas.width, L.canvas.height);
  imageTransform(v, L.ctx);
}

// view v's image at its view transform over the background: an ImageData of the backing
// size, drawn into the view's own canvas (which every draw then covers whole) and read back
// once per view transform and image (v.base)
const viewKey = (v) => `${v.s} ${v.ox} ${v.oy} ${v.c.width} ${v.c.height}`;

function baseImage(v) {
  const key = viewKey(v);
  if (v.base && v.base.key === key) return v.base.img;
  const ctx = v.ctx;
  ctx.setTransform(1, 0, 0, 1, 0, 0);
  ctx.fillStyle = "#202020";
  ctx.fillRect(0, 0, v.c.width, v.c.height);
  ctx.setTransform(v.s, 0, 0, v.s, v.ox, v.oy);
  ctx.imageSmoothingEnabled = v.s < 4;
  if (v.bitmap) ctx.drawImage(v.bitmap, 0, 0);
  ctx.setTransform(1, 0, 0, 1, 0, 0);
  v.base = { key, img: ctx.getImageData(0, 0, v.c.width, v.c.height) };
  return v.base.img;
}

// the still layers of view v, bottom to top, each painted into its layer L (a transparent
// canvas of the view's size) from the scene {data, values, lines (deriveLines), spec}
const PAINT = {
  lines(v, L, sc) {
    // the image (baseImage) with the epipolar lines of every match over it, one backing pixel
    // wide and opaque (rasterLines): L.img, which drawView puts into the view's canvas as it is
    const base = baseImage(v);
    if (!L.img || L.img.width !== base.width || L.img.height !== base.height) L.img = new ImageData(base.width, base.height);
    L.img.data.set(base.data);
    rasterLines(L.img, sc.data.bg_lines, COLS.lines, v.side, v.s, v.ox, v.oy);
    rasterLines(L.img, sc.lines.all, COLS.lines, v.side, v.s, v.ox, v.oy);
  },
  marks(v, L, sc, px) {
    const ctx = L.ctx, side = v.side, d = sc.data, k = density(v);
    strokeShapes(ctx, d.band_lines, side, px); // the uncertainty bands of the lines
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    stampMarkers(ctx, d.markers, side, sc.values.fade_markers, k, v.s, v.ox, v.oy);
    imageTransform(v, ctx);
    strokeShapes(ctx, d.shapes, side, px); // the planes view: gates and prediction links
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    stampDots(ctx, d.dots, side, k, v.s, v.ox, v.oy); // plane members, seeds, candidates
  },
  top(v, L, sc, px) {
    const ctx = L.ctx, side = v.side, d = sc.data, val = sc.values;
    ctx.lineWidth = 1.8 * px; // the lines of the selected and pending points
    strokeLines(ctx, d.lines, side);
    strokeLines(ctx, sc.lines.epi, side);
    drawSegments(ctx, d.segs, side, px, sc.spec.pair_rgb);
    drawSelection(ctx, d.markers, d.segs, side, px, val.selected, val.selected_kind);
    drawMarks(ctx, d.marks, side, px);
    if (side === 1 && val.caption) drawCaption(ctx, val.caption, density(v), v.c.width);
  },
};

// what the lines layer of view v is painted from now: the view and its image, whether the
// lines of every match are drawn, F, the markers' rows (a copy) and bg_lines
function linesInputs(v, sc) {
  const F = sc.values.F;
  return { key: viewKey(v), img: v.base && v.base.img, on: !!(F && sc.values.all_lines), F: F || [],
           M: sc.data.markers.slice(), bg: sc.data.bg_lines };
}

// the line rows to raster over the lines layer of view v painted from `was` (linesInputs) for
// the scene now, when only matches were appended since (their lines are the last drawn, so
// rastered over the others they give a whole paint's pixels): the appended matches' lines (none
// when the lines of every match are off); null otherwise
function appendedLines(v, sc, was) {
  const now = linesInputs(v, sc), mc = COLS.markers, n = was ? was.M.length : 0;
  if (!was || ["key", "img", "on", "bg"].some((k) => was[k] !== now[k]) || !sameFloats(was.F, now.F)) return null;
  if (now.M.length < n) return null;
  for (let i = 0; i < n; i += mc) for (let t = 0; t < 5; t++) if (was.M[i + t] !== now.M[i + t]) return null;
  return now.on ? matchLines(now.F, now.M.subarray(n), 3 - v.side, sc.spec, sc.sz) : [];
}

// ------------------------------------------------------------------ partial repaints
// a region of a view w x h backing pixels as tiles TILE backing pixels square (on: a byte per
// tile, row by row), whole pixels, so that a paint clipped to it gives a whole paint's pixels
const TILE = 16;
function tileRegion(w, h) {
  const nx = Math.max(1, Math.ceil(w / TILE)), ny = Math.max(1, Math.ceil(h / TILE));
  return { nx, ny, on: new Uint8Array(nx * ny) };
}

// the tiles of region T meeting the box [x0, x1) x [y0, y1) (backing pixels), visited by
// visit(index) until it returns true; whether one did
function someTile(T, x0, y0, x1, y1, visit) {
  if (!(x1 > x0 && y1 > y0) || ![x0, y0, x1, y1].every(Number.isFinite)) return false;
  const i0 = Math.max(0, Math.floor(x0 / TILE)), i1 = Math.min(T.nx - 1, Math.floor((x1 - 1e-9) / TILE));
  const j0 = Math.max(0, Math.floor(y0 / TILE)), j1 = Math.min(T.ny - 1, Math.floor((y1 - 1e-9) / TILE));
  for (let j = j0; j <= j1; j++) for (let i = i0; i <= i1; i++) if (visit(j * T.nx + i)) return true;
  return false;
}

// the box [x0, x1) x [y0, y1) (backing pixels) added to region T
function markBox(T, x0, y0, x1, y1) {
  someTile(T, x0, y0, x1, y1, (t) => void (T.on[t] = 1));
}

// whether the box of a sprite n backing pixels wide at (x, y) meets region T
const meetsTiles = (T, x, y, n) => someTile(T, x, y, x + n, y + n, (t) => T.on[t] === 1);

// the segment (xa, ya) - (xb, yb) (backing pixels) widened by pad each side added to region T,
// in pieces a tile long
function markSegment(T, xa, ya, xb, yb, pad) {
  const n = Math.min(4096, Math.max(1, Math.ceil(Math.max(Math.abs(xb - xa), Math.abs(yb - ya)) / TILE)));
  for (let p = 0; p < n; p++) {
    const xs = [xa + ((xb - xa) * p) / n, xa + ((xb - xa) * (p + 1)) / n];
    const ys = [ya + ((yb - ya) * p) / n, ya + ((yb - ya) * (p + 1)) / n];
    markBox(T, Math.min(...xs) - pad, Math.min(...ys) - pad, Math.max(...xs) + pad, Math.max(...ys) + pad);
  }
}

const tilesOn = (T) => T.on.reduce((n, t) => n + t, 0);

// the tiles of region T that are on as rectangles [x, y, w, h] (backing pixels): runs along
// each row of tiles
function tileRects(T) {
  const out = [];
  for (let j = 0; j < T.ny; j++)
    for (let i = 0; i < T.nx; i++) {
      if (!T.on[j * T.nx + i]) continue;
      let e = i;
      while (e + 1 < T.nx && T.on[j * T.nx + e + 1]) e++;
      out.push([i * TILE, j * TILE, (e - i + 1) * TILE, TILE]);
      i = e;
    }
  return out;
}

// what the marks layer of view v is painted from now: the markers', dots' and bands' rows
// (copies), whether it shows shapes (strokes over the markers), the fading and the view
function marksInputs(v, sc) {
  const d = sc.data;
  return { M: d.markers.slice(), D: d.dots.slice(), B: d.band_lines.slice(), shapes: d.shapes.length > 0,
           fade: sc.values.fade_markers, s: v.s, ox: v.ox, oy: v.oy, w: v.c.width, k: density(v) };
}

// the row offsets of A and of B (rows cols wide, compared on their first `same` values) left
// unpaired by a walk along both that pairs equal rows in order, a mismatch resolved by the
// nearest pair of equal rows within MAX_PARTIAL rows ahead ({a, b}; the paired rows are a
// common subsequence), or null when more than 2 * MAX_PARTIAL rows are left unpaired
function unpairedRows(A, B, cols, same) {
  const eq = (i, j) => {
    for (let t = 0; t < same; t++) if (A[i + t] !== B[j + t]) return false;
    return true;
  };
  const out = { a: [], b: [] }, full = () => out.a.length + out.b.length > 2 * MAX_PARTIAL;
  let i = 0, j = 0;
  const skip = (da, db) => {
    for (let t = 0; t < da; t++, i += cols) out.a.push(i);
    for (let t = 0; t < db; t++, j += cols) out.b.push(j);
  };
  while (i < A.length && j < B.length && !full()) {
    if (eq(i, j)) {
      i += cols;
      j += cols;
      continue;
    }
    let step = null;
    for (let d = 1; d <= MAX_PARTIAL && !step; d++)
      for (let da = 0; da <= d && !step; da++)
        if (i + da * cols < A.length && j + (d - da) * cols < B.length && eq(i + da * cols, j + (d - da) * cols)) step = [da, d - da];
    if (!step) break; // no equal rows near: the rest of both unpaired
    skip(...step);
  }
  skip((A.length - i) / cols, (B.length - j) / cols);
  return full() ? null : out;
}

// the sprites (boxOf(rows, i): their top-left [x, y] or false, `size` wide) of the rows of A
// and B left unpaired (unpairedRows) switched on in region T; false when too many are
function changedSprites(T, A, B, cols, same, boxOf, size) {
  const u = unpairedRows(A, B, cols, same);
  if (!u) return false;
  for (const [R, rows] of [[A, u.a], [B, u.b]])
    for (const i of rows) {
      const at = boxOf(R, i);
      if (at) markBox(T, at[0], at[1], at[0] + size, at[1] + size);
    }
  return true;
}

// every segment of the band rows B (side xa ya xb yb r g b style) of view v, as strokes reach
// (k: backing pixels per CSS pixel; the widest stroke is 2.6 CSS px), switched on in region T
function markBands(T, B, v, k) {
  const bc = COLS.band_lines, pad = 1.3 * k + 2, at = (x, o) => (x + 0.5) * v.s + o;
  for (let i = 0; i < B.length; i += bc)
    if (B[i] === v.side) markSegment(T, at(B[i + 1], v.ox), at(B[i + 2], v.oy), at(B[i + 3], v.ox), at(B[i + 4], v.oy), pad);
}

const sameFloats = (a, b) => a.length === b.length && a.every((x, i) => x === b[i]);

// the region (tiles, see markBox) of view v where the marks layer painted from `was`
// (marksInputs) differs from the scene now: the sprites of the markers (point and flag) and
// dots added, removed or changed (unpairedRows) and, when the bands changed, every segment of
// the bands then and now; or null when the layer is to be painted whole: painted from another
// view or fading since, shapes then or now, too many sprites changed, or most of the view
function changedRegion(v, sc, was) {
  const now = marksInputs(v, sc), k = now.k;
  if (!was || was.shapes || now.shapes || ["fade", "s", "ox", "oy", "w", "k"].some((key) => was[key] !== now[key])) return null;
  const T = tileRegion(v.c.width, v.c.height);
  const marker = (M, i) => markerBox(M, i, v.side, k, v.s, v.ox, v.oy);
  const dot = (D, i) => D[i] === v.side && spriteAt(D[i + 1], D[i + 2], dotSize(k), v.s, v.ox, v.oy);
  const ok = changedSprites(T, was.M, now.M, COLS.markers, 5, marker, markerSize(k)) &&
    changedSprites(T, was.D, now.D, COLS.dots, COLS.dots, dot, dotSize(k));
  if (!ok) return null;
  if (!sameFloats(was.B, now.B)) {
    markBands(T, was.B, v, k);
    markBands(T, now.B, v, k);
  }
  return tilesOn(T) <= T.on.length / 2 ? T : null;
}

// the bands (band_lines) of view v stroked whole into a canvas of the view's size (v.bands), as
// a whole paint of the marks layer strokes them first (PAINT.marks): what repaintRegion copies
// under the sprites (a stroke clipped to a region differs from a whole one by a level here and
// there; a copy is exact); kept while the bands and the view are the same
function bandsLayer(v, sc) {
  const L = v.bands, B = sc.data.band_lines, key = `${viewKey(v)} ${density(v)}`;
  if (L.was && L.was.key === key && sameFloats(L.was.B, B)) return L.canvas;
  if (L.canvas.width !== v.c.width || L.canvas.height !== v.c.height) {
    L.canvas.width = v.c.width;
    L.canvas.height = v.c.height;
  }
  clearLayer(v, L);
  strokeShapes(L.ctx, B, v.side, density(v) / v.s);
  L.was = { key, B: B.slice() };
  return L.canvas;
}

// the marks layer L of view v painted again inside region T only: cleared there, the bands
// copied in (bandsLayer) and every marker, then every dot, whose sprite meets it stamped again,
// in the order of a whole paint (PAINT.marks), clipped to it; the region is whole pixels and
// sprites sit at whole pixels, so the pixels come out as a whole paint's
function repaintRegion(v, L, sc, T) {
  const ctx = L.ctx, k = density(v), d = sc.data, rects = tileRects(T);
  const meets = (x, y, n) => meetsTiles(T, x, y, n);
  ctx.save();
  ctx.setTransform(1, 0, 0, 1, 0, 0);
  ctx.beginPath();
  for (const [x, y, w, h] of rects) ctx.rect(x, y, w, h);
  ctx.clip();
  for (const [x, y, w, h] of rects) ctx.clearRect(x, y, w, h);
  if (d.band_lines.length) ctx.drawImage(bandsLayer(v, sc), 0, 0);
  stampMarkers(ctx, d.markers, v.side, sc.values.fade_markers, k, v.s, v.ox, v.oy, meets);
  stampDots(ctx, d.dots, v.side, k, v.s, v.ox, v.oy, meets);
  ctx.restore();
}

// the still layers of view v that are not up to date, painted again (PAINT); the marks layer
// only where it changed when it shows no shapes (changedRegion), the lines layer only with the
// lines of the matches appended when nothing else changed (appendedLines)
function renderLayers(v, scene) {
  const px = density(v) / v.s; // one CSS pixel in image pixels
  for (const name of Object.keys(LAYERS)) {
    const L = v.layers[name];
    if (L.ok) continue;
    const region = name === "marks" ? changedRegion(v, scene, L.was) : null;
    const added = name === "lines" ? appendedLines(v, scene, L.was) : null;
    if (region) repaintRegion(v, L, scene, region);
    else if (added) rasterLines(L.img, added, COLS.lines, v.side, v.s, v.ox, v.oy);
    else {
      clearLayer(v, L);
      PAINT[name](v, L, scene, px);
    }
    const how = `${name} ${region ? "part" : added ? "added" : "whole"}`;
    v.paints[how] = (v.paints[how] || 0) + 1;
    if (name === "marks") L.was = marksInputs(v, scene);
    if (name === "lines") L.was = linesInputs(v, scene);
    L.ok = true;
  }
}

// the unanswered clicks `previews` ({side, x, y}) in image `side`: a point waiting for its
// match (ring, its line in the other image with F) or, after a point of the other image (the
// pending mark of marks K), the match they make (both crosses); sz the image sizes
function drawPreviews(ctx, previews, K, side, px, f, sz) {
  const kc = COLS.marks;
  let pending = null;
  for (let i = 0; i < K.length; i += kc) if (K[i + 3] === 0) pending = [K[i], K[i + 1], K[i + 2]];
  for (const p of previews) {
    const pairs = pending && pending[0] !== p.side;
    if (pairs) {
      const q = side === p.side ? [p.x, p.y] : [pending[1], pending[2]];
      ctx.beginPath();
      ctx.lineWidth = 1.5 * px;
      ctx.strokeStyle = FLAG_COLOURS[0];
      ctx.moveTo(q[0] - 4 * px, q[1]);
      ctx.lineTo(q[0] + 4 * px, q[1]);
      ctx.moveTo(q[0], q[1] - 4 * px);
      ctx.lineTo(q[0], q[1] + 4 * px);
      ctx.stroke();
      pending = null;
    } else if (side === p.side) {
      ctx.beginPath();
      ctx.arc(p.x, p.y, 6 * px, 0, 2 * Math.PI);
      ctx.lineWidth = 2 * px;
      ctx.strokeStyle = "#ffff00";
      ctx.stroke();
      pending = [p.side, p.x, p.y];
    } else if (f) {
      ctx.lineWidth = 1.8 * px;
      strokeLines(ctx, epipolarRows(f, p.side, [p.x, p.y], 2, 0, sz, () => [1, 1, 0]), side);
      pending = [p.side, p.x, p.y];
    }
  }
}

// the segment being drawn, from (x0, y0) to (x1, y1) of drag d
function drawDragSegment(ctx, d, px) {
  ctx.beginPath();
  ctx.setLineDash([6 * px, 4 * px]);
  ctx.strokeStyle = "#3ec1ff";
  ctx.lineWidth = 2 * px;
  ctx.moveTo(d.x0, d.y0);
  ctx.lineTo(d.x1, d.y1);
  ctx.stroke();
  ctx.setLineDash([]);
}

// view v drawn from the scene (renderLayers) and what moves, live {hover, previews, drag, sz}:
// the pointer's epipolar line, the unanswered clicks, the segment being drawn; returns ms
function drawView(v, scene, live) {
  const t0 = performance.now();
  renderLayers(v, scene);
  const ctx = v.ctx, px = density(v) / v.s, f = scene.values.F;
  ctx.setTransform(1, 0, 0, 1, 0, 0);
  ctx.putImageData(v.layers.lines.img, 0, 0); // the image and the lines: opaque, as a composite of them
  for (const name of ["marks", "top"]) ctx.drawImage(v.layers[name].canvas, 0, 0);
  imageTransform(v, ctx);
  const h = live.hover && live.hover.side !== v.side ? hoverLine(f, live.hover, live.sz, scene.spec.hover_rgb) : null;
  if (h) {
    ctx.lineWidth = 1.8 * px;
    strokeLines(ctx, h, v.side);
  }
  drawPreviews(ctx, live.previews, scene.data.marks, v.side, px, f, live.sz);
  const d = live.drag;
  if (d && d.view === v && d.mode === "draw" && d.moved) drawDragSegment(ctx, d, px);
  return performance.now() - t0;
}

// the loupe of view v: its backing pixels about (bx, by) magnified z times, a cross-hair at
// the centre
function drawLoupe(v, bx, by, z) {
  const L = v.loupe, lc = L.getContext("2d");
  const sw = (LOUPE_CSS_PX * density(v)) / z; // backing pixels of the view under the loupe
  lc.imageSmoothingEnabled = false;
  lc.fillStyle = "#202020";
  lc.fillRect(0, 0, L.width, L.height);
  lc.drawImage(v.c, bx - sw / 2, by - sw / 2, sw, sw, 0, 0, L.width, L.height);
  const m = L.width / 2;
  lc.strokeStyle = "rgba(0,0,0,0.8)";
  lc.lineWidth = 3;
  lc.beginPath();
  for (const [a, b, c, d] of [[m - 14, m, m - 4, m], [m + 4, m, m + 14, m], [m, m - 14, m, m - 4], [m, m + 4, m, m + 14]]) {
    lc.moveTo(a, b);
    lc.lineTo(c, d);
  }
  lc.stroke();
  lc.strokeStyle = "#ffd21f";
  lc.lineWidth = 1;
  lc.stroke();
}

// the loupe L beside the pointer at (cx, cy) (CSS pixels in its view, W wide): up and right,
// kept inside the view
function placeLoupe(L, W, cx, cy) {
  const gap = 24;
  let left = cx + gap, top = cy - LOUPE_CSS_PX - gap;
  if (left + LOUPE_CSS_PX > W) left = cx - LOUPE_CSS_PX - gap;
  if (top < 0) top = cy + gap;
  L.style.left = `${Math.max(0, left)}px`;
  L.style.top = `${top}px`;
}

// the round trips of the events the kernel answered (id <= ack), drawn at t1
function recordAnswered(stats, ack, t1) {
  for (const [id, ev] of stats.sent) {
    if (id > ack) continue;
    stats.roundtrip.push({ type: ev.type, ms: t1 - ev.t, arrived: (ev.arrived ?? t1) - ev.t });
    stats.sent.delete(id);
  }
}

// the widget: the state of a view (its layers, values, hover, previews, drag, pointer), the
// messages both ways, the frame scheduling and the pointer's state machine
function render({ model, el }) {
  const spec = model.get("spec");
  COLS = spec.columns;
  const root = document.createElement("div");
  root.className = "ex-root";
  root.tabIndex = 0;
  // roundtrip: {type, ms} per event answered and drawn (hover: pointer -> its line drawn);
  // draw: ms per full view redraw; frame: ms per animation frame
  // log: per overlay message {seq, ack, t: its handler ran, applied: applied and its lines derived,
  // drawn: the frame that drew it ended, changed: the layers and values it set}
  const stats = { roundtrip: [], draw: [], frame: [], sent: new Map(), nextId: 1, messages: 0, resyncs: 0, log: [] };
  root.explorerStats = stats;
  el.appendChild(root);
  const views = [1, 2].map((side) => makeView(side, root));

  const data = {};
  const values = { F: null, all_lines: false, caption: "", fade_markers: false, selected: -1, selected_kind: "" };
  for (const name of Object.keys(COLS)) data[name] = EMPTY;
  const scene = { data, values, spec, lines: { all: [], epi: [] }, sz: [0, 0, 0, 0] }; // lines: computed here from F
  const protocol = overlayProtocol(data, values, stats, send);
  let imagesReady = false;
  let hover = null; // the pointer's point {side, x, y}: its epipolar line is drawn here when F is known
  // clicks sent and not yet answered, drawn at once (a yellow ring and its epipolar line, or the
  // match they complete) until the kernel's overlay, the record of what is drawn, replaces them
  let previews = [], previewPending = [];
  let pointer = null; // {view, bx, by, cx, cy}: where the loupe looks
  let drag = null; // {view, mode, x0, y0, cx0, cy0, index, moved}
  let dirty = [false, false], frameReq = 0, frameTimer = 0, ackPending = null, hoverPending = null;

  const sizes = () => model.get("sizes") || [0, 0, 0, 0];
  const F = () => values.F;
  const derive = () => {
    scene.sz = sizes();
    scene.lines = deriveLines(F(), data, values.all_lines, spec, scene.sz);
  };
  const hoverRow = () => hoverLine(F(), hover, sizes(), spec.hover_rgb);
  const counts = () => writeCounts(root.dataset, data, scene.lines, hoverRow(), values.caption);
  const live = () => ({ hover, previews, drag, sz: sizes() });
  const pickRadius = (v) => (PICK_CSS_PX * density(v)) / v.s; // image pixels

  // ------------------------------------------------------------------ messages
  function applyMessage(content, buffers) {
    const t = performance.now();
    const applied = protocol.apply(content, buffers);
    if (!applied) return;
    if (applied.full || DERIVED_FROM.some((name) => applied.changed.has(name))) derive();
    counts();
    const changed = [...applied.changed].join(",");
    stats.log.push({ seq: content.seq, ack: content.ack, t, applied: performance.now(), changed });
    if (stats.log.length > 1000) stats.log.splice(0, 500);
    views.forEach((v) => markStale(v, applied.full, applied.changed));
    const answers = [...stats.sent].some(([id, ev]) => id <= content.ack && ANSWERED.has(ev.type));
    ackPending = { ack: content.ack, seq: protocol.seq() };
    const now = performance.now(); // when the answer arrived (the frame that draws it comes after)
    for (const [id, ev] of stats.sent) if (id <= content.ack && ev.arrived === undefined) ev.arrived = now;
    previews = previews.filter((p) => p.id > content.ack);
    schedule();
    if (answers) frame(); // an answer the user waits for is drawn now, not at the next frame
  }

  function send(msg, label = msg.type) {
    const id = stats.nextId++;
    stats.sent.set(id, { t: performance.now(), type: label });
    if (stats.sent.size > 200) stats.sent.delete(stats.sent.keys().next().value);
    model.send({ ...msg, id });
    return id;
  }

  let hoverTimer = null, hoverMsg = null;
  function queueHover(msg) {
    hoverMsg = msg;
    if (hoverTimer) return;
    hoverTimer = setTimeout(() => {
      hoverTimer = null;
      // with F its line is drawn here already: the kernel's answer is timed apart
      if (hoverMsg) send(hoverMsg, F() && hoverMsg.type === "hover" ? "hover-kernel" : hoverMsg.type);
      hoverMsg = null;
    }, HOVER_MS);
  }

  // ------------------------------------------------------------------ frames
  function updateLoupe() {
    const on = !!model.get("loupe");
    views.forEach((v) => {
      const show = on && pointer && pointer.view === v;
      v.loupe.style.display = show ? "block" : "none";
      if (!show) return;
      drawLoupe(v, pointer.bx, pointer.by, model.get("loupe_zoom") || 4);
      placeLoupe(v.loupe, v.wrap.clientWidth, pointer.cx, pointer.cy);
    });
    root.dataset.loupe = on && pointer ? String(pointer.view.side) : "";
  }

  // redraws are coalesced into the next animation frame (a timer too, for a hidden page)
  function schedule(i) {
    if (i === undefined) dirty = [true, true];
    else if (i >= 0) dirty[i] = true;
    if (frameReq) return;
    frameReq = requestAnimationFrame(frame);
    frameTimer = setTimeout(frame, FRAME_FALLBACK_MS);
  }

  function frame() {
    cancelAnimationFrame(frameReq);
    clearTimeout(frameTimer);
    frameReq = 0;
    if (!imagesReady) return; // loadImages draws when they are there
    const t0 = performance.now();
    views.forEach((v, i) => {
      if (dirty[i]) stats.draw.push(drawView(v, scene, live()));
      dirty[i] = false;
    });
    updateLoupe();
    const t1 = performance.now();
    stats.frame.push(t1 - t0);
    for (let i = stats.log.length - 1; i >= 0 && stats.log[i].drawn === undefined; i--) stats.log[i].drawn = t1;
    for (const a of [stats.draw, stats.frame]) if (a.length > 1000) a.shift();
    if (ackPending) {
      recordAnswered(stats, ackPending.ack, t1);
      root.dataset.overlaySeq = String(ackPending.seq);
      root.dataset.ack = String(ackPending.ack);
      ackPending = null;
      root.dataset.ready = "1";
    }
    for (const t of previewPending) stats.roundtrip.push({ type: "click-drawn", ms: t1 - t, local: true });
    previewPending = [];
    if (hoverPending !== null) {
      stats.roundtrip.push({ type: "hover", ms: t1 - hoverPending, local: true });
      hoverPending = null;
    }
    if (stats.roundtrip.length > 2000) stats.roundtrip.splice(0, 1000);
    counts();
  }

  // for tests and benchmarks: redraw (one side, or both; every layer or one) now and read a
  // pixel back, so that the time includes the raster; returns ms
  root.explorerRedraw = (side, layer) => {
    const t0 = performance.now();
    views.forEach((v) => {
      if (side !== undefined && side !== null && v.side !== side) return;
      if (layer) forget(v.layers[layer]);
      else invalidate(v);
      drawView(v, scene, live());
      v.ctx.getImageData(0, 0, 1, 1);
    });
    return performance.now() - t0;
  };
  root.explorerPaints = () => views.map((v) => ({ ...v.paints }));
  root.explorerPreviews = () => previews.map((p) => [p.side, p.x, p.y]);
  root.explorerView = () => views.map((v) => ({ side: v.side, s: v.s, ox: v.ox, oy: v.oy, w: v.c.width, h: v.c.height }));
  root.explorerLines = () => ({
    all: Array.from(scene.lines.all),
    epi: Array.from(scene.lines.epi),
    hover: hoverRow(),
    point: hover && [hover.side, hover.x, hover.y],
  });
  root.explorerEpipolar = (side, x, y) => (F() ? epipolarRows(F(), side, [x, y], 2, 0, sizes(), () => [1, 1, 1]) : null);

  async function loadImages() {
    const sz = sizes();
    imagesReady = false;
    root.dataset.ready = "0";
    await Promise.all([
      loadImage(views[0], model.get("left_png"), sz[0], sz[1]),
      loadImage(views[1], model.get("right_png"), sz[2], sz[3]),
    ]);
    imagesReady = true;
    derive();
    if (protocol.seq() > 0) root.dataset.ready = "1";
    schedule();
  }

  // ------------------------------------------------------------------ pointer
  function setPointer(v, e, p) {
    const r = v.wrap.getBoundingClientRect();
    pointer = { view: v, bx: p.bx, by: p.by, cx: e.clientX - r.left, cy: e.clientY - r.top };
  }

  const adding = (e) => !!model.get("add_mode") || e.shiftKey;

  function click(v, d, e) {
    const id = send({ type: "click", side: v.side, x: d.x0, y: d.y0 });
    previews.push({ id, side: v.side, x: d.x0, y: d.y0 });
    previewPending.push(e.timeStamp || performance.now());
    schedule();
  }

  function pointerDown(v, e) {
    root.focus({ preventScroll: true });
    v.c.setPointerCapture(e.pointerId);
    const p = toImage(v, e);
    const d = { view: v, x0: p.x, y0: p.y, x1: p.x, y1: p.y, cx0: e.clientX, cy0: e.clientY, moved: false,
                ox0: v.ox, oy0: v.oy, adding: adding(e) };
    if (e.button === 1) d.mode = "pan";
    else if (e.button === 0 && e.shiftKey) d.mode = "shift"; // a click adds a point, a drag pans
    else if (e.button === 0) {
      const m = d.adding ? -1 : nearestMarker(data.markers, v.side, p.x, p.y, pickRadius(v));
      d.mode = m >= 0 ? "point" : "draw";
      d.index = m;
    } else return;
    drag = d;
    e.preventDefault();
  }

  // the pointer over view v, no button (or a drag in the other view): its epipolar line
  function hoverAt(v, e, p) {
    hover = { side: v.side, x: p.x, y: p.y };
    if (F()) {
      hoverPending = hoverPending === null ? e.timeStamp || performance.now() : hoverPending;
      schedule(2 - v.side); // the other view: the pointer's epipolar line
    } else schedule(-1); // the loupe only
    queueHover({ type: "hover", side: v.side, x: p.x, y: p.y });
  }

  function pointerMove(v, e) {
    const p = toImage(v, e);
    setPointer(v, e, p);
    const m = drag ? -1 : nearestMarker(data.markers, v.side, p.x, p.y, pickRadius(v));
    v.label.textContent = pointerText(v, p, data.markers, m);
    if (!drag || drag.view !== v) return hoverAt(v, e, p);
    if (Math.hypot(e.clientX - drag.cx0, e.clientY - drag.cy0) >= CLICK_CSS_PX) drag.moved = true;
    drag.x1 = p.x;
    drag.y1 = p.y;
    if ((drag.mode === "pan" || drag.mode === "shift") && drag.moved) {
      const k = density(v);
      v.ox = drag.ox0 + (e.clientX - drag.cx0) * k;
      v.oy = drag.oy0 + (e.clientY - drag.cy0) * k;
      invalidate(v);
    } else if (drag.mode === "point" && drag.moved) {
      const M = data.markers, mo = v.side === 1 ? 0 : 2, i = drag.index * COLS.markers;
      M[i + mo] = p.x;
      M[i + mo + 1] = p.y;
      derive();
      views.forEach(invalidate);
      schedule();
    }
    if (drag.moved) schedule(v.side - 1);
  }

  function pointerUp(v, e) {
    if (!drag || drag.view !== v) return;
    const d = drag;
    drag = null;
    const p = toImage(v, e);
    if (d.mode === "pan") return;
    if (d.mode === "shift") {
      if (!d.moved) click(v, d, e); // Shift-click always adds
      return;
    }
    if (d.mode === "point") {
      if (d.moved) send({ type: "move", side: v.side, index: d.index, x: p.x, y: p.y });
      else send({ type: "select", kind: "match", index: d.index });
      return;
    }
    if (!d.moved) {
      const s = d.adding ? -1 : nearestSegment(data.segs, v.side, d.x0, d.y0, pickRadius(v));
      if (s >= 0) send({ type: "select", kind: "segment", index: s });
      else click(v, d, e);
    } else {
      send({ type: "segment", side: v.side, xa: d.x0, ya: d.y0, xb: p.x, yb: p.y });
    }
    schedule(v.side - 1);
  }

  function pointerLeave(v) {
    pointer = null;
    if (drag) return schedule(-1);
    hover = null;
    schedule(2 - v.side);
    queueHover({ type: "leave" });
  }

  views.forEach((v) => {
    const c = v.c;
    c.addEventListener("contextmenu", (e) => e.preventDefault());
    c.addEventListener("pointerdown", (e) => pointerDown(v, e));
    c.addEventListener("pointermove", (e) => pointerMove(v, e));
    c.addEventListener("pointerup", (e) => pointerUp(v, e));
    c.addEventListener("pointerleave", () => pointerLeave(v));
    c.addEventListener(
      "wheel",
      (e) => {
        e.preventDefault();
        const p = toImage(v, e);
        zoomAt(v, p.bx, p.by, e.deltaY);
        schedule(v.side - 1);
      },
      { passive: false },
    );
    c.addEventListener("dblclick", () => {
      resetZoom(v);
      schedule(v.side - 1);
    });
  });

  // focus(x1, y1, x2, y2) from Python: centre each view on its point, zoomed in when at fit
  model.on("change:focus_target", () => {
    const t = model.get("focus_target") || [];
    if (t.length < 6) return;
    applyFocus(views[0], t[1], t[2], t[5], spec.focus_zoom);
    applyFocus(views[1], t[3], t[4], t[5], spec.focus_zoom);
    root.dataset.focus = String(t[0]);
    schedule();
  });
  const showMode = () => {
    root.dataset.addMode = model.get("add_mode") ? "1" : "0";
    root.classList.toggle("ex-adding", !!model.get("add_mode"));
  };
  model.on("change:add_mode", showMode);
  model.on("change:loupe", () => schedule(-1));
  showMode();

  root.addEventListener("keydown", (e) => {
    const key = keyOf(e);
    if (!key) return;
    e.preventDefault();
    e.stopPropagation(); // keep JupyterLab's own shortcuts out of it
    send({ type: "key", key });
  });

  const onMessage = (content, buffers) => {
    if (content && content.type === "overlay") applyMessage(content, buffers || []);
  };
  model.on("msg:custom", onMessage);
  model.on("change:left_png", loadImages);
  model.on("change:right_png", loadImages);
  counts();
  protocol.hello();
  loadImages();
  return () => {
    if (hoverTimer) clearTimeout(hoverTimer);
    cancelAnimationFrame(frameReq);
    clearTimeout(frameTimer);
    model.off("msg:custom", onMessage);
    model.off("change:left_png", loadImages);
    model.off("change:right_png", loadImages);
  };
}

export default { render };
