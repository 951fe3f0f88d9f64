"""The app's panels: ipywidgets that show the state and forward the user's actions to the
controller. No logic lives here beyond formatting; every widget has a stable CSS class
(``ex-...``) for tests and styling. Every callback goes through
:func:`explorer.app.errors.guarded`: an exception is shown in the status line and the error
log (:class:`StatusLine`), never lost."""

from __future__ import annotations

import html

import ipywidgets as w
import numpy as np

from explorer.app import errors, overlay
from explorer.app.canvas import PairCanvas
from explorer.app.controller import methods
from explorer.failure import MODEL_ATTRIBUTES
from explorer.geometry.epipolar import rms as _rms

HISTOGRAM_BINS = 24
HISTOGRAM_QUANTILE = 0.98  # the histogram's range: up to this quantile of the residuals


def with_class(widget, *names):
    """``widget`` with the CSS classes ``names`` added (the browser tests find widgets by them)."""
    for n in names:
        widget.add_class(n)
    return widget


def button(text, cls, callback, tooltip="", state=None):
    """A button of CSS class ``cls`` that calls ``callback()`` when clicked; an exception it
    raises is reported to the error log of ``state`` (None: of every live app), see
    :func:`explorer.app.errors.guarded`."""
    b = with_class(w.Button(description=text, tooltip=tooltip, layout=w.Layout(width="auto")), cls)
    b.on_click(errors.guarded(lambda _b: callback(), text, state))
    return b


def observe(owner, handler, names, where: str, state=None) -> None:
    """``owner.observe(handler, names)`` through :func:`explorer.app.errors.guarded`."""
    owner.observe(errors.guarded(handler, where, state), names)


def _fmt(v: float) -> str:
    return f"{v:.2f}" if np.isfinite(v) else ("+inf" if v > 0 else "-inf")


def histogram_counts(residuals, inliers, *, bins: int = HISTOGRAM_BINS, quantile: float = HISTOGRAM_QUANTILE):
    """The residual histogram's numbers: (edges (bins + 1,) px, inlier counts (bins,), outlier
    counts (bins,), clipped): the range is [0, the ``quantile`` of the residuals] and the
    ``clipped`` residuals beyond it are counted in the last bin (so the counts sum to N)."""
    r = np.asarray(residuals, float)
    inl = np.asarray(inliers, bool)
    top = float(np.quantile(r, quantile)) if r.size else 0.0
    top = top if top > 1e-9 else max(float(r.max(initial=0.0)), 1.0)  # below a nanopixel: a 1 px range
    edges = np.linspace(0.0, top, bins + 1)
    rc = np.clip(r, 0.0, top)
    hi, _ = np.histogram(rc[inl], edges)
    ho, _ = np.histogram(rc[~inl], edges)
    return edges, hi, ho, int(np.count_nonzero(r > top))


def _histogram_bars(edges, hi, ho, width: int, height: int) -> str:
    peak, bins = max(1, int((hi + ho).max())), len(hi)
    bw, top = width / bins, height - 14
    bars = []
    for k in range(bins):
        h1, h2 = hi[k] / peak * top, ho[k] / peak * top
        x = k * bw
        tip = f"<title>{edges[k]:.2f}-{edges[k + 1]:.2f} px: {hi[k]} inliers, {ho[k]} outliers</title>"
        bars.append(
            f'<g><rect x="{x:.1f}" y="{height - 12 - h1:.1f}" width="{bw - 1:.1f}" height="{h1:.1f}" fill="#23a050"/>'
            f'<rect x="{x:.1f}" y="{height - 12 - h1 - h2:.1f}" width="{bw - 1:.1f}" height="{h2:.1f}" '
            f'fill="#d03050"/>{tip}</g>'
        )
    return "".join(bars) + f'<text x="2" y="10" font-size="10">{peak}</text>'


