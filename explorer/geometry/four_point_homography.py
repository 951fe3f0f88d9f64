"""The homographies of 4-point matches in closed form, many at once.

Four points p_0..p_3 of an image, no three collinear, are the images of the projective
basis e_0, e_1, e_2, (1, 1, 1) under M = [l_0 p_0, l_1 p_1, l_2 p_2] with l = [p_0 p_1 p_2]^-1
p_3 (Hartley and Zisserman, exercise of section 2.7). With c_i the rows of the adjugate of
[p_0 p_1 p_2] (c_0 = p_1 x p_2, c_1 = p_2 x p_0, c_2 = p_0 x p_1) and d_i = p_3 . c_i, the
rows of M^-1 are c_i / d_i. So the homography x2 ~ H x1 of four matches (p_k in image 1,
q_k in image 2) is

    H = M_2 M_1^-1 ~ sum_i (d2_i / d1_i) q_i c1_i^T

(the scale of M_2 dropped): a few products of (3, B) arrays instead of an 8 x 8 solve a
sample. The four determinants [p_a p_b p_c] of three of the points (D = p_0 . c_0 and the
d_i) vanish exactly when three of them are collinear, where no homography is determined.
"""

from __future__ import annotations

import numpy as np

#: A sample is degenerate when the determinant of three of its points (homogeneous) is at
#: most this share of the product of their norms (Hadamard's bound) in either image.
COLLINEAR_TOL = 1e-10
#: ... or when H maps the frame's origin to within this share of infinity (|H_22| at most
#: this share of the largest entry): the normalized 8 x 8 solve with h_22 = 1 excluded those.
ORIGIN_TOL = 1e-8


def _adjugate_rows(X: np.ndarray):
    """(c (3, 3, B), d (2, 3, B), ok (B,)) of the points X (2, 2, 4, B) (x or y, image,
    point, sample; homogeneous with w = 1): image 1's adjugate rows c_i of [p_0 p_1 p_2]
    (coordinate, i, sample), d_i = p_3 . c_i of both images, and whether no three of the
    four points are collinear in either image (module docstring)."""
    B = X.shape[-1]
    a, b = X[:, :, [1, 2, 0]], X[:, :, [2, 0, 1]]  # c_i = a_i x b_i
    C = np.empty((3, 2, 3, B))  # coordinate of c_i, image, i, sample
    np.subtract(a[1], b[1], out=C[0])
    np.subtract(b[0], a[0], out=C[1])
    np.multiply(a[0], b[1], out=C[2])
    C[2] -= a[1] * b[0]
    D = np.empty((2, 4, B))  # image, the determinant of the triple without point k
    p0, p3 = X[:, :, 0], X[:, :, 3]  # (2, 2, B)
    D[:, :3] = p3[0][:, None] * C[0] + p3[1][:, None] * C[1] + C[2]  # d_i = det of the triple without p_i
    D[:, 3] = p0[0] * C[0, :, 0] + p0[1] * C[1, :, 0] + C[2, :, 0]  # det [p_0 p_1 p_2]
    norms = np.sqrt(X[0] * X[0] + X[1] * X[1] + 1.0)  # (2, 4, B)
    bound = COLLINEAR_TOL * (norms[:, 0] * norms[:, 1] * norms[:, 2] * norms[:, 3])  # (2, B)
    # |det of a triple| x |the point it lacks| against Hadamard's bound times the tolerance
    ok = (np.abs(D) * norms > bound[:, None]).all(axis=(0, 1))
    return C[:, 0], D[:, :3], ok


def four_point_homographies(x1: np.ndarray, x2: np.ndarray):
    """The homographies x2 ~ H x1 of stacks of four matches (module docstring).

    Parameters
    ----------
    x1, x2 : (B, 4, 2) ndarray
        Four matched points a sample in image 1 and image 2, in a normalized frame (Hartley's:
        coordinates of order 1, where the tolerances above are meaningful).

    Returns
    -------
    h : (B, 9) ndarray
        H.ravel() (row-major) of unit norm with h_22 > 0; (0, ..., 0, 1) where not ok.
    ok : (B,) bool ndarray
        False where three of the four points of either image are collinear (to
        :data:`COLLINEAR_TOL`) or H_22 vanishes (to :data:`ORIGIN_TOL`).
    """
    B = len(x1)
    X = np.empty((2, 2, 4, B))  # x or y, image, point, sample
    X[:, 0] = np.transpose(x1, (2, 1, 0))
    X[:, 1] = np.transpose(x2, (2, 1, 0))
    c, d, ok = _adjugate_rows(X)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        r = d[1] / d[0]  # (3, B): r_i q_i for q_i = (x, y, 1) of image 2
        rq = np.stack([r * X[0, 1, :3], r * X[1, 1, :3], r])  # (3, 3, B): coordinate, i, sample
        h = np.einsum("aib,cib->bac", rq, c).reshape(B, 9)
        big = np.abs(h).max(axis=1)
        ok &= np.abs(h[:, 8]) > ORIGIN_TOL * big  # NaN compares False
        h *= (np.sign(h[:, 8]) / np.sqrt(np.einsum("bk,bk->b", h, h)))[:, None]
    if not ok.all():
        h[~ok] = np.eye(9)[8]
    return h, ok
