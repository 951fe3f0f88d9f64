"""The exact solution from 7 point matches (review section 3.1).

The null space of U_7 is spanned by f1, f2; det(alpha F1 + (1 - alpha) F2) = 0 is a cubic
with one or three real roots, each a fundamental matrix. With more than 7 matches the two
least right singular vectors span the least-squares pencil.
"""

from __future__ import annotations

import numpy as np

from explorer.geometry.fundamental.design import design_matrix
from explorer.geometry.fundamental.pencil import rank2_members


def seven_point_batch(U: np.ndarray, *, rank_tol: float = 1e-10):
    """Solve a stack of 7-point systems U (B, 7, 9) (or (B, n>=7, 9)).

    Returns (F, valid): F (B, 3, 3, 3) unit-norm solutions, valid (B, 3). A system whose
    rank is below 7 (repeated or degenerate samples) has no valid solution.
    """
    # full_matrices only for 7 (or 8) rows, whose null space needs the full 9 x 9 V: with
    # many rows it would build an N x N U (298 GiB for 200,000 matches)
    _, s, Vt = np.linalg.svd(U, full_matrices=U.shape[-2] < 9)
    F1 = Vt[:, -1].reshape(-1, 3, 3)
    F2 = Vt[:, -2].reshape(-1, 3, 3)
    Fs, valid = rank2_members(F1, F2)
    full_rank = s[:, 6] > rank_tol * s[:, 0]
    return Fs, valid & full_rank[:, None]


def seven_point_solutions(x1: np.ndarray, x2: np.ndarray) -> list[np.ndarray]:
    """All distinct real solutions (1 to 3 unit-norm F) for (N >= 7, 2) matches.

    Coordinates are used as given: callers normalize them first.
    """
    Fs, valid = seven_point_batch(design_matrix(x1, x2)[None])
    out: list[np.ndarray] = []
    for F in Fs[0][valid[0]]:
        if all(min(np.linalg.norm(F - G), np.linalg.norm(F + G)) > 1e-9 for G in out):
            out.append(F)
    return out