def histogram_svg(residuals, inliers, *, bins: int = HISTOGRAM_BINS, width: int = 260, height: int = 70) -> str:
    """An inline SVG histogram of residuals (px), inliers green over outliers red, with its
    counts (``data-inliers``, ``data-outliers`` per bin; the tallest bar's count written at
    the top left, each bar's in its tooltip) and a caption (``.ex-histogram-caption``) that
    says the range and how many residuals beyond it (clipped at :data:`HISTOGRAM_QUANTILE`)
    the last bin holds."""
    r = np.asarray(residuals, float)
    if r.size == 0:
        return ""
    edges, hi, ho, clipped = histogram_counts(r, inliers, bins=bins)
    top = edges[-1]
    caption = (
        f"{r.size} residuals in {bins} bins of {top / bins:.2f} px, range 0-{top:.2f} px "
        f"(the {100 * HISTOGRAM_QUANTILE:g}th percentile)"
    )
    if clipped:
        caption += f"; the {clipped} larger ones (up to {r.max():.1f} px) are counted in the last bin"
    return (
        f'<svg class="ex-histogram" width="{width}" height="{height}" style="background:#f6f6f6"'
        f' data-inliers="{",".join(map(str, hi))}" data-outliers="{",".join(map(str, ho))}"'
        f' data-range="{top:.6g}" data-clipped="{clipped}">'
        + _histogram_bars(edges, hi, ho, width, height)
        + f'<text x="0" y="{height - 1}" font-size="10">0</text>'
        + f'<text x="{width - 60}" y="{height - 1}" font-size="10">{top:.2f} px</text></svg>'
        + f'<div class="ex-histogram-caption" style="color:#666;font-size:11px">{caption}</div>'
    )


def rms_html(result, residuals=None) -> str:
    """The RMS of an estimate, saying over which matches: its inliers' (``result.rms``) and,
    when the residuals of every match are given and some are outliers, all of them (the
    number the Compare tab's Table 1 gives)."""
    n_in = result.n_inliers
    n = len(residuals) if residuals is not None else 0
    if not n:
        return f'RMS over the inliers <b class="ex-rms">{result.rms:.3f} px</b>, inliers <b>{n_in}</b>'
    all_rms = _rms(np.asarray(residuals, float))
    if n_in == n:
        return f'RMS over all {n} matches (all inliers) <b class="ex-rms">{all_rms:.3f} px</b>'
    return (
        f'RMS over the <b>{n_in}</b> inliers <b class="ex-rms">{result.rms:.3f} px</b>, '
        f'over all {n} matches <b class="ex-rms-all">{all_rms:.3f} px</b>'
    )


def result_html(result, residuals=None, inliers=None) -> str:
    """The estimator's result as HTML: F or H, epipoles, RMS, inliers, iterations, time,
    warnings, a residual histogram; or the reason of a failure."""
    if result is None:
        return '<div class="ex-result-body" data-success="none">not estimated yet</div>'
    e = html.escape
    warn = "".join(f'<div class="ex-warning">&#9888; {e(x)}</div>' for x in result.warnings)
    if not result:
        return (
            f'<div class="ex-result-body" data-success="0" data-method="{e(result.method)}">'
            f'<b>{e(result.method)}</b> failed: <span class="ex-reason">{e(result.reason)}</span>{warn}</div>'
        )
    M, name = result.model, MODEL_ATTRIBUTES[result.model_kind]
    rows = "".join("<tr>" + "".join(f"<td>{v: .4e}</td>" for v in row) + "</tr>" for row in M)
    has_all = residuals is not None and len(residuals)
    all_rms = f' data-rms-all="{_rms(np.asarray(residuals, float)):.6f}"' if has_all else ""
    parts = [
        f'<div class="ex-result-body" data-success="1" data-method="{e(result.method)}" data-rms="{result.rms:.6f}"'
        f'{all_rms} data-inliers="{result.n_inliers}">',
        f"<b>{e(result.method)}</b>: {name} =",
        f'<table class="ex-matrix" style="font-family:monospace">{rows}</table>',
    ]
    if name == "F":
        e1, e2 = result.epipole_pixels
        parts.append(f"epipoles: e1 = ({_fmt(e1[0])}, {_fmt(e1[1])}), e2 = ({_fmt(e2[0])}, {_fmt(e2[1])})<br>")
    parts.append(f"{rms_html(result, residuals)}, {result.iterations} iterations, {result.elapsed * 1e3:.1f} ms{warn}")
    parts.append(model_selection_html(getattr(result, "model_selection", None)))
    if residuals is not None and len(residuals):
        parts.append(histogram_svg(residuals, inliers))
    parts.append("</div>")
    return "".join(parts)


def model_selection_html(selection) -> str:
    """GRIC's verdict between F and the dominant plane's H (issue 11): '' without one."""
    if selection is None:
        return ""
    colour = "#a03070" if selection.verdict == "H" else "#555"
    return (
        f'<div class="ex-model-selection" data-verdict="{selection.verdict}" data-plane="{int(selection.plane.sum())}"'
        f' style="color:{colour}">{html.escape(selection.summary())}; '
        '<span style="color:#c040a0">&#9632;</span> marks the plane\'s matches</div>'
    )


