"""The app's controller: every user action as a method that calls the package and updates
an :class:`explorer.app.state.AppState`. No geometry is computed here: estimation, epipolar
lines, epipoles, matching and image loading are the package's own functions.

A caller's mistake made through the UI (too few matches for a method, a bad option, an
unreadable file) never raises out of an action: the message goes to ``state.status``. Any
other exception (a bug, a library that failed) is shown as an error: its message in the status
line, its traceback in the app's error log (:mod:`explorer.app.errors`, ``controller.log``).
"""

from __future__ import annotations

import contextlib
import dataclasses
from pathlib import Path

import numpy as np

import explorer
from explorer.app import errors
from explorer.app.deferred import Deferred
from explorer.app.estimation import Estimation
from explorer.app.match_rows import appended, kept_rows
from explorer.app.options_text import parse_options
from explorer.app.session import session_dir
from explorer.app.session_actions import SessionActions, result_summary
from explorer.app.session_store import SessionStore
from explorer.app.state import AppState
from explorer.geometry.epipolar import rms, symmetric_residuals

DEFAULT_MAX_SIZE = 1024
AUTOSAVE_DELAY = 0.25  # s after the last edit (in a kernel; at once elsewhere)
ESTIMATE_DELAY = 0.005  # s: lets the redraw of an edit leave the kernel before the estimate
_ROWS = {"match": "matches", "segment": "segment matches"}
_KINDS = {"match": ("x1", "x2", 2, "pending"), "segment": ("s1", "s2", 4, "pending_segment")}


def _fmt_row(values) -> str:
    return "(" + ", ".join(f"{float(v):.1f}" for v in values) + ")"


def methods(model: str) -> tuple:
    """The estimator names of a model: F (the review's and the anchors') or H."""
    if model == "homography":
        return tuple(explorer.HOMOGRAPHY_METHODS)
    return tuple(explorer.FUNDAMENTAL_METHODS) + tuple(explorer.ANCHOR_METHODS)


