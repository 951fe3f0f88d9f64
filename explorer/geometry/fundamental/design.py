"""The linear system U_n f = 0 of review section 3 (eq. 8), in our convention.

With x2^T F x1 = 0 and f = F.ravel() (row-major), row i of U_n is kron(x2_i, x1_i).
"""

from __future__ import annotations

import contextlib
import contextvars

import numpy as np
from scipy.linalg import lapack

from explorer.geometry.homogeneous import enforce_rank2, hartley_normalize, similarity_inverse


def design_matrix(x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """U_n (N, 9) for (N, 2) points x1 (image 1) and x2 (image 2). Built as its (9, N)
    transpose, whose rows are contiguous (a Fortran-ordered (N, 9) view is returned)."""
    n = x1.shape[0]
    u1, v1, u2, v2 = x1[:, 0], x1[:, 1], x2[:, 0], x2[:, 1]
    Ut = np.empty((9, n))
    np.multiply(u2, u1, out=Ut[0])
    np.multiply(u2, v1, out=Ut[1])
    Ut[2] = u2
    np.multiply(v2, u1, out=Ut[3])
    np.multiply(v2, v1, out=Ut[4])
    Ut[5] = v2
    Ut[6] = u1
    Ut[7] = v1
    Ut[8] = 1.0
    return Ut.T


#: The least eigenvector of U^T U by ``eigh`` when the gap between its two least eigenvalues
#: exceeds this share of the largest: its error (about 1e-16 times the largest over the gap)
#: is then below 1e-12, as the SVD's. Smaller gaps (ill-conditioned data) take the SVD of U.
EIGH_GAP = 1e-4


def symmetric_eigh(N: np.ndarray):
    """(eigenvalues ascending, eigenvectors as columns) of one symmetric matrix N (k, k):
    LAPACK's dsyevd called directly (numpy's eigh calls the same routine, with several
    microseconds of overhead: the same bits), numpy's eigh where N is not finite or the
    routine reports an error (numpy raises as before)."""
    if np.isfinite(N).all():
        w, V, info = lapack.dsyevd(N, compute_v=1, lower=1)
        if not info:
            return w, V
    return np.linalg.eigh(N)


def svd3(M: np.ndarray):
    """(U, s, Vt) of one matrix M (3, 3) by LAPACK's dgesdd (numpy's svd: the same routine
    and bits, less overhead); numpy's svd where the routine reports an error."""
    U, s, Vt, info = lapack.dgesdd(M)
    return (U, s, Vt) if not info else np.linalg.svd(M)


def rank2_projection(F: np.ndarray) -> np.ndarray:
    """The closest rank-2 matrix (3, 3) to F (Frobenius; review 3.2.3), by :func:`svd3`:
    :func:`explorer.geometry.homogeneous.enforce_rank2` of one finite matrix, the same bits."""
    if not np.isfinite(F).all():
        return enforce_rank2(F)
    U, s, Vt = svd3(F)
    s[-1] = 0.0
    return (U * s) @ Vt


def least_eigenvector(U: np.ndarray) -> np.ndarray:
    """Unit f minimizing ||U f|| (review eq. 11): the least right singular vector of U (N, 9),
    from the 9 x 9 normal matrix when it is well conditioned (:data:`EIGH_GAP`), else the SVD."""
    if U.shape[0] < 9:
        U = np.vstack([U, np.zeros((9 - U.shape[0], 9))])
    w, V = symmetric_eigh(U.T @ U)
    if w[1] - w[0] > EIGH_GAP * w[8]:
        return V[:, 0]
    return np.linalg.svd(U, full_matrices=False)[2][-1]


class Normalization:
    """Hartley's isotropic normalization of both images (review section 3.2.5).

    ``xn1 = T1 x1``, ``xn2 = T2 x2``; an F found for the normalized points maps back as
    ``F = T2^T Fn T1`` (our convention; the review writes T^T F T' for its transpose).
    With ``enabled=False`` both transforms are the identity.
    """

    def __init__(self, x1: np.ndarray, x2: np.ndarray, enabled: bool = True):
        self.T1, self.x1 = hartley_normalize(x1) if enabled else (np.eye(3), np.array(x1, dtype=np.float64))
        self.T2, self.x2 = hartley_normalize(x2) if enabled else (np.eye(3), np.array(x2, dtype=np.float64))

    def denormalize(self, Fn: np.ndarray) -> np.ndarray:
        """Pixel F (..., 3, 3) from normalized Fn (..., 3, 3)."""
        return self.T2.T @ Fn @ self.T1

    def inverse_T2(self) -> np.ndarray:
        """T2^-1 (3, 3): maps a normalized point of image 2 back to pixels."""
        return similarity_inverse(self.T2)

    def normalize(self, F: np.ndarray) -> np.ndarray:
        """Normalized Fn from a pixel F."""
        return similarity_inverse(self.T2).T @ F @ similarity_inverse(self.T1)

    def jacobian(self) -> np.ndarray:
        """d vec(F) / d vec(Fn), (9, 9), row-major vectorization: kron(T2^T, T1^T) by one
        broadcast product (np.kron's bits, a tenth of its time)."""
        A, B = self.T2.T, self.T1.T
        return (A[:, None, :, None] * B[None, :, None, :]).reshape(9, 9)


_SHARED = contextvars.ContextVar("explorer_shared_normalization", default=None)


@contextlib.contextmanager
def sharing_normalization(x1: np.ndarray, x2: np.ndarray):
    """Within the block, :func:`normalization` of these very arrays (x1, x2 (N, 2), the
    same objects) returns one :class:`Normalization`: the result contract, the method and
    its kernel normalize the matches once. Yields that Normalization."""
    norm = Normalization(x1, x2)
    token = _SHARED.set((x1, x2, norm))
    try:
        yield norm
    finally:
        _SHARED.reset(token)


def normalization(x1: np.ndarray, x2: np.ndarray, enabled: bool = True) -> Normalization:
    """``Normalization(x1, x2, enabled)``, the shared one inside :func:`sharing_normalization`
    of the same arrays (treat it as read-only)."""
    shared = _SHARED.get()
    if enabled and shared is not None and shared[0] is x1 and shared[1] is x2:
        return shared[2]
    return Normalization(x1, x2, enabled)


def unique_matches(x1: np.ndarray, x2: np.ndarray):
    """The distinct matches: exact duplicate rows of [x1 x2] counted once.

    One stable sort of x1's first coordinate when it has no ties (then every row is unique
    and that order is the rows'), else one stable lexicographic sort (twice as fast as
    ``np.unique``).

    Parameters
    ----------
    x1, x2 : ndarray, shape (N, 2)
        Matched points, pixels of image 1 and image 2.

    Returns
    -------
    first : ndarray of int, shape (M,)
        Index of the first of each set of identical rows, in the sorted order of the rows
        (as ``np.unique``).
    inverse : ndarray of int, shape (N,)
        For each row, the index (into ``first``) of its unique row.
    """
    order = np.argsort(x1[:, 0], kind="stable")
    key = x1[order, 0]
    if np.all(key[1:] != key[:-1]):
        inverse = np.empty(len(x1), np.intp)
        inverse[order] = np.arange(len(x1))
        return order, inverse
    x = np.hstack([x1, x2])
    order = np.lexsort(x.T[::-1])
    xs = x[order]
    start = np.ones(len(x), bool)
    start[1:] = np.any(xs[1:] != xs[:-1], axis=1)
    inverse = np.empty(len(x), np.intp)
    inverse[order] = np.cumsum(start) - 1
    return order[start], inverse