class CanvasPanel(w.VBox):
    """The canvas, its options (every epipolar line, add mode, loupe), and the wiring of its
    events to the controller. :meth:`focus` and :meth:`focus_match` centre both images."""

    def __init__(self, controller):
        self.controller = controller
        self.canvas = PairCanvas()
        self.all_lines = with_class(
            w.Checkbox(description="epipolar lines of every match", indent=False), "ex-all-lines"
        )
        self.all_lines.observe(lambda _c: self.refresh(), "value")
        self.add_mode = self._toggle("add mode", "ex-add-mode", "add_mode", "a click always adds (or Shift-click)")
        self.loupe = self._toggle("loupe", "ex-loupe-toggle", "loupe", "a magnifier around the pointer")
        help_text = w.HTML(
            '<span class="ex-help" style="color:#666;font-size:12px">click: a point, then its match in the other '
            "image &middot; Shift-click: always a new point &middot; drag: a segment, then its match &middot; "
            "drag a marker: move it &middot; wheel: zoom &middot; shift-drag / middle button: pan &middot; "
            "double-click: fit &middot; Delete, Ctrl-Z, Ctrl-Shift-Z, Esc</span>"
        )
        # other views add their options here
        self.options_row = w.HBox([self.all_lines, self.add_mode, self.loupe, help_text])
        super().__init__([self.canvas, self.options_row])
        with_class(self, "ex-canvas-panel")
        self._refreshes = 0
        self.canvas.on_event(self._event)
        controller.on_update(self.refresh)
        controller.state.observe(self._images, ["image1", "image2"])
        self._images()

    def _toggle(self, text, cls, trait, tooltip):
        """A toggle button of CSS class ``cls`` linked to the canvas's bool ``trait``."""
        b = with_class(w.ToggleButton(description=text, tooltip=tooltip, layout=w.Layout(width="auto")), cls)
        w.link((b, "value"), (self.canvas, trait))
        return b

    def _images(self, _change=None):
        st = self.controller.state
        if st.image1 is not None and st.image2 is not None:
            self.canvas.set_images(st.image1, st.image2)
            self.refresh()

    def refresh(self):
        """Send the canvas the overlay of the controller's current state."""
        self._refreshes += 1
        ov = overlay.build_overlay(self.controller, all_lines=self.all_lines.value, lines_in_canvas=True)
        self.canvas.set_overlay(**ov)

    def focus(self, x1: float, y1: float, x2: float, y2: float, *, frame: str = "shown") -> None:
        """Centre image 1 on (x1, y1) and image 2 on (x2, y2) (:meth:`PairCanvas.focus`):
        ``frame`` "shown" is the frame of ``state.x1``, ``x2`` (pixels of the shown images),
        "file" pixels of the image files (converted with ``state.scales``)."""
        if frame not in ("shown", "file"):
            raise ValueError(f"frame: 'shown' or 'file', got {frame!r}")
        if frame == "file":
            (a1, b1), (a2, b2) = self.controller.state.scales
            x1, y1, x2, y2 = ((v + 0.5) * s - 0.5 for v, s in ((x1, a1), (y1, b1), (x2, a2), (y2, b2)))
        self.canvas.focus(x1, y1, x2, y2)

    def focus_match(self, index: int) -> None:
        """Centre both images on match ``index`` and select it; ValueError when there is none."""
        st = self.controller.state
        if not 0 <= int(index) < st.n_matches:
            raise ValueError(f"index: no match {index} (there are {st.n_matches})")
        self.canvas.focus(*st.x1[int(index)], *st.x2[int(index)])
        self.controller.select("match", int(index))

    def _event(self, ev: dict):
        with self.controller.deferring():
            self._dispatch(ev)

    def _dispatch(self, ev: dict):
        c, t = self.controller, ev.get("type")
        seen = self._refreshes
        if t == "click":
            c.click(ev["side"], ev["x"], ev["y"])
        elif t == "segment":
            c.draw_segment(ev["side"], ev["xa"], ev["ya"], ev["xb"], ev["yb"])
        elif t == "select":
            c.select(None if int(ev["index"]) < 0 else ev["kind"], ev["index"])
        elif t == "move":
            c.move_point(int(ev["index"]), ev["side"], ev["x"], ev["y"])
        elif t == "hover":
            c.hover(ev["side"], ev["x"], ev["y"])
        elif t == "leave":
            c.hover(None)
        elif t == "key":
            action = {"delete": c.delete_selected, "undo": c.undo, "redo": c.redo, "escape": c.cancel}.get(ev["key"])
            if action is not None:
                action()
        if self._refreshes == seen:
            self.refresh()  # an event that changed nothing is acknowledged too


