"""The normalized direct linear transform for a homography x2 ~ H x1, vectorized.

A minimal building block: the dominant-plane search (:mod:`explorer.geometry.plane_search`)
uses it, and the planar engine builds its estimators (points and lines, Kalman, robust) on it.
"""

from __future__ import annotations

import numpy as np

from explorer.geometry.fundamental.design import EIGH_GAP, Normalization, symmetric_eigh


def homography_rows(x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """The DLT system A h = 0 of point matches, h = H.ravel() (row-major), x2 ~ H x1.

    Each match gives the rows (0, -x1, v x1) and (x1, 0, -u x1), x1 homogeneous and
    x2 = (u, v), written into one preallocated array (half the time of concatenating them).

    Parameters
    ----------
    x1, x2 : (..., N, 2) array_like
        Matched points of image 1 and image 2 (pixels or, better, Hartley-normalized).

    Returns
    -------
    (..., 2N, 9) ndarray
        The system, rows 2i and 2i + 1 those of match i.
    """
    x1, x2 = np.asarray(x1, dtype=np.float64), np.asarray(x2)  # u, v keep their type (signed zeros)
    rows = np.zeros(x1.shape[:-1] + (2, 9))
    u, v = x2[..., 0:1], x2[..., 1:2]
    np.negative(x1, out=rows[..., 0, 3:5])
    rows[..., 0, 5] = -1.0
    np.multiply(v, x1, out=rows[..., 0, 6:8])
    rows[..., 0, 8:9] = v
    rows[..., 1, 0:2] = x1
    rows[..., 1, 2] = 1.0
    np.multiply(-u, x1, out=rows[..., 1, 6:8])
    rows[..., 1, 8:9] = -u
    return rows.reshape(x1.shape[:-2] + (2 * x1.shape[-2], 9))


def null_vectors_8x9(A: np.ndarray):
    """The null vectors of a stack of 8 x 9 DLT systems by one batched LU solve.

    With h9 = 1, five times faster than the SVD.

    Parameters
    ----------
    A : (B, 8, 9) ndarray
        The systems A h = 0 of four matches each (:func:`homography_rows`), in a normalized
        frame.

    Returns
    -------
    h : (B, 9) ndarray
        Unit null vectors, H = h.reshape(3, 3) with x2 ~ H x1; (0, ..., 0, 1) where not ok.
    ok : (B,) bool ndarray
        False where the system has rank below 8 -- every 8 x 8 minor then vanishes (three
        collinear points, concurrent lines), so |det A8| is compared with Hadamard's bound --
        or h9 = 0.
    """
    B = len(A)
    A8 = np.ascontiguousarray(A[:, :, :8])  # one copy for the solve, the bound and the determinant
    h, ok = np.zeros((B, 9)), np.ones(B, bool)
    try:
        h[:, :8] = np.linalg.solve(A8, -A[:, :, 8:])[:, :, 0]
    except np.linalg.LinAlgError:  # a singular system in the stack: solve one by one
        for i in range(B):
            try:
                h[i, :8] = np.linalg.solve(A8[i], -A[i, :, 8])
            except np.linalg.LinAlgError:
                ok[i] = False
    h[:, 8] = 1.0
    ok &= np.abs(h).max(axis=1) < 1e8  # False where not finite (NaN compares False)
    bound = np.prod(np.sqrt(np.add.reduce(A8 * A8, axis=2)), axis=1)  # np.linalg.norm's bits
    ok &= np.abs(np.linalg.det(A8)) > 1e-10 * bound
    h = np.where(ok[:, None], h, 0.0)
    h[~ok, 8] = 1.0
    return h / np.linalg.norm(h, axis=1, keepdims=True), ok


def dlt_homographies(x1: np.ndarray, x2: np.ndarray):
    """The DLT homographies of stacks of point sets, by the SVD.

    Parameters
    ----------
    x1, x2 : (B, n, 2) ndarray
        n >= 4 matches per set, image 1 and image 2 (normalize them first).

    Returns
    -------
    H : (B, 3, 3) ndarray
        x2 ~ H x1, unit Frobenius norm (any sign).
    ok : (B,) bool ndarray
        False where the system is rank deficient (e.g. three of four points collinear).
    """
    A = homography_rows(x1, x2)
    _, s, Vt = np.linalg.svd(A, full_matrices=A.shape[-2] < 9)  # 4 points: 8 rows, keep the null vector
    return Vt[:, -1].reshape(-1, 3, 3), s[:, 7] > 1e-9 * s[:, 0]


def normalized_dlt(x1: np.ndarray, x2: np.ndarray):
    """The normalized DLT homography of point matches, in pixels.

    The least eigenvector of the 9 x 9 normal matrix of the Hartley-normalized system when
    its gap is wide (:data:`~explorer.geometry.fundamental.design.EIGH_GAP`, errors below
    1e-12 as the SVD's), the SVD of the system otherwise.

    Parameters
    ----------
    x1, x2 : (N, 2) ndarray
        N >= 4 matched points of image 1 and image 2, pixels (origin at the centre of the
        top-left pixel).

    Returns
    -------
    (3, 3) ndarray or None
        H with x2 ~ H x1 (not scaled to unit norm); None when the matches do not determine it.

    Examples
    --------
    >>> x1 = np.array([[0.0, 0.0], [100.0, 0.0], [100.0, 80.0], [0.0, 80.0], [50.0, 30.0]])
    >>> x2 = x1 * 2.0 + [10.0, -5.0]  # x2 = 2 x1 + (10, -5)
    >>> H = normalized_dlt(x1, x2)
    >>> np.round(H / H[2, 2], 6) + 0.0
    array([[ 2.,  0., 10.],
           [ 0.,  2., -5.],
           [ 0.,  0.,  1.]])
    """
    norm = Normalization(x1, x2)
    A = homography_rows(norm.x1, norm.x2)
    ev, vec = symmetric_eigh(A.T @ A)  # numpy's eigh: the same LAPACK routine and bits
    if ev[1] - ev[0] > EIGH_GAP * ev[-1]:
        H = vec[:, 0].reshape(3, 3)
    else:
        Hs, ok = dlt_homographies(norm.x1[None], norm.x2[None])
        if not ok[0]:
            return None
        H = Hs[0]
    return norm.inverse_T2() @ H @ norm.T1
