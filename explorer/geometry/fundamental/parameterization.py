"""The epipole-based parameterization of rank-2 matrices with 36 maps (review 3.4.2).

In our convention (x2^T F x1 = 0) the right null vector of F is the epipole e1 of image 1
and the left null vector is e2 of image 2. A map is (i0, j0, k): column j0 of F is a
combination of the other two columns with coefficients (x, y) (so e1 has 1 at j0 and x, y
at the other two places), row i0 is a combination of the other two rows with coefficients
(x', y') (e2 likewise), and the remaining 2x2 block [[a, b], [c, d]] is divided by its
entry k (the largest in absolute value), which is fixed to 1. The 7 parameters are
p = [x, y, x', y'] + the three free entries of the block. Reordering rows to
(i1, i2, i0) and columns to (j1, j2, j0), F = L B R with L = [I; -(x', y')] and
R = [I, -(x, y)^T] -- eq. (19) of the review, transposed to our convention.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from explorer.geometry.epipolar import epipoles

_OTHERS = {0: (1, 2), 1: (0, 2), 2: (0, 1)}


@dataclass(frozen=True)
class Map:
    """One of the 36 maps: row i0 and column j0 eliminated, block entry k fixed to 1."""

    i0: int
    j0: int
    k: int

    @property
    def free(self) -> tuple[int, int, int]:
        return tuple(m for m in range(4) if m != self.k)


def map_criterion(F: np.ndarray) -> np.ndarray:
    """The map-choice criterion (ad - bc)^2 sqrt(x^2+y^2+1) sqrt(x'^2+y'^2+1), (3, 3).

    Entry [i0, j0] is the value for eliminating row i0 and column j0 of unit-norm F; the
    best map maximizes it (the norm of the 8x8 minors of the Jacobian, eq. 20). The 2x2
    minors ad - bc are the cofactors of F (rows of the cofactor matrix are cross products
    of rows of F); sqrt(x^2+y^2+1) = |e1| / |e1[j0]| and likewise for e2.
    """
    F = F / np.linalg.norm(F)
    e1, e2 = epipoles(F)
    # cofactors: rows of F (cyclically shifted) crossed, written out for speed
    a, b = F[[1, 2, 0]], F[[2, 0, 1]]
    cof = a[:, [1, 2, 0]] * b[:, [2, 0, 1]] - a[:, [2, 0, 1]] * b[:, [1, 2, 0]]
    with np.errstate(divide="ignore", invalid="ignore"):
        out = cof**2 * (np.linalg.norm(e2) / np.abs(e2))[:, None] * (np.linalg.norm(e1) / np.abs(e1))[None, :]
    return np.where(np.isfinite(out), out, 0.0)


def block(F: np.ndarray, i0: int, j0: int) -> np.ndarray:
    """The 2x2 block [[a, b], [c, d]] left when row i0 and column j0 are removed."""
    return F[np.ix_(_OTHERS[i0], _OTHERS[j0])]


def choose_map(F: np.ndarray, crit: np.ndarray | None = None) -> Map:
    """The best of the 36 maps for F (rank 2 or nearly so); ``crit`` = map_criterion(F)."""
    crit = map_criterion(F) if crit is None else crit
    i0, j0 = np.unravel_index(int(np.argmax(crit)), (3, 3))
    return Map(int(i0), int(j0), int(np.argmax(np.abs(block(F, i0, j0)).ravel())))


def to_params(F: np.ndarray, m: Map) -> np.ndarray:
    """The 7 parameters of F in map m (F is made rank 2 through its epipoles)."""
    e1, e2 = epipoles(F)
    j1, j2 = _OTHERS[m.j0]
    i1, i2 = _OTHERS[m.i0]
    B = F[np.ix_((i1, i2), (j1, j2))].ravel()
    B = B / B[m.k]
    xy = [e1[j1] / e1[m.j0], e1[j2] / e1[m.j0], e2[i1] / e2[m.i0], e2[i2] / e2[m.i0]]
    return np.array(xy + [B[i] for i in m.free])


def from_params(p: np.ndarray, m: Map, *, jacobian: bool = False):
    """F (3, 3) of parameters p in map m, and optionally dvec(F)/dp (9, 7), row-major."""
    x, y, xp, yp = p[:4]
    b = np.ones(4)
    b[list(m.free)] = p[4:]
    B = b.reshape(2, 2)
    L = np.array([[1.0, 0.0], [0.0, 1.0], [-xp, -yp]])
    R = np.array([[1.0, 0.0, -x], [0.0, 1.0, -y]])
    inv_r, inv_c = _inverse_order(m.i0), _inverse_order(m.j0)
    F = (L @ B @ R)[inv_r][:, inv_c]
    if not jacobian:
        return F
    dR = np.zeros((2, 2, 3))
    dR[0, 0, 2] = dR[1, 1, 2] = -1.0
    dL = np.zeros((2, 3, 2))
    dL[0, 2, 0] = dL[1, 2, 1] = -1.0
    parts = [L @ B @ dR[0], L @ B @ dR[1], dL[0] @ B @ R, dL[1] @ B @ R]
    for idx in m.free:
        E = np.zeros(4)
        E[idx] = 1.0
        parts.append(L @ E.reshape(2, 2) @ R)
    J = np.stack(parts)[:, inv_r][:, :, inv_c].reshape(7, 9).T
    return F, J


@lru_cache(maxsize=3)
def _inverse_order(i0: int) -> np.ndarray:
    """Indices that undo the reordering (others of i0, then i0)."""
    return np.argsort(list(_OTHERS[i0]) + [i0])
