"""The square-root information form of the Kalman update (numpy only).

Faugeras & Lustman (1988), appendix A.3: the information form of the covariance update,
eq. (26), S_i^-1 = S_{i-1}^-1 + M_i^T W_i^-1 M_i, kept as a square root R (n, n) of the
information, S^-1 = R^T R, and updated by orthogonal transformations:

    QR of [[R, 0], [W^-1/2 M, W^-1/2 (y - M a)]]  =  [[R', d], [0, *]],

so that R'^T R' = R^T R + M^T W^-1 M (eq. 26) and a' = a + R'^-1 d = a + S' M^T W^-1
(y - M a), the estimate of eqs. (23)-(24) with the gain K = S' M^T W^-1 (the same in exact
arithmetic). The covariance form's update (25), S - K (W + M S M^T) K^T, subtracts two
matrices of the size of S: with a vague prior (S_0 = 1e8 I) the difference is about 1e-15
of each, and float64 keeps none of its digits. The square root has the square root of the
information's condition number, and orthogonal transformations do not grow errors: R',
a' and the covariance S' = R'^-1 R'^-T (symmetric positive definite by construction) keep
their digits whatever the prior's scale.
"""

from __future__ import annotations

import numpy as np


def information_root(S: np.ndarray, tol: float) -> np.ndarray | None:
    """A square root R (n, n) of the information S^-1 (R^T R = S^-1) of a covariance S.

    Parameters
    ----------
    S : (n, n) ndarray
        A symmetric positive semi-definite covariance.
    tol : float
        Relative eigenvalue tolerance: S counts as singular when its smallest eigenvalue is
        at most ``tol`` times its largest.

    Returns
    -------
    (n, n) ndarray or None
        R upper triangular; None when S is singular (its information is infinite in some
        direction: the filter stays in the covariance form).
    """
    w, V = np.linalg.eigh(0.5 * (S + S.T))
    if w[-1] <= 0.0 or w[0] <= tol * w[-1]:
        return None
    return np.linalg.qr(V.T / np.sqrt(w)[:, None], mode="r")


def noise_root(W: np.ndarray, M: np.ndarray | None, tol: float) -> np.ndarray | None:
    """W^-1/2 (q, p) of a measurement-noise covariance W (p, p), q = rank(W).

    Parameters
    ----------
    W : (p, p) ndarray
        Symmetric positive semi-definite.
    M : (p, n) ndarray or None
        The measurement's Jacobian df/da: where W is singular, M's rows must lie in W's
        range (redundant equations, as a third equation that is the sum of the other two);
        None skips that check (the plain pseudo-inverse).
    tol : float
        Relative eigenvalue tolerance for the rank of W.

    Returns
    -------
    (q, p) ndarray or None
        L with L^T L = W^+ (the pseudo-inverse, footnote b of eq. 28); None when the
        measurement has an exact component (W singular in a direction that M reaches),
        whose information eq. (26) cannot hold.
    """
    try:  # the common case: the inverse of W's Cholesky factor C, W = C C^T
        L = np.linalg.inv(np.linalg.cholesky(W))
        # lambda_min >= 1 / |L|_F^2 and lambda_max <= trace W: regular to ``tol`` for sure
        if np.trace(W) * np.sum(L * L) * tol < 1.0:
            return L
    except np.linalg.LinAlgError:
        pass
    w, V = np.linalg.eigh(0.5 * (W + W.T))
    keep = w > tol * max(w[-1], 0.0)
    null = V[:, ~keep]
    if M is not None and null.shape[1] and np.abs(null.T @ M).max() > tol * max(np.abs(M).max(), 1e-300):
        return None
    return V[:, keep].T / np.sqrt(w[keep])[:, None]


def root_update(R: np.ndarray, B: np.ndarray, e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The update of the information square root by one batch of whitened equations.

    Parameters
    ----------
    R : (n, n) ndarray
        The square root of the information before, S^-1 = R^T R.
    B : (q, n) ndarray
        The whitened Jacobian W^-1/2 M.
    e : (q,) ndarray
        The whitened innovation W^-1/2 (y - M a) (eqs. 22-23).

    Returns
    -------
    R_new : (n, n) ndarray
        Upper triangular, R_new^T R_new = R^T R + B^T B (eq. 26).
    d : (n,) ndarray
        R_new^T d = B^T e: the step of the estimate is R_new^-1 d (eq. 23).
    """
    n, q = R.shape[1], len(B)
    G = np.zeros((n + q, n + 1))
    G[:n, :n], G[n:, :n], G[n:, n] = R, B, e
    T = np.linalg.qr(G, mode="r")
    return T[:n, :n], T[:n, n]


def root_covariance(R: np.ndarray, d: np.ndarray | None = None):
    """The covariance of an information square root, and optionally a step.

    Parameters
    ----------
    R : (n, n) ndarray
        Upper triangular and regular, S^-1 = R^T R.
    d : (n,) ndarray, optional
        The step's right-hand side of :func:`root_update`.

    Returns
    -------
    S : (n, n) ndarray
        S = R^-1 R^-T, symmetric positive definite by construction.
    step : (n,) ndarray
        R^-1 d, only when ``d`` is given.
    """
    Ri = np.linalg.inv(R)  # triangular: its LU needs no pivoting
    S = Ri @ Ri.T
    S = 0.5 * (S + S.T)
    return S if d is None else (S, Ri @ d)
