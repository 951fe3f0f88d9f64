"""The homography kernel of the USAC loop (:mod:`explorer.robust.usac`) and the ``usac``
method of :func:`explorer.planar.homography.estimate_homography`.

Points and lines mix as everywhere in the planar engine (Faugeras & Lustman, sections 3
and 7): a minimal sample is four primitives, each giving two equations of the DLT
(:func:`explorer.planar.primitives.design`). Models live in the Hartley frames of the
primitives. The residual of a point is its symmetric transfer error,
sqrt((|x2 - H x1|^2 + |x1 - H^-1 x2|^2) / 2) in pixels; of a line, the one of
:func:`explorer.planar.primitives.residuals` (the larger endpoint distance in image 2).

* Sample check: four points of a sample must keep their orientation — every triangle of
  them turns the same way in both images, or every one the other way (a plane seen from
  one side; Hartley and Zisserman 2.3, "an oriented homography") — and no three may be
  collinear.
* Three thresholds (pixels of the residual above): ``threshold`` scores the models and
  counts the stopping rule's inliers; ``lo_threshold`` (default ``REFINE_FACTOR`` = sqrt(3)
  times ``threshold``) selects the inliers that local optimisation and the final refinement
  fit, with the score's weights at that threshold; ``mask_threshold`` (default
  ``threshold``) sets the returned mask.
* Final refinement: Levenberg-Marquardt (scipy) on the Sampson distances of the refinement
  inliers (``POLISH_COST``; the first-order geometric error of a match with noise in both
  images, the gold standard's cost to first order), eight parameters (the largest entry of
  H held fixed), kept only when the refinement's own cost (the score's loss at
  ``lo_threshold`` of sqrt(2) times the Sampson distances, on the scale of the transfer
  error) does not get worse; then MAGSAC++'s sigma-consensus on every match on the same
  residuals, with a largest threshold from the noise of the refinement inliers
  (:mod:`explorer.robust.sigma_consensus`), each round kept only when its own loss falls —
  unless Huber's or Cauchy's M-estimator has a significantly smaller asymptotic variance on
  those residuals (a heavier tail than a Gaussian, as real matches have), which then
  reweights them instead (:mod:`explorer.robust.least_variance`; ``info['final_weights']``).
* Closing: after the loop, the ``CLOSING`` least-cost minimal models that LO did not see go
  through it too (:func:`explorer.robust.usac._closing`), as for F.
* Samples: at most ``MAX_SAMPLES`` (100,000), as for F: a cap of 10,000 cuts the stopping
  rule short from about 85 % outliers on (a plane of 23 matches among 189 real ones:
  docs/estimators.md).
"""

from __future__ import annotations

from itertools import combinations

import numpy as np
from scipy.optimize import least_squares

from explorer._validate import MAX_SAMPLES
from explorer.geometry.homography_dlt import null_vectors_8x9
from explorer.planar.primitives import Primitives, design, normalizing_transforms, residuals, transform
from explorer.robust.least_variance import final_reweighting
from explorer.robust.scores import make_score
from explorer.robust.usac import CLOSING_POOL, UsacOptions, usac_loop

_TRIANGLES = np.array(list(combinations(range(4), 3)))
#: The refinement threshold's default, in units of the scoring threshold: sqrt(3). A point's
#: residual has two degrees of freedom, so at noise s P(r > t) = exp(-t^2 / (4 s^2)) (the
#: symmetric transfer error of a match with noise s in both images is about s sqrt(2) per
#: coordinate). Where the scoring threshold leaves out 10 % of the inliers (3 px at s = 1 px),
#: sqrt(3) times it leaves out 0.1 %, i.e. the refinement covers the inliers with the
#: confidence of the stopping rule (0.999). Refitting on the set cut at the scoring
#: threshold drops the inliers whose transfer error H magnifies -- far out, where H
#: stretches the image, those that fix it best -- and costs accuracy (measured in
#: docs/benchmarks/robust.md: 0.31 -> 0.26 px at 70 % outliers).
REFINE_FACTOR = 3.0**0.5


#: Local optimisation's inner samples: their size and number per LO round.
LO_SAMPLE, LO_INNER = 12, 10
#: The final refinement's cost: "sampson" (the default: Sampson distances, the first-order
#: geometric error of a match with noise in both images, Hartley & Zisserman 4.2.6) or
#: "transfer" (symmetric transfer errors, the default before; measured in docs/estimators.md).
POLISH_COST = "sampson"
#: sqrt(2): a Sampson distance times it is on the scale of the symmetric transfer error (at
#: noise s in both images and a near-similarity H, E d_sampson^2 = 2 s^2, E r_transfer^2 = 4 s^2).
SAMPSON_SCALE = 2.0**0.5
#: Minimal models of least cost that go through local optimisation after the loop
#: (:func:`explorer.robust.usac._closing`, as for F; 0: none). On few matches an all-inlier
#: minimal model seldom beats a locally optimised wrong consensus, so LO in the loop never
#: sees one: 30 matches with 70 % outliers, 1 px noise, 60 planes: 14 wrong consensuses
#: without, 8 with (tests/test_usac_homography_closing7.py; docs/estimators.md).
CLOSING = CLOSING_POOL


