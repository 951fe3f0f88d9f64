"""A global energy over the planes of a grouping (issue 12, finding 2), numpy and scipy only.

Greedy extraction keeps the largest support, which is often a homography spanning two
adjacent planes inside the gate, and never revisits it. Here every grown candidate is a
proposal, and the planes are the labelling of the matches that minimises

    E(l) = sum_i D_i(l_i) + w sum_{(i, j) in G} [l_i != l_j] + h |{planes used}|,

the energy of PEARL (Isack & Boykov 2012) and Progressive-X (Barath & Matas 2019): a
truncated data cost, a Potts term over the Delaunay graph G of the matches in image 1,
and a cost h per plane (the label cost, which does the model selection a minimum support
did). D_i(k) = min(d_ik, g) / g with d_ik the Mahalanobis distance of match i under the
measurement noise alone for proposal k (chi-square, 2 dof, on the plane) and g the gate
(its 99 % quantile): a match on no plane (label 0) costs 1, the truncation. The
minimisation: proposals added greedily while one lowers the energy (the facility-location
greedy of label costs), iterated conditional modes over a colouring of G (each colour
class is independent, so a class updates at once and the energy never rises), and planes
removed greedily while a removal lowers it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.spatial import Delaunay, QhullError

POTTS_WEIGHT = 0.2  # on a data cost in [0, 1]: Progressive-X's examples use 0.1-0.5; 0.2 in its pose example
LABEL_COST = 10.0  # in matches' worth of the outlier cost (the issue's prototype: 5 / 10 / 20 within 1.2 %)
_SWEEPS = 20


@dataclass
class Graph:
    """The neighbourhood graph of K matches: ``edges`` (E, 2) of the Delaunay triangulation
    of their positions in image 1, the sparse adjacency ``A`` (K, K) and ``colours`` (K,) a
    proper colouring (no edge joins two matches of one colour); per colour, its matches
    (``classes``) and their rows of A (``rows``); ``degree`` (K,)."""

    edges: np.ndarray
    A: sparse.csr_matrix
    colours: np.ndarray

    def __post_init__(self):
        self.classes = [np.flatnonzero(self.colours == c) for c in range(self.colours.max(initial=-1) + 1)]
        self.rows = [self.A[idx] for idx in self.classes]
        self.degree = np.diff(self.A.indptr)


def neighbour_graph(pos) -> Graph:
    """The Delaunay graph of the positions ``pos`` (K, 2) (no edges when they are fewer than 3
    or collinear; duplicates are joined to nothing)."""
    k = len(pos)
    edges = np.zeros((0, 2), int)
    if k >= 3:
        try:
            tri = Delaunay(pos).simplices
            e = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [0, 2]]])
            edges = np.unique(np.sort(e, axis=1), axis=0)
        except (QhullError, ValueError):
            pass
    A = sparse.coo_matrix((np.ones(2 * len(edges)), (edges.ravel(), edges[:, ::-1].ravel())), shape=(k, k)).tocsr()
    return Graph(edges, A, _colouring(A))


def _colouring(A) -> np.ndarray:
    """A greedy proper colouring (K,) of the graph A, largest degree first."""
    colours = np.full(A.shape[0], -1)
    for i in np.argsort(-np.diff(A.indptr), kind="stable"):
        used = colours[A.indices[A.indptr[i] : A.indptr[i + 1]]]
        free = np.flatnonzero(~np.isin(np.arange(len(used) + 1), used))
        colours[i] = free[0]
    return colours


def data_costs(d, gate) -> np.ndarray:
    """D = min(d, gate) / gate of Mahalanobis distances d (any shape): 1 for a match off the plane."""
    return np.minimum(np.nan_to_num(d, nan=gate, posinf=gate), gate) / gate


def energy(labels, C, graph: Graph, w, h) -> tuple:
    """(total, data, smoothness, label) terms of the labelling ``labels`` (K,) over the
    columns of C (K, m + 1): column 0 the outlier cost, column j the cost of plane j."""
    data = float(C[np.arange(len(labels)), labels].sum())
    e = graph.edges
    smooth = w * float(np.count_nonzero(labels[e[:, 0]] != labels[e[:, 1]]))
    planes = h * (C.shape[1] - 1)
    return data + smooth + planes, data, smooth, planes


def icm(labels, C, graph: Graph, w) -> np.ndarray:
    """Iterated conditional modes from ``labels`` (K,) over the columns of C (K, m + 1): each
    colour class at once takes its best label given its neighbours', until nothing moves."""
    labels = labels.copy()
    onehot = np.zeros(C.shape)
    onehot[np.arange(len(labels)), labels] = 1.0
    for _ in range(_SWEEPS):
        moved = 0
        for idx, A in zip(graph.classes, graph.rows, strict=True):
            cost = C[idx] + w * (graph.degree[idx, None] - A @ onehot)
            best = np.argmin(cost, axis=1)
            rows = np.arange(len(idx))
            better = cost[rows, best] < cost[rows, labels[idx]] - 1e-12
            if np.any(better):
                moved += int(better.sum())
                onehot[idx[better], labels[idx[better]]] = 0.0
                labels[idx[better]] = best[better]
                onehot[idx[better], best[better]] = 1.0
        if moved == 0:
            break
    return labels


def columns(D, chosen) -> np.ndarray:
    """C (K, m + 1): the outlier cost 1, then the rows of D (L, K) of the ``chosen`` proposals."""
    return np.c_[np.ones(D.shape[1]), D[list(chosen)].T]


def greedy_add(D, h, max_planes) -> list:
    """Proposals (indices into D (L, K)) added while one lowers the data cost plus label cost
    (each addition the one that lowers it most), at most ``max_planes``."""
    chosen, cur = [], np.ones(D.shape[1])
    while len(chosen) < max_planes:
        gain = np.maximum(cur[None] - D, 0.0).sum(axis=1) - h
        gain[chosen] = -np.inf
        best = int(np.argmax(gain))
        if gain[best] <= 0:
            break
        chosen.append(best)
        cur = np.minimum(cur, D[best])
    return chosen


def minimise(D, graph: Graph, w, h, max_planes, chosen=None, labels=None):
    """The labelling of least energy over the proposals D (L, K): ``chosen`` (greedy_add when
    None), ICM from ``labels`` (K,) over them (each match's cheapest column when None), then
    planes removed greedily while a removal lowers the energy. Returns (chosen, labels into
    columns(D, chosen), energy terms)."""
    chosen = greedy_add(D, h, max_planes) if chosen is None else list(chosen)
    C = columns(D, chosen)
    labels = icm(np.argmin(C, axis=1) if labels is None else labels, C, graph, w)
    best = energy(labels, C, graph, w, h)
    while chosen:
        trials = [_without(j, chosen, labels, D, graph, w, h) for j in range(len(chosen))]
        j = int(np.argmin([t[2][0] for t in trials]))
        if trials[j][2][0] >= best[0] - 1e-9:
            break
        chosen, labels, best = trials[j]
    return chosen, labels, best


def _without(j, chosen, labels, D, graph, w, h):
    """(chosen, labels, energy) with plane j (a column of C less one) removed, its matches
    re-labelled by ICM."""
    rest = chosen[:j] + chosen[j + 1 :]
    C = columns(D, rest)
    lab = labels.copy()
    lab[lab == j + 1] = 0
    lab[lab > j + 1] -= 1
    lab = icm(lab, C, graph, w)
    return rest, lab, energy(lab, C, graph, w, h)
