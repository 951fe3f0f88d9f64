"""A priori knowledge of a plane's collineation from physical parameters (section 9.1).

Faugeras & Lustman (1988): motion X2 = R X1 + t, plane n^T X1 = d in camera 1's frame,
A = d R + t n^T (eq. 3), mapped to pixels as K A K^-1. A prior is the 8 parameters a of
A / a33 (:mod:`explorer.kalman.parameters`) with their covariance, by first-order
propagation of the covariances of (r, t, n, d), r the axis-angle vector of R.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from explorer import _validate as v
from explorer.geometry.homogeneous import skew
from explorer.geometry.rotations import rotation_vector
from explorer.kalman.implicit_ekf import as_covariance, as_vector
from explorer.kalman.measurements import block_cov
from explorer.kalman.parameters import ratio_jacobian


@dataclass(frozen=True, eq=False)
class HomographyPrior:
    """An initial estimate of the 8 parameters of A (a33 = 1).

    In the pixel frame given to :func:`prior_from_motion` (K).

    Attributes
    ----------
    a : (8,) ndarray
        The parameters.
    S : (8, 8) ndarray
        Their covariance.
    A : (3, 3) ndarray
        The collineation with a33 = 1.
    """

    a: np.ndarray
    S: np.ndarray
    A: np.ndarray


def parse_prior(prior) -> tuple[np.ndarray, np.ndarray]:
    """(a0, S0) of a prior given as a :class:`HomographyPrior` or a pair (a0, S0).

    Parameters
    ----------
    prior : HomographyPrior or tuple
        a0 (8,) finite, S0 (8, 8) symmetric positive semi-definite.

    Returns
    -------
    tuple of (8,) and (8, 8) ndarray
        ``ValueError`` naming "prior", "prior a0" or "prior S0" for anything else.
    """
    if isinstance(prior, HomographyPrior):
        a0, S0 = prior.a, prior.S
    else:
        try:
            a0, S0 = prior
        except (TypeError, ValueError):
            raise ValueError("prior must be a HomographyPrior or a pair (a0 (8,), S0 (8, 8))") from None
    return as_vector(a0, "prior a0", 8), as_covariance(S0, "prior S0", 8)


def _finite_number(x, name) -> float:
    try:
        val = float(x)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a finite number, got {x!r}") from None
    if isinstance(x, bool) or not np.isfinite(val):
        raise ValueError(f"{name} must be a finite number, got {x!r}")
    return val


def _as_rotation(R) -> np.ndarray:
    R = v.as_matrix3(R, "R")
    if np.abs(R @ R.T - np.eye(3)).max() > 1e-6 or np.linalg.det(R) < 0:
        raise ValueError("R must be a rotation matrix (orthonormal, det +1)")
    return R


def rotation_derivatives(r) -> np.ndarray:
    """The derivatives dR/dr_i of R = exp([r]x) for an axis-angle vector r.

    dR/dr_i = (r_i [r]x + [r x (I - R) e_i]x) R / |r|^2 (Gallego & Yezzi 2015); [e_i]x at r = 0.

    Parameters
    ----------
    r : (3,) array_like
        The axis-angle vector (radians).

    Returns
    -------
    (3, 3, 3) ndarray
        dR/dr_i for i = 0, 1, 2.
    """
    r = as_vector(r, "r", 3)
    th2 = float(r @ r)
    if th2 < 1e-16:
        return np.stack([skew(e) for e in np.eye(3)])
    from scipy.spatial.transform import Rotation

    R = Rotation.from_rotvec(r).as_matrix()
    I = np.eye(3)
    return np.stack([(r[i] * skew(r) + skew(np.cross(r, (I - R)[:, i]))) @ R / th2 for i in range(3)])


def homography_from_motion(R, t, n, d, K=None) -> np.ndarray:
    """A = d R + t n^T (eq. 3) of the plane n^T X1 = d under X2 = R X1 + t.

    Parameters
    ----------
    R : (3, 3) array_like
        Rotation, camera 2 from camera 1.
    t : (3,) array_like
        Translation.
    n : (3,) array_like
        Plane normal, camera 1's frame.
    d : float
        Plane offset.
    K : (3, 3) array_like, optional
        Intrinsics of both views: A is then mapped to pixels as K A K^-1.

    Returns
    -------
    (3, 3) ndarray
        x2 ~ A x1 (not normalized).
    """
    R = _as_rotation(R)
    t, n = as_vector(t, "t", 3), as_vector(n, "n", 3)
    A = float(d) * R + np.outer(t, n)
    if K is None:
        return A
    K = v.as_matrix3(K, "K")
    return K @ A @ np.linalg.inv(K)


def _motion_jacobian(R, t, n, d) -> np.ndarray:
    """d vec(A) / d (r, t, n, d) (9, 10) of A = d R + t n^T, r the axis-angle vector of R."""
    dR = rotation_derivatives(rotation_vector(R))
    cols = [d * dR[i].ravel() for i in range(3)]
    cols += [np.outer(e, n).ravel() for e in np.eye(3)]
    cols += [np.outer(t, e).ravel() for e in np.eye(3)]
    cols.append(R.ravel())
    return np.stack(cols, axis=1)


def prior_from_motion(
    R, t, n, d, cov_rotation_axis_angle, cov_t, cov_n, cov_d: float = 0.0, *, K=None
) -> HomographyPrior:
    """A priori estimate (a0, S0) of the 8 parameters of A from physical parameters.

    Section 9.1, by first-order linearization of eq. (3), A = d R + t n^T, divided by a33.
    The rotation is parameterized by its axis-angle vector r (R = exp([r]x)); its
    covariance is ``cov_rotation_axis_angle`` (see :func:`vertical_axis_covariance`).
    With J = d a / d (r, t, n, d) (8, 10), S0 = J blockdiag(C_r, C_t, C_n, C_d) J^T.

    Parameters
    ----------
    R : (3, 3) array_like
        Rotation with X2 = R X1 + t.
    t : (3,) array_like
        Translation.
    n : (3,) array_like
        Normal of the plane n^T X1 = d in camera 1's frame (canonical coordinates, eq. 1).
    d : float
        Its offset.
    cov_rotation_axis_angle, cov_t, cov_n : (3, 3) array_like
        Covariances of r, t and n.
    cov_d : float
        Variance of d.
    K : (3, 3) array_like, optional
        Intrinsics (same in both views): the prior is then on K A K^-1, in pixels.

    Returns
    -------
    HomographyPrior
        a (8,), S (8, 8), A (3, 3) with a33 = 1; ``ValueError`` when a33 = 0 or the
        covariance overflows.
    """
    R = _as_rotation(R)
    t, n = as_vector(t, "t", 3), as_vector(n, "n", 3)
    d = _finite_number(d, "d")
    C = block_cov(
        [
            as_covariance(cov_rotation_axis_angle, "cov_rotation_axis_angle", 3),
            as_covariance(cov_t, "cov_t", 3),
            as_covariance(cov_n, "cov_n", 3),
            np.array([[float(v.positive(cov_d, "cov_d", allow_zero=True))]]),
        ]
    )
    J9 = _motion_jacobian(R, t, n, d)
    A = d * R + np.outer(t, n)
    L = np.eye(3) if K is None else v.as_matrix3(K, "K")
    Li = np.linalg.inv(L)
    B = L @ A @ Li
    if abs(B[2, 2]) <= 1e-12 * np.abs(B).max():
        raise ValueError("the motion gives a33 = 0: the a33 = 1 parameterization cannot represent A")
    with np.errstate(over="ignore", invalid="ignore"):
        J = ratio_jacobian(B) @ np.kron(L, Li.T) @ J9
        S = J @ C @ J.T
    if not np.all(np.isfinite(S)):
        raise ValueError("d R + t n^T is too small for its covariance: the prior on A / a33 overflows")
    return HomographyPrior((B / B[2, 2]).ravel()[:8], 0.5 * (S + S.T), B / B[2, 2])


def vertical_axis_covariance(eps: float, K: float, *, vertical=None, angle=None) -> np.ndarray:
    """The paper's S_vert = diag(eps, eps, K) (section 9.1) as a rotation-vector covariance.

    The paper puts S_vert on the rotation axis u = (0, 0, 1): its horizontal coordinates
    must stay small (eps) while the rest is free (K >> eps). We parameterize the rotation by
    its axis-angle vector r = theta u; near u = e_v (the vertical), r_h = theta u_h for the
    horizontal components and r_v ~ theta, so Var(r_h) = theta^2 Var(u_h) and Var(r_v) =
    Var(theta).

    Parameters
    ----------
    eps : float
        The variance of the horizontal components of r (rad^2), >= 0; with ``angle`` the
        paper's variance of the unit axis, scaled by angle^2.
    K : float
        The variance of the rotation angle about the vertical, > 0.
    vertical : (3,) array_like, optional
        The vertical in camera 1's frame: default (0, 0, 1) as in the paper, giving exactly
        diag(eps, eps, K); in our camera frame (y down, z along the optical axis) a vertical
        axis is (0, 1, 0).
    angle : float, optional
        The rotation angle theta (radians), see ``eps``.

    Returns
    -------
    (3, 3) ndarray
        eps (I - e_v e_v^T) + K e_v e_v^T.
    """
    eps = float(v.positive(eps, "eps", allow_zero=True))
    K = float(v.positive(K, "K"))
    e = np.array([0.0, 0.0, 1.0]) if vertical is None else as_vector(vertical, "vertical", 3)
    if not np.any(e):
        raise ValueError("vertical must be a nonzero vector")
    e = e / np.linalg.norm(e)
    if angle is not None:
        eps *= _finite_number(angle, "angle") ** 2
    P = np.outer(e, e)
    return eps * (np.eye(3) - P) + K * P
