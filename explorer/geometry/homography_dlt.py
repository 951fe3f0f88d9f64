"""The normalized direct linear transform for a homography x2 ~ H x1, vectorized.

A minimal building block: the degeneracy check of the F estimators uses it, and the
planar engine builds its estimators (points and lines, Kalman, robust) on it.
"""

from __future__ import annotations

import numpy as np

from explorer.geometry.fundamental.design import Normalization
from explorer.geometry.homogeneous import to_homogeneous
from explorer.robust.sampling import uniform_subsets


def homography_rows(x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """The (..., 2N, 9) DLT system A h = 0 with h = H.ravel(), for (..., N, 2) points."""
    h1 = np.concatenate([x1, np.ones(x1.shape[:-1] + (1,))], axis=-1)
    z = np.zeros_like(h1)
    u, v = x2[..., 0:1], x2[..., 1:2]
    r1 = np.concatenate([z, -h1, v * h1], axis=-1)
    r2 = np.concatenate([h1, z, -u * h1], axis=-1)
    return np.stack([r1, r2], axis=-2).reshape(x1.shape[:-2] + (-1, 9))


def dlt_homographies(x1: np.ndarray, x2: np.ndarray, norm: Normalization | None = None):
    """Homographies (B, 3, 3) in pixels from stacks of point sets (B, n>=4, 2), with a
    validity mask (B,): False where the system is rank deficient (e.g. 3 collinear)."""
    n1, n2 = (norm.x1, norm.x2) if norm is not None else (x1, x2)
    A = homography_rows(n1, n2)
    _, s, Vt = np.linalg.svd(A)
    Hn = Vt[:, -1].reshape(-1, 3, 3)
    valid = s[:, 7] > 1e-9 * s[:, 0]
    if norm is not None:
        Hn = np.linalg.inv(norm.T2) @ Hn @ norm.T1
    return Hn, valid


def transfer_errors_sq(Hs: np.ndarray, x1h: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """Squared transfer errors (M, N) in image 2, |x2 - H x1|^2, pixels^2."""
    u, v, w = (Hs[:, k, :] @ x1h.T for k in range(3))  # (M, N) each
    with np.errstate(divide="ignore", invalid="ignore"):
        du = u / w - x2[:, 0]
        dv = v / w - x2[:, 1]
        out = du * du + dv * dv
    out[~np.isfinite(out)] = np.inf
    return out


def homography_support(x1: np.ndarray, x2: np.ndarray, threshold: float, rng, n_samples: int = 100) -> np.ndarray:
    """Mask (N,) of the matches explained by the best of ``n_samples`` 4-point
    homographies (transfer error <= threshold px). All False when none is valid."""
    n = x1.shape[0]
    if n < 4:
        return np.zeros(n, bool)
    norm = Normalization(x1, x2)
    idx = uniform_subsets(rng, n, 4, n_samples)
    Hs, valid = dlt_homographies(norm.x1[idx], norm.x2[idx])
    Hs = np.linalg.inv(norm.T2) @ Hs @ norm.T1
    if not np.any(valid):
        return np.zeros(n, bool)
    inl = transfer_errors_sq(Hs[valid], to_homogeneous(x1), x2) <= threshold**2
    return inl[int(np.argmax(inl.sum(axis=1)))]
