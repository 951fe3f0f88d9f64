"""Optimal correction of matches onto the epipolar constraint.

For a match (x1, x2) and a fundamental matrix F, find (x1', x2') with x2'^T F x1' = 0
closest to (x1, x2) in the sum of squared image distances: the inner minimization over
the structure M_i in the review's eq. (23). Solved by iterating the first-order
(Sampson) correction re-linearized at the corrected points, which converges to the exact
minimizer (Kanatani's optimal correction); it is vectorized over matches.
"""

from __future__ import annotations

import numpy as np

from explorer.geometry.homogeneous import to_homogeneous


def correct_matches(F: np.ndarray, x1: np.ndarray, x2: np.ndarray, *, iterations: int = 10, tol: float = 1e-10):
    """Move each match to the nearest pair of points that satisfies x2^T F x1 = 0.

    Iterated first-order (Sampson) correction: each step moves both points along the
    gradient of the epipolar constraint linearized at the current estimate.

    Parameters
    ----------
    F : (3, 3) ndarray
        The fundamental matrix the corrected matches must satisfy.
    x1, x2 : (N, 2) ndarray
        The observed matches, pixels of images 1 and 2.
    iterations : int
        Most correction steps.
    tol : float
        Stop when no point moves more than this (pixels) in a step.

    Returns
    -------
    x1c, x2c : (N, 2) ndarray
        Corrected points in pixels, x2c^T F x1c = 0 to working precision. A match whose
        constraint has zero gradient (both points at the epipoles) is left where it is.
    """
    c1, c2 = x1.copy(), x2.copy()
    for _ in range(iterations):
        h1, h2 = to_homogeneous(c1), to_homogeneous(c2)
        g2 = (h1 @ F.T)[:, :2]  # gradient of x2^T F x1 with respect to x2
        g1 = (h2 @ F)[:, :2]  # ... with respect to x1
        e = np.einsum("ij,ij->i", h2 @ F, h1)
        lin = e + np.einsum("ij,ij->i", g1, x1 - c1) + np.einsum("ij,ij->i", g2, x2 - c2)
        den = np.einsum("ij,ij->i", g1, g1) + np.einsum("ij,ij->i", g2, g2)
        k = np.divide(lin, den, out=np.zeros_like(lin), where=den > 0)
        n1, n2 = x1 - k[:, None] * g1, x2 - k[:, None] * g2
        moved = max(np.abs(n1 - c1).max(initial=0.0), np.abs(n2 - c2).max(initial=0.0))
        c1, c2 = n1, n2
        if moved < tol:
            break
    return c1, c2
