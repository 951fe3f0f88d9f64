"""The filter's state: the 8 coefficients a = (a11, ..., a32) of a collineation A with a33 = 1.

Faugeras & Lustman (1988), section 7. ``params_to_matrix`` (the inverse map) lives in
:mod:`explorer.kalman.batch_equations`, which the batched equations share. Vectors are the
row-major vec of A.
"""

from __future__ import annotations

import numpy as np

from explorer import _validate as v
from explorer.kalman.batch_equations import params_to_matrix

#: d vec(A) / d a (9, 8): the row-major vec of A, a33 fixed at 1.
D_VEC_A = np.eye(9)[:, :8]


def matrix_to_params(A) -> np.ndarray:
    """The 8 parameters of A / a33.

    Parameters
    ----------
    A : (3, 3) array_like
        A collineation (any scale).

    Returns
    -------
    (8,) ndarray
        (a11, a12, a13, a21, a22, a23, a31, a32) of A / a33; ``ValueError`` when a33 = 0
        (the a33 = 1 parameterization cannot represent A).
    """
    A = v.as_matrix3(A, "A")
    if abs(A[2, 2]) <= 1e-12 * np.abs(A).max():
        raise ValueError("A has a33 = 0: the a33 = 1 parameterization cannot represent it")
    return (A / A[2, 2]).ravel()[:8]


def ratio_jacobian(B: np.ndarray) -> np.ndarray:
    """The derivative of the 8 ratios B / b33 with respect to B.

    Parameters
    ----------
    B : (3, 3) ndarray
        A collineation with b33 != 0.

    Returns
    -------
    (8, 9) ndarray
        d vec8(B / b33) / d vec(B), row-major vec.
    """
    b = B.ravel()
    J = np.zeros((8, 9))
    J[:, :8] = np.eye(8) / b[8]
    J[:, 8] = -(b[:8] / b[8]) / b[8]  # not b / b33^2: b33^2 underflows where b / b33 does not
    return J


def params_grad(G: np.ndarray) -> np.ndarray:
    """Gradients with respect to A as gradients with respect to the 8 parameters a.

    Parameters
    ----------
    G : (..., 3, 3) ndarray
        d(...)/dA.

    Returns
    -------
    (..., 8) ndarray
        The entries of a11 ... a32 (a33 = 1 is fixed).
    """
    return G.reshape(G.shape[:-2] + (9,))[..., :8]


def reparameterize(a, S, L, R):
    """Parameters and covariance of B = L A R (A of ``a``), scaled to b33 = 1 again.

    Parameters
    ----------
    a : (8,) ndarray
        The parameters of A (a33 = 1).
    S : (8, 8) ndarray
        Their covariance.
    L, R : (3, 3) ndarray
        The frame changes on the left (image 2) and on the right (image 1).

    Returns
    -------
    tuple of (8,) and (8, 8) ndarray, or None
        b (8,) and its first-order covariance (8, 8); None when B has b33 = 0.
    """
    moved = _moved(a, L, R)
    if moved is None:
        return None
    b, J = moved
    return b, J @ S @ J.T


def reparameterize_information(a, P, L, R):
    """Parameters and information of B = L A R (A of ``a``), scaled to b33 = 1 again.

    The information form of :func:`reparameterize` (the same a, L, R; P (8, 8) the
    information of a in place of its covariance): P' = J^-T P J^-1 with J = d b / d a,
    computed without inverting the covariance, which a change of frame can make too
    ill-conditioned to invert (a vague prior 1e8 I in pixels has a condition number of
    about 1e13 in Hartley-normalized frames). Returns b (8,) and its first-order
    information (8, 8), or None when B has b33 = 0.
    """
    moved = _moved(a, L, R)
    if moved is None:
        return None
    b, J = moved
    Ji = np.linalg.inv(J)
    Pb = Ji.T @ P @ Ji
    return b, 0.5 * (Pb + Pb.T)


def _moved(a, L, R):
    """(b (8,), J = d b / d a (8, 8)) of B = L A R / b33, or None when b33 = 0."""
    B = L @ params_to_matrix(a) @ R
    if abs(B[2, 2]) <= 1e-12 * np.abs(B).max():
        return None
    return (B / B[2, 2]).ravel()[:8], ratio_jacobian(B) @ np.kron(L, R.T) @ D_VEC_A
