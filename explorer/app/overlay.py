"""Packing of the canvas overlays into float32 bytes (and back, for tests and tools).

Layouts, one row per item, little-endian float32:

- lines and bg_lines: ``side, xa, ya, xb, yb, r, g, b`` (:data:`LINE_COLS`), side 1 or 2 the
  image it is drawn in, colour in [0, 1];
- markers: ``x1, y1, x2, y2, flag, residual`` (:data:`MARKER_COLS`) per match, flag 0 not
  estimated, 1 inlier, 2 outlier; residual in pixels by the current estimate (-1: none);
- segments: ``xa1, ya1, xb1, yb1, xa2, ya2, xb2, yb2, flag`` (:data:`SEGMENT_COLS`);
- marks: ``side, x, y, kind`` (:data:`MARK_COLS`), kind 0 pending point, 1 epipole,
  2 transferred point (x2 ~ H x1), 3 pending segment end;
- shapes and band_lines: ``side, xa, ya, xb, yb, r, g, b, style`` (:data:`SHAPE_COLS`), line
  segments of polylines (gates, epipolar bands, prediction links), style :data:`SOLID`,
  :data:`DASHED` (thin, dashed) or :data:`THICK`;
- dots: ``side, x, y, shape, r, g, b`` (:data:`DOT_COLS`), markers with a shape
  (:data:`DISC`, :data:`RING`, :data:`STAR`, :data:`XCROSS`, :data:`SQUARE`,
  :data:`DIAMOND`) and a colour: plane members, seeds, support, rejected candidates,
  predictions;
- epi: ``side, x, y, r, g, b`` (:data:`EPI_COLS`), a point of image ``side`` whose epipolar
  line the canvas draws (from ``F``) in the other image: the selected match's, the pending
  point's (:func:`build_overlay` with ``lines_in_canvas``).

With ``lines_in_canvas`` the canvas gets F (``F``, 9 floats row-major, or None) and draws the
epipolar lines itself, clipped to the image (canvas.js ``clipLine``, the same as
:func:`clip_lines`): those of ``epi``, those of every match when ``all_lines`` (from the
markers, coloured by flag), and the pointer's own on hover. :data:`COLUMNS` is the one source
of the row widths; :func:`canvas_spec` sends them and the colours to the canvas.

Layers beyond the matches (the planes view, the epipolar bands) are callables in
``controller.overlay_layers``: ``layer(controller) -> dict`` of rows per overlay name
(``lines``, ``shapes``, ``band_lines``, ``dots``) plus ``caption`` (a text drawn over
image 1) and ``fade_markers`` (draw the match crosses faintly); :func:`build_overlay`
concatenates and packs them.

Coordinates are image pixels, origin at the centre of the top-left pixel.
"""

from __future__ import annotations

import numpy as np

LINE_COLS, MARKER_COLS, SEGMENT_COLS, MARK_COLS, SHAPE_COLS, DOT_COLS, EPI_COLS = 8, 6, 9, 4, 9, 7, 6
# every layer of the canvas and its row width: the one source of the widths (canvas.js gets them
# through PairCanvas.spec)
COLUMNS = {
    "markers": MARKER_COLS,
    "segs": SEGMENT_COLS,
    "lines": LINE_COLS,
    "bg_lines": LINE_COLS,
    "marks": MARK_COLS,
    "shapes": SHAPE_COLS,
    "band_lines": SHAPE_COLS,
    "dots": DOT_COLS,
    "epi": EPI_COLS,
}
UNKNOWN, INLIER, OUTLIER = 0, 1, 2
SOLID, DASHED, THICK = 0, 1, 2
DISC, RING, STAR, XCROSS, SQUARE, DIAMOND = 0, 1, 2, 3, 4, 5
# matplotlib's tab10 (the figures' plane colours): plane k has PLANE_RGB[(k - 1) % 10]
PLANE_RGB = np.array(
    [
        (0.122, 0.467, 0.706),
        (1.0, 0.498, 0.055),
        (0.173, 0.627, 0.173),
        (0.839, 0.153, 0.157),
        (0.58, 0.404, 0.741),
        (0.549, 0.337, 0.294),
        (0.89, 0.467, 0.761),
        (0.498, 0.498, 0.498),
        (0.737, 0.741, 0.133),
        (0.09, 0.745, 0.812),
    ]
)