def _det3(a, b, c):
    """Orientations det[a b c] of point triples (..., 2) (homogeneous w = 1)."""
    return (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - (b[..., 1] - a[..., 1]) * (c[..., 0] - a[..., 0])


class UsacHomographyKernel:
    """The kernel on validated :class:`Primitives` (pixels)."""

    sample_size = 4
    min_fit = 5

    def __init__(self, prim: Primitives):
        self.prim = prim
        self.T1, self.T2 = normalizing_transforms(prim)
        self.nprim = transform(prim, self.T1, self.T2)
        self.rows = design(self.nprim).reshape(-1, 2, 9)
        self.n, self.n_points = len(prim), prim.n_points
        self.s1, self.s2 = float(self.T1[0, 0]), float(self.T2[0, 0])
        p1, p2 = self.nprim.x1, self.nprim.x2
        self.h1 = np.c_[p1, np.ones(len(p1))].T  # (3, N)
        self.h2 = np.c_[p2, np.ones(len(p2))].T

    def fit_minimal(self, idx: np.ndarray):
        """Models (S, 1, 3, 3) of the minimal samples ``idx`` (S, 4), normalized frames; validity (S, 1)."""
        h, ok = null_vectors_8x9(self.rows[idx].reshape(len(idx), 8, 9))
        return h.reshape(-1, 1, 3, 3), ok[:, None]

    def check_sample(self, H: np.ndarray, idx: np.ndarray) -> np.ndarray:
        """Whether each sample (S, 4) keeps its points' orientation and has no three collinear (module docstring)."""
        pts = np.all(idx < self.n_points, axis=1)
        ok = np.ones(len(idx), bool)
        if pts.any():
            q = np.where(pts[:, None], idx, 0)
            a = _det3(*(self.nprim.x1[q[:, _TRIANGLES[:, k]]] for k in range(3)))
            b = _det3(*(self.nprim.x2[q[:, _TRIANGLES[:, k]]] for k in range(3)))
            s = np.sign(a * b)
            same = np.all(s > 0, axis=1) | np.all(s < 0, axis=1)
            ok = np.where(pts, same & (np.abs(a).min(axis=1) > 1e-6) & (np.abs(b).min(axis=1) > 1e-6), ok)
        return ok[:, None] & np.ones(H.shape[:2], bool)

    def _point_residuals_sq(self, H, subset):
        K = H.shape[0]
        h1, h2 = (self.h1, self.h2) if subset is None else (self.h1[:, subset], self.h2[:, subset])
        Hi = np.linalg.inv(H)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            y = (H.reshape(3 * K, 3) @ h1).reshape(K, 3, -1)
            z = (Hi.reshape(3 * K, 3) @ h2).reshape(K, 3, -1)
            d2 = ((y[:, 0] / y[:, 2] - h2[0]) ** 2 + (y[:, 1] / y[:, 2] - h2[1]) ** 2) / self.s2**2
            d1 = ((z[:, 0] / z[:, 2] - h1[0]) ** 2 + (z[:, 1] / z[:, 2] - h1[1]) ** 2) / self.s1**2
            return 0.5 * (d1 + d2)

    def residuals_sq(self, H: np.ndarray, subset=None) -> np.ndarray:
        """Squared residuals in pixels (K, N) of normalized models H (K, 3, 3); inf where undefined."""
        if subset is not None:
            subset = np.asarray(subset)
            pts, lines = subset[subset < self.n_points], subset[subset >= self.n_points] - self.n_points
        else:
            pts, lines = None, None
        parts = [self._point_residuals_sq(H, pts)] if self.n_points else []
        if self.prim.n_lines and (lines is None or len(lines)):
            rl = np.stack([residuals(self.to_pixels(h), self.prim)[1] for h in H]) ** 2
            parts.append(rl if lines is None else rl[:, lines])
        out = np.concatenate(parts, axis=1) if len(parts) > 1 else parts[0]
        out[~np.isfinite(out)] = np.inf
        return out

    def _sampson_parts(self, H, pm):
        """(e (2, n), J J^T entries a, b, c (n,)) of the points ``pm``: the DLT's two algebraic
        errors of x2 ~ H x1 and their gradient's Gram matrix over the four pixel coordinates."""
        u, v = self.h2[0, pm], self.h2[1, pm]
        zero = np.zeros(len(pm))
        p = H @ self.h1[:, pm]
        e = np.stack([v * p[2] - p[1], p[0] - u * p[2]])
        s1, s2 = self.s1, self.s2  # d(normalized)/d(pixel)
        g1 = np.stack([(v * H[2, 0] - H[1, 0]) * s1, (v * H[2, 1] - H[1, 1]) * s1, zero, p[2] * s2])
        g2 = np.stack([(H[0, 0] - u * H[2, 0]) * s1, (H[0, 1] - u * H[2, 1]) * s1, -p[2] * s2, zero])
        return e, (g1 * g1).sum(0), (g1 * g2).sum(0), (g2 * g2).sum(0)

    def sampson_vectors(self, H, pm):
        """(2, n) whitened algebraic errors L^-1 e (L L^T = J J^T) of the points ``pm``: their
        squared norms are the Sampson distances (pixels^2) to the variety of H."""
        e, a, b, c = self._sampson_parts(H, pm)
        la = np.sqrt(a)
        r1 = e[0] / la
        l21 = b / la
        l22 = np.sqrt(np.maximum(c - l21 * l21, 1e-300))
        return np.stack([r1, (e[1] - l21 * r1) / l22])

    def final_residuals_sq(self, H: np.ndarray) -> np.ndarray:
        """(N,) squared residuals (pixels) of the final refinement's cost for one normalized H:
        the symmetric transfer errors, or SAMPSON_SCALE^2 times the Sampson distances."""
        r2 = self.residuals_sq(H[None])[0]
        if POLISH_COST == "sampson" and self.n_points:
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                d2 = SAMPSON_SCALE**2 * (self.sampson_vectors(H, np.arange(self.n_points)) ** 2).sum(0)
            r2[: self.n_points] = np.where(np.isfinite(d2), d2, np.inf)
        return r2

    def fit_weighted(self, idx: np.ndarray, w) -> np.ndarray:
        """Weighted least-squares models of the index sets ``idx`` (S, s) with weights ``w`` (S, s) or None."""
        A = self.rows[idx]  # (S, s, 2, 9)
        if w is not None:
            A = A * np.sqrt(w / w.max(axis=1, keepdims=True))[:, :, None, None]
        _, _, Vt = np.linalg.svd(A.reshape(len(idx), -1, 9), full_matrices=False)
        return Vt[:, -1].reshape(-1, 3, 3)

    def irls_weights(self, H, r2, score) -> np.ndarray:
        """IRLS weights of local optimisation (``score``: the loop's, at the refinement threshold)."""
        return score.weights(r2)

    def degeneracy(self, H, sample, rng, score):
        """No degeneracy handling for H (a plane is its own model): None."""
        return None

    def to_pixels(self, H: np.ndarray) -> np.ndarray:
        """A model of the normalized frames in pixels, unit Frobenius norm."""
        P = np.linalg.inv(self.T2) @ H @ self.T1
        return P / np.linalg.norm(P)

    def from_pixels(self, H: np.ndarray) -> np.ndarray:
        """A pixel model in the normalized frames, unit Frobenius norm."""
        P = self.T2 @ H @ np.linalg.inv(self.T1)
        return P / np.linalg.norm(P)

    def polish(self, H: np.ndarray, weights: np.ndarray, max_nfev: int = 50) -> np.ndarray:
        """Levenberg-Marquardt on the final refinement's cost (``POLISH_COST``: Sampson
        distances, or symmetric transfer errors) of the points of positive ``weights`` (N,),
        weighted by them (normalized frame H in and out); the lines keep their algebraic fit."""
        pm = np.flatnonzero(weights[: self.n_points] > 0)
        if pm.size < 5:
            return H
        sw = np.sqrt(np.tile(weights[pm], 2))
        H = H / np.abs(H).max()
        k = int(np.argmax(np.abs(H.ravel())))
        free = np.arange(9) != k

        def fun(p):
            h = H.ravel().copy()
            h[free] = p
            Hm = h.reshape(3, 3)
            if POLISH_COST == "sampson":
                return (self.sampson_vectors(Hm, pm) * sw[: pm.size]).ravel() * SAMPSON_SCALE
            Hi = np.linalg.inv(Hm)
            y = Hm @ self.h1[:, pm]
            z = Hi @ self.h2[:, pm]
            r2 = (y[:2] / y[2] - self.h2[:2, pm]) / self.s2
            r1 = (z[:2] / z[2] - self.h1[:2, pm]) / self.s1
            return np.concatenate([r1.ravel() * sw, r2.ravel() * sw]) * np.sqrt(0.5)

        try:
            with np.errstate(all="ignore"):
                sol = least_squares(fun, H.ravel()[free], method="lm", max_nfev=max_nfev)
        except (ValueError, np.linalg.LinAlgError):
            return H
        h = H.ravel().copy()
        h[free] = sol.x
        out = h.reshape(3, 3)
        return out / np.linalg.norm(out) if np.all(np.isfinite(out)) else H


def lm_step(kernel: UsacHomographyKernel, model, cost, sc, rs):
    """The LM step of the final refinement: :meth:`UsacHomographyKernel.polish` of ``model``
    (normalized frame, of cost ``cost`` under the loop's score ``sc``) weighted by ``rs``
    (the score at the refinement threshold), kept only when the loss of ``rs`` does not get
    worse. Returns (model, its cost under ``sc``, whether the step was kept)."""
    r2 = kernel.final_residuals_sq(model)
    cand = kernel.polish(model, rs.weights(r2))
    before = float(rs.loss(r2).sum())
    if float(rs.loss(kernel.final_residuals_sq(cand)).sum()) <= before * (1.0 + 1e-9) + 1e-12:
        return cand, float(sc.loss(kernel.residuals_sq(cand[None])).sum()), True
    return model, cost, False


def consensus_step(kernel: UsacHomographyKernel, model, cost, sc, threshold: float):
    """The last step of the final refinement from ``model`` (of cost ``cost`` under the loop's
    score ``sc``): sigma-consensus, its noise scale from the residuals within ``threshold``
    (pixels), or the M-estimator whose asymptotic variance is measured smaller on them
    (:func:`explorer.robust.least_variance.final_reweighting`; the residual of a point has
    two degrees of freedom). Returns (model, its cost under ``sc``, the
    :class:`~explorer.robust.least_variance.FinalReweighting`)."""
    last = final_reweighting(model, kernel.final_residuals_sq, kernel.polish, threshold, 8, 2)
    if last.rounds:
        model, cost = last.model, float(sc.loss(kernel.residuals_sq(last.model[None])).sum())
    return model, cost, last


def final_refinement(kernel: UsacHomographyKernel, model, cost, sc, rs):
    """The final refinement of the loop's best ``model``: :func:`lm_step` weighted by ``rs``
    (the score at the refinement threshold), then :func:`consensus_step` at that threshold
    (module docstring). Returns (model, its cost under the loop's score ``sc``, whether the
    LM step was kept, the last step's
    :class:`~explorer.robust.least_variance.FinalReweighting` or None). A module-level name,
    so that benchmarks/h_variants.py can measure other final stages in its place."""
    model, cost, refined = lm_step(kernel, model, cost, sc, rs)
    model, cost, last = consensus_step(kernel, model, cost, sc, rs.threshold)
    return model, cost, refined, last


def usac_homography(
    prim: Primitives,
    rng,
    control,
    *,
    threshold,
    lo_threshold=None,
    mask_threshold=None,
    score="msac",
    confidence=0.999,
    min_iter=50,
    max_iter=MAX_SAMPLES,
    refine=True,
):
    """The robust default of :func:`explorer.planar.homography.estimate_homography`: a dict
    with ``H`` (pixels), ``inliers`` (points then lines), ``iterations`` and ``info``, or
    None when no sample of four gave a homography (not projectively independent, or none
    keeps the orientation of its points)."""
    lo_t = REFINE_FACTOR * threshold if lo_threshold is None else lo_threshold
    mask_t = threshold if mask_threshold is None else mask_threshold
    sc = make_score(score, float(threshold))
    kernel = UsacHomographyKernel(prim)
    opts = UsacOptions(
        lo_threshold=lo_t,
        confidence=confidence,
        min_iter=min(min_iter, max_iter),
        max_iter=max_iter,
        lo_sample=LO_SAMPLE,
        lo_inner=LO_INNER,
        degeneracy=False,
        closing=CLOSING,
    )
    out = usac_loop(kernel, sc, opts, rng, control)
    if out.model is None:
        return None
    model, cost, refined, last = out.model, out.cost, False, None
    if refine:
        model, cost, refined, last = final_refinement(kernel, model, cost, sc, make_score(score, float(lo_t)))
    r2 = kernel.residuals_sq(model[None])[0]  # of the returned model
    inliers = r2 <= mask_t**2
    info = {
        "thresholds": {"score": float(threshold), "refine": float(lo_t), "mask": float(mask_t)},
        "score": score,
        "cost": float(cost),
        "local_optimizations": out.info["local_optimizations"],
        "refined": refined,
        "refinement_cost": POLISH_COST,
        # the last step: MAGSAC++'s largest threshold (px) where it is sigma-consensus, the weights
        # chosen ('sigma-consensus', 'huber' or 'cauchy') and the variance factors that chose them (px^2)
        "sigma_consensus_threshold": None if last is None else last.threshold,
        "final_weights": None if last is None else last.weights,
        "variance_factors": {} if last is None else dict(last.factors),
        "refinement_inliers": int(np.count_nonzero(r2 <= lo_t**2)),
    }
    return {"H": kernel.to_pixels(model), "inliers": inliers, "iterations": out.iterations, "info": info}
