"""The tentative matches of a grouping run as batched Kalman measurements.

Point matches (eq. 17) and segment matches (the image-1 endpoint equations) in the
normalized frames of :class:`explorer.planar.growth_frames.Frames`, held as the batches of
:mod:`explorer.kalman.batch_equations`, whose Jacobians in a are computed once per run.
Indices run over the points, then the segments.
"""

from __future__ import annotations

import numpy as np

from explorer.kalman.batch_equations import PointBatch, SegmentBatch
from explorer.kalman.batch_filter import information_update, innovation_cov, mahalanobis, state_covariance


class MatchStore:
    """``points`` (a :class:`PointBatch` of the n point matches) and ``segments`` (a
    :class:`SegmentBatch`, or None); ``kind`` (K,) 0 point / 1 segment; ``pos`` (K, 2) where
    each lies in image 1 (a point, or a segment's midpoint) for the nearest-first order; the
    ``frames`` they are in.

    Parameters: frames; x1, x2 (n, 2) pixel point matches; s1, s2 (m, 4) pixel segment
    matches (endpoints need not correspond) or None."""

    def __init__(self, frames, x1, x2, s1=None, s2=None):
        self.frames = frames
        self.points = PointBatch(frames.n1(x1), frames.n2(x2), frames.lam)
        self.n_points = len(x1)
        self.segments, pos = None, [self.points.X1]
        if s1 is not None and len(s1):
            q = np.c_[frames.n1(s1[:, :2]), frames.n1(s1[:, 2:])]
            r = np.c_[frames.n2(s2[:, :2]), frames.n2(s2[:, 2:])]
            self.segments = SegmentBatch(q, r, frames.segment_lam)
            pos.append(0.5 * (q[:, :2] + q[:, 2:]))
        self.pos = np.concatenate(pos)
        self.kind = (np.arange(len(self.pos)) >= self.n_points).astype(int)
        self._P = self._S = None

    def __len__(self):
        return len(self.pos)

    def linearized(self, a, idx):
        """(f (K, 2), M (K, 2, 8), W (K, 2, 2)) of the matches ``idx`` at the state a."""
        if self._points_only(idx):
            return _gathered(self.points, a, idx)
        f, M, W = np.zeros((len(idx), 2)), np.zeros((len(idx), 2, 8)), np.zeros((len(idx), 2, 2))
        pt = idx < self.n_points
        for mask, batch, rows in ((pt, self.points, idx[pt]), (~pt, self.segments, idx[~pt] - self.n_points)):
            f[mask], M[mask], W[mask] = _gathered(batch, a, rows)
        return f, M, W

    def covariance(self, P):
        """S = P^-1, kept for the last P (a state's information is never changed in place)."""
        if P is not self._P:
            self._P, self._S = P, state_covariance(P)
        return self._S

    def _points_only(self, idx):
        return self.segments is None or np.all(idx < self.n_points)

    def jacobian(self, idx):
        """M = df/da (K, 2, 8) of the matches ``idx`` (it does not depend on the state)."""
        if self._points_only(idx):
            return self.points.M[idx]
        M, pt = np.zeros((len(idx), 2, 8)), idx < self.n_points
        M[pt], M[~pt] = self.points.M[idx[pt]], self.segments.M[idx[~pt] - self.n_points]
        return M

    def predicted(self, a, P, idx):
        """(f (K, 2), W (K, 2, 2), d (K,)) of the matches ``idx`` under (a, P^-1): residuals,
        measurement-noise covariances and Mahalanobis distances of eq. (28), with the
        innovation covariance W + M S M^T in closed form for point matches."""
        if self._points_only(idx):
            f, W, Q = self.points.predicted(a, self.covariance(P), idx)
        else:
            f, M, W = self.linearized(a, idx)
            Q = innovation_cov(M, W, self.covariance(P))
        return f, W, mahalanobis(f, Q)

    def distances(self, a, P, idx):
        """Mahalanobis distances (K,) of eq. (28) of the matches ``idx`` under (a, P^-1)."""
        return self.predicted(a, P, idx)[2]

    def noise_distances(self, a, idx):
        """Mahalanobis distances (K,) of the matches ``idx`` under the measurement noise alone,
        f^T W^-1 f (the state taken as exact): chi-square with 2 dof for a match on the plane
        of a, whatever the state's own covariance (a poorly determined state, whose wide
        covariance would let every match through eq. 28's gate, is judged like a good one)."""
        if self._points_only(idx):
            return mahalanobis(self.points.residuals(a, idx), self.points.noise_cov(a, idx))
        f, _, W = self.linearized(a, idx)
        return mahalanobis(f, W)

    def refit(self, a, idx, rounds=2):
        """(a', P') of the matches ``idx`` alone: the information update (eq. 26) of a weak prior
        (P = 1e-8 I) at a, relinearized ``rounds`` times (least squares on the matches)."""
        P = np.eye(8) * 1e-8
        for _ in range(rounds):
            a, P = self.update(a, np.eye(8) * 1e-8, idx)
        return a, P

    def update(self, a, P, idx):
        """The information update (eq. 26) of (a, P) with the matches ``idx``: (a', P')."""
        return information_update(a, P, *self.linearized(a, idx))


def _gathered(batch, a, idx):
    """(f, M, W) of the rows ``idx`` of a batch, each row gathered once."""
    M = batch.M[idx]
    return M @ a + batch.c[idx], M, batch.noise_cov(a, idx)
