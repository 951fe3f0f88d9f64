"""What :func:`explorer.planar.grow_planes` returns: the planes found and the whole run."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from explorer.planar.growth_events import replay


@dataclass
class Plane:
    """A found plane: ``label`` (>= 1), ``H`` (3, 3) x2 ~ H x1 (unit norm), ``cov`` (8, 8)
    covariance of its Kalman state (a33 = 1, in the Hartley-normalized frames of the matches),
    ``H_cov`` (9, 9) the covariance of H.ravel() in pixels (first order, rank 8), ``members``
    (indices of matches, or of keypoint pairs in matching mode), ``decomposition`` and
    ``pruning`` when K1, K2 were given (the eight candidates and their verdicts)."""

    label: int
    H: np.ndarray
    cov: np.ndarray
    members: np.ndarray
    decomposition: object = None
    pruning: object = None
    segment_members: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    H_cov: np.ndarray | None = None


@dataclass
class PlaneGrowth:
    """Result of :func:`grow_planes`: per-match ``labels`` (0 = on no plane), ``planes``,
    the full ``events`` history, and for matching mode the found ``matches`` (K, 2) index
    pairs (keypoint of image 1, keypoint of image 2) with their plane in ``labels``."""

    mode: str
    labels: np.ndarray
    planes: list
    events: list
    elapsed: float
    matches: np.ndarray | None = None
    info: dict = field(default_factory=dict)
    line_labels: np.ndarray | None = None

    def __bool__(self) -> bool:
        return True

    def replay(self, k: int) -> dict:
        """The state after the first ``k`` events: current labels, the hypothesis being
        grown (id, support so far, its A) and the planes accepted so far. Indices in events
        run over the point matches, then the segment matches (``line_labels``)."""
        n_lines = 0 if self.line_labels is None else len(self.line_labels)
        return replay(self.events[:k], len(self.labels), n_lines)