def pack(rows, cols: int) -> bytes:
    """(N, cols) numbers as float32 bytes."""
    return np.ascontiguousarray(np.asarray(rows, np.float32).reshape(-1, cols)).astype("<f4").tobytes()


def unpack(data: bytes, cols: int) -> np.ndarray:
    """float32 bytes back to an (N, cols) float64 array."""
    return np.frombuffer(bytes(data), dtype="<f4").reshape(-1, cols).astype(np.float64)


def clip_lines(lines: np.ndarray, size) -> tuple[np.ndarray, np.ndarray]:
    """Endpoints (N, 4) of lines (N, 3), a x + b y + c = 0, clipped to an image of ``size``
    (w, h) spanning [-0.5, w - 0.5] x [-0.5, h - 0.5]; and a mask (N,) of those that cross it."""
    lines = np.asarray(lines, np.float64).reshape(-1, 3)
    w, h = size
    x0, x1, y0, y1 = -0.5, w - 0.5, -0.5, h - 0.5
    a, b, c = lines.T
    cand = []
    with np.errstate(divide="ignore", invalid="ignore"):
        for x in (x0, x1):  # crossings of the vertical borders
            cand.append(np.c_[np.full(len(a), x), -(a * x + c) / b])
        for y in (y0, y1):  # crossings of the horizontal borders
            cand.append(np.c_[-(b * y + c) / a, np.full(len(a), y)])
    P = np.stack(cand, axis=1)  # (N, 4 candidates, 2)
    eps = 1e-6 * max(w, h, 1)
    inside = (
        np.isfinite(P).all(axis=2)
        & (P[..., 0] >= x0 - eps)
        & (P[..., 0] <= x1 + eps)
        & (P[..., 1] >= y0 - eps)
        & (P[..., 1] <= y1 + eps)
    )
    t = np.where(inside, P[..., 0] * -b[:, None] + P[..., 1] * a[:, None], np.nan)  # position along the line
    n = len(a)
    ok = inside.sum(axis=1) >= 2
    t_lo = np.where(ok[:, None], t, 0.0)
    lo = np.nanargmin(np.where(np.isnan(t_lo), np.inf, t_lo), axis=1)
    hi = np.nanargmax(np.where(np.isnan(t_lo), -np.inf, t_lo), axis=1)
    rows = np.arange(n)
    out = np.c_[P[rows, lo], P[rows, hi]]
    ok &= np.hypot(out[:, 2] - out[:, 0], out[:, 3] - out[:, 1]) > 0
    out[~ok] = 0.0
    return out, ok


def line_rows(side: int, lines: np.ndarray, size, rgb) -> np.ndarray:
    """Rows (K, 8) of the lines (N, 3) that cross the image of ``size``, drawn in image ``side``."""
    ends, ok = clip_lines(lines, size)
    ends = ends[ok]
    return np.c_[np.full(len(ends), side), ends, np.tile(np.asarray(rgb, float), (len(ends), 1))]


def plane_rgb(labels) -> np.ndarray:
    """Colours (N, 3) of plane labels (N,) (>= 1), the figures' tab10 cycle."""
    return PLANE_RGB[(np.asarray(labels, int).reshape(-1) - 1) % len(PLANE_RGB)]


