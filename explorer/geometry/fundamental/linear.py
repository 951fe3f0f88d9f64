"""The 8-point family (review section 3.2): linear least squares, eigen analysis, rank 2.

* ``linear``: one coefficient of f set to -1 and the other eight by least squares
  (section 3.2.1); all nine choices are tried and the best kept.
* ``eigen``: unit-norm f, the least eigenvector of U_n^T U_n (section 3.2.2, eq. 11).
* rank 2 imposed a posteriori by SVD (section 3.2.3), an option of both.
* normalized input (section 3.2.5) via :class:`Normalization`.
All functions take the design matrix of (possibly normalized) points and return F in the
same frame.
"""

from __future__ import annotations

import numpy as np

from explorer.geometry.epipolar import symmetric_residuals
from explorer.geometry.fundamental.design import least_eigenvector, rank2_projection
from explorer.geometry.homogeneous import enforce_rank2


def eigen_solution(U: np.ndarray, *, rank2: bool = True) -> np.ndarray:
    """F from the least eigenvector of U^T U (computed by SVD of U for accuracy)."""
    F = least_eigenvector(U).reshape(3, 3)
    return rank2_projection(F) if rank2 else F


def fixed_coefficient_solutions(U: np.ndarray) -> np.ndarray:
    """The nine solutions of section 3.2.1: f_k = -1, the rest by least squares. (9, 3, 3).

    A choice whose 8-column system is rank deficient yields a zero matrix.
    """
    out = np.zeros((9, 9))
    for k in range(9):
        cols = [j for j in range(9) if j != k]
        sol, _, rank, _ = np.linalg.lstsq(U[:, cols], U[:, k], rcond=None)
        if rank == 8:
            out[k, cols] = sol
            out[k, k] = -1.0
    return out.reshape(9, 3, 3)


def best_fixed_coefficient(U, x1, x2, *, rank2: bool = True, to_pixels=lambda F: F):
    """The section 3.2.1 estimate: of the nine choices, the one with the smallest RMS
    symmetric point-to-epipolar-line distance in pixels (``to_pixels`` maps F there)."""
    best, best_cost = None, np.inf
    for F in fixed_coefficient_solutions(U):
        if not np.any(F):
            continue
        F = enforce_rank2(F) if rank2 else F
        cost = np.mean(symmetric_residuals(to_pixels(F), x1, x2) ** 2)
        if cost < best_cost:
            best, best_cost = F, cost
    return best
