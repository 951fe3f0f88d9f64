"""The match inspector's model (no widgets): the table of point matches or of segment matches,
sorted, filtered by residual and paged; a row's click selects it and centres both images on
it; deletions by residual are one undoable edit each (:meth:`Controller.delete_rows`).

A row is ``index, residual, inlier, coordinates``: the residual (px) and inlier flag are the
current estimate's (``controller.row_residuals``: F's symmetric epipolar distance, or H's
transfer error; segments have residuals under a homography only), NaN and -1 where there is
none. Coordinates are pixels of the shown images (origin at the centre of the top-left pixel):
``x1 y1 x2 y2`` for a match, ``xa1 ya1 xb1 yb1 xa2 ya2 xb2 yb2`` for a segment match.
"""

from __future__ import annotations

import numpy as np
import traitlets

KINDS = ("match", "segment")
MATCH_COLUMNS = ("index", "residual", "inlier", "x1", "y1", "x2", "y2")
SEGMENT_COLUMNS = ("index", "residual", "inlier", "xa1", "ya1", "xb1", "yb1", "xa2", "ya2", "xb2", "yb2")
PAGE_SIZE = 100
_WATCHED = ["x1", "x2", "s1", "s2", "result", "selection"]


class MatchInspector(traitlets.HasTraits):
    """The table of a controller's matches (``kind`` "match") or segment matches ("segment").

    Traits: ``kind``; ``sort_by`` (a column name), ``descending``; the filter ``min_residual``,
    ``max_residual`` (px: rows outside are hidden; rows without a residual show only when the
    filter is open, 0 to inf); ``page`` and ``page_size``; ``threshold`` (px, of "delete
    residual > x"); ``version`` (bumped whenever the table may have changed: the panel redraws).

    focus : ``focus(x1, y1, x2, y2)`` centres both images on a point pair (the canvas's), or None.
    """

    kind = traitlets.Enum(KINDS, default_value="match")
    sort_by = traitlets.Unicode("index")
    descending = traitlets.Bool(False)
    min_residual = traitlets.Float(0.0)
    max_residual = traitlets.Float(np.inf)
    page = traitlets.Int(0)
    page_size = traitlets.Int(PAGE_SIZE)
    threshold = traitlets.Float(3.0)
    version = traitlets.Int(0)

    def __init__(self, controller, focus=None, **kwargs):
        super().__init__(**kwargs)
        self.controller, self.focus = controller, focus
        self._cache = None
        controller.state.observe(self._changed, _WATCHED)
        self.observe(self._changed, ["kind", "sort_by", "descending", "min_residual", "max_residual", "page_size"])
        self.observe(lambda _c: self._bump(), ["page"])

    def _changed(self, change=None) -> None:
        self._cache = None
        if change is not None and change.name == "selection":
            self._show_selected()
        elif change is not None:
            self.page = min(self.page, max(self.n_pages - 1, 0))
        if change is not None and change.owner is self.controller.state:
            # an edit made on the canvas: the table is redrawn just after the canvas's overlay
            # has left the kernel (the click's answer first; at once outside the canvas's events)
            self.controller.deferred.later("inspector", self._bump, 0.0)
        else:
            self._bump()

    def _show_selected(self) -> None:
        """Turn to the page of the selected row (selected in the images, say) when it is shown."""
        at = np.flatnonzero(self.order() == self.selected())
        if len(at):
            self.page = int(at[0]) // max(self.page_size, 1)

    def _bump(self) -> None:
        self.version += 1

    @property
    def columns(self) -> tuple:
        """The table's column names for the current ``kind``."""
        return MATCH_COLUMNS if self.kind == "match" else SEGMENT_COLUMNS

    # ------------------------------------------------------------------ table
    def table(self) -> np.ndarray:
        """(N, len(columns)) float: every row of the kind, in index order (residual NaN and
        inlier -1 without an estimate)."""
        st = self.controller.state
        a, b = (st.x1, st.x2) if self.kind == "match" else (st.s1, st.s2)
        res, inl = self.controller.row_residuals(self.kind)
        n = len(a)
        res = np.full(n, np.nan) if res is None else np.asarray(res, float)
        inl = np.full(n, -1.0) if inl is None else np.asarray(inl, float)
        return np.column_stack([np.arange(n), res, inl, a, b])

    def order(self) -> np.ndarray:
        """The row indices shown, filtered by residual and sorted (stable; NaN last)."""
        if self._cache is not None:
            return self._cache
        t = self.table()
        r = t[:, 1]
        if self.min_residual > 0 or np.isfinite(self.max_residual):
            shown = np.flatnonzero((r >= self.min_residual) & (r <= self.max_residual))
        else:
            shown = np.arange(len(t))
        if self.sort_by not in self.columns:
            raise ValueError(f"sort_by: one of {self.columns}, not {self.sort_by!r}")
        key = t[shown, self.columns.index(self.sort_by)]
        key = np.where(np.isnan(key), np.inf, -key if self.descending else key)
        self._cache = shown[np.argsort(key, kind="stable")]
        return self._cache

    @property
    def n_shown(self) -> int:
        """Rows that pass the residual filter."""
        return len(self.order())

    @property
    def n_pages(self) -> int:
        """Pages of ``page_size`` rows (at least 1)."""
        return max(1, -(-self.n_shown // max(self.page_size, 1)))

    def page_rows(self) -> np.ndarray:
        """The rows of the current page, (k, len(columns)), in the shown order."""
        idx = self.order()[self.page * self.page_size : (self.page + 1) * self.page_size]
        return self.table()[idx]

    # ---------------------------------------------------------------- actions
    def sort(self, column: str) -> None:
        """Sort by ``column``; a second sort by the same column reverses the order."""
        if column not in self.columns:
            raise ValueError(f"column: one of {self.columns}, not {column!r}")
        if column == self.sort_by:
            self.descending = not self.descending
        else:
            self.sort_by, self.descending = column, False

    def set_filter(self, low: float = 0.0, high: float = np.inf) -> None:
        """Show only the rows of residual in [low, high] px (0, inf: all rows)."""
        low, high = float(low), float(high)
        if np.isnan(low) or np.isnan(high) or low < 0 or high < low:
            raise ValueError(f"low, high: a residual range 0 <= low <= high, not ({low}, {high})")
        with self.hold_trait_notifications():
            self.min_residual, self.max_residual = low, high

    def goto(self, page: int) -> None:
        """Show page ``page`` (clipped to the pages there are)."""
        self.page = int(min(max(int(page), 0), self.n_pages - 1))

    def click(self, index: int) -> None:
        """Select row ``index`` (a match or segment index) and centre both images on it."""
        st = self.controller.state
        a, b = (st.x1, st.x2) if self.kind == "match" else (st.s1, st.s2)
        index = int(index)
        if not 0 <= index < len(a):
            st.status = f"no {self.kind} {index} (there are {len(a)})"
            return
        self.controller.select(self.kind, index)
        if self.focus is not None:
            p, q = a[index].reshape(-1, 2).mean(axis=0), b[index].reshape(-1, 2).mean(axis=0)
            self.focus(float(p[0]), float(p[1]), float(q[0]), float(q[1]))

    def selected(self) -> int:
        """The selected row's index when it is of this table's kind, else -1."""
        sel = self.controller.state.selection
        return int(sel[1]) if sel is not None and sel[0] == self.kind else -1

    def delete_outliers(self) -> int:
        """Delete the rows flagged outliers by the current estimate (one undoable edit); how many."""
        return self.controller.delete_outliers(self.kind)

    def delete_above(self, threshold: float | None = None) -> int:
        """Delete the rows of residual > ``threshold`` (default: the ``threshold`` trait)."""
        return self.controller.delete_residual_above(self.threshold if threshold is None else threshold, self.kind)
