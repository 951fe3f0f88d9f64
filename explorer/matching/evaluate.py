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
