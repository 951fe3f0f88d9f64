"""Epipolar residuals of many F at once, as linear forms in monomials of the matches.

For a match (x1, x2) in homogeneous coordinates and a model F (x2^T F x1 = 0):

* the algebraic residual r = x2^T F x1 = f . kron(x2, x1) is linear in the 9 products;
* the squared gradient terms n2 = (F x1)_0^2 + (F x1)_1^2 = x1^T Q2 x1 with
  Q2 = F[:2]^T F[:2], and n1 = (F^T x2)_0^2 + (F^T x2)_1^2 = x2^T Q1 x2 with
  Q1 = F[:, :2] F[:, :2]^T, are quadratic forms: linear in the monomials
  (u^2, u v, v^2, u, v, 1) of each point.

So with the 15 monomials of each match as the columns of a (15, N) basis, the residual
terms of M models are rows of one (k M, 15) @ (15, N) matrix product: one BLAS call scores
every hypothesis of a robust batch (RANSAC's count, MSAC's truncated cost, LMedS's symmetric
distance), 3 to 5 times less arithmetic than forming the epipolar lines. The basis is in the
Hartley-normalized frame (coordinates of order 1, so float32 ranks models safely); ``scales``
(s1, s2) turn the gradients into pixels (a pixel line is s times the normalized one).
"""

from __future__ import annotations

import numpy as np

#: Rows of the basis: 0-3 the cross products u2 u1, u2 v1, v2 u1, v2 v1; 4-8 u2, v2, u1, v1,
#: 1; 9-14 u1^2, u1 v1, v1^2, u2^2, u2 v2, v2^2. The residual uses rows 0-8, the gradient
#: forms rows 4-14: two products with no zero coefficients.
_KRON = np.array([0, 1, 4, 2, 3, 5, 6, 7, 8])  # basis row of kron(x2h, x1h)[i] (row-major f)
_R, _G = slice(0, 9), slice(4, 15)
#: Column (in the gradient block, basis rows 4-14) of the monomial h_i h_j of image 1 / 2.
_MONOMIAL1 = {(0, 0): 5, (0, 1): 6, (1, 1): 7, (0, 2): 2, (1, 2): 3, (2, 2): 4}
_MONOMIAL2 = {(0, 0): 8, (0, 1): 9, (1, 1): 10, (0, 2): 0, (1, 2): 1, (2, 2): 4}


def _gradient_tensors() -> tuple[np.ndarray, np.ndarray]:
    """(T1, T2), each (81, 11): the coefficients of n1 (image 1's line F^T x2) and n2 (image
    2's line F x1) are outer(f, f).ravel() @ T for f = F.ravel() (they are quadratic in F):
    n1 = sum_{k<2} (sum_i F[i, k] x2_i)^2 and n2 = sum_{k<2} (sum_j F[k, j] x1_j)^2."""
    T1, T2 = np.zeros((9, 9, 11)), np.zeros((9, 9, 11))
    for k in range(2):
        for i in range(3):
            for j in range(3):
                T1[3 * i + k, 3 * j + k, _MONOMIAL2[min(i, j), max(i, j)]] += 1.0
                T2[3 * k + i, 3 * k + j, _MONOMIAL1[min(i, j), max(i, j)]] += 1.0
    return T1.reshape(81, 11), T2.reshape(81, 11)


_T1, _T2 = _gradient_tensors()


def monomial_basis(x1n: np.ndarray, x2n: np.ndarray, dtype=np.float32) -> np.ndarray:
    """The (15, N) basis of (N, 2) normalized matches (module docstring)."""
    u1, v1 = x1n[:, 0], x1n[:, 1]
    u2, v2 = x2n[:, 0], x2n[:, 1]
    rows = [u2 * u1, u2 * v1, v2 * u1, v2 * v1, u2, v2, u1, v1, np.ones_like(u1)]
    rows += [u1 * u1, u1 * v1, v1 * v1, u2 * u2, u2 * v2, v2 * v2]
    return np.array(rows, dtype=dtype)


def gradient_coefficients(Fs: np.ndarray, w1: float, w2: float) -> np.ndarray:
    """(M, 11) coefficients (basis rows 4-14) of w1 n1 + w2 n2 for models Fs (M, 3, 3): n1
    the squared gradient of the line in image 1 (F^T x2), n2 in image 2 (F x1)."""
    f = Fs.reshape(len(Fs), 9)
    return (f[:, :, None] * f[:, None, :]).reshape(len(Fs), 81) @ (w1 * _T1 + w2 * _T2)


def split_gradient_coefficients(Fs: np.ndarray, w1: float, w2: float):
    """((M, 11), (M, 11)): the coefficients of w1 n1 and of w2 n2 for models Fs (M, 3, 3),
    from one product (:func:`gradient_coefficients` of each, to rounding)."""
    f = Fs.reshape(len(Fs), 9)
    C = (f[:, :, None] * f[:, None, :]).reshape(len(Fs), 81) @ np.hstack([w1 * _T1, w2 * _T2])
    return C[:, :11], C[:, 11:]


