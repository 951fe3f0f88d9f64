"""Growing planes by hypothesis, prediction and verification (Faugeras & Lustman, section 9).

Two modes:

* ``grouping``: tentative point (and segment) matches from a feature matcher, outliers
  included, are split into planes. A hypothesis takes four nearby matches (the paper's
  "n >= 4 primitives supposed coplanar"), A is estimated from them, and the Kalman filter
  of the appendix then predicts every other match: a match inside the Mahalanobis gate
  (eq. 28-29, chi-square at ``confidence``) is accepted and refines A (eq. 23-25), nearest
  first, pass after pass until none is added. A hypothesis that stops below
  ``min_support`` matches is abandoned; of ``hypotheses`` tries the best becomes a plane, its
  matches are removed, and the search goes on for the next plane.
* ``matching``: detected but unmatched keypoints of both images. Hypotheses are formed
  from a few seed matches (``seeds``); A predicts where each keypoint of image 1 must be in
  image 2 and the keypoint of image 2 inside the gate (the only one, or clearly the nearest)
  becomes a match and refines A.

Every step is recorded as an :class:`Event` (hypothesis formed, prediction pass, match
accepted or rejected with its Mahalanobis distance, plane accepted or abandoned) so that
the whole run can be replayed step by step (:meth:`PlaneGrowth.replay`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from explorer import _validate as v
from explorer.geometry.homogeneous import normalize_matrix, unit_norm_jacobian
from explorer.planar.homography import linear_homography
from explorer.planar.primitives import as_lines, as_primitives
from explorer.progress import Cancelled, Control
from explorer.reconstruction.cameras import as_intrinsics, normalized_coordinates

MODES = ("grouping", "matching")


@dataclass
class _Run:
    """The settings and the event log shared by the steps of one run."""

    gate: float
    min_support: int
    max_planes: int
    hypotheses: int
    max_passes: int
    ambiguity: float
    record: bool
    rng: np.random.Generator
    control: Control
    events: list
    states: list = field(default_factory=list)
    prior: tuple | None = None  # (a, P) in the normalized frames, for the first plane


@dataclass
class Event:
    """One step: ``kind`` in {'hypothesis', 'pass', 'accept', 'reject', 'plane', 'abandon'};
    ``hypothesis`` its id; ``plane`` the plane label when one is being grown or accepted;
    ``data``: the step's numbers (indices, Mahalanobis distances, A, predictions ...)."""

    kind: str
    hypothesis: int
    plane: int
    data: dict = field(default_factory=dict)


@dataclass
class Plane:
    """A found plane: ``label`` (>= 1), ``H`` (3, 3) x2 ~ H x1 (unit norm), ``cov`` (8, 8)
    covariance of its Kalman state (a33 = 1, in the Hartley-normalized frames of the matches),
    ``H_cov`` (9, 9) the covariance of H.ravel() in pixels (first order, rank 8), ``members`` (indices of matches, or of
    keypoint pairs in matching mode), ``decomposition`` and ``pruning`` when K1, K2 were
    given (the eight candidates and their verdicts)."""

    label: int
    H: np.ndarray
    cov: np.ndarray
    members: np.ndarray
    decomposition: object = None
    pruning: object = None
    segment_members: np.ndarray = field(default_factory=lambda: np.zeros(0, int))
    H_cov: np.ndarray | None = None


@dataclass
class PlaneGrowth:
    """Result of :func:`grow_planes`: per-match ``labels`` (0 = on no plane), ``planes``,
    the full ``events`` history, and for matching mode the found ``matches`` (K, 2) index
    pairs (keypoint of image 1, keypoint of image 2) with their plane in ``labels``."""

    mode: str
    labels: np.ndarray
    planes: list
    events: list
    elapsed: float
    matches: np.ndarray | None = None
    info: dict = field(default_factory=dict)
    line_labels: np.ndarray | None = None

    def __bool__(self) -> bool:
        return True

    def replay(self, k: int) -> dict:
        """The state after the first ``k`` events: current labels, the hypothesis being
        grown (id, support so far, its A) and the planes accepted so far. Indices in events
        run over the point matches, then the segment matches (``line_labels``)."""
        n = len(self.labels)
        labels = np.zeros(n + (0 if self.line_labels is None else len(self.line_labels)), int)
        support, hyp, A, planes = [], None, None, []
        for ev in self.events[:k]:
            if ev.kind == "hypothesis":
                hyp, support, A = ev.hypothesis, [], ev.data["A"]
            elif ev.kind == "accept":
                support.append(ev.data["index"])
            elif ev.kind == "pass" and "A" in ev.data:
                A = ev.data["A"]
            elif ev.kind == "plane":
                labels[np.asarray(ev.data["members"], int)] = ev.plane
                planes.append(ev.plane)
                support, hyp = [], None
            elif ev.kind == "abandon":
                support, hyp = [], None
            elif ev.kind == "reject" and ev.data.get("stage") == "verification" and ev.data["index"] in support:
                support.remove(ev.data["index"])
        return {
            "labels": labels[:n],
            "line_labels": labels[n:],
            "hypothesis": hyp,
            "support": np.array(support, int),
            "A": A,
            "planes": planes,
        }


# --- the Kalman state of A (a33 = 1), vectorized over matches, in Hartley-normalized frames


def _A(a):
    return np.append(a, 1.0).reshape(3, 3)


