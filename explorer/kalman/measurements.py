"""The implicit measurement equations f(x, a) = 0 of the collineation A, one match at a time.

Faugeras & Lustman (1988), section 7 (eq. 17 for points, eq. 6 for lines) and the appendix
(eq. 18). Conventions (docs/conventions.md): x2 ~ A x1 (eq. 2), lines (a, b, c) with
a x + b y + c = 0 map as n1 ~ A^T n2 (eq. 6). State: a (8,) of A with a33 = 1
(:mod:`explorer.kalman.parameters`).

* point (x1, y1) <-> (x2, y2): the two equations (17),
  a1 . m1 - x2 (a3 . m1) = 0 and a2 . m1 - y2 (a3 . m1) = 0, with m1 = (x1, y1, 1).
* homogeneous lines n1 <-> n2 (eq. 6, n1 ~ A^T n2): with l = A^T n2 and k the index of
  the largest |n1_k| (fixed per match), the two equations n1_k l_i - n1_i l_k = 0 (i != k):
  the two independent components of n1 x (A^T n2) = 0, i.e. l proportional to n1 once n1
  is normalized to n1_k = 1 -- the exact dual of (17), where m2 is normalized to z = 1.
* segments whose endpoints need not correspond. A point p of image 2 lies on the image of
  the line n1 of image 1 iff its preimage A^-1 p lies on n1. By (6) that image is
  n2 ~ A^-T n1, so each endpoint p of an image-2 segment gives n1^T A^-1 p = 0
  (``segment_image=2``: nonlinear in a). Dually, each endpoint q of an image-1 segment maps
  onto the image-2 line: n2^T A q = 0 (``segment_image=1``: linear in a, the analogue of 17).
  Note that (A^T n1) would be the wrong transfer here: A^T carries image-2 lines to image 1.

All Jacobians are analytic (tests compare them with finite differences).
"""

from __future__ import annotations

import numpy as np

from explorer import _validate as v
from explorer.geometry.homogeneous import skew
from explorer.kalman.batch_equations import params_to_matrix, point_jacobian_a, point_jacobian_x
from explorer.kalman.implicit_ekf import Measurement, UndefinedAtEstimate, as_covariance, as_vector
from explorer.kalman.parameters import params_grad


def block_cov(blocks) -> np.ndarray:
    """The block-diagonal covariance of square blocks.

    Parameters
    ----------
    blocks : sequence of (k_i, k_i) ndarray
        The blocks, in order.

    Returns
    -------
    (sum k_i, sum k_i) ndarray
        blockdiag(blocks).
    """
    size = sum(b.shape[0] for b in blocks)
    C, i = np.zeros((size, size)), 0
    for b in blocks:
        C[i : i + b.shape[0], i : i + b.shape[0]] = b
        i += b.shape[0]
    return C


def point_cov(sigma, cov, size):
    """Covariance (size, size) of ``size // 2`` pixel points.

    Parameters
    ----------
    sigma : float
        Isotropic pixel noise, used when ``cov`` is None (sigma^2 I).
    cov : None, (size, size) array_like, or a sequence of ``size // 2`` (2, 2) blocks
        The covariance given by the caller.
    size : int
        The number of coordinates (twice the number of points).

    Returns
    -------
    (size, size) ndarray
    """
    if cov is None:
        v.positive(sigma, "sigma")
        return float(sigma) ** 2 * np.eye(size)
    if isinstance(cov, (list, tuple)) and len(cov) == size // 2:
        return block_cov([as_covariance(c, "cov", 2) for c in cov])
    return as_covariance(cov, "cov", size)