def polyline_rows(side: int, polylines, rgb, style: int = SOLID) -> np.ndarray:
    """Rows (K, 9) of :data:`SHAPE_COLS` for polylines drawn in image ``side``: an (n, 2)
    array, a list of them, or a (P, n, 2) stack; consecutive points become segments (a
    segment with a NaN end is dropped, so NaN splits a polyline)."""
    polys = [polylines] if isinstance(polylines, np.ndarray) and polylines.ndim == 2 else list(polylines)
    segs = [np.c_[p[:-1], p[1:]] for p in (np.asarray(q, float).reshape(-1, 2) for q in polys) if len(p) > 1]
    if not segs:
        return np.zeros((0, SHAPE_COLS))
    ends = np.vstack(segs)
    ends = ends[np.all(np.isfinite(ends), axis=1)]
    k = len(ends)
    return np.c_[np.full(k, side), ends, np.tile(np.asarray(rgb, float), (k, 1)), np.full(k, style)]


def dot_rows(side: int, points, shape: int, rgb) -> np.ndarray:
    """Rows (K, 7) of :data:`DOT_COLS`: points (K, 2) of image ``side`` with one shape and
    one colour (3,) or a colour per point (K, 3)."""
    pts = np.asarray(points, float).reshape(-1, 2)
    rgb = np.broadcast_to(np.asarray(rgb, float), (len(pts), 3))
    return np.c_[np.full(len(pts), side), pts, np.full(len(pts), shape), rgb]


def _layers(controller) -> dict:
    """The rows of every extra layer of ``controller.overlay_layers``, concatenated."""
    out = {"lines": [], "shapes": [], "band_lines": [], "dots": [], "caption": [], "fade_markers": False}
    for layer in getattr(controller, "overlay_layers", ()):  # Controller.attach_layer
        got = layer(controller) or {}
        for key, val in got.items():
            if key == "fade_markers":
                out[key] = out[key] or bool(val)
            elif key == "caption":
                if val:
                    out[key].append(str(val))
            elif len(val):
                out[key].append(np.asarray(val, float))
    return out


HOVER_RGB = (1.0, 0.55, 0.0)
SELECTED_RGB = (1.0, 1.0, 1.0)
PENDING_RGB = (1.0, 1.0, 0.0)
SEGMENT_RGB = (0.24, 0.76, 1.0)
DOMINANT_PLANE_RGB = (0.75, 0.25, 0.63)  # the dominant plane of F's model selection
ALL_RGB = {UNKNOWN: (0.85, 0.75, 0.2), INLIER: (0.15, 0.65, 0.3), OUTLIER: (0.8, 0.2, 0.3)}


def canvas_spec() -> dict:
    """What canvas.js reads once: the row width of every layer (:data:`COLUMNS`) and the
    colours of the epipolar lines it draws (by match flag, hovered, selected, pending) and of
    the segment pairs (the tab10 cycle: pair i in ``pair_rgb[i % 10]`` in both images)."""
    return {
        "columns": dict(COLUMNS),
        "flag_rgb": [list(ALL_RGB[f]) for f in (UNKNOWN, INLIER, OUTLIER)],
        "hover_rgb": list(HOVER_RGB),
        "pair_rgb": PLANE_RGB.tolist(),
    }


def _per_match(result, kind):
    """(residuals, inlier flags) per match of an F or H result, or (None, None)."""
    if kind == "fundamental":
        return result.residuals, result.inliers
    if kind == "homography":
        return result.residuals_points, result.inliers_points
    return None, None


def _marker_flags(controller, result, kind, n):
    """The markers' flags (n,) (0 not estimated, INLIER, OUTLIER) and residuals (n,) (-1: none).

    Matches appended since the estimate (a click, an auto-match that adds) are "not estimated"
    while the other rows keep their flags until the new estimate arrives, so that an added
    match changes one marker row, not every one (the overlay is sent as a diff)."""
    res, inl = controller.point_residuals()
    if inl is not None:
        return np.where(inl, INLIER, OUTLIER).astype(float), np.asarray(res, float)
    flags, out = np.zeros(n), np.full(n, -1.0)
    r, i = _per_match(result, kind) if result else (None, None)
    if r is not None and 0 < len(r) < n:
        flags[: len(r)] = np.where(i, INLIER, OUTLIER)
        out[: len(r)] = r
    return flags, out