def _linearize(a, X1, X2):
    """Eq. (17) at many matches: f (K, 2), df/da (K, 2, 8), df/dx (K, 2, 4) with
    x = (x1, y1, x2, y2)."""
    x1, y1, x2, y2 = X1[:, 0], X1[:, 1], X2[:, 0], X2[:, 1]
    w = a[6] * x1 + a[7] * y1 + 1.0
    f = np.stack([a[0] * x1 + a[1] * y1 + a[2] - x2 * w, a[3] * x1 + a[4] * y1 + a[5] - y2 * w], axis=1)
    k = len(x1)
    one, zero = np.ones(k), np.zeros(k)
    Ja = np.stack(
        [
            np.stack([x1, y1, one, zero, zero, zero, -x2 * x1, -x2 * y1], 1),
            np.stack([zero, zero, zero, x1, y1, one, -y2 * x1, -y2 * y1], 1),
        ],
        axis=1,
    )
    Jx = np.stack(
        [
            np.stack([a[0] - x2 * a[6], a[1] - x2 * a[7], -w, zero], 1),
            np.stack([a[3] - y2 * a[6], a[4] - y2 * a[7], zero, -w], 1),
        ],
        axis=1,
    )
    return f, Ja, Jx


def _lin_points(a, X1, X2, lam):
    """f (K, 2), df/da (K, 2, 8) and W = df/dx Lambda df/dx^T (K, 2, 2) of eq. (17);
    ``lam`` (4,) the variances of (x1, y1, x2, y2)."""
    f, Ja, Jx = _linearize(a, X1, X2)
    return f, Ja, np.einsum("kij,j,klj->kil", Jx, lam, Jx)


def mahalanobis(a, S, X1, X2, lam):
    """Generalized Mahalanobis distances (K,) of eq. (28) for point matches under the state
    (a, S); ``lam`` (4,) the variances of (x1, y1, x2, y2)."""
    return _mahal(*_lin_points(a, X1, X2, lam), S)


def _cov(P):
    """The state covariance S = P^-1 (pseudo-inverse when the information is singular)."""
    try:
        return np.linalg.inv(P)
    except np.linalg.LinAlgError:
        return np.linalg.pinv(P)


def information_update(a, P, X1, X2, lam):
    """Kalman update (23)-(26) with a batch of point measurements, in information form:
    P' = P + sum M^T W^-1 M and a' solving P' a' = P a + sum M^T W^-1 y, with M = df/da,
    W = df/dx Lambda df/dx^T, y = -f + M a (eq. 22) -- the same estimate as updating with
    them one at a time (eq. 27). Returns (a', P')."""
    return _update(a, P, *_lin_points(a, X1, X2, lam))


def _linearize_segments(a, Q1, P2):
    """The endpoint equations f_e = l2^T A q_e (e = a, b) of segment matches whose
    endpoints need not correspond: q_a, q_b = Q1 (K, 4) in image 1, l2 the unit-normal line
    through the endpoints P2 (K, 4) of image 2. Returns f (K, 2), df/da (K, 2, 8) and
    df/dx (K, 2, 8) with x = (q_a, q_b, p_a, p_b)."""
    A = _A(a)
    k = len(Q1)
    pa = np.c_[P2[:, :2], np.ones(k)]
    pb = np.c_[P2[:, 2:], np.ones(k)]
    raw = np.cross(pa, pb)
    rho = np.maximum(np.hypot(raw[:, 0], raw[:, 1]), 1e-300)
    l2 = raw / rho[:, None]

    def skew_cols(v):  # [v]x[:, :2] for each row: (K, 3, 2)
        z = np.zeros(len(v))
        return np.stack([np.stack([z, -v[:, 2]], 1), np.stack([v[:, 2], z], 1), np.stack([-v[:, 1], v[:, 0]], 1)], 1)

    J_raw = np.concatenate([-skew_cols(pb), skew_cols(pa)], axis=2)  # d raw / d(pa, pb): (K, 3, 4)
    rr = np.c_[raw[:, 0], raw[:, 1], np.zeros(k)]
    J_norm = np.eye(3)[None] / rho[:, None, None] - raw[:, :, None] * rr[:, None, :] / (rho**3)[:, None, None]
    J_l = J_norm @ J_raw  # (K, 3, 4)
    f, Ja, Jx = np.zeros((k, 2)), np.zeros((k, 2, 8)), np.zeros((k, 2, 8))
    for e in (0, 1):
        q = np.c_[Q1[:, 2 * e : 2 * e + 2], np.ones(k)]
        Aq = q @ A.T
        f[:, e] = np.einsum("ki,ki->k", l2, Aq)
        Ja[:, e] = np.c_[l2[:, 0:1] * q, l2[:, 1:2] * q, l2[:, 2:3] * q[:, :2]]
        Jx[:, e, 2 * e : 2 * e + 2] = l2 @ A[:, :2]
        Jx[:, e, 4:] = np.einsum("ki,kij->kj", Aq, J_l)
    return f, Ja, Jx


def _lin_any(a, X1, X2, kind, lam):
    """Linearization of mixed matches (rows of X1, X2 (K, 4): points use the first two
    columns, segments all four; ``kind`` (K,) 0 point, 1 segment). Returns f (K, 2),
    df/da (K, 2, 8) and the measurement covariance W (K, 2, 2)."""
    k = len(X1)
    f, Ja, W = np.zeros((k, 2)), np.zeros((k, 2, 8)), np.zeros((k, 2, 2))
    pt = kind == 0
    if np.any(pt):
        f[pt], Ja[pt], W[pt] = _lin_points(a, X1[pt, :2], X2[pt, :2], lam)
    if np.any(~pt):
        lam_s = np.r_[lam[0], lam[0], lam[0], lam[0], lam[2], lam[2], lam[2], lam[2]]
        fs, Jas, Jxs = _linearize_segments(a, X1[~pt], X2[~pt])
        f[~pt], Ja[~pt], W[~pt] = fs, Jas, np.einsum("kij,j,klj->kil", Jxs, lam_s, Jxs)
    return f, Ja, W


