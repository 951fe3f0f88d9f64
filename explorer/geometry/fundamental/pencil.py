"""Rank-2 members of a pencil of 3x3 matrices: det(a F1 + b F2) = 0.

Used by the 7-point method (review section 3.1: the cubic in alpha) and by the analytic
rank-2 method (section 3.3: the homogeneous cubic in f8, f9). Vectorized over a stack of
pencils so that LMedS and RANSAC solve all their subsamples at once. Inside, the batch is
the last axis (the pencil's entries (2, 9, B), the cubic's coefficients (4, B), its roots
(3, B)): each operation's inner loop then runs over the batch, not over 3 or 9 entries, and
there are only as many operations as the formulas need (for the small stacks of the robust
loops their count, not their size, sets the time).
"""

from __future__ import annotations

import numpy as np


def _cofactors(A):
    """Cofactor matrices (B, 3, 3) of a stack A (B, 3, 3): rows A1 x A2, A2 x A0, A0 x A1
    (:func:`_cofactor_rows` with the batch first)."""
    return _cofactor_rows(np.transpose(A, (1, 2, 0))[None])[0].transpose(2, 0, 1)


def _cofactor_rows(A):
    """Cofactor matrices (k, 3, 3, B) of stacks A (k, 3, 3, B), the batch last: C_ij =
    A_i+1,j+1 A_i+2,j+2 - A_i+1,j+2 A_i+2,j+1 (indices mod 3), the four products read from
    one copy E (k, 4, 4, B) of A's rows and columns 1, 2, 0, 1 (E_ij = A_i+1,j+1)."""
    k, B = A.shape[0], A.shape[-1]
    E = A.reshape(k, 9, B).take(_WRAP, axis=1).reshape(k, 4, 4, B)
    return E[:, :3, :3] * E[:, 1:, 1:] - E[:, :3, 1:] * E[:, 1:, :3]


_WRAP = (3 * np.array([1, 2, 0, 1])[:, None] + np.array([1, 2, 0, 1])).ravel()


def _coefficient_rows(S):
    """The cubic p(t) = det(F2 + t D) of the pencils S (2, 9, B) = [F2, D] (row-major 3 x 3
    entries, the batch last) in rows: c0..c3 (4, B). c0 = det F2, c3 = det D, c1 =
    tr(adj(F2) D), c2 = tr(F2 adj(D)): the traces as sums of entrywise products with the
    cofactors, one cofactor pass for both matrices."""
    B = S.shape[-1]
    M = S.reshape(2, 3, 3, B)
    C = _cofactor_rows(M)
    coef = np.empty((4, B))
    np.add.reduce(M[:, 0] * C[:, 0], axis=1, out=coef[::3])  # det F2, det D
    np.add.reduce((C * M[::-1]).reshape(2, 9, B), axis=1, out=coef[1:3])
    return coef


def _pencil_stack(F1, F2):
    """[F2, F1 - F2] (2, 9, B) of a stack of pencils F1, F2 (B, 3, 3): the entries in rows."""
    B = len(F1)
    return pencil_rows(F1.reshape(B, 9).T, F2.reshape(B, 9).T)


def pencil_rows(F1: np.ndarray, F2: np.ndarray) -> np.ndarray:
    """The pencil [F2, F1 - F2] (2, 9, B) of F1, F2 (9, B) (row-major entries, the batch
    last): the input of :func:`stack_members`."""
    S = np.empty((2, *F1.shape))
    S[0] = F2
    np.subtract(F1, F2, out=S[1])
    return S


def _cubic_coefficients(F1, F2):
    """c0..c3 (B, 4) of p(t) = det(F2 + t D) = det F2 + t tr(adj(F2) D) + t^2 tr(F2 adj(D))
    + t^3 det D, and D = F1 - F2 (B, 3, 3)."""
    S = _pencil_stack(F1, F2)
    return _coefficient_rows(S).T, S[1].T.reshape(-1, 3, 3)


def _real_roots_monic(a):
    """Roots of z^3 + a2 z^2 + a1 z + a0 for a stack (B, 3) = [a0, a1, a2]: (re (B, 3), im
    (B, 3)) (a complex pair for one real root); :func:`_monic_root_rows` in columns."""
    re, im = _monic_root_rows(np.array(a, float).T)
    return re.T, im.T


