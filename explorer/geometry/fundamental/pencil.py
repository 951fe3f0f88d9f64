"""Rank-2 members of a pencil of 3x3 matrices: det(a F1 + b F2) = 0.

Used by the 7-point method (review section 3.1: the cubic in alpha) and by the analytic
rank-2 method (section 3.3: the homogeneous cubic in f8, f9). Vectorized over a stack of
pencils so that LMedS and RANSAC solve all their subsamples at once.
"""

from __future__ import annotations

import numpy as np

_NEXT, _PREV = np.array([1, 2, 0]), np.array([2, 0, 1])


def _cofactors(A):
    """Cofactor matrices (B, 3, 3) of a stack A (B, 3, 3): rows A1 x A2, A2 x A0, A0 x A1,
    the three cross products at once (``take``: the entries of fancy indexing, faster)."""
    a, b = A.take(_NEXT, axis=1), A.take(_PREV, axis=1)
    return a.take(_NEXT, axis=2) * b.take(_PREV, axis=2) - a.take(_PREV, axis=2) * b.take(_NEXT, axis=2)


def _cubic_coefficients(F1, F2):
    """c0..c3 of p(t) = det(F2 + t (F1 - F2)) = det F2 + t tr(adj(F2) D) + t^2 tr(F2 adj(D))
    + t^3 det D, D = F1 - F2 (the traces as sums of entrywise products with cofactors)."""
    D = F1 - F2
    C2, CD = _cofactors(F2), _cofactors(D)
    c0 = (F2[:, 0] * C2[:, 0]).sum(axis=1)
    c3 = (D[:, 0] * CD[:, 0]).sum(axis=1)
    c1 = (C2 * D).sum(axis=(1, 2))
    c2 = (F2 * CD).sum(axis=(1, 2))
    return np.stack([c0, c1, c2, c3], axis=1), D


def _real_roots_monic(a):
    """Roots of z^3 + a2 z^2 + a1 z + a0 for a stack (B, 3) = [a0, a1, a2]: (re (B, 3), im
    (B, 3)) (a complex pair for one real root). Closed form in real arithmetic (the
    trigonometric solution for three real roots, Cardano's for one, both evaluated for the
    whole stack and chosen by the discriminant), each real root polished by one Newton
    step: the batched eigenvalues of the companion matrix cost five times as much."""
    a0, a1, a2 = a[:, 0, None], a[:, 1, None], a[:, 2, None]
    p = a1 - a2 * a2 / 3.0
    q = 2.0 * a2**3 / 27.0 - a2 * a1 / 3.0 + a0
    disc = (q / 2.0) ** 2 + (p / 3.0) ** 3
    three = disc < 0
    with np.errstate(all="ignore"):
        m = 2.0 * np.sqrt(-p / 3.0)
        th = np.arccos(np.minimum(np.maximum(3.0 * q / (p * m), -1.0), 1.0)) / 3.0  # np.clip's values
        z3 = m * np.cos(th - _THIRDS)
        sq, half_q = np.sqrt(disc), -q / 2.0
        u, w = np.cbrt(half_q + sq), np.cbrt(half_q - sq)
        s, d = u + w, (u - w) * _SQRT3_2
        half_s = -s / 2.0
        re = np.where(three, z3, np.concatenate([s, half_s, half_s], axis=1)) - a2 / 3.0
        im = np.where(three, 0.0, np.concatenate([np.zeros_like(d), d, -d], axis=1))
        f = a0 + re * (a1 + re * (a2 + re))
        df = a1 + re * (2.0 * a2 + 3.0 * re)
        step = np.where(np.abs(df) > 0, f / np.where(df == 0, 1.0, df), 0.0)
        polished = np.where(np.isfinite(step) & (im == 0), re - step, re)
    return np.where(np.isfinite(polished), polished, re), im


_THIRDS = 2.0 * np.pi * np.arange(3) / 3.0  # the three trigonometric branches
_SQRT3_2 = np.sqrt(3.0) / 2.0
_BACKWARD = np.array([3, 2, 1])  # u^3 p(1/u)'s coefficients c3, c2, c1 over c0


def frobenius(M: np.ndarray, axis: int, keepdims: bool = False) -> np.ndarray:
    """numpy.linalg.norm(M, axis=axis, keepdims=keepdims) for real M (its own sum), without
    its call's overhead (which dominates for the small stacks of the robust loops)."""
    return np.sqrt(np.add.reduce(M * M, axis=axis, keepdims=keepdims))


def rank2_members(F1: np.ndarray, F2: np.ndarray, *, imag_tol: float = 1e-7):
    """All real rank-2 matrices in the pencils spanned by F1[k] and F2[k].

    F1, F2: (B, 3, 3). Returns (F, valid): F (B, 3, 3, 3) unit-Frobenius solutions and
    valid (B, 3) bool. A pencil whose determinant vanishes identically (every member
    singular: the data do not determine F) gets no valid solution.
    """
    coef, D = _cubic_coefficients(F1, F2)
    scale = np.max(np.abs(coef), axis=1)
    degenerate = scale <= 1e-300
    scale = np.where(degenerate, 1.0, scale)
    coef = coef / scale[:, None]
    forward = np.abs(coef[:, 3]) >= np.abs(coef[:, 0])
    # forward: roots t of p(t); F = F2 + t D. Else roots u of u^3 p(1/u); F = u F2 + D.
    lead = np.where(forward, coef[:, 3], coef[:, 0])
    lead = np.where(lead == 0, 1.0, lead)
    mon_f = coef[:, :3] / lead[:, None]
    mon_b = coef.take(_BACKWARD, axis=1) / lead[:, None]
    t, im = _real_roots_monic(np.where(forward[:, None], mon_f, mon_b))
    with np.errstate(invalid="ignore"):
        real = np.abs(im) <= imag_tol * (1.0 + np.hypot(t, im))
    alpha = np.where(forward[:, None], 1.0, t)[:, :, None, None]
    beta = np.where(forward[:, None], t, 1.0)[:, :, None, None]
    Fs = alpha * F2[:, None] + beta * D[:, None]
    norms = frobenius(Fs.reshape(Fs.shape[0], 3, 9), 2)
    valid = real & (norms > 1e-12) & ~degenerate[:, None]
    Fs = Fs / np.where(norms > 0, norms, 1.0)[:, :, None, None]
    return Fs, valid
