"""Data that cannot determine F (review section 5.2), detected before and after estimation."""

from __future__ import annotations

import numpy as np

from explorer.geometry.epipolar import symmetric_residuals
from explorer.geometry.fundamental.design import design_matrix, normalization, sharing_normalization
from explorer.geometry.fundamental.linear import eigen_solution
from explorer.geometry.plane_search import plane_support
from explorer.robust.losses import median

# A homography explaining at least this share of the inliers makes F undetermined ...
DEGENERATE_SHARE = 0.95
# ... and at least this share earns a warning.
WARN_SHARE = 0.6


def _spread(x: np.ndarray) -> tuple[float, float]:
    c = x - x.mean(axis=0)
    s = np.linalg.svd(c, compute_uv=False) if len(x) > 1 else np.zeros(2)
    return float(s[0]), float(s[1]) if s.size > 1 else 0.0


def _clearly_spread(x: np.ndarray, centred=None) -> bool:
    """True when the (N, 2) points are certainly not coincident, collinear, or collinear but
    for one, judged from their 2 x 2 scatter S (a few microseconds; the exact tests of
    :func:`configuration_problem` run otherwise). det(S) / tr(S)^2 bounds the ratio of the
    singular values squared from below, and removing point k leaves the scatter
    S - n / (n - 1) d_k d_k^T (d_k its offset from the centroid), of determinant
    det(S) - n / (n - 1) d_k^T adj(S) d_k: both above 1e-8 tr(S)^2 put every spread ratio
    above 1e-4, far from the exact tests' 1e-9 and from the rounding of S. ``centred``:
    (d (2, N), s) the points' offsets from their centroid times s (a Hartley normalization),
    when known."""
    n = x.shape[0]
    if n < 4:
        return False
    if centred is None:
        d, s = np.array(x.T, order="C"), 1.0  # (2, N): contiguous coordinate rows
        d -= (d.sum(axis=1) / n)[:, None]
    else:
        d, s = centred
    (a, b), (_, c) = d @ d.T  # the scatter of the offsets as given (s^2 times the pixels')
    tr, det = a + c, a * c - b * b
    scale = 1.0 + float(np.abs(x).max())
    if not (tr > 1e-10 * (s * scale) ** 2 and det > 1e-8 * tr * tr):
        return False
    u, v = d
    q = (c * u - (2.0 * b) * v) * u + (a * v) * v  # d_k^T adj(S) d_k
    return bool(det - n / (n - 1.0) * float(q.max()) > 1e-8 * tr * tr)


def configuration_problem(x1: np.ndarray, x2: np.ndarray, norm=None) -> str | None:
    """A reason string when the points alone rule out an estimate of F, else None. ``norm``:
    the :class:`~explorer.geometry.fundamental.design.Normalization` of (x1, x2) if known."""
    centred = (None, None) if norm is None else ((norm.x1.T, norm.T1[0, 0]), (norm.x2.T, norm.T2[0, 0]))
    for name, x, c in (("image 1", x1, centred[0]), ("image 2", x2, centred[1])):
        if _clearly_spread(x, c):
            continue
        big, small = _spread(x)
        scale = 1.0 + float(np.abs(x).max(initial=0.0))
        if big <= 1e-9 * scale:
            return f"all points of {name} coincide"
        if small <= 1e-9 * big:
            return f"the points of {name} are collinear"
        if _collinear_but_one(x, big):
            return f"the points of {name} are collinear but for one, which leaves F undetermined"
    return None


def _collinear_but_one(x: np.ndarray, big: float) -> bool:
    """All points of ``x`` (N, 2) but the one farthest from their total-least-squares line
    lie on one line (within 1e-9 of the spread)."""
    if len(x) < 4:
        return False
    c = x - x.mean(axis=0)
    normal = np.linalg.svd(c, full_matrices=False)[2][1]
    rest = np.delete(x, int(np.argmax(np.abs(c @ normal))), axis=0)
    return _spread(rest)[1] <= 1e-9 * big


def noise_threshold(x1, x2) -> float:
    """A pixel tolerance for 'explained by a homography', from the residuals of the
    normalized 8-point F (independent of the method being checked).

    With noise sigma on each coordinate, a point-to-epipolar-line residual is about
    |N(0, 2 sigma^2)| (median 0.95 sigma) while a transfer error |x2 - H x1| is Rayleigh
    with scale sqrt(2) sigma (95 % quantile 3.5 sigma): 3.6 medians. On data that really
    are explained by a homography, F also fits part of the noise, which shrinks its
    residuals; 5 medians (at least 0.5 px) keeps the 95 % quantile inside."""
    norm = normalization(x1, x2)  # the plane search's, inside dominant_plane
    F = norm.denormalize(eigen_solution(design_matrix(norm.x1, norm.x2)))
    return max(5.0 * median(symmetric_residuals(F, x1, x2)), 0.5)


def dominant_plane(x1, x2, inliers, rng):
    """(plane (N,) bool, threshold px): the inliers that the homography of the largest
    support among them transfers within :func:`noise_threshold`; all False (and threshold
    0) with fewer than 8 inliers. The search (:func:`explorer.geometry.plane_search.plane_support`)
    finds a plane of :data:`WARN_SHARE` of the inliers or more with confidence 0.999 and
    stops as soon as its best plane makes more samples pointless."""
    idx = np.flatnonzero(inliers)
    plane = np.zeros(len(x1), bool)
    if idx.size < 8:
        return plane, 0.0
    a, b = x1[idx], x2[idx]
    with sharing_normalization(a, b):  # one Hartley normalization of the inliers for both
        threshold = noise_threshold(a, b)
        plane[idx[plane_support(a, b, threshold, rng, min_share=WARN_SHARE).mask]] = True
    return plane, threshold


def planar_degeneracy(x1, x2, inliers, rng, plane=None):
    """(failure_reason | None, warning | None, share) for a homography that explains the
    inliers: a plane or a pure rotation (review 5.2), where F is not determined.
    ``plane``: a (plane, threshold) of :func:`dominant_plane` already computed."""
    idx = np.flatnonzero(inliers)
    if idx.size < 8:
        return None, None, 0.0
    support, threshold = plane if plane is not None else dominant_plane(x1, x2, inliers, rng)
    share = float(support[idx].mean())
    msg = (
        f"one homography explains {100 * share:.0f}% of the {idx.size} inlier matches "
        f"(within {threshold:.2g} px): the scene is planar or the camera only rotated"
    )
    if share >= DEGENERATE_SHARE:
        return msg + ", so F is not determined (review section 5.2)", None, share
    if share >= WARN_SHARE:
        return None, msg + "; F rests on the few matches off that plane", share
    return None, None, share