def _plane_rows(controller, result, n):
    """The dominant plane's matches (n,) bool, kept for the rows estimated when matches were
    appended since (as :func:`_marker_flags`), or None."""
    plane = controller.dominant_plane()
    sel = getattr(result, "model_selection", None) if result else None
    if plane is None and sel is not None and 0 < len(sel.plane) < n:
        plane = np.r_[np.asarray(sel.plane, bool), np.zeros(n - len(sel.plane), bool)]
    return plane


class _EpipolarRows:
    """The epipolar-line rows of one overlay: computed here (``lines``, ``bg``: line rows of
    :func:`line_rows`) or, with ``in_canvas``, points for the canvas to draw from F (``epi``)."""

    def __init__(self, F, size: dict, in_canvas: bool):
        from explorer import epipolar_lines  # at use, not at import (as build_overlay had it)

        self.F, self.size, self.in_canvas, self._epipolar_lines = F, size, in_canvas, epipolar_lines
        self.lines, self.bg, self.epi = [], [], []

    def add(self, side: int, pts, rgb, *, background: bool = False) -> None:
        """The lines in the other image of points ``pts`` (n, 2) of image ``side``."""
        if self.F is None or not len(pts):
            return
        if self.in_canvas:
            self.epi.append(np.c_[np.full(len(pts), side), pts, np.tile(rgb, (len(pts), 1))])
            return
        out = self.bg if background else self.lines
        out.append(line_rows(3 - side, self._epipolar_lines(self.F, pts, from_image=side), self.size[3 - side], rgb))


def _marks_and_lines(controller, H, epi: _EpipolarRows, marks: list, all_lines: bool, flags) -> None:
    """The epipolar lines of every match (``all_lines``), of the selected and pending points
    and of the hovered one (unless the canvas draws it), into ``epi``; the pending point, the
    hovered point's transfer by H and the epipoles into ``marks`` (side, x, y, kind)."""
    st = controller.state
    if all_lines and st.n_matches and not epi.in_canvas:
        for flag, rgb in ALL_RGB.items():
            m = flags == flag
            epi.add(1, st.x1[m], rgb, background=True)
            epi.add(2, st.x2[m], rgb, background=True)
    sel = st.selection
    if sel is not None and sel[0] == "match" and 0 <= sel[1] < st.n_matches:
        epi.add(1, st.x1[sel[1] : sel[1] + 1], SELECTED_RGB)
        epi.add(2, st.x2[sel[1] : sel[1] + 1], SELECTED_RGB)
    if st.pending is not None:
        side, x, y = st.pending
        marks.append((side, x, y, 0))
        epi.add(side, np.array([[x, y]]), PENDING_RGB)
    if st.pending_segment is not None:
        side, *seg = st.pending_segment
        epi.lines.append(np.r_[side, seg, PENDING_RGB][None])
    if st.hover is not None:
        side, x, y = st.hover
        if not epi.in_canvas:
            epi.add(side, np.array([[x, y]]), HOVER_RGB)
        if H is not None:
            _transfer_mark(H, side, x, y, marks)
    eps = controller.epipoles()
    if eps is not None:
        for side, e in ((1, eps[0]), (2, eps[1])):
            if np.all(np.isfinite(e)) and np.all(np.abs(e) < 1e6):
                marks.append((side, e[0], e[1], 1))


def _transfer_mark(H, side: int, x: float, y: float, marks: list) -> None:
    """The mark of pixel (x, y) of image ``side`` transferred by H (x2 ~ H x1) into the other."""
    T = H if side == 1 else np.linalg.inv(H)
    h = T @ np.array([x, y, 1.0])
    q = h[:2] / h[2] if abs(h[2]) > 1e-12 else np.full(2, np.inf)
    if np.all(np.isfinite(q)):
        marks.append((3 - side, q[0], q[1], 2))


