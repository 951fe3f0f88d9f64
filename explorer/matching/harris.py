"""Harris corners matched by correlation, the matching stage of Zhang, Deriche, Faugeras and
Luong (1995), "A robust technique for matching two uncalibrated images through the recovery
of the unknown epipolar geometry", before any geometry is estimated.

Corners are detected in both images with the Harris measure (k = 0.04) and refined to
sub-pixel precision. A corner ``m1`` of image 1 and a corner ``m2`` of image 2 are
candidates when ``m2`` lies in the square search window of half-size ``max_disparity``
around ``m1``. Candidates are scored by the zero-normalized cross-correlation (ZNCC) of the
(2w+1) x (2w+1) grey windows around them, sampled bilinearly at the sub-pixel positions. A
pair is kept when its ZNCC reaches ``min_zncc`` and each corner is the best candidate of the
other (mutual best); optionally the second-best candidate must score clearly lower.

Pixels have their origin at the centre of the top-left pixel, x right, y down
(docs/conventions.md). The score of a match is its ZNCC in [-1, 1] (higher is better).
"""

from __future__ import annotations

import numbers
import time

import cv2
import numpy as np

from explorer import _validate as v
from explorer.matching._image import to_gray_uint8
from explorer.matching.result import PointMatches

_BLOCK = 1 << 20  # entries of the ZNCC matrix computed at once (8 MiB of float64)


def _check_options(max_corners, quality, min_distance, window, max_disparity, min_zncc, uniqueness):
    v.positive(max_corners, "max_corners", integer=True)
    v.probability(quality, "quality")
    v.positive(min_distance, "min_distance", allow_zero=True)
    v.positive(window, "window", integer=True)
    if max_disparity is not None:
        v.positive(max_disparity, "max_disparity")
    if isinstance(min_zncc, bool) or not isinstance(min_zncc, numbers.Real) or not -1 <= min_zncc <= 1:
        raise ValueError(f"min_zncc must be a number in [-1, 1], got {min_zncc!r}")
    if uniqueness is not None and (
        isinstance(uniqueness, bool) or not isinstance(uniqueness, numbers.Real) or not 0 < uniqueness <= 1
    ):
        raise ValueError(f"uniqueness must be None or a number in (0, 1], got {uniqueness!r}")


def harris_corners(gray: np.ndarray, max_corners: int, quality: float, min_distance: float) -> np.ndarray:
    """Harris corners of a grey image, refined to sub-pixel precision.

    Parameters
    ----------
    gray : (H, W) ndarray of uint8
        The grey image.
    max_corners : int
        Most corners kept (the strongest), as in ``cv2.goodFeaturesToTrack``.
    quality : float
        The weakest corner's Harris response relative to the strongest, in (0, 1).
    min_distance : float
        Minimum distance between two corners, in pixels.

    Returns
    -------
    (N, 2) ndarray of float64
        Corners (x, y) in pixels, origin at the centre of the top-left pixel, strongest
        first.
    """
    c = cv2.goodFeaturesToTrack(
        gray, int(max_corners), float(quality), float(min_distance), blockSize=3, useHarrisDetector=True, k=0.04
    )
    if c is None or len(c) == 0:
        return np.zeros((0, 2))
    half = min(5, (min(gray.shape) - 5) // 2)  # cornerSubPix needs an image of 2 half + 5 pixels
    if half >= 1:
        criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 30, 0.01)
        c = cv2.cornerSubPix(gray, np.ascontiguousarray(c, np.float32), (half, half), (-1, -1), criteria)
    return c.reshape(-1, 2).astype(np.float64)


def zncc_windows(gray: np.ndarray, points: np.ndarray, w: int) -> np.ndarray:
    """Zero-mean, unit-norm grey windows around sub-pixel points, as rows.

    Parameters
    ----------
    gray : (H, W) ndarray of uint8
        The grey image.
    points : (N, 2) array_like
        Window centres (x, y) in pixels, origin at the centre of the top-left pixel.
    w : int
        Half-size; each window is (2w+1) x (2w+1), sampled bilinearly (the image is
        mirrored beyond its border).

    Returns
    -------
    (N, (2w+1)^2) ndarray of float64
        The windows as rows; the dot product of two rows is their ZNCC. A flat window is
        all zeros, so its ZNCC with anything is 0.
    """
    pad = w + 2
    img = cv2.copyMakeBorder(gray, pad, pad, pad, pad, cv2.BORDER_REFLECT_101).astype(np.float64)
    p = np.clip(np.asarray(points, np.float64).reshape(-1, 2), -1.0, [gray.shape[1], gray.shape[0]]) + pad
    base = np.floor(p).astype(np.intp)
    fx, fy = (p - base).T
    d = np.arange(-w, w + 1)
    xs = base[:, 0, None, None] + d[None, None, :]  # (N, 1, 2w+1)
    ys = base[:, 1, None, None] + d[None, :, None]  # (N, 2w+1, 1)
    fx, fy = fx[:, None, None], fy[:, None, None]
    win = (1 - fy) * ((1 - fx) * img[ys, xs] + fx * img[ys, xs + 1]) + fy * (
        (1 - fx) * img[ys + 1, xs] + fx * img[ys + 1, xs + 1]
    )
    win = win.reshape(len(p), (2 * w + 1) ** 2)
    win -= win.mean(axis=1, keepdims=True)
    norm = np.linalg.norm(win, axis=1, keepdims=True)
    return np.divide(win, norm, out=np.zeros_like(win), where=norm > 1e-6 * win.shape[1])