def point_measurement(x1, x2, *, sigma: float = 1.0, cov=None) -> Measurement:
    """The two equations (17) of a point match m1 (x1, y1) <-> m2 (x2, y2).

    f(x, a) = (a1.m1 - x2 a3.m1, a2.m1 - y2 a3.m1) with x = (x1, y1, x2, y2), m1 = (x1, y1, 1).

    Parameters
    ----------
    x1, x2 : (2,) array_like
        The matched points of image 1 and image 2 (pixels, or the filter's frame).
    sigma : float
        Isotropic pixel noise when ``cov`` is None (Λ = sigma^2 I4).
    cov : (4, 4) array_like, or a pair of (2, 2) covariances (image 1, image 2), optional
        The covariance of x.

    Returns
    -------
    :class:`explorer.kalman.implicit_ekf.Measurement`
        ``kind`` "point", x (4,).
    """
    x = np.concatenate([as_vector(x1, "x1", 2), as_vector(x2, "x2", 2)])

    def jac_a(x, a):  # the batch's M (explorer.kalman.batch_equations), one row
        return point_jacobian_a(x[None, :2], x[None, 2:])[0]

    def f(x, a):  # affine in a: M a + c with c = -(x2, y2)
        return jac_a(x, a) @ a - x[2:4]

    def jac_x(x, a):
        return point_jacobian_x(a, x[None, :2], x[None, 2:])[0]

    return Measurement(f, jac_x, jac_a, x, point_cov(sigma, cov, 4), kind="point")


def line_measurement(n1, n2, cov1, cov2) -> Measurement:
    """Two equations of a line match n1 <-> n2 from eq. (6), n1 ~ A^T n2.

    With l = A^T n2 and k = argmax |n1_k| (fixed at construction), f_i = n1_k l_i - n1_i l_k
    for the two i != k: the independent components of n1 x (A^T n2) = 0.

    Parameters
    ----------
    n1, n2 : (3,) array_like
        Homogeneous lines (a, b, c) of image 1 and image 2 (nonzero).
    cov1, cov2 : (3, 3) array_like
        Their covariances (PSD; rank 2 for unit-normal lines).

    Returns
    -------
    :class:`explorer.kalman.implicit_ekf.Measurement`
        ``kind`` "line", x = (n1, n2) (6,).
    """
    n1 = as_vector(n1, "n1", 3)
    n2 = as_vector(n2, "n2", 3)
    if not np.any(n1) or not np.any(n2):
        raise ValueError("n1, n2 must be nonzero lines")
    k = int(np.argmax(np.abs(n1)))
    others = [i for i in range(3) if i != k]
    x = np.concatenate([n1, n2])
    cov = block_cov([as_covariance(cov1, "cov1", 3), as_covariance(cov2, "cov2", 3)])

    def f(x, a):
        l = params_to_matrix(a).T @ x[3:]
        return np.array([x[k] * l[i] - x[i] * l[k] for i in others])

    def jac_a(x, a):
        e = np.eye(3)
        G = np.stack([x[k] * np.outer(x[3:], e[i]) - x[i] * np.outer(x[3:], e[k]) for i in others])
        return params_grad(G)

    def jac_x(x, a):
        A = params_to_matrix(a)
        l = A.T @ x[3:]
        e = np.eye(3)
        rows = [np.concatenate([l[i] * e[k] - l[k] * e[i], x[k] * A[:, i] - x[i] * A[:, k]]) for i in others]
        return np.array(rows)

    return Measurement(f, jac_x, jac_a, x, cov, kind="line")


