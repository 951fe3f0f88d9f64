// The two-image canvas of explorer's app (an anywidget ES module, no build step).
//
// Everything is in image pixels, origin at the centre of the top-left pixel: a canvas's
// backing store is the image size, and the view transform (zoom s, offset ox, oy, in
// backing pixels) maps an image point x to backing pixel s * (x + 0.5) + ox. Client
// coordinates are mapped with clientLeft / clientWidth (the padding box), not the
// bounding rectangle, so a CSS-scaled canvas still gives exact image pixels.
//
// Python -> JS: left_png / right_png (PNG bytes), sizes [w1, h1, w2, h2], and overlays as
// packed little-endian float32 (see explorer/app/overlay.py): markers (x1 y1 x2 y2 flag residual),
// segs (9 floats), lines and bg_lines (side xa ya xb yb r g b), marks (side x y kind), shapes
// and band_lines (side xa ya xb yb r g b style: polylines as segments), dots (side x y shape
// r g b), caption (text over image 1), fade_markers (faint match crosses); sent
// together inside hold_sync() with overlay_seq bumped, and ack = id of the last JS event
// Python handled. JS -> Python: model.send({type, ...}) events with an increasing id.

const MARKER_COLS = 6, SEGMENT_COLS = 9, LINE_COLS = 8, MARK_COLS = 4, SHAPE_COLS = 9, DOT_COLS = 7;
const FLAG_COLOURS = ["#ffd21f", "#23d160", "#ff3860"]; // not estimated, inlier, outlier
const PICK_CSS_PX = 7, CLICK_CSS_PX = 4, HOVER_MS = 30;

function floats(dv) {
  if (!dv || !dv.byteLength) return new Float32Array(0);
  if (dv.byteOffset % 4 === 0) return new Float32Array(dv.buffer, dv.byteOffset, dv.byteLength / 4);
  return new Float32Array(dv.buffer.slice(dv.byteOffset, dv.byteOffset + dv.byteLength));
}

