"""The Kalman filter's steps for a batch of K measurements at once (numpy and scipy.special).

Faugeras & Lustman (1988), appendix: the innovation covariance of eq. (24)
Q = W + M S M^T, the generalized Mahalanobis distance f^T Q^-1 f of eq. (28), its
chi-square gate (eq. 29), and the information-form update (eq. 26) with its estimate,
the minimizer of criterion (27) linearized at a:

    P' = P + sum_k M_k^T W_k^-1 M_k,      P' a' = P a + sum_k M_k^T W_k^-1 y_k,

with y_k = -f_k + M_k a (eq. 22) -- the same estimate as the recursive filter (23)-(25)
applied to the K measurements one at a time with the same linearizations (the end of
A.3). Measurements come from :mod:`explorer.kalman.batch_equations` (any object with
``residuals``, ``M`` and ``noise_cov``); every matrix here is (K, p, p) with p = 1 or 2,
inverted in closed form. State: a (8,), its covariance S (8, 8) and information P = S^-1.
"""

from __future__ import annotations

import functools

import numpy as np
from scipy import special

from explorer.kalman.batch_equations import PointBatch

_PINV_RCOND = 1e-15  # numpy.linalg.pinv's default: below it an eigenvalue counts as zero


@functools.lru_cache(maxsize=256)
def chi2_quantile(confidence: float, dof: int) -> float:
    """The chi-square quantile chi2.ppf(confidence, dof), the gate's threshold of eq. (29).

    -2 log(1 - confidence) for 2 dof, else 2 P^-1(dof / 2, confidence) (the inverse
    regularized gamma function, as scipy.stats computes it); cached.

    Parameters
    ----------
    confidence : float
        In (0, 1).
    dof : int
        The degrees of freedom q = rank(Q) of the distance (eq. 28).

    Returns
    -------
    float
        The threshold; +inf for dof = 0 (nothing testable: always accepted).

    Examples
    --------
    >>> round(chi2_quantile(0.95, 2), 4)
    5.9915
    """
    if dof <= 0:
        return float("inf")
    if dof == 2:
        return float(-2.0 * np.log1p(-confidence))
    return float(2.0 * special.gammaincinv(0.5 * dof, confidence))


def innovation_cov(M, W, S) -> np.ndarray:
    """The innovation covariances Q = W + M S M^T (the bracket of eq. 24).

    The covariance of the residual f predicted by the state (a, S), for a batch.

    Parameters
    ----------
    M : (K, p, n) ndarray
        The Jacobians df/da (eq. 22).
    W : (K, p, p) ndarray
        The measurement-noise covariances.
    S : (n, n) ndarray
        The state's covariance, symmetric.

    Returns
    -------
    (K, p, p) ndarray
        Q, symmetric.
    """
    k, p, n = M.shape
    MS = (M.reshape(-1, n) @ S).reshape(k, p, n)
    Q = np.array(W, dtype=float)
    for i in range(p):
        for j in range(i, p):
            q = np.einsum("kn,kn->k", MS[:, i], M[:, j])
            Q[:, i, j] += q
            if j != i:
                Q[:, j, i] += q
    return Q


def _det(Q):
    if Q.shape[1] == 1:
        return Q[:, 0, 0]
    return Q[:, 0, 0] * Q[:, 1, 1] - Q[:, 0, 1] * Q[:, 1, 0]


def _adjugate(Q):
    if Q.shape[1] == 1:
        return np.ones_like(Q)
    adj = np.empty_like(Q)
    adj[:, 0, 0], adj[:, 1, 1] = Q[:, 1, 1], Q[:, 0, 0]
    adj[:, 0, 1], adj[:, 1, 0] = -Q[:, 0, 1], -Q[:, 1, 0]
    return adj


