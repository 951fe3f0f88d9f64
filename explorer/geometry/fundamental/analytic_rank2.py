"""Analytic method with the rank-2 constraint (review section 3.3, after Faugeras 1995).

For a pair (f_j, f_k) of coefficients, the other seven are the least-squares solution of
B g = -f_j c_j - f_k c_k, so f is linear in (f_j, f_k); det F = 0 is then a homogeneous
cubic in (f_j, f_k). All 36 pairs are tried and, among the (up to 108) real solutions, the
unit-norm f of least ||U_n f|| is kept.
"""

from __future__ import annotations

from itertools import combinations

import numpy as np

from explorer.geometry.fundamental.pencil import rank2_members


def analytic_rank2_solution(U: np.ndarray):
    """Return (F, n_candidates) for the design matrix U (N, 9), or (None, 0)."""
    pairs = list(combinations(range(9), 2))
    Fa = np.zeros((len(pairs), 9))
    Fb = np.zeros((len(pairs), 9))
    for p, (j, k) in enumerate(pairs):
        rest = [i for i in range(9) if i not in (j, k)]
        sol, _, rank, _ = np.linalg.lstsq(U[:, rest], -U[:, [j, k]], rcond=None)
        if rank < 7:
            continue
        Fa[p, rest], Fa[p, j] = sol[:, 0], 1.0
        Fb[p, rest], Fb[p, k] = sol[:, 1], 1.0
    ok = np.any(Fa, axis=1)
    if not np.any(ok):
        return None, 0
    Fs, valid = rank2_members(Fa[ok].reshape(-1, 3, 3), Fb[ok].reshape(-1, 3, 3))
    cands = Fs[valid].reshape(-1, 9)
    if cands.shape[0] == 0:
        return None, 0
    cost = np.linalg.norm(U @ cands.T, axis=0)
    return cands[np.argmin(cost)].reshape(3, 3), cands.shape[0]