class EstimatorPanel(w.VBox):
    """Model (F or H), method, options; the result, updated on every change."""

    def __init__(self, controller):
        self.controller = controller
        st = controller.state
        self.model = with_class(
            w.ToggleButtons(options=[("F", "fundamental"), ("H", "homography")], value=st.model), "ex-model"
        )
        self.model.style.button_width = "50px"
        self.method = with_class(
            w.Dropdown(options=methods(st.model), value=st.method, description="method"), "ex-method"
        )
        self.options = with_class(
            w.Text(placeholder="options, e.g. threshold=1.0, max_iter=500", continuous_update=False), "ex-options"
        )
        self.result = with_class(w.HTML(result_html(None)), "ex-result")
        go = button("Estimate", "ex-estimate", controller.estimate, state=st)
        self.show_plane = with_class(
            w.Checkbox(value=controller.show_plane, description="highlight the dominant plane", indent=False),
            "ex-show-plane",
        )
        observe(self.show_plane, lambda ch: controller.set_show_plane(ch.new), "value", "highlight the plane", st)
        self.solution = with_class(  # the 7-point method's solutions (shown when there are several)
            w.Dropdown(options=[], description="solution", layout=w.Layout(display="none")), "ex-solution"
        )
        rows = [w.HTML("<b>Estimator</b>"), self.model, self.method, w.HBox([self.options, go])]
        super().__init__([*rows, self.show_plane, self.solution, self.result])
        with_class(self, "ex-estimator-panel")
        self._syncing = False
        observe(self.model, self._model_changed, "value", "model", st)
        observe(self.method, self._method_changed, "value", "method", st)
        observe(self.options, self._options_changed, "value", "options", st)
        observe(self.solution, self._solution_changed, "value", "solution", st)
        observe(st, self._show_settings, ["model", "method", "options"], "showing the settings", st)
        observe(st, self._show_result, "result", "showing the result", st)
        self._show_result()

    def _model_changed(self, change):
        if not self._syncing:
            self.controller.set_method("usac", change.new)

    def _method_changed(self, change):
        if not self._syncing and change.new is not None:
            self.controller.set_method(change.new, self.model.value)

    def _options_changed(self, change):
        if not self._syncing:
            self.controller.set_options_text(change.new)

    def _solution_changed(self, change):
        if not self._syncing and change.new is not None:
            self.controller.choose_solution(change.new)

    def _show_settings(self, _change=None):
        st = self.controller.state
        self._syncing = True
        try:
            self.model.value = st.model
            self.method.options = methods(st.model)
            self.method.value = st.method
            self.options.value = ", ".join(f"{k}={v!r}" for k, v in st.options.items())
        finally:
            self._syncing = False

    def _show_result(self, _change=None):
        res, inl = self.controller.point_residuals()
        self.result.value = result_html(self.controller.state.result, res, inl)
        self._show_solutions()

    def _show_solutions(self):
        """The solution selector: one entry per candidate F (RMS over all matches), shown
        when the estimate has more than one (the 7-point method)."""
        c = self.controller
        rms_all = c.solution_rms()
        several = len(rms_all) > 1  # hidden otherwise: no update of its options sent for one F
        options = tuple((f"{k + 1} of {len(rms_all)}: RMS {v:.3f} px", k) for k, v in enumerate(rms_all) if several)
        value = c.solution_index() if several else None
        self._syncing = True
        try:
            if tuple(self.solution.options) != options:
                self.solution.options = options
            if self.solution.value != value:
                self.solution.value = value
        finally:
            self._syncing = False
        self.solution.layout.display = "" if several else "none"


class MatchPanel(w.VBox):
    """Automatic matching of points (any available matcher) and of line segments."""

    def __init__(self, controller):
        from explorer.matching import available_matchers

        self.controller = controller
        self.available = available_matchers()
        opts = [(m if ok else f"{m} ({_missing(m)})", m) for m, (ok, _msg) in self.available.items()]
        self.matcher = with_class(w.Dropdown(options=opts, value="sift", description="matcher"), "ex-matcher")
        self.note = with_class(w.HTML(), "ex-matcher-note")  # why the chosen matcher cannot run
        self.options = with_class(w.Text(placeholder="matcher options, e.g. ratio=0.8"), "ex-matcher-options")
        self.replace = with_class(
            w.Checkbox(value=False, description="replace the matches", indent=False), "ex-replace"
        )
        st = controller.state
        points = button("Match points", "ex-match-points", self._points, state=st)
        segments = button("Match segments", "ex-match-segments", self._segments, state=st)
        super().__init__(
            [
                w.HTML("<b>Auto-match</b>"),
                self.matcher,
                self.note,
                self.options,
                self.replace,
                w.HBox([points, segments]),
            ]
        )
        with_class(self, "ex-match-panel")
        observe(self.matcher, self._show_note, "value", "matcher", st)
        self._show_note()

    def _show_note(self, _change=None):
        ok, why = self.available.get(self.matcher.value, (True, ""))
        self.note.value = "" if ok else f'<span style="color:#a05000;font-size:11px">{html.escape(why)}</span>'

    def _points(self):
        self.controller.auto_match_text(self.matcher.value, self.options.value, replace=self.replace.value)

    def _segments(self):
        self.controller.auto_match_segments_text(self.options.value, replace=self.replace.value)