def _mahal(f, Ja, W, S):
    """f^T Q^-1 f with Q = W + df/da S df/da^T (eq. 28), inf where Q is singular."""
    Q = W + np.einsum("kij,jl,kml->kim", Ja, S, Ja)
    det = Q[:, 0, 0] * Q[:, 1, 1] - Q[:, 0, 1] * Q[:, 1, 0]
    inv = np.stack([np.stack([Q[:, 1, 1], -Q[:, 0, 1]], 1), np.stack([-Q[:, 1, 0], Q[:, 0, 0]], 1)], 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.einsum("ki,kij,kj->k", f, inv, f) / det
    return np.where(np.isfinite(d) & (det > 0), d, np.inf)


def _update(a, P, f, Ja, W):
    """The information-form update (26) and its estimate, from a linearization."""
    Wi = np.linalg.pinv(W)
    y = -f + np.einsum("kij,j->ki", Ja, a)
    Pn = P + np.einsum("kji,kjl,klm->im", Ja, Wi, Ja)
    rhs = P @ a + np.einsum("kji,kjl,kl->i", Ja, Wi, y)
    try:
        return np.linalg.solve(Pn, rhs), Pn
    except np.linalg.LinAlgError:
        return np.linalg.lstsq(Pn, rhs, rcond=None)[0], Pn + 1e-12 * np.eye(8)


def mahalanobis_any(a, S, X1, X2, kind, lam):
    """Mahalanobis distances (K,) of mixed point and segment matches (see :func:`_lin_any`)."""
    return _mahal(*_lin_any(a, X1, X2, kind, lam), S)


def update_any(a, P, X1, X2, kind, lam):
    """Information-form update (23)-(26) with mixed point and segment matches."""
    return _update(a, P, *_lin_any(a, X1, X2, kind, lam))


def _chi2_2(confidence):
    return float(-2.0 * np.log1p(-confidence))  # chi-square quantile with 2 dof


class _Frames:
    """Hartley frames of both images and the pixel noise in them."""

    def __init__(self, pts1, pts2, sigma):
        from explorer.geometry.homogeneous import hartley_transform

        self.T1, self.T2 = hartley_transform(pts1), hartley_transform(pts2)
        s1, s2 = self.T1[0, 0], self.T2[0, 0]
        self.lam = np.array([s1, s1, s2, s2]) ** 2 * sigma**2

    def n1(self, x):
        return x @ self.T1[:2, :2].T + self.T1[:2, 2]

    def n2(self, x):
        return x @ self.T2[:2, :2].T + self.T2[:2, 2]

    def pixel_H(self, a):
        return normalize_matrix(np.linalg.inv(self.T2) @ _A(a) @ self.T1)

    def pixel_H_cov(self, a, S):
        """(9, 9) covariance of :meth:`pixel_H` (row-major, unit norm, sign rule) from the
        state's (8, 8) covariance S, to first order: vec(T2^-1 A T1) = (T2^-1 kron T1^T) vec(A)."""
        T2i = np.linalg.inv(self.T2)
        J = (unit_norm_jacobian(T2i @ _A(a) @ self.T1) @ np.kron(T2i, self.T1.T))[:, :8]
        return J @ S @ J.T

    def plane(self, label, a, P, members) -> Plane:
        """The :class:`Plane` of state (a, P) with its pixel homography and covariances."""
        S = _cov(P)
        return Plane(label, self.pixel_H(a), S, members, H_cov=self.pixel_H_cov(a, S))


def _seed_state(X1, X2, lam, prior=None):
    """State (a, P) from four (or more) seed matches, or None if they are degenerate. With
    ``prior`` (a0, P0) in the normalized frames (section 9.1), the seeds update the prior
    instead of a weak one."""
    from explorer.planar.primitives import Primitives

    prim = Primitives(X1, X2, np.zeros((0, 3)), np.zeros((0, 3)), None, None)
    A = linear_homography(prim, normalize=False)
    if A is None or abs(A[2, 2]) < 1e-9 * np.abs(A).max():
        return None
    a = (A / A[2, 2]).ravel()[:8]
    if prior is not None:  # the prior's estimate and information, then the seeds (linearized at the prior)
        a0, P0 = prior
        return _update(a0, P0, *_lin_any(a0, np.c_[X1, 0 * X1], np.c_[X2, 0 * X2], np.zeros(len(X1), int), lam))
    return information_update(a, np.eye(8) * 1e-8, X1, X2, lam)  # a weak prior, then the seeds


def prior_in_frames(prior, frames) -> tuple:
    """A prior on A in pixels -- (a (8,), S (8, 8)) with a33 = 1, or an
    :class:`explorer.kalman.homography.HomographyPrior` -- as (a, P) in the Hartley frames
    of the growth (first-order: the 8 x 8 Jacobian of the change of frames)."""
    from explorer.kalman.homography import parse_prior

    a_pix, S_pix = parse_prior(prior)

    def to_frame(a):
        An = frames.T2 @ _A(a) @ np.linalg.inv(frames.T1)
        return (An / An[2, 2]).ravel()[:8]

    a_n = to_frame(a_pix)
    h = 1e-7 * np.maximum(np.abs(a_pix), 1e-9)
    J = np.stack([(to_frame(a_pix + hk * e) - to_frame(a_pix - hk * e)) / (2 * hk) for hk, e in zip(h, np.eye(8))], 1)
    return a_n, np.linalg.pinv(J @ S_pix @ J.T)


def _seed_indices(rng, pool_pts, k=4, spread=6):
    """A random match of the pool and three of its ``spread`` nearest neighbours in image 1."""
    i = rng.integers(len(pool_pts))
    d = np.linalg.norm(pool_pts - pool_pts[i], axis=1)
    near = np.argsort(d)[1 : spread + 1]
    if len(near) < k - 1:
        return None
    return np.r_[i, rng.choice(near, k - 1, replace=False)]


def _by_distance(X1, cand, centre):
    """Candidates ordered by their distance in image 1 from the hypothesis' centre."""
    return cand[np.argsort(np.linalg.norm(X1[cand] - centre, axis=1), kind="stable")]


def _chunks(n, first=8):
    """Slices of doubling size over range(n): the region grows outwards, and the state is
    refined by the nearer matches before the farther ones are tested."""
    start, size = 0, first
    while start < n:
        yield slice(start, start + size)
        start, size = start + size, 2 * size


@dataclass
class _Store:
    """Matches in the normalized frames: X1, X2 (K, 4) (points use the first two columns),
    ``kind`` (K,) 0 point / 1 segment, ``pos`` (K, 2) where each lies in image 1 (a point,
    or a segment's midpoint) for the nearest-first order."""

    X1: np.ndarray
    X2: np.ndarray
    kind: np.ndarray
    pos: np.ndarray
    lam: np.ndarray
    frames: object = None

    def d(self, a, P, idx):
        return mahalanobis_any(a, _cov(P), self.X1[idx], self.X2[idx], self.kind[idx], self.lam)

    def update(self, a, P, idx):
        return update_any(a, P, self.X1[idx], self.X2[idx], self.kind[idx], self.lam)


def _store(frames, x1, x2, s1=None, s2=None) -> _Store:
    pts1, pts2 = frames.n1(x1), frames.n2(x2)
    X1, X2 = np.c_[pts1, np.zeros((len(x1), 2))], np.c_[pts2, np.zeros((len(x1), 2))]
    kind, pos = np.zeros(len(x1), int), pts1
    if s1 is not None and len(s1):
        q = np.c_[frames.n1(s1[:, :2]), frames.n1(s1[:, 2:])]
        r = np.c_[frames.n2(s2[:, :2]), frames.n2(s2[:, 2:])]
        X1, X2 = np.r_[X1, q], np.r_[X2, r]
        kind = np.r_[kind, np.ones(len(s1), int)]
        pos = np.r_[pos, 0.5 * (q[:, :2] + q[:, 2:])]
    return _Store(X1, X2, kind, pos, frames.lam, frames)


def _accept_event(st, i, d, hyp, plane):
    return Event(
        "accept", hyp, plane, {"index": int(i), "distance": float(d), "kind": "segment" if st.kind[i] else "point"}
    )


def _pixel_state(st: _Store, a, P) -> dict:
    """The state that gates a pass's first chunk, in pixels: ``H_start`` (3, 3, unit norm) and
    ``H_cov_start`` (9, 9), so that a view can draw the filter's own gates (eq. 28)."""
    if st.frames is None:
        return {}
    S = _cov(P)
    return {"H_start": st.frames.pixel_H(a), "H_cov_start": st.frames.pixel_H_cov(a, S)}


def _grow(a, P, st: _Store, pool, run: _Run, hyp, plane, centre):
    """Grow one hypothesis over the matches ``pool`` (indices into the store), nearest
    first: each chunk of candidates is gated with the current state (eq. 28-29) and the
    accepted ones update it (eq. 23-26) before the next, farther chunk. Passes repeat over
    what is left until one adds nothing. Returns (a, P, support indices)."""
    support = np.zeros(len(st.X1), bool)
    for p in range(run.max_passes):
        cand = _by_distance(st.pos, pool[~support[pool]], centre)
        added, rej, rej_d = 0, [], []
        start = _pixel_state(st, a, P) if run.record else {}
        for sl in _chunks(len(cand)):
            c = cand[sl]
            d = st.d(a, P, c)
            ok = d < run.gate
            run.events.extend(_accept_event(st, i, di, hyp, plane) for i, di in zip(c[ok], d[ok], strict=True))
            if run.record:
                near = ~ok & (d < 4 * run.gate)
                rej.append(c[near])
                rej_d.append(d[near])
            if np.any(ok):
                support[c[ok]] = True
                added += int(ok.sum())
                a, P = st.update(a, P, c[ok])
        data = {"candidates": len(cand), "accepted": added, "gate": run.gate, "pass": p, **start}
        if run.record and rej:
            data.update(rejected=np.concatenate(rej), rejected_distance=np.concatenate(rej_d))
        run.events.append(Event("pass", hyp, plane, data))
        if added == 0:
            break
    return _verify(a, P, st, support, run, hyp, plane)


def _verify(a, P, st: _Store, support, run: _Run, hyp, plane, rounds=3):
    """Re-test every accepted match against the final state (matches accepted early, while
    the gate was wide, may not fit the plane the others define) and refit A from those that
    do, until none is dropped."""
    sup = np.flatnonzero(support)
    for _ in range(rounds):
        if len(sup) < 4:
            break
        d = st.d(a, P, sup)
        bad = d >= run.gate
        if not np.any(bad):
            break
        run.events.extend(
            Event("reject", hyp, plane, {"index": int(i), "distance": float(di), "stage": "verification"})
            for i, di in zip(sup[bad], d[bad], strict=True)
        )
        sup = sup[~bad]
        for _ in range(2):  # refit, then relinearized at the refit
            a, P = st.update(a, np.eye(8) * 1e-8, sup)
    return a, P, sup


def _try_hypothesis(st, pool, run, hyp, label):
    """Form one hypothesis from four neighbouring point matches of the pool and grow it;
    returns (a, P, support) or None (the events say why)."""
    points = pool[st.kind[pool] == 0]
    seed = _seed_indices(run.rng, st.pos[points])
    if seed is None:
        return None
    seed = points[seed]
    state = _seed_state(st.X1[seed, :2], st.X2[seed, :2], st.lam, run.prior if label == 1 else None)
    if state is None:
        run.events.append(Event("abandon", hyp, 0, {"reason": "degenerate seed", "seed": seed}))
        return None
    run.events.append(Event("hypothesis", hyp, label, {"seed": seed, "A": st.frames.pixel_H(state[0])}))
    try:
        a, P, sup = _grow(*state, st, pool, run, hyp, label, st.pos[seed].mean(axis=0))
    except np.linalg.LinAlgError:
        run.events.append(Event("abandon", hyp, 0, {"reason": "numerically degenerate state"}))
        return None
    if len(sup) < run.min_support:
        run.events.append(Event("abandon", hyp, 0, {"reason": f"only {len(sup)} matches (< {run.min_support})"}))
        return None
    run.events.append(Event("candidate", hyp, label, {"support": len(sup)}))
    return a, P, sup


def _group(st: _Store, frames, run: _Run):
    labels = np.zeros(len(st.X1), int)
    planes, hyp = [], 0
    while len(planes) < run.max_planes:
        pool = np.flatnonzero(labels == 0)
        if len(pool) < max(run.min_support, 4) or np.count_nonzero(st.kind[pool] == 0) < 4:
            break
        best = None
        for _ in range(run.hypotheses):
            run.control.step(hyp)
            hyp += 1
            out = _try_hypothesis(st, pool, run, hyp, len(planes) + 1)
            if out is not None and (best is None or len(out[2]) > len(best[2])):
                best = (*out, hyp)
        if best is None:
            break
        a, P, sup, h = best
        label = len(planes) + 1
        labels[sup] = label
        planes.append(frames.plane(label, a, P, sup))
        run.events.append(Event("plane", h, label, {"members": sup, "A": planes[-1].H}))
    return labels, planes, hyp


def _predict(a, S, X1, lam):
    """Predicted points A x1 (K, 2) of image 2 and their covariance (K, 2, 2) (state and
    both images' noise), from the implicit form at x2 = prediction divided by w^2."""
    h = X1 @ _A(a)[:, :2].T + _A(a)[:, 2]
    w = h[:, 2]
    p = h[:, :2] / w[:, None]
    _, Ja, Jx = _linearize(a, X1, p)
    Q = np.einsum("kij,j,klj->kil", Jx, lam, Jx) + np.einsum("kij,jl,kml->kim", Ja, S, Ja)
    return p, Q / (w**2)[:, None, None]


def _match_pass(a, P, K1n, K2n, cand1, free2, lam, gate, ambiguity, tree):
    """Prediction and verification for the keypoints ``cand1`` of image 1: (i, j, d) of
    the accepted pairs: the keypoint j of image 2 inside the gate of i's prediction that is
    the only one, or nearer than ``ambiguity`` times the second; one claim per j."""
    S = _cov(P)
    if len(cand1) == 0:
        return np.zeros((0, 3))
    p, Q = _predict(a, S, K1n[cand1], lam)
    radius = np.sqrt(gate * np.linalg.eigvalsh(Q)[:, -1])
    ok = np.isfinite(radius) & np.all(np.isfinite(p), axis=1) & (radius < 1.0)  # < half the normalized image
    if not np.any(ok):
        return np.zeros((0, 3))
    lists = tree.query_ball_point(p[ok], radius[ok])
    counts = np.array([len(x) for x in lists])
    if counts.sum() == 0:
        return np.zeros((0, 3))
    pk = np.repeat(np.flatnonzero(ok), counts)
    pj = np.concatenate([np.asarray(x, int) for x in lists if len(x)])
    keep = free2[pj]
    pk, pj = pk[keep], pj[keep]
    if len(pk) == 0:
        return np.zeros((0, 3))
    d = mahalanobis(a, S, K1n[cand1[pk]], K2n[pj], lam)
    order = np.lexsort((d, pk))
    pk, pj, d = pk[order], pj[order], d[order]
    first = np.flatnonzero(np.r_[True, pk[1:] != pk[:-1]])
    second = first + 1
    has2 = (second < len(pk)) & (np.r_[pk, -1][np.minimum(second, len(pk))] == pk[first])
    d2 = np.where(has2, d[np.minimum(second, len(pk) - 1)], np.inf)
    good = (d[first] < gate) & (d[first] < ambiguity * d2)
    out = np.c_[cand1[pk[first[good]]], pj[first[good]], d[first[good]]]
    if len(out) == 0:
        return out
    order = np.lexsort((out[:, 2], out[:, 1]))  # per keypoint of image 2, the nearest claim
    out = out[order]
    return out[np.r_[True, out[1:, 1] != out[:-1, 1]]]


def _match(k1, k2, s1, s2, frames, run: _Run):
    gate, min_support, max_planes, hypotheses = run.gate, run.min_support, run.max_planes, run.hypotheses
    rng, control, events, max_passes, ambiguity = run.rng, run.control, run.events, run.max_passes, run.ambiguity
    from scipy.spatial import cKDTree

    K1n, K2n, S1n, S2n = frames.n1(k1), frames.n2(k2), frames.n1(s1), frames.n2(s2)
    tree = cKDTree(K2n)
    used1, used2 = np.zeros(len(k1), bool), np.zeros(len(k2), bool)
    found, planes, hyp = [], [], 0
    while len(planes) < max_planes:
        best = None
        for _ in range(hypotheses):
            control.step(hyp)
            hyp += 1
            seed = _seed_indices(rng, S1n)
            state = None if seed is None else _seed_state(S1n[seed], S2n[seed], frames.lam)
            if state is None:
                continue
            label = len(planes) + 1
            events.append(Event("hypothesis", hyp, label, {"seed": seed, "A": frames.pixel_H(state[0])}))
            a, P = state
            f1, f2, got = ~used1, ~used2, []
            centre = S1n[seed].mean(axis=0)
            for p in range(max_passes):
                added = 0
                cand = _by_distance(K1n, np.flatnonzero(f1), centre)
                for sl in _chunks(len(cand)):
                    acc = _match_pass(a, P, K1n, K2n, cand[sl][f1[cand[sl]]], f2, frames.lam, gate, ambiguity, tree)
                    if len(acc) == 0:
                        continue
                    i, j = acc[:, 0].astype(int), acc[:, 1].astype(int)
                    for ii, jj, dd in acc:
                        events.append(
                            Event("accept", hyp, label, {"index": int(ii), "match": int(jj), "distance": float(dd)})
                        )
                    f1[i], f2[j] = False, False
                    got.append(acc)
                    added += len(acc)
                    a, P = information_update(a, P, K1n[i], K2n[j], frames.lam)
                events.append(Event("pass", hyp, label, {"pass": p, "accepted": added, "gate": gate}))
                if added == 0:
                    break
            got = np.concatenate(got) if got else np.zeros((0, 3))
            if len(got) >= 4:  # re-test every pair against the final state, as in grouping mode
                i, j = got[:, 0].astype(int), got[:, 1].astype(int)
                d = mahalanobis(a, _cov(P), K1n[i], K2n[j], frames.lam)
                bad = d >= gate
                for ii, jj, dd in zip(i[bad], j[bad], d[bad], strict=True):
                    events.append(
                        Event(
                            "reject",
                            hyp,
                            label,
                            {"index": int(ii), "match": int(jj), "distance": float(dd), "stage": "verification"},
                        )
                    )
                got = got[~bad]
            if len(got) < min_support:
                events.append(Event("abandon", hyp, 0, {"reason": f"only {len(got)} matches (< {min_support})"}))
                continue
            if best is None or len(got) > len(best[2]):
                best = (a, P, got, hyp)
        if best is None:
            break
        a, P, got, h = best
        label = len(planes) + 1
        i, j = got[:, 0].astype(int), got[:, 1].astype(int)
        used1[i], used2[j] = True, True
        offset = sum(len(f) for f in found)
        rows = np.arange(offset, offset + len(i))
        found.append(np.c_[i, j, np.full(len(i), label)])
        planes.append(frames.plane(label, a, P, rows))
        run.states.append((label, h, (a, P)))
        events.append(Event("plane", h, label, {"members": rows, "keypoints1": i, "keypoints2": j, "A": planes[-1].H}))
    m = np.concatenate(found) if found else np.zeros((0, 3), int)
    return m, planes, hyp


def _segment_pass(a, P, G1, G2, free1, free2, lam, gate, ambiguity, min_overlap=0.3):
    """Segments of image 1 predicted by the plane (a, P) and verified among the segments of
    image 2 (normalized frames, (M, 4)): the endpoint equations inside the gate, the carried
    segment overlapping the candidate by ``min_overlap`` of the shorter, the nearest unique
    (ambiguity rule as for points), one claim per segment of image 2. (i, j, d) rows."""
    i1, i2 = np.flatnonzero(free1), np.flatnonzero(free2)
    if len(i1) == 0 or len(i2) == 0:
        return np.zeros((0, 3))
    A = _A(a)
    ends = [np.c_[G1[i1, 2 * e : 2 * e + 2], np.ones(len(i1))] @ A.T for e in (0, 1)]
    ca, cb = (q[:, :2] / q[:, 2:3] for q in ends)  # carried endpoints (K1, 2)
    pi, pj = np.repeat(np.arange(len(i1)), len(i2)), np.tile(np.arange(len(i2)), len(i1))
    sa, sb = G2[i2[pj], :2], G2[i2[pj], 2:]
    u = sb - sa
    length = np.maximum(np.linalg.norm(u, axis=1), 1e-12)
    u = u / length[:, None]
    ta, tb = np.einsum("ij,ij->i", ca[pi] - sa, u), np.einsum("ij,ij->i", cb[pi] - sa, u)
    lo, hi = np.minimum(ta, tb), np.maximum(ta, tb)
    overlap = np.clip(np.minimum(hi, length) - np.maximum(lo, 0), 0, None)
    ok = overlap >= min_overlap * np.maximum(np.minimum(hi - lo, length), 1e-12)
    if not np.any(ok):
        return np.zeros((0, 3))
    pi, pj = pi[ok], pj[ok]
    d = mahalanobis_any(a, _cov(P), G1[i1[pi]], G2[i2[pj]], np.ones(len(pi), int), lam)
    order = np.lexsort((d, pi))
    pi, pj, d = pi[order], pj[order], d[order]
    first = np.flatnonzero(np.r_[True, pi[1:] != pi[:-1]])
    nxt = np.minimum(first + 1, len(pi) - 1)
    d2 = np.where((first + 1 < len(pi)) & (pi[nxt] == pi[first]), d[nxt], np.inf)
    good = (d[first] < gate) & (d[first] < ambiguity * d2)
    out = np.c_[i1[pi[first[good]]], i2[pj[first[good]]], d[first[good]]]
    if len(out) == 0:
        return out
    out = out[np.lexsort((out[:, 2], out[:, 1]))]
    return out[np.r_[True, out[1:, 1] != out[:-1, 1]]]


def _match_segments(planes_state, seg1, seg2, frames, run, events):
    """Match detected segments plane by plane (largest first), each accepted match refining
    its plane's state. Returns (M, 3) rows (segment of image 1, segment of image 2, label)."""
    G1 = np.c_[frames.n1(seg1[:, :2]), frames.n1(seg1[:, 2:])]
    G2 = np.c_[frames.n2(seg2[:, :2]), frames.n2(seg2[:, 2:])]
    free1, free2 = np.ones(len(seg1), bool), np.ones(len(seg2), bool)
    rows = []
    for label, hyp, (a, P) in planes_state:
        for _ in range(run.max_passes):
            acc = _segment_pass(a, P, G1, G2, free1, free2, frames.lam, run.gate, run.ambiguity)
            if len(acc) == 0:
                break
            i, j = acc[:, 0].astype(int), acc[:, 1].astype(int)
            events.extend(
                Event(
                    "accept",
                    hyp,
                    label,
                    {"segment": int(ii), "match": int(jj), "distance": float(dd), "kind": "segment"},
                )
                for ii, jj, dd in acc
            )
            free1[i], free2[j] = False, False
            rows.append(np.c_[i, j, np.full(len(i), label)])
            a, P = update_any(a, P, G1[i], G2[j], np.ones(len(i), int), frames.lam)
    return np.concatenate(rows).astype(int) if rows else np.zeros((0, 3), int)


def _line_point_matches(g, seg1, seg2, K1, K2):
    """Section 9: with the motion known, each matched segment gives two point matches, the
    endpoints of its image-1 segment and the intersections of their epipolar lines with the
    matched line of image 2. Returns (x1 (2M, 2), x2 (2M, 2)) or None."""
    from explorer.planar.epipolar_transfer import fundamental_from_plane_motion, points_from_line_match
    from explorer.planar.primitives import segment_lines

    motion = g.info.get("motion")
    if motion is None or g.info.get("segment_matches") is None or not len(g.info["segment_matches"]):
        return None
    c = motion["choice"].chosen[0]
    if not np.linalg.norm(c.t_over_d) > 1e-12:  # a pure rotation: no epipolar geometry
        return None
    F = fundamental_from_plane_motion(c.R, c.t_over_d, K1, K2)
    m = g.info["segment_matches"]
    l2 = segment_lines(seg2[m[:, 1]])
    pairs = [points_from_line_match(F, seg1[i], line) for i, line in zip(m[:, 0], l2, strict=True)]
    pairs = [q for q in pairs if q is not None and np.all(np.isfinite(q[1]))]
    if not pairs:
        return None
    return np.concatenate([q[0] for q in pairs]), np.concatenate([q[1] for q in pairs])


def _decompose(planes, K1, K2, pts1, pts2):
    from explorer.planar.decomposition import decompose_pixel_homography, prune

    for pl, (x1, x2) in zip(planes, zip(pts1, pts2, strict=True), strict=True):
        dec = decompose_pixel_homography(pl.H, K1, K2)
        if not dec:
            continue
        n1, n2 = normalized_coordinates(K1, x1), normalized_coordinates(K2, x2)
        pl.decomposition, pl.pruning = dec, prune(dec, n1, n2)


def _common_motion(planes):
    """Section 6: the motion chosen by the two largest planes' Proposition-4 survivors
    (their common (R, t direction)), or None."""
    from explorer.planar.disambiguation import by_second_plane

    with_pruning = sorted((p for p in planes if p.pruning is not None), key=lambda p: -len(p.members))
    if len(with_pruning) < 2:
        return None
    a, b = with_pruning[:2]
    choice = by_second_plane(a.pruning.after_proposition4, b.pruning.after_proposition4)
    return {"planes": (a.label, b.label), "choice": choice} if choice and choice.consistent else None


def grow_planes(
    x1=None,
    x2=None,
    *,
    mode: str = "grouping",
    lines1=None,
    lines2=None,
    keypoints1=None,
    keypoints2=None,
    segments1=None,
    segments2=None,
    sigma: float = 1.0,
    confidence: float = 0.99,
    min_support: int = 20,
    max_planes: int = 8,
    hypotheses: int = 100,
    max_passes: int = 20,
    ambiguity: float = 0.25,
    K1=None,
    K2=None,
    prior=None,
    rng=None,
    record: bool = False,
    progress=None,
    cancel=None,
) -> PlaneGrowth:
    """Find planes by hypothesis, prediction and verification (section 9).

    grouping mode : x1, x2 (N, 2) tentative pixel matches (outliers allowed), and optionally
        lines1, lines2 (M, 4) tentative segment matches whose endpoints need not correspond
        (their labels are ``line_labels``; hypotheses are formed from points).
    matching mode : keypoints1 (N1, 2), keypoints2 (N2, 2) detected, unmatched pixel
        points; x1, x2 a few seed matches from which hypotheses are formed; optionally
        segments1 (M1, 4), segments2 (M2, 4) detected, unmatched segments, matched plane by
        plane once the planes are found (``info['segment_matches']``: rows (segment of
        image 1, segment of image 2, plane)); with K1, K2 each segment match then gives two
        point matches through the epipolar lines of the common motion (section 9;
        ``info['line_point_matches']``).
    sigma : pixel noise (std) of every coordinate. confidence : of the Mahalanobis gate
        (chi-square, 2 dof). min_support : matches a hypothesis needs to become a plane.
    hypotheses : tries per plane (the best is kept). ambiguity : in matching mode, the
        nearest candidate must be below this fraction of the second's distance.
    K1, K2 : intrinsics (3, 3), upper triangular and invertible (else ValueError); when
        given, each plane carries its decomposition into the eight candidates and their
        pruning, and ``info['motion']`` the motion on which the two largest planes agree
        (section 6, disambiguation by a second plane).
        prior : a priori knowledge on the first plane's A (section 9.1), in pixels: (a (8,),
            S (8, 8)) with a33 = 1 or a ``HomographyPrior`` of
            :func:`explorer.kalman.homography.prior_from_motion` (grouping mode).
        record : keep the rejected candidates of every
        pass in the events (for the app's display; more memory).
    Returns :class:`PlaneGrowth`; ``labels`` are per tentative match (grouping) or per found
    match (matching), 0 for no plane.
    """
    t0 = time.perf_counter()
    v.choice(mode, "mode", MODES)
    v.positive(sigma, "sigma")
    v.probability(confidence, "confidence")
    for name, val in (
        ("min_support", min_support),
        ("max_planes", max_planes),
        ("hypotheses", hypotheses),
        ("max_passes", max_passes),
    ):
        v.positive(val, name, integer=True)
    v.probability(ambiguity, "ambiguity")
    if (K1 is None) != (K2 is None):
        raise ValueError("K1 and K2 must be given together")
    if K1 is not None:
        K1, K2 = as_intrinsics(K1, "K1"), as_intrinsics(K2, "K2")
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    control, events, gate = Control(progress, cancel, total=hypotheses * max_planes), [], _chi2_2(confidence)
    run = _Run(gate, min_support, max_planes, hypotheses, max_passes, ambiguity, record, gen, control, events)
    prim = as_primitives(x1, x2)
    try:
        with np.errstate(all="ignore"):
            if mode == "grouping":
                if prim.n_points < 4:
                    raise ValueError(f"x1, x2: grouping needs at least 4 matches, got {prim.n_points}")
                seg = as_primitives(x1, x2, lines1, lines2) if lines1 is not None else None
                s1 = None if seg is None else seg.s1
                s2 = None if seg is None else seg.s2
                if lines1 is not None and s1 is None:
                    raise ValueError("lines1, lines2: grouping takes line matches as segments (M, 4)")
                ends1 = prim.x1 if s1 is None else np.r_[prim.x1, s1[:, :2], s1[:, 2:]]
                ends2 = prim.x2 if s2 is None else np.r_[prim.x2, s2[:, :2], s2[:, 2:]]
                frames = _Frames(ends1, ends2, sigma)
                run.prior = None if prior is None else prior_in_frames(prior, frames)
                st = _store(frames, prim.x1, prim.x2, s1, s2)
                all_labels, planes, nh = _group(st, frames, run)
                n = prim.n_points
                labels, line_labels = all_labels[:n], all_labels[n:]
                for pl in planes:
                    pl.segment_members = pl.members[pl.members >= n] - n
                    pl.members = pl.members[pl.members < n]
                matches, pts = None, [(prim.x1[p.members], prim.x2[p.members]) for p in planes]
            else:
                line_labels = None
                k1, k2 = (
                    v.as_points(keypoints1, "keypoints1", min_count=4, max_abs=v.MAX_COORDINATE),
                    v.as_points(keypoints2, "keypoints2", min_count=4, max_abs=v.MAX_COORDINATE),
                )
                if prim.n_points < 4:
                    raise ValueError(f"x1, x2: matching needs at least 4 seed matches, got {prim.n_points}")
                frames = _Frames(k1, k2, sigma)
                m, planes, nh = _match(k1, k2, prim.x1, prim.x2, frames, run)
                labels, matches = m[:, 2].astype(int), m[:, :2].astype(int)
                pts = [(k1[matches[p.members, 0]], k2[matches[p.members, 1]]) for p in planes]
                seg_matches = None
                if segments1 is not None:
                    g1, g2 = (
                        as_lines(s, name, columns=(4,))
                        for s, name in ((segments1, "segments1"), (segments2, "segments2"))
                    )
                    order = sorted(run.states, key=lambda st: -len(next(p for p in planes if p.label == st[0]).members))
                    seg_matches = _match_segments(order, g1, g2, frames, run, events)
                    for pl in planes:
                        pl.segment_members = np.flatnonzero(seg_matches[:, 2] == pl.label)
    except Cancelled as exc:
        from explorer.failure import EstimationFailure

        return EstimationFailure("grow_planes", str(exc), time.perf_counter() - t0)
    info = {"hypotheses": nh, "gate": gate}
    if mode == "matching":
        info["segment_matches"] = seg_matches
    if K1 is not None and planes:
        _decompose(planes, K1, K2, *zip(*pts))
        info["motion"] = _common_motion(planes)
    result = PlaneGrowth(
        mode,
        labels,
        planes,
        events,
        time.perf_counter() - t0,
        matches,
        info,
        line_labels if mode == "grouping" else None,
    )
    if mode == "matching" and segments1 is not None and K1 is not None:
        result.info["line_point_matches"] = _line_point_matches(result, g1, g2, K1, K2)
    return result
