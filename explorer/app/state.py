"""The app's evented state: what the user sees and edits, with no widgets in it.

:class:`AppState` is a ``traitlets.HasTraits``: panels and the canvas observe its traits,
the controller (:mod:`explorer.app.controller`) is the only code that changes them. Points
are pixels with the origin at the centre of the top-left pixel (docs/conventions.md); row i
of ``x1`` (image 1) matches row i of ``x2`` (image 2); segments are (M, 4) endpoints
(x_a, y_a, x_b, y_b), ``s1[i]`` matching ``s2[i]``.

Every edit goes through :meth:`AppState.edit`, which keeps a snapshot of the editable traits
(:data:`EDITABLE`) so that :meth:`AppState.undo` and :meth:`AppState.redo` restore them, and
bumps ``revision`` (observe it to react once per edit).
"""

from __future__ import annotations

import numpy as np
import traitlets

EDITABLE = ("x1", "x2", "s1", "s2", "pending", "pending_segment", "selection", "model", "method", "options")
MODELS = ("fundamental", "homography")
HISTORY_LIMIT = 500


class Array(traitlets.TraitType):
    """A read-only finite float64 array of shape (N, cols); notifies only when the values change."""

    info_text = "a finite (N, cols) float array"

    def __init__(self, cols: int, **kwargs):
        self.cols = cols
        super().__init__(default_value=_frozen(np.zeros((0, cols))), **kwargs)

    def validate(self, obj, value):
        """``value`` as a read-only float array (n, cols); a TraitError naming the trait for a non-finite one."""
        a = np.array(value, dtype=np.float64).reshape(-1, self.cols) if np.size(value) else np.zeros((0, self.cols))
        if not np.all(np.isfinite(a)):
            raise traitlets.TraitError(f"{self.name}: coordinates must be finite")
        return _frozen(a)

    def set(self, obj, value):
        """Set and notify only when the values change (not on an equal array)."""
        new = self._validate(obj, value)
        old = obj._trait_values.get(self.name, self.default_value)
        obj._trait_values[self.name] = new
        if not (old.shape == new.shape and np.array_equal(old, new)):
            obj._notify_trait(self.name, old, new)


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.float64)
    a.setflags(write=False)
    return a


class AppState(traitlets.HasTraits):
    """The pair, its matches and segments, the estimator settings and result, a status line.

    Traits
    ------
    pair_name : name of the loaded pair (two image files: "IMG_1.jpg + IMG_2.jpg").
    image1, image2 : (H, W) or (H, W, 3) uint8 arrays shown in the app (maybe downscaled).
    image_sizes : ((w1, h1), (w2, h2)) of those arrays; ``scales`` of each from its file.
    K1, K2 : (3, 3) intrinsics in the shown images' pixels, or None.
    x1, x2 : (N, 2) matched points; s1, s2 : (M, 4) matched segments.
    pending : None or (side, x, y): a point clicked in image ``side`` (1 or 2) awaiting its
        match in the other image. pending_segment : None or (side, xa, ya, xb, yb).
    selection : None or (kind, index), kind "match" or "segment".
    hover : None or (side, x, y), the pointer over an image (not part of the history).
    model : "fundamental" or "homography"; method, options : the estimator and its options.
    result : FundamentalResult, HomographyResult, EstimationFailure or None (not estimated).
    status : a sentence for the user (what happened, or why it could not).
    revision : bumped once per edit, undo and redo.
    """

    pair_name = traitlets.Unicode("")
    image1 = traitlets.Any(None)
    image2 = traitlets.Any(None)
    image_sizes = traitlets.Any(((0, 0), (0, 0)))
    scales = traitlets.Any(((1.0, 1.0), (1.0, 1.0)))
    K1 = traitlets.Any(None)
    K2 = traitlets.Any(None)
    x1 = Array(2)
    x2 = Array(2)
    s1 = Array(4)
    s2 = Array(4)
    pending = traitlets.Any(None)
    pending_segment = traitlets.Any(None)
    selection = traitlets.Any(None)
    hover = traitlets.Any(None)
    model = traitlets.Enum(MODELS, default_value="fundamental")
    method = traitlets.Unicode("usac")
    options = traitlets.Dict()
    result = traitlets.Any(None)
    status = traitlets.Unicode("")
    revision = traitlets.Int(0)
    can_undo = traitlets.Bool(False)
    can_redo = traitlets.Bool(False)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._undo: list[dict] = []
        self._redo: list[dict] = []

    @property
    def n_matches(self) -> int:
        """The number of point matches."""
        return int(self.x1.shape[0])

    @property
    def n_segments(self) -> int:
        """The number of segment matches."""
        return int(self.s1.shape[0])

    def snapshot(self) -> dict:
        """The editable traits (:data:`EDITABLE`) as a dict (arrays are read-only, so shared)."""
        return {k: getattr(self, k) for k in EDITABLE}

    def _apply(self, values: dict) -> None:
        with self.hold_trait_notifications():
            for k, val in values.items():
                setattr(self, k, val)
            self.can_undo = bool(self._undo)
            self.can_redo = bool(self._redo)
        self.revision += 1

    def edit(self, **changes) -> None:
        """Change editable traits as one undoable step; ``ValueError`` on a non-editable name."""
        bad = set(changes) - set(EDITABLE)
        if bad:
            raise ValueError(f"not editable: {sorted(bad)}; editable: {list(EDITABLE)}")
        self._undo.append(self.snapshot())
        del self._undo[:-HISTORY_LIMIT]
        self._redo.clear()
        self._apply(changes)

    def _step(self, source: list, target: list) -> bool:
        if not source:
            return False
        target.append(self.snapshot())
        self._apply(source.pop())
        return True

    def undo(self) -> bool:
        """Restore the state before the last edit; False when there is nothing to undo."""
        return self._step(self._undo, self._redo)

    def redo(self) -> bool:
        """Redo the last undone edit; False when there is nothing to redo."""
        return self._step(self._redo, self._undo)

    def reset_history(self) -> None:
        """Forget undo and redo (after loading another pair)."""
        self._undo.clear()
        self._redo.clear()
        self.can_undo = self.can_redo = False
