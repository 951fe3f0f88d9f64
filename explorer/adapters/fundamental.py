"""OpenCV's cv2.findFundamentalMat and kornia's RANSAC behind our result type.

Both libraries use our convention x2^T F x1 = 0 with (points1, points2) in pixels.
"""

from __future__ import annotations

import time

import numpy as np

from explorer import _validate as v
from explorer.failure import EstimationFailure
from explorer.geometry.epipolar import symmetric_residuals
from explorer.geometry.fundamental.result import FundamentalResult
from explorer.geometry.homogeneous import normalize_matrix

_CV2_FLAGS = {
    "opencv_8point": "FM_8POINT",
    "opencv_lmeds": "FM_LMEDS",
    "opencv_ransac": "FM_RANSAC",
    "opencv_magsac": "USAC_MAGSAC",
}
ANCHOR_METHODS = (*_CV2_FLAGS, "kornia_ransac")


def _result(name, F, inliers, x1, x2, t0, options, iterations=0):
    if F is None or np.shape(F) != (3, 3) or not np.all(np.isfinite(F)):
        return EstimationFailure(name, "the library returned no fundamental matrix", time.perf_counter() - t0)
    F = normalize_matrix(F)
    res = symmetric_residuals(F, x1, x2)
    return FundamentalResult(F, inliers, res, name, iterations, time.perf_counter() - t0, (), (F,), dict(options))


def _opencv(name, x1, x2, *, threshold=1.0, confidence=0.99, max_iter=10000, seed=None):
    import cv2

    flag = getattr(cv2, _CV2_FLAGS[name])
    t0 = time.perf_counter()
    if seed is not None:
        cv2.setRNGSeed(int(seed))
    if name == "opencv_8point":
        F, mask = cv2.findFundamentalMat(x1, x2, flag)
    else:
        F, mask = cv2.findFundamentalMat(x1, x2, flag, threshold, confidence, max_iter)
    if F is not None and F.shape != (3, 3):  # several solutions stacked: keep the first
        F = F[:3]
    inliers = np.ones(len(x1), bool) if mask is None else mask.ravel().astype(bool)
    opts = {"threshold": threshold, "confidence": confidence, "max_iter": max_iter}
    return _result(name, F, inliers, x1, x2, t0, opts)


def _kornia_ransac(x1, x2, *, threshold=1.0, confidence=0.99, max_iter=10, seed=None):
    import torch
    from kornia.geometry.ransac import RANSAC

    t0 = time.perf_counter()
    est = RANSAC("fundamental", inl_th=threshold, max_iter=max_iter, confidence=confidence, seed=seed)
    with torch.no_grad():
        F, inl = est(torch.from_numpy(x1), torch.from_numpy(x2))
    opts = {"threshold": threshold, "confidence": confidence, "max_iter": max_iter}
    return _result("kornia_ransac", F.double().numpy(), inl.numpy().astype(bool), x1, x2, t0, opts)


def estimate_fundamental_anchor(x1, x2, method: str, *, rng=None, **options):
    """Run an anchor library on (N, 2) pixel matches x1, x2; ``method`` in ANCHOR_METHODS.

    Options: ``threshold`` (pixels, the library's own residual: OpenCV's epipolar
    distance, kornia's Sampson error), ``confidence``, ``max_iter``. ``rng`` (an int)
    seeds OpenCV's global RNG or kornia's sampler.
    """
    v.choice(method, "method", ANCHOR_METHODS)
    x1, x2 = v.as_matches(x1, x2, min_count=8)
    allowed = {"threshold", "confidence", "max_iter"}
    for k in options:
        if k not in allowed:
            raise ValueError(f"unknown option {k!r} for {method!r}; allowed: {sorted(allowed)}")
    seed = None if rng is None else int(rng) if isinstance(rng, (int, np.integer)) else int(rng.integers(2**31))
    try:
        if method == "kornia_ransac":
            return _kornia_ransac(x1, x2, seed=seed, **options)
        return _opencv(method, x1, x2, seed=seed, **options)
    except Exception as exc:  # the library's own error on degenerate data becomes a failure
        if isinstance(exc, ValueError) and "must" in str(exc):
            raise
        return EstimationFailure(method, f"{type(exc).__name__}: {exc}")
