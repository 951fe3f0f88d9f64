"""Later planes under the epipolar geometry of the first two (Faugeras & Lustman, section 9;
issue 12, finding 6).

Two plane homographies H1, H2 of one motion share the epipole e' of image 2: H2 H1^-1 is
a planar homology whose distinct eigenvalue's eigenvector is e'. Every other plane's
homography is then H = H1 + e' v^T (Hartley & Zisserman, result 13.3): 3 degrees of
freedom instead of 8. A match (x, x') on that plane satisfies x' x (H1 x + s e') = 0 with
the scalar s = v^T x, one equation in v per match, so three matches determine a plane
(a seed of 3 instead of 4, and no four-point degeneracy). Each such seed's H selects the
matches within the gate under the noise alone, and the filter refitted on them
(unconstrained, eq. 26) is a proposal of the pool. All in the Hartley frames of the run.
"""

from __future__ import annotations

import numpy as np

from explorer.kalman.batch_equations import params_to_matrix
from explorer.planar.growth_regrow import local_optimisation
from explorer.planar.growth_seeds import seed_indices

_HOMOLOGY_TOL = 0.1  # the repeated pair of eigenvalues within 10 % of each other (relative), else no homology


def epipole(a1, a2):
    """e' (3,) of image 2 (unit norm) from two plane states a1, a2 (8,) of one motion: the
    eigenvector of the distinct eigenvalue of H2 H1^-1; None when it is not a homology
    (complex or three distinct eigenvalues)."""
    G = params_to_matrix(a2) @ np.linalg.inv(params_to_matrix(a1))
    w, V = np.linalg.eig(G)
    if np.max(np.abs(w.imag)) > 1e-9 * np.max(np.abs(w)):
        return None
    w, V = w.real, V.real
    pair = [(i, j) for i in range(3) for j in range(i + 1, 3)]
    i, j = min(pair, key=lambda p: abs(w[p[0]] - w[p[1]]))
    k = 3 - i - j
    if abs(w[i] - w[j]) > _HOMOLOGY_TOL * max(abs(w[i]), abs(w[j])):
        return None
    return V[:, k] / np.linalg.norm(V[:, k])


def constrained_state(a1, e2, X1, X2):
    """The state a (8,) of H = H1 + e' v^T through three matches X1, X2 (3, 2) (normalized
    frames), or None when they do not determine v or H's a33 vanishes."""
    x = np.c_[X1, np.ones(len(X1))]
    xp = np.c_[X2, np.ones(len(X2))]
    u = np.cross(xp, e2)  # x' x e'
    r = np.cross(xp, x @ params_to_matrix(a1).T)  # x' x H1 x
    nu = np.einsum("ij,ij->i", u, u)
    if np.any(nu < 1e-12):
        return None
    s = -np.einsum("ij,ij->i", r, u) / nu
    try:
        v = np.linalg.solve(x, s)
    except np.linalg.LinAlgError:
        return None
    H = params_to_matrix(a1) + np.outer(e2, v)
    if abs(H[2, 2]) < 1e-9 * np.abs(H).max():
        return None
    return (H / H[2, 2]).ravel()[:8]


def epipolar_proposal(st, a1, e2, seeds, gate, rng):
    """One proposal (a, P, inliers) from a 3-match seed drawn among ``seeds`` (point indices
    into the store ``st``) under H1 (state a1) and e2; None when it does not make one."""
    points = seeds[st.kind[seeds] == 0]
    pick = seed_indices(rng, st.pos[points], k=3)
    if pick is None:
        return None
    seed = points[pick]
    a = constrained_state(a1, e2, st.points.X1[seed], st.points.X2[seed])
    if a is None:
        return None
    everything = np.arange(len(st))
    return local_optimisation(st, a, everything, gate)