def _monic_root_rows(a):
    """Roots of z^3 + a2 z^2 + a1 z + a0 for rows a (3, B) = [a0, a1, a2]: (re (3, B), im
    (3, B)) (a complex pair for one real root). Closed form in real arithmetic (the
    trigonometric solution for three real roots, Cardano's for one, both evaluated for the
    whole stack and chosen by the discriminant), each real root polished by one Newton
    step: the batched eigenvalues of the companion matrix cost five times as much."""
    a0, a1, a2 = a
    with np.errstate(all="ignore"):
        p = a1 - a2 * a2 / 3.0
        q = 2.0 * (a2 * a2 * a2) / 27.0 - a2 * a1 / 3.0 + a0  # products: ** 3 is pow()
        q2, p3 = q / 2.0, p / 3.0
        disc = q2 * q2 + p3 * p3 * p3
        re, im = _cardano(q2, disc)
        three = disc < 0
        m = 2.0 * np.sqrt(-p3)
        th = np.arccos(np.minimum(np.maximum(3.0 * q / (p * m), -1.0), 1.0)) / 3.0  # np.clip's values
        np.copyto(re, m * np.cos(th - _THIRDS), where=three)
        np.copyto(im, 0.0, where=three)
        re -= a2 / 3.0
        _newton_step(a0, a1, a2, re, im)
    return re, im


def _cardano(q2, disc):
    """Cardano's roots (re (3, B), im (3, B)) of the depressed cubic z^3 + p z + q with
    q2 = q / 2 and disc = q2^2 + (p / 3)^3 >= 0: s = u + w and the pair -s/2 +- i d."""
    sq = np.sqrt(disc)
    u, w = np.cbrt(sq - q2), np.cbrt(-q2 - sq)
    re, im = np.empty((3, len(disc))), np.zeros((3, len(disc)))
    np.add(u, w, out=re[0])
    np.multiply(re[0], -0.5, out=re[1])
    re[2] = re[1]
    np.multiply(u - w, _SQRT3_2, out=im[1])
    np.negative(im[1], out=im[2])
    return re, im


def _newton_step(a0, a1, a2, re, im):
    """One Newton step on the real roots re (3, B) of z^3 + a2 z^2 + a1 z + a0, in place: kept
    where the step is not finite (a zero or overflowing derivative)."""
    f = a0 + re * (a1 + re * (a2 + re))
    df = a1 + re * (2.0 * a2 + 3.0 * re)
    polished = re - f / df
    np.copyto(re, polished, where=np.isfinite(polished) & (im == 0))


_THIRDS = 2.0 * np.pi * np.arange(3)[:, None] / 3.0  # the three trigonometric branches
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
    return stack_members(_pencil_stack(F1, F2), imag_tol)


def stack_members(S: np.ndarray, imag_tol: float = 1e-7):
    """:func:`rank2_members` of the pencils S (2, 9, B) = [F2, D] (the row-major entries of F2
    and D = F1 - F2, the batch last): F = F2 + t D at the roots t of det(F2 + t D) (or
    u F2 + D at the roots u of u^3 p(1/u), where |c0| > |c3|). Returns (F (B, 3, 3, 3),
    valid (B, 3))."""
    coef = _coefficient_rows(S)
    scale = np.abs(coef).max(axis=0)
    degenerate = scale <= 1e-300
    np.copyto(scale, 1.0, where=degenerate)
    coef /= scale
    forward = np.abs(coef[3]) >= np.abs(coef[0])
    lead = np.where(forward, coef[3], coef[0])
    np.copyto(lead, 1.0, where=lead == 0)
    mon = np.where(forward, coef[:3], coef[_BACKWARD])
    mon /= lead
    t, im = _monic_root_rows(mon)
    with np.errstate(invalid="ignore"):
        real = np.abs(im) <= imag_tol * (1.0 + np.hypot(t, im))
    return _unit_members(S, np.where(forward, 1.0, t), np.where(forward, t, 1.0), real & ~degenerate)


def _unit_members(S, alpha, beta, valid):
    """The members alpha F2 + beta D of the pencils S (2, 9, B) = [F2, D] for alpha, beta
    (3, B), at unit Frobenius norm: (F (B, 3, 3, 3), valid (B, 3) & a nonzero norm)."""
    Fs = alpha[:, None] * S[0] + beta[:, None] * S[1]  # (3, 9, B)
    norms = frobenius(Fs, 1)
    ok = norms > 1e-12
    ok &= valid
    Fs /= np.where(norms > 0, norms, 1.0)[:, None]
    B = S.shape[-1]
    return np.ascontiguousarray(Fs.transpose(2, 0, 1)).reshape(B, 3, 3, 3), np.ascontiguousarray(ok.T)