def residual_coefficients(Fs: np.ndarray) -> np.ndarray:
    """(M, 9) coefficients (basis rows 0-8) of the algebraic residual x2^T F x1."""
    out = np.empty((len(Fs), 9))
    out[:, _KRON] = Fs.reshape(len(Fs), 9)
    return out


def row_counts(compare, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(M,) number of True in each row of ``compare(a, b)`` for (M, N) arrays: the mask is
    written into zero-padded rows of whole 8-byte words, the words summed as integers (each
    byte adds its own 0/1 lanes, at most 255 words at a time so that no byte overflows), then
    the bytes of the sums: twice as fast as ``np.count_nonzero(..., axis=1)``."""
    M, N = a.shape
    mask = np.zeros((M, -(-N // 8) * 8), bool)
    compare(a, b, out=mask[:, :N])
    words = mask.view(np.uint64)
    total = np.zeros(M, dtype=np.intp)
    for start in range(0, words.shape[1], 255):
        partial = np.add.reduce(words[:, start : start + 255], axis=1)
        total += np.add.reduce(partial.view(np.uint8).reshape(M, 8), axis=1, dtype=np.intp)
    return total


class EpipolarForms:
    """The monomial basis of N normalized matches and batched residuals of models in that
    frame. ``scales`` (s1, s2): the Hartley scales of image 1 and image 2."""

    def __init__(self, x1n: np.ndarray, x2n: np.ndarray, scales=(1.0, 1.0)):
        self.basis = monomial_basis(x1n, x2n)
        self.w1, self.w2 = float(scales[0]) ** 2, float(scales[1]) ** 2
        self._tensors = {}  # t2 -> the (81, 11) tensor of t2 (w1 n1 + w2 n2)

    def count_coefficients(self, Fs: np.ndarray, t2: float):
        """float32 ((M, 9), (M, 11)): the coefficients of x2^T F x1 and of t2 (w1 n1 + w2 n2)
        (px^2) for models Fs (M, 3, 3), those of :meth:`sampson_counts` (the tensor of t2 built
        once: a robust loop asks with one t2)."""
        T = self._tensors.get(t2)
        if T is None:
            T = self._tensors[t2] = (t2 * self.w1) * _T1 + (t2 * self.w2) * _T2
        f = Fs.reshape(len(Fs), 9)
        G = (f[:, :, None] * f[:, None, :]).reshape(len(Fs), 81) @ T
        return residual_coefficients(Fs).astype(np.float32), G.astype(np.float32)

    def counts(self, coefficients, subset=slice(None)) -> np.ndarray:
        """(M,) matches with squared Sampson distance <= t2 for the :meth:`count_coefficients`
        (rows of both may be taken together), among the matches ``subset`` (a slice)."""
        r = coefficients[0] @ self.basis[_R, subset]
        g = coefficients[1] @ self.basis[_G, subset]
        np.multiply(r, r, out=r)
        return row_counts(np.less_equal, r, g)

    def _residuals(self, Fs, subset=None) -> np.ndarray:
        basis = self.basis[_R] if subset is None else self.basis[_R][:, subset]
        return residual_coefficients(Fs).astype(np.float32) @ basis

    def _gradients(self, *coefficients, subset=None) -> list[np.ndarray]:
        C = np.concatenate(coefficients).astype(np.float32)
        basis = self.basis[_G] if subset is None else self.basis[_G][:, subset]
        return np.split(C @ basis, len(coefficients))

    def sampson_counts(self, Fs: np.ndarray, t2: float, subset=None) -> np.ndarray:
        """(M,) number of matches with squared Sampson distance <= t2 (px^2), float32:
        r^2 <= t2 (n1 + n2) in pixels (no division; a match at both epipoles, where the
        distance is undefined, counts only with r = 0); among the matches ``subset`` (an
        index array or a slice) only, when given (the same per-match tests)."""
        if subset is None or isinstance(subset, slice):
            return self.counts(self.count_coefficients(Fs, t2), slice(None) if subset is None else subset)
        r = self._residuals(Fs, subset)
        (g,) = self._gradients(gradient_coefficients(Fs, t2 * self.w1, t2 * self.w2), subset=subset)
        np.multiply(r, r, out=r)
        return row_counts(np.less_equal, r, g)

    def sampson_sq(self, Fs: np.ndarray, subset=None) -> np.ndarray:
        """(M, N) squared Sampson distances, px^2, float32 (inf or NaN at an epipole); those
        of the matches ``subset`` (an index array) only, (M, len(subset)), when given."""
        r = self._residuals(Fs, subset)
        (g,) = self._gradients(gradient_coefficients(Fs, self.w1, self.w2), subset=subset)
        np.multiply(r, r, out=r)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.divide(r, g, out=r)

    def symmetric_sq(self, Fs: np.ndarray) -> np.ndarray:
        """(M, N) d1^2 + d2^2 = r^2 (n1 + n2) / (n1 n2), px^2, float32 (inf or NaN at an
        epipole): the LMedS residual of review 3.7.2."""
        r = self._residuals(Fs)
        n1, n2 = self._gradients(*split_gradient_coefficients(Fs, self.w1, self.w2))
        np.multiply(r, r, out=r)
        s = n1 + n2
        r *= s
        n1 *= n2
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            return np.divide(r, n1, out=r)