def endpoint_measurement(
    line, segment, cov_line, *, sigma: float = 1.0, cov_segment=None, segment_image: int = 2
) -> Measurement:
    """Two equations of a line match given as a line in one image and a segment in the other.

    The segment's endpoints need not correspond to anything in the first image.
    ``segment_image=2`` (line n1 of image 1, endpoints p_a, p_b of image 2):
    f_j = n1^T A^-1 p_j (the preimage of each endpoint lies on n1; equivalently p_j lies on
    the transferred line A^-T n1 of eq. 6). ``segment_image=1`` (line n2 of image 2,
    endpoints q_a, q_b of image 1): f_j = n2^T A q_j (each endpoint maps onto n2).

    Parameters
    ----------
    line : (3,) array_like
        The homogeneous line of the other image.
    segment : (4,) array_like
        (x_a, y_a, x_b, y_b) of the segment image.
    cov_line : (3, 3) array_like
        The line's covariance.
    sigma : float
        Endpoint pixel noise when ``cov_segment`` is None (sigma^2 I4).
    cov_segment : (4, 4) array_like, or a pair of (2, 2) endpoint covariances, optional
        The endpoints' covariance.
    segment_image : {1, 2}
        The image of the segment.

    Returns
    -------
    :class:`explorer.kalman.implicit_ekf.Measurement`
        ``kind`` "segment1" or "segment2"; x = (line (3), p_a (2), p_b (2)) and
        Λ = blockdiag(cov_line, cov_segment) (7, 7). With ``segment_image=2`` its equation
        raises :class:`~explorer.kalman.implicit_ekf.UndefinedAtEstimate` at a singular A.
    """
    if segment_image not in (1, 2):
        raise ValueError(f"segment_image must be 1 or 2, got {segment_image!r}")
    n = as_vector(line, "line", 3)
    s = as_vector(segment, "segment", 4)
    if not np.any(n):
        raise ValueError("line must be a nonzero line")
    x = np.concatenate([n, s])
    cov = block_cov([as_covariance(cov_line, "cov_line", 3), point_cov(sigma, cov_segment, 4)])
    ends = ((3, 5), (5, 7))

    def parts(x, a):
        A = params_to_matrix(a)
        P = np.stack([np.append(x[i:j], 1.0) for i, j in ends])  # (2, 3) endpoints
        if segment_image == 1:
            return A, P, A @ P.T, A.T @ x[:3]  # A q_j (3, 2), A^T n2
        try:
            Ainv = np.linalg.inv(A)
        except np.linalg.LinAlgError:
            raise UndefinedAtEstimate("meas: the estimate of A is singular") from None
        return A, P, Ainv @ P.T, Ainv.T @ x[:3]  # A^-1 p_j (3, 2), m = A^-T n1

    def f(x, a):
        _, _, Q, _ = parts(x, a)
        return x[:3] @ Q

    def jac_a(x, a):
        _, P, Q, m = parts(x, a)
        if segment_image == 1:
            G = np.stack([np.outer(x[:3], P[j]) for j in range(2)])
        else:
            G = np.stack([-np.outer(m, Q[:, j]) for j in range(2)])
        return params_grad(G)

    def jac_x(x, a):
        _, _, Q, m = parts(x, a)
        J = np.zeros((2, 7))
        J[:, :3] = Q.T
        J[0, 3:5] = m[:2]
        J[1, 5:7] = m[:2]
        return J

    return Measurement(f, jac_x, jac_a, x, cov, kind=f"segment{segment_image}")


def line_from_segment(segment, *, sigma: float = 1.0, cov=None):
    """The unit-normal line (a^2 + b^2 = 1) through a segment, and its covariance.

    Parameters
    ----------
    segment : (4,) array_like
        (x_a, y_a, x_b, y_b), pixels (or the filter's frame).
    sigma : float
        Endpoint noise when ``cov`` is None.
    cov : (4, 4) array_like or a pair of (2, 2), optional
        The endpoints' covariance.

    Returns
    -------
    n : (3,) ndarray
        The line n = (p_a x p_b) / |(p_a x p_b)_{1:2}|.
    cov_n : (3, 3) ndarray
        Its first-order covariance (rank 2).
    """
    s = as_vector(segment, "segment", 4)
    C = point_cov(sigma, cov, 4)
    pa, pb = np.append(s[:2], 1.0), np.append(s[2:], 1.0)
    raw = np.cross(pa, pb)
    rho = float(np.hypot(raw[0], raw[1]))
    if rho <= 1e-12 * max(1.0, np.abs(s).max()):
        raise ValueError("segment has coincident endpoints")
    J_raw = np.concatenate([-skew(pb)[:, :2], skew(pa)[:, :2]], axis=1)  # d(pa x pb)/d(pa, pb)
    J_norm = np.eye(3) / rho - np.outer(raw, [raw[0], raw[1], 0.0]) / rho**3
    J = J_norm @ J_raw
    cn = J @ C @ J.T
    return raw / rho, 0.5 * (cn + cn.T)
