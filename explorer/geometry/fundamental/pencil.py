"""Rank-2 members of a pencil of 3x3 matrices: det(a F1 + b F2) = 0.

Used by the 7-point method (review section 3.1: the cubic in alpha) and by the analytic
rank-2 method (section 3.3: the homogeneous cubic in f8, f9). Vectorized over a stack of
pencils so that LMedS and RANSAC solve all their subsamples at once.
"""

from __future__ import annotations

import numpy as np


def _cubic_coefficients(F1, F2):
    """c0..c3 of p(t) = det(F2 + t (F1 - F2)), from exact evaluation at four points."""
    D = F1 - F2
    ts = np.array([0.0, 1.0, -1.0, 2.0])
    v = np.linalg.det(F2[:, None] + ts[None, :, None, None] * D[:, None])
    c0 = v[:, 0]
    c2 = 0.5 * (v[:, 1] + v[:, 2]) - c0
    s = 0.5 * (v[:, 1] - v[:, 2])
    c3 = (v[:, 3] - c0 - 4.0 * c2 - 2.0 * s) / 6.0
    c1 = s - c3
    return np.stack([c0, c1, c2, c3], axis=1), D


def _real_roots_monic(a):
    """Roots of z^3 + a2 z^2 + a1 z + a0 for a stack (B, 3) = [a0, a1, a2]; (B, 3) complex
    (a complex pair for one real root). Closed form (the trigonometric solution for three
    real roots, Cardano's for one), each root polished by one Newton step: the batched
    eigenvalues of the companion matrix cost five times as much."""
    a0, a1, a2 = a[:, 0], a[:, 1], a[:, 2]
    p = a1 - a2 * a2 / 3.0
    q = 2.0 * a2**3 / 27.0 - a2 * a1 / 3.0 + a0
    disc = (q / 2.0) ** 2 + (p / 3.0) ** 3
    z = np.zeros((len(a), 3), complex)
    three = disc < 0
    with np.errstate(all="ignore"):
        if three.any():
            m = 2.0 * np.sqrt(-p[three] / 3.0)
            th = np.arccos(np.clip(3.0 * q[three] / (p[three] * m), -1.0, 1.0)) / 3.0
            z[three] = m[:, None] * np.cos(th[:, None] - 2.0 * np.pi * np.arange(3) / 3.0)
        one = ~three
        if one.any():
            sq = np.sqrt(disc[one])
            u, w = np.cbrt(-q[one] / 2.0 + sq), np.cbrt(-q[one] / 2.0 - sq)
            re, im = -(u + w) / 2.0, (u - w) * np.sqrt(3.0) / 2.0
            z[one] = np.stack([u + w + 0j, re + 1j * im, re - 1j * im], axis=1)
        z = z - a2[:, None] / 3.0
        r = z.real
        f = a0[:, None] + r * (a1[:, None] + r * (a2[:, None] + r))
        df = a1[:, None] + r * (2.0 * a2[:, None] + 3.0 * r)
        step = np.where(np.abs(df) > 0, f / np.where(df == 0, 1.0, df), 0.0)
        polished = np.where(np.isfinite(step) & (z.imag == 0), r - step, r)
    return np.where(np.isfinite(polished), polished, r) + 1j * z.imag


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
    mon_b = coef[:, [3, 2, 1]] / lead[:, None]
    roots = _real_roots_monic(np.where(forward[:, None], mon_f, mon_b))
    real = np.abs(roots.imag) <= imag_tol * (1.0 + np.abs(roots))
    t = roots.real
    Fs = np.where(
        forward[:, None, None, None],
        F2[:, None] + t[:, :, None, None] * D[:, None],
        t[:, :, None, None] * F2[:, None] + D[:, None],
    )
    norms = np.linalg.norm(Fs.reshape(Fs.shape[0], 3, 9), axis=2)
    valid = real & (norms > 1e-12) & ~degenerate[:, None]
    Fs = Fs / np.where(norms > 0, norms, 1.0)[:, :, None, None]
    return Fs, valid
