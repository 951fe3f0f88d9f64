"""First-order uncertainty of triangulated points (Zhang's review, section 5.1 applied to A.3).

A point X triangulated by minimizing the image reprojection error (the nonlinear or the
optimal method) is, to first order, the maximum-likelihood estimate under isotropic pixel
noise sigma; its covariance is sigma^2 (J^T J)^-1 with J (4, 3) the Jacobian of the two
projections (u1, v1, u2, v2) with respect to X (the review's eq. 32 with the cost's Hessian
approximated by J^T J). Frame and units are those of the cameras (camera 1's metric frame for a
metric pair, the projective frame otherwise).
"""

from __future__ import annotations

import numpy as np

from explorer import _validate as v
from explorer.geometry.rotations import rotation_vector
from explorer.reconstruction.cameras import as_intrinsics, motions_from_essential


def projection_jacobian(P, points) -> np.ndarray:
    """The derivatives of the pixel projection of points by a camera.

    Parameters
    ----------
    P : (3, 4) array_like
        The camera, pixels.
    points : (N, 3) ndarray
        Euclidean points in P's world frame.

    Returns
    -------
    (N, 2, 3) ndarray
        d(x, y)/dX per point; rows of points on the camera's focal plane (depth 0: no
        projection), or where the numbers overflow, are filled with ``inf``.
    """
    P = v.as_matrix(P, "P", (3, 4))
    Xh = np.c_[points, np.ones(len(points))]
    with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
        u = Xh @ P[:2].T  # (N, 2)
        w = Xh @ P[2]  # (N,)
        flat = np.abs(w) <= 1e-12 * (np.abs(Xh) @ np.abs(P[2]))
        w = np.where(flat, 1.0, w)
        J = (P[None, :2, :3] * w[:, None, None] - u[:, :, None] * P[None, 2, :3]) / (w**2)[:, None, None]
    bad = flat | ~np.isfinite(J).all(axis=(1, 2))
    J[bad] = np.inf
    return J


def point_covariances(P1, P2, points, sigma: float = 1.0, *, valid=None) -> np.ndarray:
    """First-order covariances of triangulated points, sigma^2 (J^T J)^-1.

    Parameters
    ----------
    P1, P2 : (3, 4) array_like
        Cameras of the two views, x ~ P X.
    points : (N, 3) array_like
        Euclidean points in the cameras' world frame.
    sigma : float
        Isotropic pixel noise (standard deviation in pixels, both images).
    valid : (N,) array_like of bool, optional
        Points to compute; the others get ``inf``.

    Returns
    -------
    (N, 3, 3) ndarray
        Covariances in the frame of ``points``. Rows of points that are not valid, or whose
        J^T J is singular (a point at infinity, on the baseline or on a focal plane), are
        filled with ``inf`` -- never NaN.
    """
    pts = v.as_matrix(points, "points", (None, 3))
    sigma = v.positive(sigma, "sigma")
    J = np.concatenate([projection_jacobian(P1, pts), projection_jacobian(P2, pts)], axis=1)  # (N, 4, 3)
    ok = np.isfinite(J).all(axis=(1, 2))
    if valid is not None:
        ok &= np.asarray(valid, bool)
    out = np.full((len(pts), 3, 3), np.inf)
    if not ok.any():
        return out
    with np.errstate(over="ignore", invalid="ignore"):
        JtJ = np.einsum("nki,nkj->nij", J[ok], J[ok])
        scale = np.abs(JtJ).max(axis=(1, 2))
        good = np.isfinite(JtJ).all(axis=(1, 2)) & (scale > 0)
        good[good] = np.linalg.cond(JtJ[good] / scale[good, None, None]) < 1e12
        cov = np.full((len(JtJ), 3, 3), np.inf)
        if good.any():
            cov[good] = sigma**2 * np.linalg.inv(JtJ[good])
    cov[~np.isfinite(cov).all(axis=(1, 2))] = np.inf
    out[ok] = cov
    return out


