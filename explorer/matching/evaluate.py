"""Scoring matches against ground truth: precision, number correct, recall.

Ground truth is a function ``truth(x1) -> (x2_true (N, 2), valid (N,) bool)`` giving, for
points of image 1, where they truly are in image 2 (valid False where the point has no
visible correspondent). :func:`homography_truth` builds one from a homography and
:func:`planar_truth` from per-pixel plane labels and the plane homographies of a synthetic
pair.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class MatchScore:
    """How many matches are correct against a ground truth (:func:`score_matches`,
    :func:`score_segment_matches`); precision and recall in [0, 1], tolerance in pixels."""

    precision: float  # correct / matches (1.0 when there are no matches)
    n_correct: int
    n_matches: int
    recall: float | None  # correct / keypoints of image 1 that have a detectable true match
    tolerance: float


def homography_truth(H: np.ndarray, image_size2):
    """Ground truth of a pair related by x2 ~ H x1 (image 2 of size (w, h))."""
    w, h = image_size2

    def truth(x1):
        p = np.c_[x1, np.ones(len(x1))] @ H.T
        x2 = p[:, :2] / p[:, 2:3]
        ok = (p[:, 2] > 0) & (x2[:, 0] >= 0) & (x2[:, 0] <= w - 1) & (x2[:, 1] >= 0) & (x2[:, 1] <= h - 1)
        return x2, ok

    return truth


def planar_truth(labels1: np.ndarray, labels2: np.ndarray, homographies: dict):
    """Ground truth of a piecewise-planar pair: ``labels1``, ``labels2`` (H, W) plane labels
    of each image (0: none), ``homographies`` {label: H} mapping image 1 to image 2. A point
    is valid when its plane is the same at its true position in image 2 (not occluded)."""
    h2, w2 = labels2.shape

    def truth(x1):
        r = np.clip(np.rint(x1).astype(int), 0, [labels1.shape[1] - 1, labels1.shape[0] - 1])
        lab = labels1[r[:, 1], r[:, 0]]
        x2 = np.zeros_like(x1, dtype=float)
        ok = np.zeros(len(x1), bool)
        for k, H in homographies.items():
            m = lab == k
            if np.any(m):
                p = np.c_[x1[m], np.ones(m.sum())] @ H.T
                x2[m] = p[:, :2] / p[:, 2:3]
                ok[m] = p[:, 2] > 0
        inside = ok & (x2[:, 0] >= 0) & (x2[:, 0] <= w2 - 1) & (x2[:, 1] >= 0) & (x2[:, 1] <= h2 - 1)
        q = np.clip(np.rint(x2).astype(int), 0, [w2 - 1, h2 - 1])
        return x2, inside & (labels2[q[:, 1], q[:, 0]] == lab)

    return truth


def score_matches(matches, truth, *, tolerance: float = 3.0) -> MatchScore:
    """Precision, correct count and (when the matcher reports its keypoints in
    ``info['keypoints1']``, ``info['keypoints2']``) recall of :class:`PointMatches`."""
    x2t, ok = truth(matches.x1)
    correct = ok & (np.linalg.norm(matches.x2 - x2t, axis=1) <= tolerance)
    n = len(matches)
    recall = None
    k1, k2 = matches.info.get("keypoints1"), matches.info.get("keypoints2")
    if k1 is not None and k2 is not None and len(k1) and len(k2):
        t2, ok1 = truth(np.asarray(k1, float))
        d = np.linalg.norm(t2[:, None, :] - np.asarray(k2, float)[None], axis=2).min(axis=1) if ok1.any() else None
        possible = int(np.count_nonzero(ok1 & (d <= tolerance))) if d is not None else 0
        recall = float(correct.sum() / possible) if possible else None
    return MatchScore(float(correct.mean()) if n else 1.0, int(correct.sum()), n, recall, tolerance)


def segment_homographies(labels1: np.ndarray, labels2: np.ndarray, homographies: dict):
    """For segments of a piecewise-planar pair: ``f(s1 (N, 4)) -> (H (N, 3, 3), valid (N,))``,
    the homography of the plane under each segment's midpoint in image 1, valid when that
    plane is seen around the carried midpoint in image 2 (a 3 x 3 neighbourhood, so that
    segments on the edges where planes meet count)."""
    h1, w1 = labels1.shape
    h2, w2 = labels2.shape

    def f(s1):
        mid = 0.5 * (s1[:, :2] + s1[:, 2:])
        r = np.clip(np.rint(mid).astype(int), 0, [w1 - 1, h1 - 1])
        lab = labels1[r[:, 1], r[:, 0]]
        H = np.zeros((len(s1), 3, 3))
        ok = np.zeros(len(s1), bool)
        for k, Hk in homographies.items():
            m = lab == k
            H[m] = Hk
            if np.any(m):
                p = np.c_[mid[m], np.ones(m.sum())] @ Hk.T
                q = np.rint(p[:, :2] / p[:, 2:3]).astype(int)
                seen = np.zeros(m.sum(), bool)
                for dy in (-1, 0, 1):
                    for dx in (-1, 0, 1):
                        qq = np.clip(q + [dx, dy], 0, [w2 - 1, h2 - 1])
                        seen |= labels2[qq[:, 1], qq[:, 0]] == k
                inside = (q[:, 0] >= 0) & (q[:, 0] < w2) & (q[:, 1] >= 0) & (q[:, 1] < h2) & (p[:, 2] > 0)
                ok[m] = seen & inside
        return H, ok

    return f


def score_segment_matches(matches, homographies_of, *, tolerance: float = 2.0, min_overlap: float = 0.5) -> MatchScore:
    """Precision of :class:`SegmentMatches`. ``homographies_of(s1) -> (H (N, 3, 3), valid)``
    gives the true homography under each segment of image 1 (:func:`segment_homographies`,
    or ``lambda s: (np.broadcast_to(H, (len(s), 3, 3)), np.ones(len(s), bool))``). A match is
    correct when both endpoints of s1 carried by it lie within ``tolerance`` px of the line
    of s2 and the carried segment overlaps s2 by ``min_overlap`` of the shorter of the two
    (endpoints need not correspond). Matches without a valid truth count as wrong."""
    from explorer.matching.result import segments_to_lines

    s1, s2 = matches.s1, matches.s2
    H, ok = homographies_of(s1)
    pa = np.einsum("nij,nj->ni", H, np.c_[s1[:, :2], np.ones(len(s1))])
    pb = np.einsum("nij,nj->ni", H, np.c_[s1[:, 2:], np.ones(len(s1))])
    with np.errstate(divide="ignore", invalid="ignore"):
        a, b = pa[:, :2] / pa[:, 2:3], pb[:, :2] / pb[:, 2:3]
    ok = ok & np.all(np.isfinite(a), axis=1) & np.all(np.isfinite(b), axis=1)
    a, b = np.where(ok[:, None], a, 0.0), np.where(ok[:, None], b, 0.0)
    lines = segments_to_lines(s2)
    dist = np.maximum(
        np.abs(np.einsum("ij,ij->i", np.c_[a, np.ones(len(a))], lines)),
        np.abs(np.einsum("ij,ij->i", np.c_[b, np.ones(len(b))], lines)),
    )
    d = s2[:, 2:] - s2[:, :2]
    length = np.linalg.norm(d, axis=1)
    u = d / np.maximum(length, 1e-12)[:, None]
    ta, tb = np.einsum("ij,ij->i", a - s2[:, :2], u), np.einsum("ij,ij->i", b - s2[:, :2], u)
    lo, hi = np.minimum(ta, tb), np.maximum(ta, tb)
    overlap = np.clip(np.minimum(hi, length) - np.maximum(lo, 0.0), 0.0, None)
    shorter = np.maximum(np.minimum(hi - lo, length), 1e-12)
    correct = ok & (dist <= tolerance) & (overlap >= min_overlap * shorter)
    n = len(matches)
    return MatchScore(float(correct.mean()) if n else 1.0, int(correct.sum()), n, None, tolerance)


def misclassification(found: np.ndarray, truth: np.ndarray) -> float:
    """Share of matches whose found label (0 = outlier / no plane) differs from the true
    one after the best one-to-one assignment of found labels to true labels (the standard
    score of multi-structure fitting on AdelaideRMF)."""
    from scipy.optimize import linear_sum_assignment

    found, truth = np.asarray(found), np.asarray(truth)
    kf, kt = np.unique(found), np.unique(truth)
    C = np.array([[np.sum((found == f) & (truth == t)) for t in kt] for f in kf])
    r, c = linear_sum_assignment(-C)
    mapping = {kf[i]: kt[j] for i, j in zip(r, c, strict=True)}
    return float(np.mean(np.array([mapping.get(f, -1) for f in found]) != truth))
