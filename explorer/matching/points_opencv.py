"""OpenCV point matchers: SIFT, ORB and AKAZE, with Lowe's ratio test and a mutual check.

The score of a match is 1 - d1/d2, with d1, d2 the descriptor distances to the best and
second-best candidate (higher is better; 0.2 is the ratio test at 0.8).
"""

from __future__ import annotations

import time

import cv2
import numpy as np

from explorer import _validate as v
from explorer.matching._image import to_gray_uint8
from explorer.matching.result import PointMatches

OPENCV_FEATURES = ("sift", "orb", "akaze")


def _detector(name: str, max_features: int):
    if name == "sift":
        return cv2.SIFT_create(nfeatures=max_features), cv2.NORM_L2
    if name == "orb":
        return cv2.ORB_create(nfeatures=max_features), cv2.NORM_HAMMING
    # AKAZE moved to the contrib module xfeatures2d in OpenCV 5
    create = getattr(cv2, "AKAZE_create", None) or cv2.xfeatures2d.AKAZE_create
    return create(), cv2.NORM_HAMMING


def _ratio_best(desc_a, desc_b, norm, ratio):
    """For each descriptor of a: index of its best match in b and 1 - d1/d2, or -1."""
    best = np.full(len(desc_a), -1)
    score = np.zeros(len(desc_a))
    if len(desc_a) == 0 or len(desc_b) < 2:
        return best, score
    knn = cv2.BFMatcher(norm).knnMatch(desc_a, desc_b, k=2)
    for m in knn:
        if len(m) == 2 and m[0].distance <= ratio * m[1].distance:
            best[m[0].queryIdx] = m[0].trainIdx
            score[m[0].queryIdx] = 1.0 - m[0].distance / max(m[1].distance, 1e-12)
    return best, score


def match_opencv(
    image1, image2, method: str = "sift", *, max_features: int = 4000, ratio: float = 0.8, mutual: bool = True
) -> PointMatches:
    """Detect, describe and match points between two images with OpenCV.

    image1, image2 : (H, W) or (H, W, 3) arrays (uint8, uint16 or float in [0, 1]).
    method : 'sift', 'orb' or 'akaze'. max_features : keypoints kept per image (SIFT, ORB).
    ratio : Lowe's ratio test threshold in (0, 1]. mutual : keep only matches that are
    also the best (passing the ratio test) from image 2 to image 1.
    Returns :class:`PointMatches` in pixels (origin at the centre of the top-left pixel),
    deterministic for the same input.
    """
    v.choice(method, "method", OPENCV_FEATURES)
    v.positive(max_features, "max_features", integer=True)
    if isinstance(ratio, bool) or not isinstance(ratio, (int, float)) or not 0 < ratio <= 1:
        raise ValueError(f"ratio must be in (0, 1], got {ratio!r}")
    g1, g2 = to_gray_uint8(image1, "image1"), to_gray_uint8(image2, "image2")
    t0 = time.perf_counter()
    det, norm = _detector(method, max_features)
    k1, d1 = det.detectAndCompute(g1, None)
    k2, d2 = det.detectAndCompute(g2, None)
    d1 = d1 if d1 is not None else np.zeros((0, 32), np.uint8)
    d2 = d2 if d2 is not None else np.zeros((0, 32), np.uint8)
    fwd, score = _ratio_best(d1, d2, norm, ratio)
    keep = fwd >= 0
    if mutual and np.any(keep):
        back, _ = _ratio_best(d2, d1, norm, ratio)
        keep &= back[np.maximum(fwd, 0)] == np.arange(len(fwd))
    idx = np.flatnonzero(keep)
    p1 = np.array([k1[i].pt for i in idx]).reshape(-1, 2)
    p2 = np.array([k2[fwd[i]].pt for i in idx]).reshape(-1, 2)
    return PointMatches(
        p1,
        p2,
        score[idx],
        method,
        time.perf_counter() - t0,
        (len(k1), len(k2)),
        {"max_features": max_features, "ratio": ratio, "mutual": mutual},
        {
            "score": "1 - d1/d2 (ratio test margin)",
            "keypoints1": np.array([k.pt for k in k1]).reshape(-1, 2),
            "keypoints2": np.array([k.pt for k in k2]).reshape(-1, 2),
        },
    )
