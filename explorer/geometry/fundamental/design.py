"""The linear system U_n f = 0 of review section 3 (eq. 8), in our convention.

With x2^T F x1 = 0 and f = F.ravel() (row-major), row i of U_n is kron(x2_i, x1_i).
"""

from __future__ import annotations

import numpy as np

from explorer.geometry.homogeneous import apply_transform, hartley_transform


def design_matrix(x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """U_n (N, 9) for (N, 2) points x1 (image 1) and x2 (image 2)."""
    n = x1.shape[0]
    h1 = np.concatenate([x1, np.ones((n, 1))], axis=1)
    h2 = np.concatenate([x2, np.ones((n, 1))], axis=1)
    return (h2[:, :, None] * h1[:, None, :]).reshape(n, 9)


def least_eigenvector(U: np.ndarray) -> np.ndarray:
    """Unit f minimizing ||U f|| (review eq. 11): the least right singular vector of U."""
    if U.shape[0] < 9:
        U = np.vstack([U, np.zeros((9 - U.shape[0], 9))])
    return np.linalg.svd(U, full_matrices=False)[2][-1]


class Normalization:
    """Hartley's isotropic normalization of both images (review section 3.2.5).

    ``xn1 = T1 x1``, ``xn2 = T2 x2``; an F found for the normalized points maps back as
    ``F = T2^T Fn T1`` (our convention; the review writes T^T F T' for its transpose).
    With ``enabled=False`` both transforms are the identity.
    """

    def __init__(self, x1: np.ndarray, x2: np.ndarray, enabled: bool = True):
        self.T1 = hartley_transform(x1) if enabled else np.eye(3)
        self.T2 = hartley_transform(x2) if enabled else np.eye(3)
        self.x1 = apply_transform(self.T1, x1)
        self.x2 = apply_transform(self.T2, x2)

    def denormalize(self, Fn: np.ndarray) -> np.ndarray:
        """Pixel F (..., 3, 3) from normalized Fn (..., 3, 3)."""
        return self.T2.T @ Fn @ self.T1

    def normalize(self, F: np.ndarray) -> np.ndarray:
        """Normalized Fn from a pixel F."""
        return np.linalg.inv(self.T2).T @ F @ np.linalg.inv(self.T1)

    def jacobian(self) -> np.ndarray:
        """d vec(F) / d vec(Fn), (9, 9), row-major vectorization."""
        return np.kron(self.T2.T, self.T1.T)
