"""What :func:`explorer.kalman.homography.kalman_homography` returns: the estimate and its records."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from explorer.failure import EstimationSuccess

METHOD = "kalman_homography"


@dataclass(frozen=True, eq=False)
class MatchRecord:
    """What the filter did with one primitive.

    Attributes
    ----------
    kind : str
        "point" or "line".
    index : int
        Its index in its input array.
    accepted : bool
        Whether the filter used it.
    distance : float
        The Mahalanobis distance (eq. 28) before its update.
    dof : int
        Its degrees of freedom (0 while the state was still undetermined).
    """

    kind: str
    index: int
    accepted: bool
    distance: float
    dof: int


@dataclass(frozen=True, eq=False)
class KalmanHomographyResult(EstimationSuccess):
    """A successful Kalman estimate of the collineation (truthy).

    Attributes
    ----------
    A : (3, 3)  x2 ~ A x1, unit Frobenius norm and the sign rule (``H`` is an alias).
    params : (8,) or None  a = (a11 ... a32) of A / a33 in pixels (None if a33 = 0).
    cov_params : (8, 8) or None  covariance of ``params``.
    cov_A : (9, 9)  covariance of A.ravel() (rank 8, tangent to the unit sphere).
    records : tuple of :class:`MatchRecord`, points first, then lines, in filter order.
    point_inliers : (N,) bool, line_inliers : (L,) bool  the accepted primitives.
    n_used : int  number of primitives used.
    updates : tuple of :class:`UpdateRecord`  the filter steps, in the normalized frame.
    a_normalized, S_normalized : (8,), (8, 8)  state and covariance in that frame.
    T1, T2 : (3, 3)  its Hartley transforms (x' = T x; A = T2^-1 A' T1).
    """

    A: np.ndarray
    params: np.ndarray | None
    cov_params: np.ndarray | None
    cov_A: np.ndarray
    records: tuple
    point_inliers: np.ndarray
    line_inliers: np.ndarray
    n_used: int
    updates: tuple
    a_normalized: np.ndarray
    S_normalized: np.ndarray
    T1: np.ndarray
    T2: np.ndarray
    elapsed: float = 0.0
    method: str = METHOD
    warnings: tuple = ()

    @property
    def H(self) -> np.ndarray:
        """The collineation (3, 3), the same as ``A``."""
        return self.A

    @property
    def n_rejected(self) -> int:
        """The number of primitives the gate rejected."""
        return len(self.records) - self.n_used