class Controller(SessionActions):
    """The actions of the app on a state (the loading and session ones are
    :class:`explorer.app.session_actions.SessionActions`).

    state : the :class:`AppState` to drive (a new one when None).
    session_path : the file Save as and Open use when given no path (never an autosave
        target: every edit is autosaved to the loaded pair's folder of the session store,
        ``$EXPLORER_SESSION_DIR`` or ``~/.explorer/sessions``). autosave : False to neither
        read nor write the store (no restore on load; Save as and Open only).
    max_size : longer side of the shown images (larger images are downscaled, with their
        coordinates and intrinsics). auto_estimate : re-estimate after every edit.
    """

    def __init__(self, state: AppState | None = None, *, session_path=None, autosave=True, max_size=DEFAULT_MAX_SIZE):
        self.state = state if state is not None else AppState()
        self.session_path = None if session_path is None else Path(session_path)
        self.store = SessionStore(session_dir())
        self.source = None  # the loaded pair's PairSource: its identity is where it autosaves
        self.autosave = autosave
        self.max_size = max_size
        self.auto_estimate = True
        self.show_plane = True  # draw the matches of the dominant plane of F's model selection
        self.pair = None
        self.matcher = "sift"
        self.matcher_options: dict = {}
        self._estimate_note = self._said = ""
        self._listeners: list = []
        self._version_listeners: list = []
        self.log = errors.log_of(self.state)  # the errors shown under the status line
        self.deferred = Deferred(self.state, self.report)  # see deferring()
        self.estimation = Estimation(self)  # what the result was fitted to; robust fits as jobs
        self.jobs = None  # a JobRunner: robust estimates run as jobs there (Estimation.in_background)
        self.overlay_layers: list = []  # extra layers of the canvas overlay: attach_layer, detach_layer
        self.state.observe(self._on_revision, "revision")

    # ----------------------------------------------------------------- events
    def attach_layer(self, layer) -> None:
        """Draw ``layer`` on the canvas too: a callable ``layer(controller) -> dict`` of overlay
        rows by name (``lines``, ``shapes``, ``band_lines``, ``dots`` as in
        :mod:`explorer.app.overlay`, and ``caption``, ``fade_markers``), called on every
        redraw; the canvas is redrawn now."""
        if not callable(layer):
            raise ValueError(f"layer: a callable layer(controller) -> dict expected, got {type(layer).__name__}")
        if layer not in self.overlay_layers:
            self.overlay_layers.append(layer)
        self._notify()

    def detach_layer(self, layer) -> None:
        """Stop drawing ``layer`` (attached by :meth:`attach_layer`); the canvas is redrawn."""
        if layer in self.overlay_layers:
            self.overlay_layers.remove(layer)
            self._notify()

    def on_update(self, callback) -> None:
        """Call ``callback()`` after every edit, undo, redo, estimate or hover (views redraw)."""
        self._listeners.append(callback)

    def _notify(self) -> None:
        for cb in list(self._listeners):
            cb()

    def _on_revision(self, _change) -> None:
        # views redraw at once (the new match shows before the estimate); see deferring()
        self._estimate_note = self._said = ""
        self._notify()
        if self.auto_estimate:
            self.deferred.later("estimate", self.estimation.after_edit, ESTIMATE_DELAY)
        if self.autosave:
            self.deferred.later("autosave", self._autosave, AUTOSAVE_DELAY)

    @contextlib.contextmanager
    def deferring(self):
        """Within it (the canvas's event handlers), an edit's re-estimate and autosave run just
        after the handler, on the kernel's event loop, so that the redraw leaves first. Outside
        it, they run before an action returns (a script sees the new result at once). An
        exception raised inside is reported (status line and error log), never lost in the
        canvas's event dispatch (:class:`explorer.app.deferred.Deferred`)."""
        with self.deferred.deferring():
            yield self

    def flush(self) -> None:
        """Run a pending estimate and autosave now."""
        self.deferred.run_now("estimate", self.estimation.after_edit)
        self.deferred.run_now("autosave", self._autosave)

    @property
    def jobs(self):
        """The :class:`~explorer.app.jobs.JobRunner` of long work (None: all runs here); a
        job's exception is reported to this controller's error log."""
        return self._jobs

    @jobs.setter
    def jobs(self, runner) -> None:
        self._jobs = runner
        if runner is not None:
            runner.report = self.report

    def report(self, where: str, exc: BaseException) -> str:
        """Show an unexpected exception: its message in the status line, its traceback in
        ``self.log``; returns the status sentence."""
        return self.log.report(where, exc)

    def _fail(self, exc: Exception) -> None:
        self.state.status = str(exc)

    def _say(self, msg: str) -> None:
        """Status after an edit: what was done, then what the re-estimate gave (now, or when
        the deferred estimate ends)."""
        note, self._estimate_note = self._estimate_note, ""
        self._said = "" if note else msg
        self.state.status = f"{msg} | {note}" if note else msg

    # ------------------------------------------------- point and segment edits
    def _half(self, kind: str, side: int, values: tuple, what: str) -> None:
        """The first half of a match or segment match, or its second half when the other
        image has one pending (then the pair is added)."""
        st = self.state
        side, pend_name = int(side), _KINDS[kind][3]
        values = tuple(float(v) for v in values)
        p = getattr(st, pend_name)
        if p is not None and p[0] != side:
            a, b = (tuple(p[1:]), values) if side == 2 else (values, tuple(p[1:]))
            self._add(kind, a, b)
            return
        st.edit(**{pend_name: (side, *values)}, selection=None)
        self._say(f"{what} in image {side}: now {'click' if kind == 'match' else 'draw'} its match in image {3 - side}")

    def _add(self, kind: str, a, b) -> None:
        st = self.state
        n1, n2, cols, pend_name = _KINDS[kind]
        new1 = np.vstack([getattr(st, n1), np.asarray(a, float).reshape(1, cols)])
        new2 = np.vstack([getattr(st, n2), np.asarray(b, float).reshape(1, cols)])
        st.edit(**{n1: new1, n2: new2, pend_name: None}, selection=(kind, len(new1) - 1))
        self._say(f"{kind} {len(new1) - 1} added: {_fmt_row(a)} <-> {_fmt_row(b)}")

    def _exists(self, kind: str, index: int) -> bool:
        n = len(getattr(self.state, _KINDS[kind][0]))
        if 0 <= index < n:
            return True
        self._fail(ValueError(f"no {kind} {index} (there are {n})"))
        return False

    def _set_row(self, kind: str, index: int, side: int, value) -> None:
        if not self._exists(kind, index):
            return
        name = _KINDS[kind][0 if int(side) == 1 else 1]
        a = np.array(getattr(self.state, name))
        a[index] = np.asarray(value, float).reshape(-1)
        self.state.edit(**{name: a}, selection=(kind, int(index)))
        self._say(f"{kind} {index} moved in image {side} to {_fmt_row(a[index])}")

    def _delete(self, kind: str, index: int) -> None:
        if not self._exists(kind, index):
            return
        st = self.state
        n1, n2 = _KINDS[kind][:2]
        keep = np.arange(len(getattr(st, n1))) != index
        st.edit(**{n1: getattr(st, n1)[keep], n2: getattr(st, n2)[keep]}, selection=None)
        self._say(f"{kind} {index} deleted ({int(keep.sum())} left)")

    def click(self, side: int, x: float, y: float) -> None:
        """A click in image ``side`` (1 or 2) at pixel (x, y): the first half of a match, or
        its second half when a point of the other image is pending (then the match is added)."""
        self._half("match", side, (x, y), f"point ({x:.1f}, {y:.1f})")

    def add_match(self, p1, p2) -> None:
        """Add the match p1 (image 1) <-> p2 (image 2), each (x, y), as one edit."""
        self._add("match", p1, p2)

    def move_point(self, index: int, side: int, x: float, y: float) -> None:
        """Move the point of match ``index`` in image ``side`` to (x, y)."""
        self._set_row("match", index, side, (x, y))

    def delete_match(self, index: int) -> None:
        """Delete match ``index`` (one undoable edit)."""
        self._delete("match", index)

    def set_matches(self, x1, x2) -> None:
        """Replace every match by (N, 2) arrays x1 (image 1) and x2 (image 2), as one edit."""
        x1, x2 = np.asarray(x1, float).reshape(-1, 2), np.asarray(x2, float).reshape(-1, 2)
        if len(x1) != len(x2):
            return self._fail(ValueError(f"x1, x2: {len(x1)} and {len(x2)} points do not pair up"))
        self.state.edit(x1=x1, x2=x2, pending=None, selection=None)
        self._say(f"{len(x1)} matches set")

    def clear_matches(self) -> None:
        """Delete every match (one undoable edit)."""
        st = self.state
        st.edit(x1=np.zeros((0, 2)), x2=np.zeros((0, 2)), pending=None, selection=None)
        self._say("all matches deleted (undo brings them back)")

    def draw_segment(self, side: int, xa: float, ya: float, xb: float, yb: float) -> None:
        """A segment drawn in image ``side``: pending until its match is drawn in the other image."""
        self._half("segment", side, (xa, ya, xb, yb), "segment")

    def add_segment(self, seg1, seg2) -> None:
        """Add the segment match seg1 (image 1) <-> seg2 (image 2), each (xa, ya, xb, yb)."""
        self._add("segment", seg1, seg2)

    def move_segment(self, index: int, side: int, segment) -> None:
        """Move segment match ``index``'s segment in image ``side`` to ``segment`` (x1, y1, x2, y2) pixels."""
        self._set_row("segment", index, side, segment)

    def delete_segment(self, index: int) -> None:
        """Delete segment match ``index`` (one undoable edit)."""
        self._delete("segment", index)

    # --------------------------------------------------------------- selection
    def select(self, kind: str | None, index: int | None = None) -> None:
        """Select a match or segment (kind "match" / "segment"), or nothing (None)."""
        sel = None if kind is None else (str(kind), int(index))
        if sel != self.state.selection:
            self.state.edit(selection=sel)
        if sel is not None:
            self.state.status = self.describe(sel)

    def delete_selected(self) -> None:
        """Delete the selected match or segment match, if any."""
        sel = self.state.selection
        if sel is None:
            if self.state.pending is not None or self.state.pending_segment is not None:
                self.state.edit(pending=None, pending_segment=None)
                self.state.status = "pending point cancelled"
            return
        (self.delete_match if sel[0] == "match" else self.delete_segment)(sel[1])

    def describe(self, sel) -> str:
        """A sentence on a selected match or segment (its residual and inlier flag when known)."""
        kind, i = sel
        st = self.state
        if kind == "match" and 0 <= i < st.n_matches:
            text = f"match {i}: ({st.x1[i, 0]:.1f}, {st.x1[i, 1]:.1f}) <-> ({st.x2[i, 0]:.1f}, {st.x2[i, 1]:.1f})"
            res, inl = self.point_residuals()
            if res is not None and i < len(res):
                text += f", residual {res[i]:.2f} px, {'inlier' if inl[i] else 'outlier'}"
            return text
        if kind == "segment" and 0 <= i < st.n_segments:
            return f"segment match {i}"
        return ""

    def cancel(self) -> None:
        """Escape: drop a pending point or segment, else clear the selection."""
        st = self.state
        if st.pending is not None or st.pending_segment is not None:
            st.edit(pending=None, pending_segment=None)
            self._say("pending point cancelled")
        elif st.selection is not None:
            st.edit(selection=None)

    def hover(self, side: int | None, x: float = 0.0, y: float = 0.0) -> None:
        """The pointer is over image ``side`` at (x, y) (None: it left); not an edit."""
        self.state.hover = None if side is None else (int(side), float(x), float(y))
        self._notify()

    # ------------------------------------------------------------- undo, redo
    def undo(self) -> None:
        """Undo the last edit (the status says what, or that there is none)."""
        if not self.state.undo():
            self.state.status = "nothing to undo"
        else:
            self._say("undone")

    def redo(self) -> None:
        """Redo the last undone edit."""
        if not self.state.redo():
            self.state.status = "nothing to redo"
        else:
            self._say("redone")

    # -------------------------------------------------------------- estimation
    def set_method(self, method: str, model: str | None = None, options: dict | None = None) -> None:
        """Choose the estimator (one of :func:`methods` of the model) and its options (one edit)."""
        model = model or self.state.model
        if method not in methods(model):
            return self._fail(ValueError(f"method: unknown {model} method {method!r}; known: {methods(model)}"))
        self.state.edit(model=model, method=method, options=dict(options or {}))

    def set_options(self, options: dict) -> None:
        """The estimator's options (a dict of keyword arguments; one edit)."""
        self.state.edit(options=dict(options))

    def set_options_text(self, text: str) -> bool:
        """Options typed as ``key=value, ...`` (see :func:`parse_options`)."""
        try:
            self.set_options(parse_options(text))
        except ValueError as exc:
            self._fail(exc)
            return False
        return True

    def estimate(self, *, force: bool = True):
        """Estimate F or H from the current matches with the chosen method (``rng=0``); the
        result (or an EstimationFailure carrying a caller's-mistake message) goes to
        ``state.result`` and a sentence to ``state.status``."""
        return self.estimation.run(force=force)

    def apply_result(self, result):
        """Make ``result`` the state's result and say it in the status line; returns it."""
        st = self.state
        st.result = result
        if result:
            note = f"{st.method}: {result.n_inliers} inliers, RMS {result.rms:.3f} px, {result.elapsed * 1e3:.1f} ms"
        else:
            note = f"{st.method}: {result.reason}"
        self._estimate_note = note
        st.status = f"{self._said} | {note}" if self._said else note
        self._said = ""
        return result

    def set_show_plane(self, flag: bool) -> None:
        """Highlight (or not) the matches of the dominant plane that the model selection of
        the current F found (:mod:`explorer.geometry.model_selection`)."""
        self.show_plane = bool(flag)
        self._notify()

    def dominant_plane(self):
        """(N,) bool: the matches of the dominant plane of the current F's model selection,
        or None (no F, no selection, or it no longer fits the matches)."""
        r = self.state.result
        sel = getattr(r, "model_selection", None) if r else None
        if sel is None or len(sel.plane) != self.state.n_matches:
            return None
        return np.asarray(sel.plane, bool)

    def point_residuals(self):
        """(residuals (N,) px, inlier flags (N,) bool) of the matches by the current result,
        or (None, None) when there is none or it no longer fits the matches."""
        r = self.state.result
        if not r:
            return None, None
        res = getattr(r, "residuals", None)
        inl = getattr(r, "inliers", None)
        if res is None:
            res, inl = r.residuals_points, r.inliers_points
        if len(res) != self.state.n_matches:
            return None, None
        return np.asarray(res), np.asarray(inl, bool)

    def _solutions(self) -> tuple:
        r = self.state.result
        if not r or r.model_kind != "fundamental" or len(r.residuals) != self.state.n_matches:
            return ()  # no F, or one that no longer fits the matches
        return tuple(r.solutions)

    def solution_rms(self) -> list:
        """The RMS over all matches (px) of each candidate F of the current estimate (the
        7-point method's 1 to 3 solutions; one for the other methods; [] without an F)."""
        st = self.state
        return [float(rms(symmetric_residuals(G, st.x1, st.x2))) for G in self._solutions()]

    def solution_index(self) -> int | None:
        """Which of the current estimate's ``solutions`` its F is (None without an F)."""
        sols = self._solutions()
        if not sols:
            return None
        F = self.state.result.F
        return int(np.argmin([min(np.linalg.norm(F - G), np.linalg.norm(F + G)) for G in sols]))

    def choose_solution(self, index: int) -> bool:
        """Make solution ``index`` of the current estimate's ``solutions`` its F (the 7-point
        method returns up to 3; the estimate picks the one of least RMS): the result's F,
        residuals and epipoles become that solution's (its model selection is dropped: it
        was made for the other F). Lasts until the next estimate; False (and a status) for
        an index out of range."""
        st, sols = self.state, self._solutions()
        if not 0 <= int(index) < len(sols):
            self._fail(ValueError(f"solution: no solution {index}; the estimate has {len(sols)}"))
            return False
        r, G = st.result, sols[int(index)]
        residuals = symmetric_residuals(G, st.x1, st.x2)
        info = {**r.info, "solution": int(index)}
        chosen = dataclasses.replace(r, F=G, residuals=residuals, model_selection=None, info=info)
        self.apply_result(chosen)
        self._notify()
        return True

    def epipolar_line(self, side: int, x: float, y: float):
        """The epipolar line (3,) in the other image of pixel (x, y) of image ``side``, by
        the current F (None without one)."""
        r = self.state.result
        if not r or r.model_kind != "fundamental":
            return None
        return explorer.epipolar_lines(r.F, np.array([[x, y]]), from_image=int(side))[0]

    def epipoles(self):
        """Epipoles in pixels (e1, e2) of the current F (inf where at infinity), or None."""
        r = self.state.result
        if not r or r.model_kind != "fundamental":
            return None
        return r.epipole_pixels

    # ---------------------------------------------------------------- matching
    def auto_match(self, method: str | None = None, *, replace: bool = False, **options) -> bool:
        """Match the points of the two shown images with a matcher of
        ``explorer.matching.POINT_MATCHERS``; adds to the matches (those already there are not added
        twice) or, with ``replace=True``, replaces them; one undoable edit."""
        from explorer.matching import available_matchers, match_points

        method = method or self.matcher
        self.matcher, self.matcher_options = method, dict(options)
        ok, why = available_matchers().get(method, (True, ""))
        if not ok:  # a classic matcher whose detector could not be built, weights not on disk
            self.state.status = why
            return False
        return self._matched("match", method, lambda a, b: match_points(a, b, method, **options), replace)

    def auto_match_segments(self, *, replace: bool = False, **options) -> bool:
        """Detect and match line segments (``explorer.matching.match_segments``), one edit."""
        from explorer.matching import match_segments

        return self._matched("segment", "segments", lambda a, b: match_segments(a, b, **options), replace)

    def _matched(self, kind: str, what: str, run, replace: bool) -> bool:
        st = self.state
        try:
            m = run(st.image1, st.image2)
        except (ValueError, FileNotFoundError, ImportError) as exc:
            self._fail(exc)
            return False
        except Exception as exc:  # a matcher that fails at run time is reported, never silent
            self.report(f"matching ({what})", exc)
            return False
        n1, n2, _cols, pend_name = _KINDS[kind]
        found = (m.x1, m.x2) if kind == "match" else (m.s1, m.s2)
        old = len(getattr(st, n1))
        if not replace:  # added to the hand-picked ones, never silently replacing them
            found = appended(getattr(st, n1), getattr(st, n2), *found)
        st.edit(**{n1: found[0], n2: found[1], pend_name: None}, selection=None)
        how = f"{old} replaced" if replace else f"{len(found[0]) - old} new added to the {old} there"
        self._say(f"{what}: {len(m)} matches in {m.elapsed * 1e3:.0f} ms, {how}")
        return True

    def auto_match_text(self, method: str, text: str = "", *, replace: bool = False) -> bool:
        """:meth:`auto_match` with options typed as ``key=value, ...``; False (and a status) on a bad option."""
        try:
            options = parse_options(text)
        except ValueError as exc:
            self._fail(exc)
            return False
        return self.auto_match(method, replace=replace, **options)

    def auto_match_segments_text(self, text: str = "", *, replace: bool = False) -> bool:
        """:meth:`auto_match_segments` with options typed as ``key=value, ...``; False on a bad option."""
        try:
            options = parse_options(text)
        except ValueError as exc:
            self._fail(exc)
            return False
        return self.auto_match_segments(replace=replace, **options)

    # ------------------------------------------------ the match inspector (issue 13)
    def row_residuals(self, kind: str = "match"):
        """(residuals px, inlier flags) of the matches (kind "match", as :meth:`point_residuals`)
        or of the segment matches ("segment": a homography's line residuals), or (None, None)
        when the current result gives none that fit them."""
        if kind == "match":
            return self.point_residuals()
        r = self.state.result
        res = getattr(r, "residuals_lines", None) if r else None
        if res is None or len(res) != self.state.n_segments:
            return None, None
        return np.asarray(res), np.asarray(r.inliers_lines, bool)

    def delete_rows(self, kind: str, keep, what: str) -> int:
        """Keep the matches (or segment matches) where ``keep`` (bool, one per row) is True and
        delete the others, as ONE undoable edit; returns how many were deleted."""
        st = self.state
        n1, n2 = _KINDS[kind][:2]
        keep = np.asarray(keep, bool)
        gone = int((~keep).sum())
        if gone:
            st.edit(**{n1: getattr(st, n1)[keep], n2: getattr(st, n2)[keep]}, selection=None)
            self._say(f"{gone} {_ROWS[kind]} deleted ({what}; undo brings them back)")
        else:
            st.status = f"no {_ROWS[kind]} to delete ({what})"
        return gone

    def delete_outliers(self, kind: str = "match") -> int:
        """Delete the outliers of the current estimate (one edit); 0 and a status without one."""
        return self._delete_by_residual(kind, "the outliers", outliers=True)

    def delete_residual_above(self, threshold: float, kind: str = "match") -> int:
        """Delete the rows of residual > ``threshold`` px under the current estimate (one edit)."""
        try:
            threshold = float(threshold)
        except (TypeError, ValueError):
            threshold = float("nan")
        if not np.isfinite(threshold) or threshold < 0:
            self._fail(ValueError(f"threshold: a residual in px >= 0, not {threshold!r}"))
            return 0
        return self._delete_by_residual(kind, f"residual > {threshold:g} px", above=threshold)

    def _delete_by_residual(self, kind: str, what: str, **test) -> int:
        if kind not in _KINDS:
            self._fail(ValueError(f"kind: 'match' or 'segment', not {kind!r}"))
            return 0
        res, inl = self.row_residuals(kind)
        if res is None:
            self.state.status = f"cannot delete {what}: no estimate of the current {_ROWS[kind]}" + (
                "" if kind == "match" else " (segments have residuals under a homography only)"
            )
            return 0
        return self.delete_rows(kind, kept_rows(res, inl, **test), what)


__all__ = ["Controller", "methods", "parse_options", "result_summary"]