def mahalanobis(f, Q) -> np.ndarray:
    """The generalized Mahalanobis distances f^T Q^-1 f of eq. (28), in closed form.

    Parameters
    ----------
    f : (K, p) ndarray
        The residuals, p = 1 or 2.
    Q : (K, p, p) ndarray
        Their covariances (:func:`innovation_cov`).

    Returns
    -------
    (K,) ndarray
        The distances; +inf where Q is singular or not finite (such a match cannot be tested,
        and is never accepted).
    """
    det = _det(Q)
    if Q.shape[1] == 1:
        num = f[:, 0] * f[:, 0]
    else:
        f0, f1 = f[:, 0], f[:, 1]
        num = f0 * f0 * Q[:, 1, 1] - f0 * f1 * (Q[:, 0, 1] + Q[:, 1, 0]) + f1 * f1 * Q[:, 0, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        d = num / det
    return np.where(np.isfinite(d) & (det > 0), d, np.inf)


def within_gate(d, confidence: float, dof: int = 2) -> np.ndarray:
    """The gate of eq. (29): d < chi2.ppf(confidence, dof).

    Parameters
    ----------
    d : (K,) array_like
        Mahalanobis distances (eq. 28).
    confidence : float
        In (0, 1).
    dof : int
        Their degrees of freedom.

    Returns
    -------
    (K,) bool ndarray
        True where accepted.
    """
    return np.asarray(d) < chi2_quantile(float(confidence), int(dof))


def psd_inverse(W) -> np.ndarray:
    """The pseudo-inverses W^+ of symmetric positive semi-definite matrices.

    Parameters
    ----------
    W : (K, p, p) ndarray
        p = 1 or 2.

    Returns
    -------
    (K, p, p) ndarray
        The closed-form inverse, and numpy's pseudo-inverse where W is singular (an
        eigenvalue ratio below 1e-15).
    """
    det = _det(W)
    regular = det > (_PINV_RCOND * np.trace(W, axis1=1, axis2=2) ** 2 if W.shape[1] == 2 else 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = _adjugate(W) / det[:, None, None]
    if not np.all(regular):
        out[~regular] = np.linalg.pinv(W[~regular])
    return out


def information_update(a, P, f, M, W):
    """The information-form update (eq. 26) with a batch linearized at a, and its estimate.

    With y = -f + M a (eq. 22): P' = P + sum M^T W^-1 M and a' = P'^-1 (P a + sum M^T W^-1 y),
    the minimizer of criterion (27) linearized at a -- the same estimate as the recursive
    filter (23)-(25) run over the batch with the same linearizations. Accurate whatever the
    prior's scale (P = 1e-8 I is a vague prior, exactly).

    Parameters
    ----------
    a : (n,) ndarray
        The state.
    P : (n, n) ndarray
        Its information S^-1.
    f : (K, p) ndarray
        The residuals at a.
    M : (K, p, n) ndarray
        df/da.
    W : (K, p, p) ndarray
        The measurement-noise covariances.

    Returns
    -------
    a_new : (n,) ndarray
        The estimate (least squares when P' is singular).
    P_new : (n, n) ndarray
        Its information (P' + 1e-12 I when P' is singular).
    """
    Wi = psd_inverse(W)
    y = -f + M @ a
    WiM = (Wi @ M).reshape(-1, M.shape[2])
    Mf = M.reshape(-1, M.shape[2])
    Pn = P + Mf.T @ WiM
    rhs = P @ a + WiM.T @ y.reshape(-1)
    try:
        return np.linalg.solve(Pn, rhs), Pn
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(Pn, rhs, rcond=None)[0], Pn + 1e-12 * np.eye(len(a))


def batch_distances(batch, a, S, idx=None) -> np.ndarray:
    """The Mahalanobis distances (eq. 28) of measurements of a batch under a state.

    Parameters
    ----------
    batch : PointBatch, SegmentBatch or LineBatch
        The measurements (:mod:`explorer.kalman.batch_equations`).
    a : (n,) ndarray
        The state.
    S : (n, n) ndarray
        Its covariance (:func:`state_covariance` of the information).
    idx : (K,) int ndarray, optional
        The measurements to test; all when None.

    Returns
    -------
    (K,) ndarray
        The distances.
    """
    M = batch.M if idx is None else batch.M[idx]
    return mahalanobis(batch.residuals(a, idx), innovation_cov(M, batch.noise_cov(a, idx), S))


def batch_update(batch, a, P, idx=None):
    """The information update (eq. 26) of a state with measurements of a batch.

    Parameters
    ----------
    batch : PointBatch, SegmentBatch or LineBatch
        The measurements, linearized at ``a``.
    a : (n,) ndarray
        The state.
    P : (n, n) ndarray
        Its information.
    idx : (K,) int ndarray, optional
        The measurements to use; all when None.

    Returns
    -------
    tuple of (n,) and (n, n) ndarray
        (a', P') of :func:`information_update`.
    """
    M = batch.M if idx is None else batch.M[idx]
    return information_update(a, P, batch.residuals(a, idx), M, batch.noise_cov(a, idx))


def point_mahalanobis(a, S, X1, X2, lam) -> np.ndarray:
    """The Mahalanobis distances (eq. 28) of point matches under a state.

    Parameters
    ----------
    a : (8,) ndarray
        The state (a33 = 1), in the frames of X1, X2.
    S : (8, 8) ndarray
        Its covariance.
    X1, X2 : (K, 2) ndarray
        The matches (eq. 17), x2 ~ A x1.
    lam : (4,) ndarray
        The variances of (x1, y1, x2, y2).

    Returns
    -------
    (K,) ndarray
        The distances, 2 dof each.
    """
    return batch_distances(PointBatch(X1, X2, lam), a, S)


def point_information_update(a, P, X1, X2, lam):
    """The information update (eq. 26) of a state (a (8,), its information P (8, 8)) with
    point matches, linearized at a: X1, X2 and lam as for :func:`point_mahalanobis`.

    Returns
    -------
    tuple of (8,) and (8, 8) ndarray
        (a', P') of :func:`information_update`.
    """
    return batch_update(PointBatch(X1, X2, lam), a, P)


def state_covariance(P) -> np.ndarray:
    """The state covariance of an information matrix.

    Parameters
    ----------
    P : (n, n) ndarray
        The information S^-1.

    Returns
    -------
    (n, n) ndarray
        S = P^-1 (the pseudo-inverse when P is singular).
    """
    try:
        return np.linalg.inv(P)
    except np.linalg.LinAlgError:
        return np.linalg.pinv(P)
