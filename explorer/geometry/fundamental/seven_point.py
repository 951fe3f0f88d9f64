"""The exact solution from 7 point matches (review section 3.1).

The null space of U_7 is spanned by f1, f2; det(alpha F1 + (1 - alpha) F2) = 0 is a cubic
with one or three real roots, each a fundamental matrix. With more than 7 matches the two
least right singular vectors span the least-squares pencil.
"""

from __future__ import annotations

import numpy as np

from explorer.geometry.fundamental.design import design_matrix, unique_matches
from explorer.geometry.fundamental.pencil import frobenius, pencil_rows, rank2_members, stack_members

_LU_LIMIT = 1e6  # |A^-1 b| beyond this: the LU solve is left to the SVD


def _null_rows(U: np.ndarray):
    """The null spaces of 7 x 9 systems U (B, 7, 9) as an orthonormal basis F1, F2 (9, B)
    (row-major entries, the batch last): Gram-Schmidt of (-A^-1 b8, 1, 0), (-A^-1 b9, 0, 1),
    so that the pencil is as well conditioned as the SVD's, and so are the roots of its
    cubic. ok (B,): False where A is singular or ill-conditioned (left to the SVD)."""
    B = len(U)
    try:
        # A^-1 b: the LU is sign-symmetric, so these are exactly the negated first entries of f
        Y = np.linalg.solve(U[:, :, :7], U[:, :, 7:])
    except np.linalg.LinAlgError:
        Y, ok = np.zeros((B, 7, 2)), np.zeros(B, bool)
    else:
        # columns of U are O(1) in the Hartley frame: a large solution means A is near
        # singular (NaN and inf compare False: not ok either); the whole stack's maximum
        # first, the per-sample ones only when it is too large
        ok = np.ones(B, bool) if np.abs(Y).max() < _LU_LIMIT else np.abs(Y).max(axis=(1, 2)) < _LU_LIMIT
        if not ok.all():
            Y[~ok] = 0.0  # those go to the SVD: zeros keep their pencil finite
    N = np.zeros((2, 9, B))
    np.negative(Y.transpose(2, 1, 0), out=N[:, :7])
    N[0, 7] = N[1, 8] = 1.0
    a = N[0] / frobenius(N[0], 0)
    b = N[1] - np.add.reduce(N[1] * a, axis=0) * a
    b /= frobenius(b, 0)
    return a, b, ok


def seven_point_batch(U: np.ndarray, *, rank_tol: float = 1e-10, repeats: bool = True):
    """Solve a stack of 7-point systems U (B, 7, 9) (or (B, n>=7, 9)).

    Returns (F, valid): F (B, 3, 3, 3) unit-norm solutions, valid (B, 3). A system whose
    rank is below 7 (repeated or degenerate samples) has no valid solution. Seven rows are
    solved by one batched LU (:func:`_null_rows`, five times faster than the SVD, the
    same pencil); its ill-conditioned systems, and more rows, by the SVD. ``repeats=False``
    says the rows come from distinct matches (:func:`has_repeated_matches` False), which
    skips the test for a match repeated in a sample (:func:`_repeated_rows`, ~30 us a batch
    of 128).
    """
    if U.shape[-2] == 7 and len(U):
        F1, F2, ok = _null_rows(U)
        Fs, valid = stack_members(pencil_rows(F1, F2))
        valid &= ok[:, None]
        if not ok.all():
            Fb, vb = _seven_point_svd(U[~ok], rank_tol)
            Fs[~ok], valid[~ok] = Fb, vb
        if repeats:
            valid &= ~_repeated_rows(U)[:, None]
        return Fs, valid
    return _seven_point_svd(U, rank_tol)


def has_repeated_matches(x1: np.ndarray, x2: np.ndarray) -> bool:
    """Whether two of the matches (x1, x2) (N, 2) are exactly equal (then a 7-sample may hold
    one match twice: :func:`seven_point_batch` must test its samples)."""
    return unique_matches(x1, x2)[0].size < len(x1)


#: The columns of a design row (review eq. 2) that are the match's own coordinates
#: (x2, y2, x1, y1): equal there, equal everywhere (the others are their products).
_MATCH_COLUMNS = np.array([2, 5, 6, 7])


def _repeated_rows(U: np.ndarray) -> np.ndarray:
    """(B,) bool: the 7-row systems U (B, 7, 9) with a match twice (as exact duplicates in the
    data give). Their A is singular in exact arithmetic, but the LU can round its zero pivot
    to a tiny one and solve it to an arbitrary member of the 3-D null space: such a sample
    determines no F. Compared exactly, on the coordinates themselves, for each of the 21
    pairs of rows (the batch last, so that the comparisons run over the batch)."""
    k = U[:, :, _MATCH_COLUMNS].transpose(1, 2, 0)  # (7, 4, B)
    return (k[_PAIRS[0]] == k[_PAIRS[1]]).all(axis=1).any(axis=0)


_PAIRS = np.triu_indices(7, 1)


def _seven_point_svd(U: np.ndarray, rank_tol: float):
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
