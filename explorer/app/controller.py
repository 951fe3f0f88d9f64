"""The app's controller: every user action as a method that calls the package and updates
an :class:`explorer.app.state.AppState`. No geometry is computed here: estimation, epipolar
lines, epipoles, matching and image loading are the package's own functions.

A caller's mistake made through the UI (too few matches for a method, a bad option, an
unreadable file) never raises out of an action: the message goes to ``state.status``.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import re
from pathlib import Path

import numpy as np

import explorer
from explorer.app import jobs as jobs_module
from explorer.app.session import (
    SESSION_FORMAT,
    SESSION_VERSION,
    SessionError,
    default_session_path,
    read_session,
    write_session,
)
from explorer.app.state import AppState
from explorer.failure import EstimationFailure

DEFAULT_MAX_SIZE = 1024
AUTOSAVE_DELAY = 0.25  # s after the last edit (in a kernel; at once elsewhere)
ESTIMATE_DELAY = 0.005  # s: lets the redraw of an edit leave the kernel before the estimate
BACKGROUND_METHODS = frozenset({"lmeds", "ransac", "msac", "lo_ransac", "reprojection", "m_estimator"})
_FIT_KEYS = ("x1", "x2", "s1", "s2", "model", "method", "options")
_KINDS = {"match": ("x1", "x2", 2, "pending"), "segment": ("s1", "s2", 4, "pending_segment")}


def _fmt_row(values) -> str:
    return "(" + ", ".join(f"{float(v):.1f}" for v in values) + ")"


def methods(model: str) -> tuple:
    """The estimator names of a model: F (the review's and the anchors') or H."""
    if model == "homography":
        return tuple(explorer.HOMOGRAPHY_METHODS)
    return tuple(explorer.FUNDAMENTAL_METHODS) + tuple(explorer.ANCHOR_METHODS)


def _to_uint8(a: np.ndarray) -> np.ndarray:
    if a.dtype == np.uint8:
        return a
    return (a.astype(np.float64) / max(1.0, float(a.max())) * 255).round().astype(np.uint8)


def _file_pixels(x: np.ndarray, scale) -> np.ndarray:
    """Shown-image pixels back to pixels of the file (inverse of explorer.images.scale_points)."""
    s = np.tile(np.asarray(scale, float), x.shape[1] // 2)
    return (x + 0.5) / s - 0.5


def _shown_pixels(x: np.ndarray, scale) -> np.ndarray:
    s = np.tile(np.asarray(scale, float), x.shape[1] // 2)
    return (x + 0.5) * s - 0.5


def result_summary(result) -> dict | None:
    """A JSON-able summary of an estimate (F or H) or a failure."""
    if result is None:
        return None
    out = {"method": result.method, "success": bool(result), "elapsed": float(result.elapsed)}
    out["warnings"] = list(result.warnings)
    if not result:
        out["reason"] = result.reason
        return out
    out["rms"] = float(result.rms)
    out["n_inliers"] = int(result.n_inliers)
    out["iterations"] = int(result.iterations)
    if hasattr(result, "F"):
        e1, e2 = result.epipole_pixels
        out["F"] = result.F.tolist()
        out["epipoles"] = [[float(v) if np.isfinite(v) else str(v) for v in e] for e in (e1, e2)]
    else:
        out["H"] = result.H.tolist()
    return out


class Controller:
    """The actions of the app on a state.

    state : the :class:`AppState` to drive (a new one when None).
    session_path : the JSON file autosaved after every edit (None: :func:`default_session_path`
        of the loaded pair). autosave : False to write only on :meth:`save_session`.
    max_size : longer side of the shown images (larger images are downscaled, with their
        coordinates and intrinsics). auto_estimate : re-estimate after every edit.
    """

    def __init__(self, state: AppState | None = None, *, session_path=None, autosave=True, max_size=DEFAULT_MAX_SIZE):
        self.state = state if state is not None else AppState()
        self.session_path = None if session_path is None else Path(session_path)
        self._explicit_session = session_path is not None
        self.autosave = autosave
        self.max_size = max_size
        self.auto_estimate = True
        self.pair = None
        self.matcher = "sift"
        self.matcher_options: dict = {}
        self._fit_key = None
        self._estimate_note = self._said = ""
        self._listeners: list = []
        self._scheduled: dict = {}
        self._disk: tuple | None = None  # (path, mtime_ns, size) of the last session file written
        self.defer = False  # see deferring()
        self.jobs = None  # a JobRunner: robust estimates run as jobs there (see _background_estimate)
        self._rerun = False
        self.state.observe(self._on_revision, "revision")

    # ----------------------------------------------------------------- events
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
            self._later("estimate", self._estimate_and_notify, ESTIMATE_DELAY)
        if self.autosave:
            self._later("autosave", self._autosave, AUTOSAVE_DELAY)

    def _estimate_and_notify(self) -> None:
        if self._background_estimate():
            return
        before = self.state.result
        if self.estimate(force=False) is not before:
            self._notify()

    def _later(self, key: str, fn, delay: float) -> None:
        """Run ``fn`` after ``delay`` s on the kernel's event loop, once per key, inside
        :meth:`deferring`; at once otherwise, or outside a kernel."""
        loop = jobs_module.kernel_loop() if self.defer else None
        if loop is None:
            fn()
            return
        old = self._scheduled.pop(key, None)
        if old is not None:
            old.cancel()

        def run():
            self._scheduled.pop(key, None)
            try:
                fn()
            except Exception as exc:  # a failure here must reach the user, not the kernel's log
                self.state.status = f"{key} failed: {exc}"

        self._scheduled[key] = loop.call_later(delay, run)

    @contextlib.contextmanager
    def deferring(self):
        """Within it (the canvas's event handlers), an edit's re-estimate and autosave run just
        after the handler, on the kernel's event loop, so that the redraw leaves first. Outside
        it, they run before an action returns (a script sees the new result at once)."""
        old, self.defer = self.defer, True
        try:
            yield self
        finally:
            self.defer = old

    def flush(self) -> None:
        """Run a pending estimate and autosave now."""
        for key, fn in (("estimate", self._estimate_and_notify), ("autosave", self._autosave)):
            h = self._scheduled.pop(key, None)
            if h is not None:
                h.cancel()
                fn()

    def _fail(self, exc: Exception) -> None:
        self.state.status = str(exc)

    def _say(self, msg: str) -> None:
        """Status after an edit: what was done, then what the re-estimate gave (now, or when
        the deferred estimate ends)."""
        note, self._estimate_note = self._estimate_note, ""
        self._said = "" if note else msg
        self.state.status = f"{msg} | {note}" if note else msg

    # ---------------------------------------------------------------- loading
    def load_pair(self, name_or_paths="corridor", *, with_matches: bool = True) -> bool:
        """Load a bundled pair by name, a pair folder, or two image files (path1, path2);
        its matches too unless ``with_matches=False``. False (and a status) on failure."""
        try:
            pair = explorer.load_pair(name_or_paths)
            ims = pair.load_images(max_size=self.max_size)
        except (ValueError, OSError) as exc:
            self._fail(exc)
            return False
        scales = (tuple(ims[0].scale), tuple(ims[1].scale))
        shown = pair.scaled(scales) if scales != ((1.0, 1.0), (1.0, 1.0)) else pair
        self.pair = shown
        st = self.state
        st.unobserve(self._on_revision, "revision")
        try:
            with st.hold_trait_notifications():
                st.pair_name = pair.name
                st.image1, st.image2 = (_to_uint8(im.pixels) for im in ims)
                st.image_sizes = (ims[0].size, ims[1].size)
                st.scales = scales
                st.K1, st.K2 = shown.K1, shown.K2
                st.x1, st.x2 = (shown.x1, shown.x2) if with_matches else (np.zeros((0, 2)), np.zeros((0, 2)))
                st.s1 = st.s2 = np.zeros((0, 4))
                st.pending = st.pending_segment = st.selection = st.hover = None
                st.result = None
            st.reset_history()
            self._fit_key = None
            if not self._explicit_session:
                self.session_path = default_session_path(pair.name)
            self.estimate(force=True)
            st.revision += 1
            self._notify()
        finally:
            st.observe(self._on_revision, "revision")
        (w1, h1), (w2, h2) = st.image_sizes
        st.status = f"loaded {pair.name}: {w1} x {h1} and {w2} x {h2} px, {st.n_matches} matches"
        if self.session_path is not None and self.session_path.is_file():
            st.status += f"; an autosaved session is at {self.session_path} (Open to restore it)"
        return True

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
        self._delete("match", index)

    def set_matches(self, x1, x2) -> None:
        """Replace every match by (N, 2) arrays x1 (image 1) and x2 (image 2), as one edit."""
        x1, x2 = np.asarray(x1, float).reshape(-1, 2), np.asarray(x2, float).reshape(-1, 2)
        if len(x1) != len(x2):
            return self._fail(ValueError(f"x1, x2: {len(x1)} and {len(x2)} points do not pair up"))
        self.state.edit(x1=x1, x2=x2, pending=None, selection=None)
        self._say(f"{len(x1)} matches set")

    def clear_matches(self) -> None:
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
        self._set_row("segment", index, side, segment)

    def delete_segment(self, index: int) -> None:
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
        if not self.state.undo():
            self.state.status = "nothing to undo"
        else:
            self._say("undone")

    def redo(self) -> None:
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
        key = self._current_key()
        if not force and self._same_key(key):
            return self.state.result
        self._fit_key = key
        return self._apply(self._fit())

    def _current_key(self) -> tuple:
        st = self.state
        keys = _FIT_KEYS if st.model == "homography" else tuple(k for k in _FIT_KEYS if k not in ("s1", "s2"))
        # arrays by identity (they are read-only: a change is a new array; holding them here
        # keeps their ids from being reused), settings by value
        return tuple(getattr(st, k) if k in ("x1", "x2", "s1", "s2") else repr(getattr(st, k)) for k in keys)

    def _same_key(self, key) -> bool:
        old = self._fit_key
        return (
            old is not None
            and len(old) == len(key)
            and all(a is b if isinstance(b, np.ndarray) else a == b for a, b in zip(old, key))
        )

    def _fit(self, progress=None, cancel=None):
        """The estimate of the current matches and settings (the package's call), or the
        failure a caller's mistake (too few matches, a bad option) gives."""
        st = self.state
        try:
            if st.model == "homography":
                kw = {}
                if st.n_segments:
                    kw = {"lines1": st.s1, "lines2": st.s2}
                x1, x2 = (st.x1, st.x2) if st.n_matches else (None, None)
                return explorer.estimate_homography(x1, x2, method=st.method, rng=0, **kw, **st.options)
            extra = {} if progress is None else {"progress": progress, "cancel": cancel}
            return explorer.estimate_fundamental(st.x1, st.x2, st.method, rng=0, **st.options, **extra)
        except (ValueError, TypeError) as exc:
            return EstimationFailure(st.method, str(exc))

    def _apply(self, result):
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

    def _background_estimate(self) -> bool:
        """In a kernel, a robust estimate of F (LMedS, RANSAC, ... with many samples can take
        seconds) runs as a job of ``self.jobs``: progress bar, Cancel, the UI stays live. A
        newer edit cancels the running estimate and starts again when it has stopped. Returns
        False when the estimate should run here and now instead."""
        st, jobs = self.state, self.jobs
        if (
            jobs is None
            or st.model != "fundamental"
            or st.method not in BACKGROUND_METHODS
            or jobs_module.kernel_loop() is None
        ):
            return False
        if jobs.running:
            if jobs.name != "estimate":
                return False  # another long job holds the worker: estimate here
            self._rerun = True
            jobs.cancel()
            return True
        key = self._current_key()
        if self._same_key(key):
            return True
        self._fit_key, self._rerun = key, False

        def done(result):
            if self._rerun:  # the matches changed while it ran: start again on the new ones
                self._fit_key = None
                self._estimate_and_notify()
            elif self._same_key(self._current_key()):
                self._apply(result)
                self._notify()

        return jobs.start("estimate", lambda progress, cancel: self._fit(progress, cancel), done)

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

    def epipolar_line(self, side: int, x: float, y: float):
        """The epipolar line (3,) in the other image of pixel (x, y) of image ``side``, by
        the current F (None without one)."""
        r = self.state.result
        if not r or not hasattr(r, "F"):
            return None
        return explorer.epipolar_lines(r.F, np.array([[x, y]]), from_image=int(side))[0]

    def epipoles(self):
        """Epipoles in pixels (e1, e2) of the current F (inf where at infinity), or None."""
        r = self.state.result
        if not r or not hasattr(r, "F"):
            return None
        return r.epipole_pixels

    # ---------------------------------------------------------------- matching
    def auto_match(self, method: str | None = None, *, replace: bool = True, **options) -> bool:
        """Match the points of the two shown images with a matcher of
        ``explorer.matching.POINT_MATCHERS``; replaces (or appends to) the matches in one edit."""
        from explorer.matching import match_points

        method = method or self.matcher
        self.matcher, self.matcher_options = method, dict(options)
        return self._matched("match", method, lambda a, b: match_points(a, b, method, **options), replace)

    def auto_match_segments(self, *, replace: bool = True, **options) -> bool:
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
        n1, n2, _cols, pend_name = _KINDS[kind]
        found = (m.x1, m.x2) if kind == "match" else (m.s1, m.s2)
        if not replace:
            found = (np.vstack([getattr(st, n1), found[0]]), np.vstack([getattr(st, n2), found[1]]))
        st.edit(**{n1: found[0], n2: found[1], pend_name: None}, selection=None)
        self._say(f"{what}: {len(m)} matches in {m.elapsed * 1e3:.0f} ms")
        return True

    def auto_match_text(self, method: str, text: str = "", *, replace: bool = True) -> bool:
        try:
            options = parse_options(text)
        except ValueError as exc:
            self._fail(exc)
            return False
        return self.auto_match(method, replace=replace, **options)

    def auto_match_segments_text(self, text: str = "", *, replace: bool = True) -> bool:
        try:
            options = parse_options(text)
        except ValueError as exc:
            self._fail(exc)
            return False
        return self.auto_match_segments(replace=replace, **options)

    # ----------------------------------------------------------------- session
    def save_session_as(self, path: str = "") -> Path | None:
        """Save to ``path`` (the session path when empty), which becomes the autosave file."""
        if path.strip():
            self.session_path, self._explicit_session = Path(path.strip()).expanduser(), True
        out = self.save_session()
        if out is not None:
            self.state.status = f"session saved to {out}"
        return out

    def open_session_from(self, path: str = "") -> bool:
        """Open ``path`` (the session path when empty); it becomes the autosave file."""
        p = Path(path.strip()).expanduser() if path.strip() else self.session_path
        ok = self.open_session(p)
        if ok:
            self.session_path, self._explicit_session = p, True
        return ok

    def session_dict(self) -> dict:
        """The session as a JSON-able dict: pair, matches and segments in pixels of the image
        files, settings, result summary."""
        st = self.state
        s1, s2 = st.scales
        pair = {"name": st.pair_name}
        if self.pair is not None and self.pair.folder is None:
            pair["images"] = [str(p) for p in self.pair.images]
        elif self.pair is not None:
            pair["folder"] = str(self.pair.folder)
        return {
            "format": SESSION_FORMAT,
            "version": SESSION_VERSION,
            "saved_at": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
            "pair": pair,
            "coordinates": "pixels of the image files, origin at the centre of the top-left pixel",
            "matches": {"x1": _file_pixels(st.x1, s1).tolist(), "x2": _file_pixels(st.x2, s2).tolist()},
            "segments": {"s1": _file_pixels(st.s1, s1).tolist(), "s2": _file_pixels(st.s2, s2).tolist()},
            "settings": {
                "model": st.model,
                "method": st.method,
                "options": st.options,
                "matcher": self.matcher,
                "matcher_options": self.matcher_options,
            },
            "result": result_summary(st.result),
        }

    def save_session(self, path=None) -> Path | None:
        """Write the session atomically to ``path`` (default: the session path); the file it
        replaces, if it was a good session, is kept as ``<path>.bak``."""
        path = Path(path) if path is not None else self.session_path
        if path is None:
            return None
        try:
            self._disk = write_session(path, self.session_dict(), self._disk)
        except OSError as exc:
            self._fail(OSError(f"cannot save the session to {path}: {exc}"))
            return None
        return path

    def _autosave(self) -> None:
        if self.session_path is not None and self.state.pair_name:
            self.save_session(self.session_path)

    def open_session(self, path=None) -> bool:
        """Read a session file and restore its matches, segments and settings (one undoable
        edit). A corrupt file changes nothing: the status says why, and where the last good
        copy (``<path>.bak``) is; that copy and the file itself are left in place."""
        path = Path(path) if path is not None else self.session_path
        st = self.state
        try:
            data = read_session(path)
        except SessionError as exc:
            self.state.status = str(exc)
            return False
        name = data["pair"].get("name")
        if name and st.pair_name and name != st.pair_name:
            self.state.status = f"session {path} is of pair {name!r}, not of {st.pair_name!r}: load that pair first"
            return False
        sc1, sc2 = st.scales
        m, s, cfg = data["matches"], data["segments"], data["settings"]
        st.edit(
            x1=_shown_pixels(np.asarray(m["x1"], float).reshape(-1, 2), sc1),
            x2=_shown_pixels(np.asarray(m["x2"], float).reshape(-1, 2), sc2),
            s1=_shown_pixels(np.asarray(s["s1"], float).reshape(-1, 4), sc1),
            s2=_shown_pixels(np.asarray(s["s2"], float).reshape(-1, 4), sc2),
            model=cfg.get("model", st.model),
            method=cfg.get("method", st.method),
            options=dict(cfg.get("options", {})),
            pending=None,
            pending_segment=None,
            selection=None,
        )
        self.matcher = cfg.get("matcher", self.matcher)
        self.matcher_options = dict(cfg.get("matcher_options", {}))
        self._say(f"opened session {path}: {st.n_matches} matches, {st.n_segments} segments")
        return True


def parse_options(text: str) -> dict:
    """``"threshold=1.0, max_iter=500, loss='huber'"`` -> dict; values are Python literals
    (a bare word is a string). ``ValueError`` on a malformed item."""
    import ast

    out = {}
    text = (text or "").strip()
    if not text:
        return out
    for item in re.split(r",(?![^\[\(]*[\]\)])", text):
        if not item.strip():
            continue
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key.isidentifier():
            raise ValueError(f"options: {item.strip()!r} is not key=value")
        value = value.strip()
        try:
            out[key] = ast.literal_eval(value)
        except (ValueError, SyntaxError):
            out[key] = value
    return out
