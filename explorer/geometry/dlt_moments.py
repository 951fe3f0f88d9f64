"""The normalized DLT homography of many subsets of one set of matches, from their moments.

The DLT system of a match (p = (x, y, 1) in image 1, (u, v) in image 2) has the rows
(0, -p, v p) and (p, 0, -u p) (:func:`~explorer.geometry.homography_dlt.homography_rows`),
so its 9 x 9 normal matrix is

    [[S0, 0, -Su], [0, S0, -Sv], [-Su, -Sv, Sq]]

with S0 = sum p p^T, Su = sum u p p^T, Sv = sum v p p^T and Sq = sum (u^2 + v^2) p p^T over
the matches: 24 moments, linear in the matches. In the Hartley frame of a subset (image 1:
p' = T p, image 2: q' = s2 (q - c2), T and (s2, c2) the subset's Hartley normalizations) they
are

    S0' = T S0 T^T,  Su' = s2 T (Su - c2u S0) T^T,  Sv' = s2 T (Sv - c2v S0) T^T,
    Sq' = s2^2 T (Sq - 2 c2u Su - 2 c2v Sv + |c2|^2 S0) T^T,

so the normalized DLT of a subset (:func:`~explorer.geometry.homography_dlt.normalized_dlt`:
the least eigenvector of that matrix) needs one product of its mask with the matches' (n, 24)
monomials, their centroids (among the moments) and mean distances from them (one pass):
no gathered copies, no Hartley-normalized points, no 2k x 9 system. The same homography to
rounding (the moments are taken in a frame of coordinates of order 1, where the shift to the
subset's centroid loses no more than a digit).
"""

from __future__ import annotations

import numpy as np

from explorer.geometry.fundamental.design import EIGH_GAP, symmetric_eigh
from explorer.geometry.homogeneous import PRODUCT_MONOMIAL, quadratic_monomials
from explorer.geometry.homography_dlt import normalized_dlt


def _normal_matrix_map():
    """(index (81,), sign (81,)): entry k of the normal matrix (row-major 9 x 9) is
    sign[k] * blocks.ravel()[index[k]] for blocks (4, 3, 3) = (S0', Su', Sv', Sq')."""
    which = np.array([[0, -1, 1], [-1, 0, 2], [1, 2, 3]])  # block of (row block, column block); -1: zero
    sign = np.array([[1.0, 0.0, -1.0], [0.0, 1.0, -1.0], [-1.0, -1.0, 1.0]])
    index, sgn = np.zeros((9, 9), int), np.zeros((9, 9))
    for a in range(3):
        for b in range(3):
            for i in range(3):
                for j in range(3):
                    # the lower-left blocks are the transposes of the upper-right ones (symmetric)
                    index[3 * a + i, 3 * b + j] = 9 * max(which[a, b], 0) + (3 * i + j if a <= b else 3 * j + i)
                    sgn[3 * a + i, 3 * b + j] = sign[a, b]
    return index.ravel(), sgn.ravel()


_INDEX, _SIGN = _normal_matrix_map()


class DltMoments:
    """The matches x1, x2 (n, 2) (in a frame of coordinates of order 1: a Hartley frame of
    all of them) ready for :meth:`homography` of any subset.

    Parameters
    ----------
    x1, x2 : (n, 2) ndarray
        Matched points of image 1 and image 2.
    """

    def __init__(self, x1: np.ndarray, x2: np.ndarray):
        self.x1, self.x2 = x1, x2
        self.coords = np.array([x1.T, x2.T])  # (2, 2, n): image, x or y, match
        x, y = self.coords[0]
        u, v = self.coords[1]
        pp = quadratic_monomials(x, y)  # (6, n)
        self.monomials = np.vstack([pp, u * pp, v * pp, (u * u + v * v) * pp]).T  # (n, 24)

    def homography(self, mask: np.ndarray):
        """The normalized DLT of the matches ``mask`` ((n,) bool, at least 4): H (3, 3) with
        x2 ~ H x1 in the frame of the points given (not of unit norm), or None when they do
        not determine it."""
        w = mask.astype(np.float64)
        m = (w @ self.monomials).reshape(4, 6)  # S0, Su, Sv, Sq
        c = np.array([[m[0, 2], m[0, 4]], [m[1, 5], m[2, 5]]]) / m[0, 5]  # centroids (image, x or y)
        d = self.coords - c[:, :, None]
        mean = (np.sqrt(d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1]) @ w) / m[0, 5]
        (x1, y1), (cu, cv) = c.tolist()
        s1, s2 = (  # Hartley's scales (as hartley_normalize: 1 for coincident points)
            np.sqrt(2.0) / mk if mk > 1e-12 * (1.0 + max(abs(a), abs(b))) else 1.0
            for mk, (a, b) in zip(mean.tolist(), ((x1, y1), (cu, cv)))
        )
        shift = np.array([[1, 0, 0, 0], [-cu, 1, 0, 0], [-cv, 0, 1, 0], [cu * cu + cv * cv, -2 * cu, -2 * cv, 1]])
        shift *= np.array([1.0, s2, s2, s2 * s2])[:, None]
        T1 = np.array([[s1, 0.0, -s1 * x1], [0.0, s1, -s1 * y1], [0.0, 0.0, 1.0]])
        blocks = T1 @ (shift @ m)[:, PRODUCT_MONOMIAL] @ T1.T  # (4, 3, 3)
        ev, vec = symmetric_eigh((blocks.ravel()[_INDEX] * _SIGN).reshape(9, 9))
        if not ev[1] - ev[0] > EIGH_GAP * ev[-1]:  # ill-conditioned (or NaN): the SVD of the system
            return normalized_dlt(self.x1[mask], self.x2[mask])
        inv2 = np.array([[1.0 / s2, 0.0, cu], [0.0, 1.0 / s2, cv], [0.0, 0.0, 1.0]])
        return inv2 @ vec[:, 0].reshape(3, 3) @ T1