// lines (side xa ya xb yb r g b) of one side, one path per run of equal colour
function strokeLines(ctx, L, side) {
  if (!L || !L.length) return;
  let colour = "";
  ctx.beginPath();
  for (let i = 0; i < L.length; i += LINE_COLS) {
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
  for (let i = 0; i < L.length; i += SHAPE_COLS) {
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

// dots (side x y shape r g b): 0 disc, 1 ring, 2 star, 3 x cross, 4 square, 5 diamond;
// one path per run of equal shape and colour, a dark outline so they read on any image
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
  for (let i = 0; i < D.length; i += DOT_COLS) {
    if (D[i] !== side) continue;
    const k = `${D[i + 3]},${D[i + 4]},${D[i + 5]},${D[i + 6]}`;
    if (k !== key) {
      flush();
      ctx.beginPath();
      ctx.fillStyle = ctx.strokeStyle = rgb(D[i + 4], D[i + 5], D[i + 6]);
      shape = D[i + 3];
      key = k;
    }
    const x = D[i + 1], y = D[i + 2];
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
  flush();
}

function render({ model, el }) {
  const root = document.createElement("div");
  root.className = "ex-root";
  root.tabIndex = 0;
  const stats = { roundtrip: [], draw: [], sent: new Map(), nextId: 1 };
  root.explorerStats = stats;
  el.appendChild(root);

  const views = [1, 2].map((side) => {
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
    wrap.appendChild(c);
    wrap.appendChild(label);
    root.appendChild(wrap);
    return { side, c, label, ctx: c.getContext("2d"), bitmap: null, s: 1, ox: 0, oy: 0 };
  });

  let data = {};
  let drag = null; // {view, mode, x0, y0, cx0, cy0, index, moved}

  function readOverlays() {
    data = {
      markers: floats(model.get("markers")),
      segs: floats(model.get("segs")),
      lines: floats(model.get("lines")),
      bgLines: floats(model.get("bg_lines")),
      marks: floats(model.get("marks")),
      shapes: floats(model.get("shapes")),
      bandLines: floats(model.get("band_lines")),
      dots: floats(model.get("dots")),
      caption: model.get("caption") || "",
      fade: !!model.get("fade_markers"),
      selected: model.get("selected"),
      selectedKind: model.get("selected_kind"),
    };
    root.dataset.nMatches = String(data.markers.length / MARKER_COLS);
    root.dataset.nSegments = String(data.segs.length / SEGMENT_COLS);
    root.dataset.nLines = String((data.lines.length + data.bgLines.length) / LINE_COLS);
    root.dataset.nShapes = String(data.shapes.length / SHAPE_COLS);
    root.dataset.nBandLines = String(data.bandLines.length / SHAPE_COLS);
    root.dataset.nDots = String(data.dots.length / DOT_COLS);
    root.dataset.caption = data.caption;
  }

  // backing pixels per CSS pixel of a view
  const density = (v) => v.c.width / Math.max(1, v.c.clientWidth);

  function toImage(v, e) {
    const k = density(v);
    const bx = (e.clientX - v.c.getBoundingClientRect().left - v.c.clientLeft) * k;
    const by = (e.clientY - v.c.getBoundingClientRect().top - v.c.clientTop) * k;
    return { x: (bx - v.ox) / v.s - 0.5, y: (by - v.oy) / v.s - 0.5, bx, by };
  }

  function drawView(v) {
    const ctx = v.ctx;
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.fillStyle = "#202020";
    ctx.fillRect(0, 0, v.c.width, v.c.height);
    ctx.setTransform(v.s, 0, 0, v.s, v.ox, v.oy);
    ctx.imageSmoothingEnabled = v.s < 4;
    if (v.bitmap) ctx.drawImage(v.bitmap, 0, 0);
    ctx.translate(0.5, 0.5); // image coordinates: origin at the centre of the top-left pixel
    const px = density(v) / v.s; // one CSS pixel in image pixels
    const side = v.side;
    // epipolar lines of every match, then those of the hovered, selected and pending points
    ctx.lineWidth = 1.3 * px;
    strokeLines(ctx, data.bgLines, side);
    ctx.lineWidth = 1.8 * px;
    strokeLines(ctx, data.lines, side);
    strokeShapes(ctx, data.bandLines, side, px); // the uncertainty bands of those lines
    // segments
    const S = data.segs || new Float32Array(0);
    const o = side === 1 ? 0 : 4;
    for (let f = 0; f < 3; f++) {
      ctx.beginPath();
      ctx.strokeStyle = f === 0 ? "#3ec1ff" : FLAG_COLOURS[f];
      ctx.lineWidth = 2 * px;
      for (let i = 0; i < S.length; i += SEGMENT_COLS) {
        if (S[i + 8] !== f) continue;
        ctx.moveTo(S[i + o], S[i + o + 1]);
        ctx.lineTo(S[i + o + 2], S[i + o + 3]);
      }
      ctx.stroke();
    }
    // match markers: a cross per match, coloured by its inlier flag
    const M = data.markers || new Float32Array(0);
    const mo = side === 1 ? 0 : 2;
    const r = 4 * px;
    ctx.lineWidth = 1.5 * px;
    ctx.globalAlpha = data.fade ? 0.35 : 1;
    for (let f = 0; f < 3; f++) {
      ctx.beginPath();
      ctx.strokeStyle = FLAG_COLOURS[f];
      for (let i = 0; i < M.length; i += MARKER_COLS) {
        if (M[i + 4] !== f) continue;
        const x = M[i + mo], y = M[i + mo + 1];
        ctx.moveTo(x - r, y);
        ctx.lineTo(x + r, y);
        ctx.moveTo(x, y - r);
        ctx.lineTo(x, y + r);
      }
      ctx.stroke();
    }
    ctx.globalAlpha = 1;
    // the planes view: gates and prediction links, then plane members, seeds, candidates
    strokeShapes(ctx, data.shapes, side, px);
    drawDots(ctx, data.dots, side, px);
    const sel = data.selected;
    if (sel >= 0 && data.selectedKind === "match" && sel * MARKER_COLS < M.length) {
      const i = sel * MARKER_COLS;
      ctx.beginPath();
      ctx.arc(M[i + mo], M[i + mo + 1], 7 * px, 0, 2 * Math.PI);
      ctx.lineWidth = 4 * px; // a dark halo under the white ring: visible on white and black
      ctx.strokeStyle = "rgba(0,0,0,0.8)";
      ctx.stroke();
      ctx.lineWidth = 2 * px;
      ctx.strokeStyle = "#ffffff";
      ctx.stroke();
    }
    if (sel >= 0 && data.selectedKind === "segment" && sel * SEGMENT_COLS < S.length) {
      const i = sel * SEGMENT_COLS;
      ctx.beginPath();
      ctx.lineWidth = 4 * px;
      ctx.strokeStyle = "rgba(255,255,255,0.8)";
      ctx.moveTo(S[i + o], S[i + o + 1]);
      ctx.lineTo(S[i + o + 2], S[i + o + 3]);
      ctx.stroke();
    }
    // marks: 0 pending point, 1 epipole, 2 transferred point
    const K = data.marks || new Float32Array(0);
    for (let i = 0; i < K.length; i += MARK_COLS) {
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
    // the segment being drawn
    if (drag && drag.view === v && drag.mode === "draw" && drag.moved) {
      ctx.beginPath();
      ctx.setLineDash([6 * px, 4 * px]);
      ctx.strokeStyle = "#3ec1ff";
      ctx.lineWidth = 2 * px;
      ctx.moveTo(drag.x0, drag.y0);
      ctx.lineTo(drag.x1, drag.y1);
      ctx.stroke();
      ctx.setLineDash([]);
    }
    if (side === 1 && data.caption) {
      // the caption (what the planes view shows), fixed on screen whatever the zoom
      ctx.setTransform(1, 0, 0, 1, 0, 0);
      const k = density(v), fs = Math.round(12 * k);
      ctx.font = `${fs}px sans-serif`;
      const tw = Math.min(v.c.width - 8 * k, ctx.measureText(data.caption).width + 10 * k);
      ctx.fillStyle = "rgba(0,0,0,0.7)";
      ctx.fillRect(4 * k, 4 * k, tw, fs + 8 * k);
      ctx.fillStyle = "#ffffff";
      ctx.fillText(data.caption, 9 * k, 4 * k + fs + 1 * k, tw - 10 * k);
    }
  }

  function draw(side) {
    const t0 = performance.now();
    if (side === 1 || side === 2) drawView(views[side - 1]);
    else views.forEach(drawView);
    const ms = performance.now() - t0;
    stats.draw.push(ms);
    if (stats.draw.length > 1000) stats.draw.shift();
    return ms;
  }
  root.explorerRedraw = draw; // for tests and benchmarks: redraw (one side, or both), returns ms

  function send(msg) {
    const id = stats.nextId++;
    stats.sent.set(id, { t: performance.now(), type: msg.type });
    if (stats.sent.size > 200) stats.sent.delete(stats.sent.keys().next().value);
    model.send({ ...msg, id });
    return id;
  }

  async function loadImage(v, key, w, h) {
    const dv = model.get(key);
    if (!dv || !dv.byteLength) return;
    const blob = new Blob([dv], { type: "image/png" });
    v.bitmap = await createImageBitmap(blob);
    v.c.width = w || v.bitmap.width;
    v.c.height = h || v.bitmap.height;
    v.s = 1;
    v.ox = v.oy = 0;
  }

  async function loadImages() {
    const sz = model.get("sizes") || [0, 0, 0, 0];
    root.dataset.ready = "0";
    await Promise.all([loadImage(views[0], "left_png", sz[0], sz[1]), loadImage(views[1], "right_png", sz[2], sz[3])]);
    root.dataset.ready = "1";
    draw();
  }

  function nearestMarker(v, x, y) {
    const M = data.markers;
    const mo = v.side === 1 ? 0 : 2;
    const lim = (PICK_CSS_PX * density(v)) / v.s;
    let best = -1, bd = lim * lim;
    for (let i = 0, k = 0; i < M.length; i += MARKER_COLS, k++) {
      const dx = M[i + mo] - x, dy = M[i + mo + 1] - y, d = dx * dx + dy * dy;
      if (d <= bd) {
        bd = d;
        best = k;
      }
    }
    return best;
  }

  function nearestSegment(v, x, y) {
    const S = data.segs;
    const o = v.side === 1 ? 0 : 4;
    const lim = (PICK_CSS_PX * density(v)) / v.s;
    let best = -1, bd = lim;
    for (let i = 0, k = 0; i < S.length; i += SEGMENT_COLS, k++) {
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

  let hoverTimer = null, hoverMsg = null;
  function queueHover(msg) {
    hoverMsg = msg;
    if (hoverTimer) return;
    hoverTimer = setTimeout(() => {
      hoverTimer = null;
      if (hoverMsg) send(hoverMsg);
      hoverMsg = null;
    }, HOVER_MS);
  }

  views.forEach((v) => {
    const c = v.c;
    c.addEventListener("contextmenu", (e) => e.preventDefault());
    c.addEventListener("pointerdown", (e) => {
      root.focus({ preventScroll: true });
      c.setPointerCapture(e.pointerId);
      const p = toImage(v, e);
      const d = { view: v, x0: p.x, y0: p.y, x1: p.x, y1: p.y, cx0: e.clientX, cy0: e.clientY, moved: false };
      if (e.shiftKey || e.button === 1) {
        d.mode = "pan";
        d.ox0 = v.ox;
        d.oy0 = v.oy;
      } else if (e.button === 0) {
        const m = nearestMarker(v, p.x, p.y);
        if (m >= 0) {
          d.mode = "point";
          d.index = m;
        } else {
          d.mode = "draw";
        }
      } else {
        return;
      }
      drag = d;
      e.preventDefault();
    });
    c.addEventListener("pointermove", (e) => {
      const p = toImage(v, e);
      let text = `image ${v.side}: (${p.x.toFixed(1)}, ${p.y.toFixed(1)})  zoom ${v.s.toFixed(2)}`;
      const m = drag ? -1 : nearestMarker(v, p.x, p.y);
      if (m >= 0) {
        const r = data.markers[m * MARKER_COLS + 5], f = data.markers[m * MARKER_COLS + 4];
        text += `  |  match ${m}: ` + (r >= 0 ? `residual ${r.toFixed(2)} px, ${f === 1 ? "inlier" : "outlier"}` : "not estimated");
      }
      v.label.textContent = text;
      if (!drag || drag.view !== v) {
        queueHover({ type: "hover", side: v.side, x: p.x, y: p.y });
        return;
      }
      if (Math.hypot(e.clientX - drag.cx0, e.clientY - drag.cy0) >= CLICK_CSS_PX) drag.moved = true;
      drag.x1 = p.x;
      drag.y1 = p.y;
      if (drag.mode === "pan") {
        const k = density(v);
        v.ox = drag.ox0 + (e.clientX - drag.cx0) * k;
        v.oy = drag.oy0 + (e.clientY - drag.cy0) * k;
      } else if (drag.mode === "point" && drag.moved) {
        const M = data.markers, mo = v.side === 1 ? 0 : 2, i = drag.index * MARKER_COLS;
        M[i + mo] = p.x;
        M[i + mo + 1] = p.y;
      }
      if (drag.moved) drawView(v);
    });
    c.addEventListener("pointerup", (e) => {
      if (!drag || drag.view !== v) return;
      const d = drag;
      drag = null;
      const p = toImage(v, e);
      if (d.mode === "pan") return;
      if (d.mode === "point") {
        if (d.moved) send({ type: "move", side: v.side, index: d.index, x: p.x, y: p.y });
        else send({ type: "select", kind: "match", index: d.index });
        return;
      }
      if (!d.moved) {
        const s = nearestSegment(v, d.x0, d.y0);
        if (s >= 0) send({ type: "select", kind: "segment", index: s });
        else send({ type: "click", side: v.side, x: d.x0, y: d.y0 });
      } else {
        send({ type: "segment", side: v.side, xa: d.x0, ya: d.y0, xb: p.x, yb: p.y });
      }
      drawView(v);
    });
    c.addEventListener("pointerleave", () => {
      if (!drag) queueHover({ type: "leave" });
    });
    c.addEventListener(
      "wheel",
      (e) => {
        e.preventDefault();
        const p = toImage(v, e);
        const f = Math.exp(-e.deltaY * 0.0015);
        const s = Math.min(40, Math.max(1, v.s * f));
        const g = s / v.s;
        v.ox = p.bx - (p.bx - v.ox) * g;
        v.oy = p.by - (p.by - v.oy) * g;
        v.s = s;
        if (s === 1) v.ox = v.oy = 0;
        drawView(v);
      },
      { passive: false },
    );
    c.addEventListener("dblclick", () => {
      v.s = 1;
      v.ox = v.oy = 0;
      drawView(v);
    });
  });

  root.addEventListener("keydown", (e) => {
    const k = e.key;
    let key = null;
    if (k === "Delete" || k === "Backspace") key = "delete";
    else if (k === "Escape") key = "escape";
    else if ((e.ctrlKey || e.metaKey) && k.toLowerCase() === "z") key = e.shiftKey ? "redo" : "undo";
    else if ((e.ctrlKey || e.metaKey) && k.toLowerCase() === "y") key = "redo";
    if (!key) return;
    e.preventDefault();
    e.stopPropagation(); // keep JupyterLab's own shortcuts out of it
    send({ type: "key", key });
  });

  model.on("change:overlay_seq", () => {
    readOverlays();
    draw();
    const ack = model.get("ack");
    const ev = stats.sent.get(ack);
    if (ev !== undefined) {
      stats.roundtrip.push({ type: ev.type, ms: performance.now() - ev.t });
      stats.sent.delete(ack);
    }
    root.dataset.overlaySeq = String(model.get("overlay_seq"));
    root.dataset.ack = String(ack);
  });
  model.on("change:left_png", loadImages);
  model.on("change:right_png", loadImages);
  readOverlays();
  loadImages();
  return () => {
    if (hoverTimer) clearTimeout(hoverTimer);
  };
}

export default { render };