def _missing(matcher: str) -> str:
    """What an unavailable matcher lacks, for its label in the matcher list."""
    from explorer.matching.points import LEARNED

    return "no weights" if matcher in LEARNED else "unavailable"


class EditPanel(w.VBox):
    """Undo, redo, delete, clear; the counts; the pair and session widgets
    (:class:`explorer.app.session_panel.SessionBox`: ``pairs``, ``upload``, ``path``, ...)."""

    def __init__(self, controller):
        from explorer.app.session_panel import SessionBox

        self.controller = controller
        st = controller.state
        self.undo = button("Undo", "ex-undo", controller.undo, "Ctrl-Z", st)
        self.redo = button("Redo", "ex-redo", controller.redo, "Ctrl-Shift-Z", st)
        delete = button("Delete selected", "ex-delete", controller.delete_selected, "Delete", st)
        clear = button("Clear matches", "ex-clear", controller.clear_matches, state=st)
        self.counts = with_class(w.HTML(), "ex-counts")
        self.session = SessionBox(controller)
        self.pairs, self.upload, self.path = self.session.pairs, self.session.upload, self.session.path
        super().__init__(
            [
                w.HTML("<b>Edit</b>"),
                w.HBox([self.undo, self.redo, delete, clear]),
                self.counts,
                w.HTML("<b>Pair and session</b>"),
                self.session,
            ]
        )
        with_class(self, "ex-edit-panel")
        st.observe(self._show, ["revision", "can_undo", "can_redo"])
        self._show()

    def _show(self, _change=None):
        st = self.controller.state
        self.undo.disabled, self.redo.disabled = not st.can_undo, not st.can_redo
        self.counts.value = (
            f'<span class="ex-count" data-matches="{st.n_matches}" data-segments="{st.n_segments}">'
            f"{st.n_matches} matches, {st.n_segments} segments</span>"
        )


class StatusLine(w.VBox):
    """The status sentence (``.ex-status``; ``.ex-status-error`` while it reports an error)
    and, under it, the error log of the app (``.ex-error-log``: a collapsible
    ``<details class="ex-log">``, newest first, each entry's traceback in a ``<pre>``;
    hidden while empty). ``value`` is the status sentence's HTML."""

    def __init__(self, state):
        self._state, self.error_log = state, errors.log_of(state)
        self.text = with_class(w.HTML(), "ex-status")
        self.errors = with_class(w.HTML(), "ex-error-log")
        super().__init__([self.text, self.errors])
        with_class(self, "ex-status-line")
        observe(state, self._show, "status", "the status line", state)
        observe(self.error_log, self._show_log, "entries", "the error log", state)
        self._show()
        self._show_log()

    @property
    def value(self) -> str:
        """The status line's text."""
        return self.text.value

    def _show(self, _change=None):
        latest = self.error_log.latest
        error = latest is not None and latest["message"] in self._state.status
        (self.text.add_class if error else self.text.remove_class)("ex-status-error")
        colour = "#b00020" if error else "inherit"
        self.text.value = (
            f'<div class="ex-status-text" style="font-family:monospace;color:{colour}">'
            f"{html.escape(self._state.status)}</div>"
        )

    def _show_log(self, _change=None):
        entries = self.error_log.entries
        self.errors.layout.display = "" if entries else "none"
        items = "".join(
            f'<div class="ex-log-entry"><b>{html.escape(x["time"])}</b> {html.escape(x["message"])}'
            f'<pre class="ex-traceback" style="font-size:11px;white-space:pre-wrap;margin:2px 0 6px 0">'
            f"{html.escape(x['traceback'])}</pre></div>"
            for x in reversed(entries)
        )
        self.errors.value = (
            f'<details class="ex-log"><summary style="cursor:pointer;color:#b00020">error log: {len(entries)} '
            f"error{'s' if len(entries) != 1 else ''} (click for the tracebacks)</summary>"
            f'<div style="max-height:320px;overflow:auto">{items}</div></details>'
        )
        self._show()