def ellipsoid_axes(cov, *, confidence: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
    """The semi-axes of the confidence ellipsoids of 3D covariances.

    Parameters
    ----------
    cov : (N, 3, 3) array_like
        Covariances (of :attr:`Reconstruction.covariances`, say).
    confidence : float
        In (0, 1): the chi-square quantile with 3 degrees of freedom sets the size
        (0.95 -> 2.80 sigma).

    Returns
    -------
    lengths : (N, 3) ndarray
        The semi-axes' lengths (inf where a covariance is not finite).
    directions : (N, 3, 3) ndarray
        directions[:, :, k] the k-th axis, unit.

    Examples
    --------
    >>> lengths, _ = ellipsoid_axes(np.diag([1.0, 4.0, 9.0])[None])
    >>> np.round(lengths, 2)
    array([[2.8 , 5.59, 8.39]])
    """
    from scipy.stats import chi2

    c = np.asarray(cov, float)
    if c.ndim != 3 or c.shape[1:] != (3, 3):
        raise ValueError(f"cov must have shape (N, 3, 3), got {c.shape}")
    k = np.sqrt(chi2.ppf(v.probability(confidence, "confidence"), 3))
    finite = np.isfinite(c).all(axis=(1, 2))
    lengths = np.full((len(c), 3), np.inf)
    dirs = np.tile(np.eye(3), (len(c), 1, 1))
    if finite.any():
        w, V = np.linalg.eigh(c[finite])
        lengths[finite] = k * np.sqrt(np.clip(w, 0.0, None))
        dirs[finite] = V
    return lengths, dirs


def _nearest_motion(E, R0, t0):
    motions = motions_from_essential(E)
    R, t = min(motions, key=lambda m: np.linalg.norm(m[0] - R0) + np.linalg.norm(m[1] - t0))
    return R, t


def motion_covariance(F, F_cov, K1, K2, R, t, *, step: float = 1e-6) -> np.ndarray:
    """The first-order covariance of the motion that an uncertain F gives.

    Through E = K2^T F K1 and its decomposition, at the chosen motion (R, t) (e.g. a metric
    CameraPair's). The Jacobian is taken by central differences of the decomposition (each
    perturbed E follows the branch nearest to (R, t)); the translation block has rank 2
    (|t| = 1).

    Parameters
    ----------
    F : (3, 3) array_like
        x2^T F x1 = 0, unit norm, pixels.
    F_cov : (9, 9) array_like
        The covariance of F.ravel().
    K1, K2 : (3, 3) array_like
        Intrinsics (upper triangular, invertible:
        :func:`~explorer.reconstruction.cameras.as_intrinsics`), else ``ValueError`` naming
        them.
    R : (3, 3) array_like
        The chosen rotation, X2 = R X1 + t.
    t : (3,) array_like
        The chosen unit translation.
    step : float
        The central differences' step, relative to |F|.

    Returns
    -------
    (6, 6) ndarray
        The covariance of (the rotation vector of R0^T R, radians; the unit translation t).
    """
    F = v.as_matrix3(F, "F")
    C = v.as_matrix(F_cov, "F_cov", (9, 9))
    K1, K2, R0 = as_intrinsics(K1, "K1"), as_intrinsics(K2, "K2"), v.as_matrix3(R, "R")
    K1, K2 = (K / (np.abs(K).max() or 1.0) for K in (K1, K2))  # E's scale is free: no overflow
    t0 = v.as_matrix(t, "t", (3,))
    h = v.positive(step, "step") * np.linalg.norm(F)

    def motion(Fk):
        E = K2.T @ Fk @ K1
        U, _, Vt = np.linalg.svd(E)
        Rk, tk = _nearest_motion(U @ np.diag([1.0, 1.0, 0.0]) @ Vt, R0, t0)
        return np.r_[rotation_vector(R0.T @ Rk), tk]

    J = np.empty((6, 9))
    for k in range(9):
        d = np.zeros(9)
        d[k] = h
        J[:, k] = (motion(F + d.reshape(3, 3)) - motion(F - d.reshape(3, 3))) / (2 * h)
    return J @ C @ J.T