def _best_pairs(c1, c2, f1, f2, max_disparity):
    """Row-wise best and second-best ZNCC among candidates, and column-wise best, by blocks.

    Returns (best_j, best, second, col_best_i, col_best) with -inf where no candidate."""
    n1, n2 = len(c1), len(c2)
    best_j = np.full(n1, -1)
    best = np.full(n1, -np.inf)
    second = np.full(n1, -np.inf)
    col_i = np.full(n2, -1)
    col_best = np.full(n2, -np.inf)
    step = max(1, _BLOCK // max(n2, 1))
    for s in range(0, n1 if n2 >= 1 else 0, step):
        z = f1[s : s + step] @ f2.T
        far = np.abs(c1[s : s + step, None, :] - c2[None, :, :]).max(axis=2) > max_disparity
        z[far] = -np.inf
        rows = np.arange(len(z))
        j = np.argmax(z, axis=1)
        best[s : s + step], best_j[s : s + step] = z[rows, j], j
        z[rows, j] = -np.inf
        second[s : s + step] = z.max(axis=1) if n2 > 1 else -np.inf
        z[rows, j] = best[s : s + step]
        i = np.argmax(z, axis=0)
        zi = z[i, np.arange(n2)]
        better = zi > col_best  # strict: the first block wins ties, as argmax does within a block
        col_best[better], col_i[better] = zi[better], i[better] + s
    return best_j, best, second, col_i, col_best


def match_harris(
    image1,
    image2,
    *,
    max_corners: int = 1000,
    quality: float = 0.01,
    min_distance: float = 5,
    window: int = 7,
    max_disparity: float | None = None,
    min_zncc: float = 0.8,
    uniqueness: float | None = None,
) -> PointMatches:
    """Match Harris corners of two images by ZNCC, keeping mutual best pairs.

    Parameters
    ----------
    image1, image2 : (H, W) or (H, W, 3|4) ndarray
        The two images, uint8, uint16 or float in [0, 1] (colour is turned grey).
    max_corners : int
        Corners kept per image (the strongest Harris responses), > 0.
    quality : float
        The weakest corner's Harris response relative to the strongest, in (0, 1).
    min_distance : float
        Minimum distance between two corners of one image, in pixels, >= 0.
    window : int
        Half-size w of the (2w+1) x (2w+1) correlation window, > 0.
    max_disparity : float, optional
        Half-size in pixels of the square search window around a corner's position, in
        image 2 (|dx| and |dy| at most this). ``None``: 1/8 of the diagonal of image 1.
    min_zncc : float
        The lowest ZNCC of a kept match, in [-1, 1].
    uniqueness : float, optional
        ``None`` (off) or a number in (0, 1]: a match is also dropped when the second-best
        candidate of its image-1 corner has a ZNCC above ``uniqueness`` times the best one.

    Returns
    -------
    PointMatches
        ``x1``, ``x2`` (N, 2) pixels (origin at the centre of the top-left pixel), ``scores``
        the ZNCC (N,), method ``"harris_zncc"``, ``n_keypoints`` the corner counts. Rows are
        in the order of the image-1 corners (strongest first). Deterministic.

    Raises
    ------
    ValueError
        For a bad image or option, naming the parameter.
    """
    _check_options(max_corners, quality, min_distance, window, max_disparity, min_zncc, uniqueness)
    g1, g2 = to_gray_uint8(image1, "image1"), to_gray_uint8(image2, "image2")
    t0 = time.perf_counter()
    if max_disparity is None:
        max_disparity = float(np.hypot(*g1.shape)) / 8.0
    c1 = harris_corners(g1, max_corners, quality, min_distance)
    c2 = harris_corners(g2, max_corners, quality, min_distance)
    f1, f2 = zncc_windows(g1, c1, window), zncc_windows(g2, c2, window)
    best_j, best, second, col_i, _ = _best_pairs(c1, c2, f1, f2, max_disparity)
    keep = (best_j >= 0) & (best >= min_zncc)
    if len(c2):
        keep &= col_i[np.maximum(best_j, 0)] == np.arange(len(c1))
    if uniqueness is not None:
        keep &= ~(second > uniqueness * best)
    idx = np.flatnonzero(keep)
    options = {
        "max_corners": max_corners,
        "quality": quality,
        "min_distance": min_distance,
        "window": window,
        "max_disparity": float(max_disparity),
        "min_zncc": min_zncc,
        "uniqueness": uniqueness,
    }
    return PointMatches(
        c1[idx],
        c2[best_j[idx]],
        best[idx],
        "harris_zncc",
        time.perf_counter() - t0,
        (len(c1), len(c2)),
        options,
        {"score": "ZNCC of the (2w+1)x(2w+1) grey windows, in [-1, 1]", "keypoints1": c1, "keypoints2": c2},
    )