def _extra_rows(controller, result) -> dict:
    """The attached layers' rows (:func:`_layers`), with the dominant plane's squares unless a
    layer draws dots of its own (the planes view owns them)."""
    st = controller.state
    extra = _layers(controller)
    plane = _plane_rows(controller, result, st.n_matches) if getattr(controller, "show_plane", False) else None
    if plane is not None and plane.any() and not extra["dots"]:
        extra["dots"] += [
            dot_rows(1, st.x1[plane], SQUARE, DOMINANT_PLANE_RGB),
            dot_rows(2, st.x2[plane], SQUARE, DOMINANT_PLANE_RGB),
        ]
    return extra


def _stacked(parts: list, cols: int) -> np.ndarray:
    """Row blocks stacked into one (n, cols) array (empty: (0, cols))."""
    got = [r.reshape(-1, cols) for r in parts]
    return np.vstack(got) if got else np.zeros((0, cols))


def build_overlay(controller, *, all_lines: bool = False, lines_in_canvas: bool = False) -> dict:
    """Keyword arguments of :meth:`explorer.app.canvas.PairCanvas.set_overlay` for the state
    of ``controller``: match markers coloured by the current estimate, segments, the
    epipolar lines of the hovered, selected and pending points (``lines``), those of every
    match when ``all_lines`` (``bg_lines``, apart so that a hover does not resend them), the
    epipoles, and for a homography the transferred hovered point.

    With ``lines_in_canvas`` no epipolar line is computed here: ``F`` goes to the canvas with
    ``all_lines``, the selected and pending points go to ``epi``, and the hovered point's line
    is the canvas's own (drawn at the pointer, without a round trip)."""
    st = controller.state
    result = st.result
    kind = getattr(result, "model_kind", "") if result else ""
    F = result.F if kind == "fundamental" else None
    H = result.H if kind == "homography" else None
    flags, res = _marker_flags(controller, result, kind, st.n_matches)
    seg_flags = np.zeros(st.n_segments)
    if H is not None and len(result.inliers_lines) == st.n_segments:
        seg_flags = np.where(result.inliers_lines, INLIER, OUTLIER)
    epi = _EpipolarRows(F, {1: st.image_sizes[0], 2: st.image_sizes[1]}, lines_in_canvas)
    marks: list = []
    _marks_and_lines(controller, H, epi, marks, all_lines, flags)
    extra = _extra_rows(controller, result)
    sel = st.selection
    selected, sel_kind = (-1, "") if sel is None else (sel[1], sel[0])
    return {
        "shapes": pack(_stacked(extra["shapes"], SHAPE_COLS), SHAPE_COLS),
        "band_lines": pack(_stacked(extra["band_lines"], SHAPE_COLS), SHAPE_COLS),
        "dots": pack(_stacked(extra["dots"], DOT_COLS), DOT_COLS),
        "caption": " | ".join(extra["caption"]),
        "fade_markers": extra["fade_markers"],
        "markers": pack(np.c_[st.x1, st.x2, flags, res], MARKER_COLS),
        "segs": pack(np.c_[st.s1, st.s2, seg_flags], SEGMENT_COLS),
        "lines": pack(_stacked(epi.lines + extra["lines"], LINE_COLS), LINE_COLS),
        "bg_lines": pack(_stacked(epi.bg, LINE_COLS), LINE_COLS),
        "marks": pack(np.asarray(marks, float).reshape(-1, MARK_COLS), MARK_COLS),
        "selected": selected,
        "selected_kind": sel_kind,
        "epi": pack(_stacked(epi.epi, EPI_COLS), EPI_COLS),
        "F": np.asarray(F, float).reshape(-1).tolist() if F is not None and lines_in_canvas else None,
        "all_lines": bool(all_lines and lines_in_canvas),
    }
