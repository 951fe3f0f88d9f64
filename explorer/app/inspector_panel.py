"""The match inspector's panel (thin ipywidgets over :class:`explorer.app.inspector.MatchInspector`):
points or segments, the residual filter, "Delete outliers", "Delete residual > x", the pages
and the table (:class:`explorer.app.inspector_table.InspectorTable`)."""

from __future__ import annotations

import html

import ipywidgets as w
import numpy as np

from explorer.app import errors
from explorer.app.inspector import MatchInspector
from explorer.app.inspector_table import InspectorTable, json_rows
from explorer.app.panels import button, observe, with_class

KIND_OPTIONS = [("points", "match"), ("segments", "segment")]


def canvas_focus(canvas):
    """``focus(x1, y1, x2, y2)`` centring both images of ``canvas`` on a point pair, when the
    canvas has its own ``focus(x1, y1, x2, y2)`` (else nothing: the row is only selected;
    ipywidgets' ``DOMWidget.focus()``, the keyboard focus, is not that one)."""

    def focus(x1, y1, x2, y2):
        f = getattr(canvas, "focus", None)
        if callable(f) and getattr(f, "__func__", None) is not w.DOMWidget.focus:
            f(x1, y1, x2, y2)

    return focus


class InspectorPanel(w.VBox):
    """The view of a :class:`MatchInspector` (``inspector``, given: its controller drives the
    edits) with its ``table``."""

    def __init__(self, inspector: MatchInspector):
        self.controller = controller = inspector.controller
        self.inspector = ins = inspector
        st = controller.state  # errors of the callbacks go to this app's log
        self.kind = with_class(w.ToggleButtons(options=KIND_OPTIONS, value=ins.kind), "ex-inspector-kind")
        self.kind.style.button_width = "90px"
        self.low = with_class(w.FloatText(value=0.0, description="residual ≥", layout=_width(150)), "ex-filter-min")
        self.high = with_class(w.Text(placeholder="any", description="≤", layout=_width(120)), "ex-filter-max")
        for box in (self.low, self.high):
            box.style.description_width = "initial"
        observe(self.low, self._filter, "value", "Residual filter", st)
        observe(self.high, self._filter, "value", "Residual filter", st)
        self.threshold = with_class(
            w.BoundedFloatText(value=ins.threshold, min=0, max=1e6, step=0.5, description="x (px)"),
            "ex-inspector-threshold",
        )
        self.threshold.layout.width, self.threshold.style.description_width = "130px", "initial"
        observe(self.threshold, lambda ch: setattr(ins, "threshold", float(ch.new)), "value", "Threshold", st)
        outliers = button("Delete outliers", "ex-delete-outliers", ins.delete_outliers, "one edit: Undo restores", st)
        above = button("Delete residual > x", "ex-delete-above", ins.delete_above, "one edit: Undo restores", st)
        prev = button("<", "ex-page-prev", lambda: ins.goto(ins.page - 1), "previous page", st)
        nxt = button(">", "ex-page-next", lambda: ins.goto(ins.page + 1), "next page", st)
        for b in (prev, nxt):
            b.layout = w.Layout(width="36px", min_width="36px")
        self.pages = with_class(w.HTML(), "ex-inspector-pages")
        self.table = InspectorTable()
        self.table.on_event(errors.guarded(self._event, "Match inspector", st))
        observe(self.kind, lambda ch: setattr(ins, "kind", ch.new), "value", "Match inspector", st)
        super().__init__(
            [
                w.HBox([self.kind, self.low, self.high], layout=w.Layout(flex_flow="row wrap")),
                w.HBox([outliers, self.threshold, above], layout=w.Layout(flex_flow="row wrap")),
                w.HBox([prev, self.pages, nxt]),
                self.table,
            ]
        )
        with_class(self, "ex-inspector-panel")
        observe(ins, self._show, "version", "Match inspector", st)
        self._show()

    def _filter(self, _change=None):
        text = self.high.value.strip()
        try:
            high = float(text) if text else np.inf
            self.inspector.set_filter(float(self.low.value), high)
        except ValueError as exc:
            self.controller.state.status = f"residual filter: {exc}"

    def _event(self, ev: dict):
        if ev["type"] == "row":
            self.inspector.click(int(ev["index"]))
        elif ev.get("column") in self.inspector.columns:
            self.inspector.sort(ev["column"])

    def _show(self, _change=None):
        ins, t = self.inspector, self.table
        with t.hold_sync():
            t.columns = list(ins.columns)
            t.rows = json_rows(ins.page_rows())
            t.selected = ins.selected()
            t.sort_by, t.descending = ins.sort_by, ins.descending
        n = len(self.controller.state.x1 if ins.kind == "match" else self.controller.state.s1)
        self.pages.value = (
            f'<span class="ex-page" data-page="{ins.page}" data-pages="{ins.n_pages}" data-shown="{ins.n_shown}"'
            f' data-total="{n}">page {ins.page + 1} of {ins.n_pages} &middot; {ins.n_shown} of {n} '
            f"{html.escape('matches' if ins.kind == 'match' else 'segment matches')} shown</span>"
        )


def _width(px: int) -> w.Layout:
    return w.Layout(width=f"{px}px")
