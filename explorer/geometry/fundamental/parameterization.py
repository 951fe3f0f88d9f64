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
from functools import cached_property, lru_cache

import numpy as np

from explorer.geometry.epipolar import epipoles

_OTHERS = {0: (1, 2), 1: (0, 2), 2: (0, 1)}
_NEXT, _PREV = np.array([1, 2, 0]), np.array([2, 0, 1])  # cyclic shifts of the rows / columns


@dataclass(frozen=True)
class Map:
    """One of the 36 maps: row i0 and column j0 eliminated, block entry k fixed to 1."""

    i0: int
    j0: int
    k: int

    @cached_property
    def free(self) -> tuple[int, int, int]:
        """The three block entries (of 0..3) other than the fixed one, k."""
        return tuple(m for m in range(4) if m != self.k)


def map_criterion(F: np.ndarray, poles: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """The map-choice criterion (ad - bc)^2 sqrt(x^2+y^2+1) sqrt(x'^2+y'^2+1), (3, 3).

    Entry [i0, j0] is the value for eliminating row i0 and column j0 of unit-norm F; the
    best map maximizes it (the norm of the 8x8 minors of the Jacobian, eq. 20). The 2x2
    minors ad - bc are the cofactors of F (rows of the cofactor matrix are cross products
    of rows of F); sqrt(x^2+y^2+1) = |e1| / |e1[j0]| and likewise for e2. ``poles``: the
    epipoles (e1, e2) of F when already computed.
    """
    F = F / np.linalg.norm(F)
    e1, e2 = epipoles(F) if poles is None else poles
    # cofactors: rows of F (cyclically shifted) crossed, written out for speed (``take``
    # with index arrays: the entries of list indexing, without converting the lists)
    a, b = F.take(_NEXT, axis=0), F.take(_PREV, axis=0)
    cof = a.take(_NEXT, axis=1) * b.take(_PREV, axis=1) - a.take(_PREV, axis=1) * b.take(_NEXT, axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        out = cof**2 * (np.linalg.norm(e2) / np.abs(e2))[:, None] * (np.linalg.norm(e1) / np.abs(e1))[None, :]
    return np.where(np.isfinite(out), out, 0.0)


def block(F: np.ndarray, i0: int, j0: int) -> np.ndarray:
    """The 2x2 block [[a, b], [c, d]] left when row i0 and column j0 are removed."""
    return F[np.ix_(_OTHERS[i0], _OTHERS[j0])]


def choose_map(F: np.ndarray, crit: np.ndarray | None = None) -> Map:
    """The best of the 36 maps for F (rank 2 or nearly so); ``crit`` = map_criterion(F)."""
    crit = map_criterion(F) if crit is None else crit
    i0, j0 = divmod(int(np.argmax(crit)), 3)  # np.unravel_index's (row, column), without its call
    return Map(i0, j0, int(np.argmax(np.abs(F.take(_OTHERS[i0], axis=0).take(_OTHERS[j0], axis=1)))))


def chart(F: np.ndarray) -> tuple[Map, np.ndarray]:
    """The best map of F (rank 2 or nearly so) and the 7 parameters of F in it: choose_map
    and to_params from one computation of the epipoles."""
    poles = epipoles(F)
    m = choose_map(F, map_criterion(F, poles))
    return m, to_params(F, m, poles)


def to_params(F: np.ndarray, m: Map, poles: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """The 7 parameters of F in map m (F is made rank 2 through its epipoles ``poles``,
    computed when not given)."""
    e1, e2 = epipoles(F) if poles is None else poles
    j1, j2 = _OTHERS[m.j0]
    i1, i2 = _OTHERS[m.i0]
    B = F.take((i1, i2), axis=0).take((j1, j2), axis=1).ravel()  # F[np.ix_(...)]'s entries
    B = B / B[m.k]
    xy = [e1[j1] / e1[m.j0], e1[j2] / e1[m.j0], e2[i1] / e2[m.i0], e2[i2] / e2[m.i0]]
    return np.array(xy + [B[i] for i in m.free])


def from_params(p: np.ndarray, m: Map, *, jacobian: bool = False):
    """F (3, 3) of parameters p in map m, and optionally dvec(F)/dp (9, 7), row-major.

    Eq. (19) in closed form: with B = [[a, b], [c, d]], e = (x, y), e' = (x', y'), the
    reordered F is [[B, -B e], [-e'^T B, e'^T B e]] (L B R, products grouped as (L B) R);
    its derivatives are columns or rows of L B and B R, and outer products of the
    columns of L and rows of R for the block entries (24 nonzeros).
    """
    x, y, xp, yp, *free = p.tolist()
    blk = [1.0, 1.0, 1.0, 1.0]
    for idx, val in zip(m.free, free):
        blk[idx] = val
    a, b, c, d = blk
    u, v = -xp * a + -yp * c, -xp * b + -yp * d  # row i0 of L B
    w0, w1 = a * -x + b * -y, c * -x + d * -y  # column j0 of B R
    F = np.array([a, b, w0, c, d, w1, u, v, u * -x + v * -y])[_order(m.i0, m.j0)].reshape(3, 3)
    if not jacobian:
        return F
    vals = [-a, -c, -u, -b, -d, -v, -a, -b, -w0, -c, -d, -w1]
    for idx in m.free:
        er, ec = (-xp, -yp)[idx // 2], (-x, -y)[idx % 2]
        vals += [1.0, ec, er, er * ec]
    J = np.zeros((9, 7))
    J.flat[_jacobian_slots(m)] = vals
    return F, J


@lru_cache(maxsize=9)
def _order(i0: int, j0: int) -> np.ndarray:
    """Flat indices into the reordered F (rows i1, i2, i0; columns j1, j2, j0) of each
    entry of F in row-major order."""
    inv_r, inv_c = np.argsort(list(_OTHERS[i0]) + [i0]), np.argsort(list(_OTHERS[j0]) + [j0])
    return (3 * inv_r[:, None] + inv_c[None, :]).ravel()


@lru_cache(maxsize=36)
def _jacobian_slots(m: Map) -> np.ndarray:
    """Flat indices into the (9, 7) Jacobian of the values listed by :func:`from_params`:
    column 2 of the reordered F for x and y, row 2 for x' and y', and for each free block
    entry (r, c) the places (r, c), (r, 2), (2, c), (2, 2)."""
    where = np.argsort(_order(m.i0, m.j0))  # reordered flat index -> row-major index of F
    cells = [(q, (i, 2)) for q in (0, 1) for i in range(3)] + [(q, (2, j)) for q in (2, 3) for j in range(3)]
    for q, idx in enumerate(m.free, start=4):
        r, c = divmod(idx, 2)
        cells += [(q, (r, c)), (q, (r, 2)), (q, (2, c)), (q, (2, 2))]
    return np.array([7 * where[3 * i + j] + q for q, (i, j) in cells])
