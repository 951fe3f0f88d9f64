"""Epipolar lines, epipoles and residuals, in our convention x2^T F x1 = 0.

F maps a point x1 of image 1 to its epipolar line l2 = F x1 in image 2, and x2 to
l1 = F^T x2 in image 1. (The review writes m^T F m' = 0: its F is our F^T.) All distances
are in pixels of the image the point lives in.
"""

from __future__ import annotations

import numpy as np

from explorer.geometry.fundamental.design import svd3
from explorer.geometry.homogeneous import to_homogeneous


def epipolar_lines(F: np.ndarray, x: np.ndarray, *, from_image: int = 1) -> np.ndarray:
    """Epipolar lines (N, 3), a x + b y + c = 0, of (N, 2) points.

    ``from_image=1``: lines in image 2 of points of image 1 (F x1);
    ``from_image=2``: lines in image 1 of points of image 2 (F^T x2).
    Lines are scaled so that a^2 + b^2 = 1 where possible.
    """
    M = F if from_image == 1 else F.T
    lines = to_homogeneous(x) @ M.T
    n = np.hypot(lines[:, 0], lines[:, 1])
    return lines / np.where(n > 0, n, 1.0)[:, None]


def epipoles(F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Homogeneous unit epipoles (e1, e2): F e1 = 0 (image 1) and F^T e2 = 0 (image 2)."""
    big = np.abs(F).max()
    M = F / big if big > 0 else F
    U, _, Vt = svd3(M) if M.shape == (3, 3) and np.isfinite(M).all() else np.linalg.svd(M)  # svd3: the same bits
    return Vt[-1], U[:, -1]


def epipole_pixels(e: np.ndarray) -> np.ndarray:
    """Pixel position (2,) of a homogeneous epipole; +/-inf components when at infinity."""
    if abs(e[2]) < 1e-15 * np.linalg.norm(e):
        return np.where(np.abs(e[:2]) > 0, np.copysign(np.inf, e[:2]), 0.0)
    return e[:2] / e[2]


def algebraic_residuals(F: np.ndarray, x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """x2^T F x1 for each match (N,)."""
    return np.einsum("ij,ij->i", to_homogeneous(x2) @ F, to_homogeneous(x1))


def _line_terms(F, x1, x2):
    h1, h2 = to_homogeneous(x1), to_homogeneous(x2)
    l2 = h1 @ F.T  # lines in image 2
    l1 = h2 @ F  # lines in image 1
    r = np.einsum("ij,ij->i", l2, h2)
    return r, l1, l2


def epipolar_distances(F: np.ndarray, x1: np.ndarray, x2: np.ndarray):
    """Signed point-to-epipolar-line distances of matches (review eq. 14).

    Parameters
    ----------
    F : (3, 3) ndarray
        Fundamental matrix, x2^T F x1 = 0.
    x1, x2 : (N, 2) ndarray
        Matches in pixels.

    Returns
    -------
    d1 : (N,) ndarray
        Distance in pixels from x1 to its epipolar line F^T x2 in image 1.
    d2 : (N,) ndarray
        Distance in pixels from x2 to its epipolar line F x1 in image 2. A match whose line
        is undefined (point at the epipole) gets the distance 0.
    """
    x1t, x2t = x1.T, x2.T  # (2, N) views: the lines' coordinates as contiguous rows
    l2 = F[:, :2] @ x1t + F[:, 2:]  # (3, N) lines in image 2
    l1 = F[:2, :].T @ x2t + F[2:, :].T  # (3, N) lines in image 1
    r = l2[0] * x2t[0] + l2[1] * x2t[1] + l2[2]
    return _fast_ratio(r, _norm2(l1), l1), _fast_ratio(r, _norm2(l2), l2)


def _norm2(lines):
    """|(a, b)| of lines (3, N): sqrt(a^2 + b^2), or hypot where the squares overflow."""
    with np.errstate(over="ignore"):
        n = np.sqrt(lines[0] * lines[0] + lines[1] * lines[1])
    return n if np.isfinite(n).all() else np.hypot(lines[0], lines[1])


def _fast_ratio(r, n, lines):
    """:func:`_safe_ratio` for lines (3, N): r / n directly when every normal is clearly
    nonzero and every ratio finite (the common case), else the guarded ratio."""
    big = float(np.abs(lines).max(initial=0.0))
    if n.size and float(n.min()) > 1e-12 * big:
        with np.errstate(over="ignore"):
            out = r / n
        if np.isfinite(out).all():
            return out
    return _safe_ratio(r, n, lines.T)


def _safe_ratio(r, n, lines):
    """r / n, and 0 where the line's normal (a, b) vanishes next to the line itself: the
    point sits at the epipole and its epipolar line is undefined."""
    ok = n > 1e-12 * np.abs(lines).max(axis=1)
    with np.errstate(over="ignore"):
        out = np.divide(r, n, out=np.zeros_like(r), where=ok)
    return np.where(np.isfinite(out), out, 0.0)


def symmetric_residuals(F: np.ndarray, x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """Per-match RMS of the two point-to-epipolar-line distances, sqrt((d1^2 + d2^2)/2), px.

    The RMS column of the review's Table 1 is sqrt(mean(residual^2)) of these.
    """
    d1, d2 = epipolar_distances(F, x1, x2)
    return np.hypot(d1, d2) * np.sqrt(0.5)  # hypot: no overflow for distances near 1e154


def sampson_residuals(F: np.ndarray, x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """Signed gradient-weighted (Sampson) residuals f_i / g_i of review section 3.5, px."""
    r, l1, l2 = _line_terms(F, x1, x2)
    g = np.sqrt(l1[:, 0] ** 2 + l1[:, 1] ** 2 + l2[:, 0] ** 2 + l2[:, 1] ** 2)
    return _safe_ratio(r, g, np.concatenate([l1, l2], axis=1))


def rms(residuals: np.ndarray) -> float:
    """Root mean square of a residual vector (0.0 for an empty one), scaled by its largest
    entry so that residuals near 1e154 do not overflow their squares (inf if one is inf)."""
    if not residuals.size:
        return 0.0
    big = float(np.max(np.abs(residuals)))
    if not 0.0 < big < np.inf:
        return big
    return big * float(np.sqrt(np.mean((residuals / big) ** 2)))


def batch_squared_distances(
    Fs: np.ndarray, x1h: np.ndarray, x2h: np.ndarray, kind: str = "symmetric", *, scales=(1.0, 1.0), dtype=np.float64
) -> np.ndarray:
    """Squared residuals (M, N) of N homogeneous matches under M matrices Fs (M, 3, 3).

    ``symmetric``: d1^2 + d2^2 (the LMedS residual of review 3.7.2);
    ``sampson``: (x2^T F x1)^2 / (l1^2 + l2^2 + l1'^2 + l2'^2) (review 3.5).
    ``scales`` = (s1, s2): when the points and Fs are Hartley-normalized (x = T x_pixel with
    scale s), the line gradients are divided by s to give pixel distances. Written as five
    matrix products so that BLAS does the work for many models at once; ``dtype`` float32
    halves the memory traffic when ranking many models (use it on normalized data only).
    """
    return distances_from_basis(Fs, distance_basis(x1h, x2h, dtype), kind, scales=scales)


def distance_basis(x1h: np.ndarray, x2h: np.ndarray, dtype=np.float64) -> np.ndarray:
    """The (15, N) basis [kron(x2, x1); x1; x2] of :func:`batch_squared_distances` for N
    homogeneous matches (N, 3), in ``dtype``: build it once for many calls."""
    h1, h2 = x1h.T.astype(dtype), x2h.T.astype(dtype)
    return np.concatenate([(h2[:, None, :] * h1[None, :, :]).reshape(9, -1), h1, h2])


def distances_from_basis(Fs: np.ndarray, basis: np.ndarray, kind: str = "symmetric", *, scales=(1.0, 1.0)):
    """:func:`batch_squared_distances` of models Fs (M, 3, 3) from the :func:`distance_basis`
    of the matches (its dtype is the computation's): (M, N)."""
    dtype = basis.dtype.type
    M = Fs.shape[0]
    F = Fs.astype(dtype, copy=False)
    # one product: [r; l2_0; l2_1; l1_0; l1_1] = C @ [kron(x2, x1); x1; x2], C (5M, 15)
    C = np.zeros((5, M, 15), dtype)
    C[0, :, :9] = F.reshape(M, 9)
    C[1, :, 9:12], C[2, :, 9:12] = F[:, 0, :], F[:, 1, :]
    C[3, :, 12:], C[4, :, 12:] = F[:, :, 0], F[:, :, 1]
    r, a, b, c, d = (C.reshape(5 * M, 15) @ basis).reshape(5, M, -1)
    r *= r
    n2 = a * a
    n2 += b * b
    n1 = c * c
    n1 += d * d
    s1, s2 = scales
    if s1 != 1.0 or s2 != 1.0:  # pixel line gradients: image 1 lines scale with s1
        n1 *= dtype(s1 * s1)
        n2 *= dtype(s2 * s2)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        if kind == "sampson":
            n1 += n2
            r /= n1
        else:
            s = n1 + n2
            n1 *= n2
            r *= s
            r /= n1
    if dtype == np.float64:  # a point at an epipole: distance 0, as in epipolar_distances
        r[~np.isfinite(r)] = 0.0
    return r  # float32 ranking path: such entries stay inf/NaN and rank last (np.fmin, partition)
