"""Estimating the collineation A (x2 ~ A x1) of a plane from point and line matches
(Faugeras & Lustman, sections 3 and 7).

Methods (``HOMOGRAPHY_METHODS``):

* ``a33``: the paper's least squares with a33 = 1 (eq. 17 for points, eq. 6 for lines);
* ``dlt``: the normalized direct linear transform (unit-norm A, Hartley normalization);
* ``kalman``: the extended Kalman filter of the appendix, with pixel covariances;
* ``ransac`` and ``lmeds``: robust, over samples of four primitives (points and lines
  mixed), refitted by ``dlt`` on the inliers;
* ``usac`` (the default): the USAC-class loop of :mod:`explorer.planar.usac_homography`
  (oriented samples, local optimisation, re-verification, a final refinement of the
  symmetric transfer error).
Any mix of at least four primitives works; degenerate sets (three of four points
collinear, concurrent lines ...) give a falsy failure with the reason.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from explorer import _validate as v
from explorer.failure import EstimationFailure, EstimationSuccess, Undetermined, estimator_of, undetermined_reason
from explorer.geometry.homogeneous import normalize_matrix
from explorer.planar.primitives import Primitives, as_primitives, design, normalizing_transforms, residuals, transform
from explorer.planar.usac_homography import usac_homography
from explorer.progress import Cancelled, Control
from explorer.robust.lmeds import lmeds as lmeds_loop
from explorer.robust.lmeds import scale_problem
from explorer.robust.ransac import ransac as ransac_loop
from explorer.robust.sampling import trials_needed, uniform_subsets

HOMOGRAPHY_METHODS = ("a33", "dlt", "kalman", "ransac", "lmeds", "usac")
DEGENERATE = (
    "the primitives are not projectively independent (three of four points collinear, concurrent lines, "
    "or two points with two lines, which give only 7 independent equations)"
)

A33_SINGULAR = (
    DEGENERATE + "; or the coordinates are too large for the a33 = 1 least squares, solved in pixels "
    "unnormalized (the normalized dlt is not)"
)


@dataclass
class HomographyResult(EstimationSuccess):
    """A successful estimate (truthy): ``H`` (3, 3) with x2 ~ H x1, unit Frobenius norm and
    the sign rule; ``inliers_points`` (N,), ``inliers_lines`` (M,) bool; ``residuals_points``
    (N,) transfer errors in image 2 and ``residuals_lines`` (M,) (see
    :func:`explorer.planar.primitives.residuals`), pixels; ``cov`` (9, 9) of H.ravel() when
    the method gives one (kalman); method, iterations, elapsed, warnings, info, options (what
    every result shares: :class:`explorer.failure.EstimationSuccess`)."""

    model_kind: ClassVar[str] = "homography"

    H: np.ndarray
    inliers_points: np.ndarray
    inliers_lines: np.ndarray
    residuals_points: np.ndarray
    residuals_lines: np.ndarray
    method: str
    iterations: int = 1
    elapsed: float = 0.0
    warnings: tuple = ()
    cov: np.ndarray | None = None
    info: dict = field(default_factory=dict)
    options: dict = field(default_factory=dict)  # the options of the call (explorer.failure.estimator_of)

    @property
    def n_inliers(self) -> int:
        """Inlier points plus inlier lines."""
        return int(self.inliers_points.sum() + self.inliers_lines.sum())

    @property
    def rms(self) -> float:
        """RMS residual (px) over the inliers, points and lines together; 0 without any."""
        r = np.concatenate([self.residuals_points[self.inliers_points], self.residuals_lines[self.inliers_lines]])
        return float(np.sqrt(np.mean(r**2))) if r.size else 0.0


def _solve(rows: np.ndarray, a33: bool):
    """Unit-norm h of least ||rows h|| (or a33 = 1 least squares); None if undetermined."""
    if a33:
        sol, _, rank, s = np.linalg.lstsq(rows[:, :8], -rows[:, 8], rcond=None)
        if rank < 8 or s[-1] <= 1e-10 * s[0]:
            return None
        return np.append(sol, 1.0).reshape(3, 3)
    if rows.shape[0] < 8:
        return None
    _, s, Vt = np.linalg.svd(rows, full_matrices=rows.shape[0] < 9)
    if s[7] <= 1e-10 * s[0]:
        return None
    return Vt[-1].reshape(3, 3)


def invertible(M) -> bool:
    """M (3, 3) finite and of rank 3 to working precision (s3 > 1e-10 s1). Judge a pixel H in
    the normalized frames of its matches (:func:`normalized_frame`): in pixels its singular
    values spread with the image size (1 : 1e-10 for a shift of 1e5 px) whatever the data."""
    if not np.all(np.isfinite(M)) or not np.any(M):
        return False
    s = np.linalg.svd(M / np.abs(M).max(), compute_uv=False)
    return bool(s[2] > 1e-10 * s[0])


def normalized_frame(H, prim: Primitives) -> np.ndarray:
    """T2 H T1^-1 (3, 3): the pixel H in the Hartley frames of the primitives."""
    T1, T2 = normalizing_transforms(prim)
    return T2 @ H @ np.linalg.inv(T1)


def linear_homography(prim: Primitives, *, a33: bool = False, normalize: bool = True):
    """A from all the primitives by linear least squares (in pixels), or None."""
    T1, T2 = normalizing_transforms(prim) if normalize else (np.eye(3), np.eye(3))
    An = _solve(design(transform(prim, T1, T2)), a33)
    if An is None or not invertible(An if normalize else normalized_frame(An, prim)):
        return None
    return np.linalg.inv(T2) @ An @ T1


class HomographyKernel:
    """Four-primitive samples for the generic robust loops; residuals in squared pixels."""

    sample_size = 4
    n_params = 8

    def __init__(self, prim: Primitives):
        self.prim = prim
        self.T1, self.T2 = normalizing_transforms(prim)
        self.rows = design(transform(prim, self.T1, self.T2)).reshape(-1, 2, 9)
        self.n = len(prim)

    def fit_minimal(self, idx: np.ndarray):
        """Homographies of the minimal samples ``idx`` (S, 4) by the SVD of their 8 x 9 systems, valid mask."""
        A = self.rows[idx].reshape(len(idx), 8, 9)
        _, s, Vt = np.linalg.svd(A, full_matrices=True)
        H = np.linalg.inv(self.T2) @ Vt[:, -1].reshape(-1, 3, 3) @ self.T1
        valid = s[:, 7] > 1e-9 * s[:, 0]
        return H[:, None], valid[:, None]

    def residuals_sq(self, models: np.ndarray) -> np.ndarray:
        """Squared residuals (K, N) in pixels of every primitive under each model (K, 3, 3)."""
        out = np.stack([np.concatenate(residuals(H, self.prim)) for H in models])
        return out * out

    def fit(self, mask: np.ndarray):
        """The least-squares homography of the primitives in ``mask`` (N,), or None."""
        n = self.prim.n_points
        sub = _subset(self.prim, mask[:n], mask[n:])
        return linear_homography(sub) if len(sub) >= 4 else None

    def to_pixels(self, model):
        """The model in pixels (this kernel's models already are)."""
        return model


def _subset(prim: Primitives, pmask, lmask) -> Primitives:
    return Primitives(
        prim.x1[pmask],
        prim.x2[pmask],
        prim.l1[lmask],
        prim.l2[lmask],
        None if prim.s1 is None else prim.s1[lmask],
        None if prim.s2 is None else prim.s2[lmask],
    )


class _Sampler:
    def __init__(self, n):
        self.n = n

    def sample(self, rng, size):
        return uniform_subsets(rng, self.n, 4, size)


def _robust(prim, method, rng, control, threshold, confidence, max_iter, n_samples):
    kernel = HomographyKernel(prim)
    if method == "ransac":
        out = ransac_loop(
            kernel,
            _Sampler(len(prim)),
            threshold=threshold,
            confidence=confidence,
            max_iter=max_iter,
            rng=rng,
            variant="lo",
            control=control,
        )
    else:
        m = n_samples if n_samples is not None else trials_needed(0.4, confidence, 4)
        adaptive = (confidence, v.MAX_SAMPLES) if n_samples is None else None
        out = lmeds_loop(kernel, _Sampler(len(prim)), n_samples=m, rng=rng, control=control, adaptive=adaptive)
    if out is None:
        return Undetermined(DEGENERATE)
    if method == "lmeds":
        pts = prim.x2 if prim.n_points else (None if prim.s2 is None else prim.s2.reshape(-1, 2))
        problem = None if pts is None else scale_problem(out.info["sigma"], pts)
        if problem:
            return Undetermined(problem)
    limit = threshold**2 if method == "ransac" else (2.5 * out.info["sigma"]) ** 2
    H, inliers = out.model, out.inliers
    for _ in range(3):
        refit = kernel.fit(inliers)
        if refit is None:
            break
        new = kernel.residuals_sq(refit[None])[0] <= limit
        H = refit
        if np.array_equal(new, inliers):
            break
        inliers = new
    return {"H": H, "inliers": inliers, "iterations": out.iterations, "info": dict(out.info)}


def _kalman(prim, sigma, confidence):
    from explorer.kalman.homography import kalman_homography

    lines1 = prim.s1 if prim.s1 is not None else (prim.l1 if prim.n_lines else None)
    lines2 = prim.s2 if prim.s2 is not None else (prim.l2 if prim.n_lines else None)
    res = kalman_homography(
        prim.x1 if prim.n_points else None,
        prim.x2 if prim.n_points else None,
        lines1,
        lines2,
        sigma=sigma,
        confidence=confidence,
    )
    if not res:
        return Undetermined(res.reason)
    return {"H": res.A, "cov": getattr(res, "cov_A", None), "info": {"kalman": res}}


@estimator_of("homography")
def estimate_homography(
    x1=None,
    x2=None,
    lines1=None,
    lines2=None,
    *,
    method: str = "usac",
    rng=None,
    threshold: float | None = None,
    confidence: float | None = None,
    max_iter: int | None = None,
    n_samples=None,
    sigma: float = 1.0,
    gate_confidence=None,
    progress=None,
    cancel=None,
    lo_threshold: float | None = None,
    mask_threshold: float | None = None,
    score: str = "msac",
    refine: bool = True,
):
    """Estimate the collineation x2 ~ H x1 of a plane from points and/or lines.

    Parameters
    ----------
    x1, x2 : (N, 2) array_like, optional
        Matched pixel points of image 1 and image 2 (docs/conventions.md).
    lines1, lines2 : (M, 3) or (M, 4) array_like, optional
        Matched homogeneous lines (a x + b y + c = 0) in the pixels of image 1 and image 2,
        or matched segments (x_a, y_a, x_b, y_b) whose endpoints need not correspond.
    method : str
        One of ``HOMOGRAPHY_METHODS`` (default ``usac``).
    rng : None, int or numpy.random.Generator
        Seed or generator of the robust methods.
    threshold : float, optional
        Inlier threshold in pixels (``usac``: its scoring threshold on the symmetric
        transfer error, default 3; ``ransac``: default 2).
    confidence : float, optional
        Default 0.999 for ``usac``, 0.99 otherwise.
    max_iter : int, optional
        Most subsamples of ``ransac`` (default 5000) and ``usac`` (100,000), in
        [1, MAX_SAMPLES].
    n_samples : int, optional
        Subsamples of ``lmeds`` (None: enough for 40 % outliers at ``confidence``, more
        when the best model shows more), in [1, MAX_SAMPLES]. LMedS that finds no consensus
        of half of the matches is a failure saying so
        (:func:`explorer.robust.lmeds.scale_problem`).
    sigma : float
        Pixel noise (standard deviation) for the Kalman filter.
    gate_confidence : float, optional
        The Kalman filter's Mahalanobis gate (None: accept every match).
    progress : callable, optional
        ``progress(done, total)`` of the robust loop.
    cancel : callable or threading.Event, optional
        Stops the robust loop when set.
    lo_threshold : float, optional
        ``usac``'s refinement-inlier threshold (default sqrt(3) ``threshold``:
        ``REFINE_FACTOR``).
    mask_threshold : float, optional
        ``usac``'s returned-mask threshold (default ``threshold``).
    score : {"msac", "magsac"}
        ``usac``'s scoring (:mod:`explorer.planar.usac_homography`).
    refine : bool
        ``usac``'s final refinement.

    Returns
    -------
    HomographyResult or EstimationFailure
        :class:`HomographyResult` (truthy): ``H`` (3, 3) with x2 ~ H x1, unit Frobenius norm
        and the sign rule, ``inliers_points`` (N,) and ``inliers_lines`` (M,) bool, their
        ``residuals_points`` (N,) and ``residuals_lines`` (M,) in pixels of image 2, ``cov``
        (9, 9) of H.ravel() for ``kalman``; or a falsy
        :class:`explorer.failure.EstimationFailure` when the data do not determine H. Fewer
        than four primitives is a caller's mistake (``ValueError``), as are bad shapes, NaN
        and bad options.

    Examples
    --------
    Forty points of a plane, the first eight matches wrong:

    >>> import numpy as np, explorer
    >>> from explorer.geometry.homogeneous import normalize_matrix
    >>> H = np.array([[1.1, 0.05, 20.0], [-0.02, 0.95, -10.0], [1e-4, 2e-5, 1.0]])
    >>> rng = np.random.default_rng(0)
    >>> x1 = rng.uniform(0, 640, (40, 2))
    >>> q = np.c_[x1, np.ones(40)] @ H.T
    >>> x2 = q[:, :2] / q[:, 2:]
    >>> x2[:8] += rng.uniform(-60, 60, (8, 2))
    >>> res = explorer.estimate_homography(x1, x2, rng=0)
    >>> bool(res.inliers_points[:8].any()), bool(res.inliers_points[8:].all())
    (False, True)
    >>> bool(np.allclose(res.H, normalize_matrix(H)))  # unit norm, largest entry positive
    True

    The Kalman filter on the inliers also gives the covariance of H.ravel():

    >>> explorer.estimate_homography(x1[8:], x2[8:], method="kalman", sigma=1.0).cov.shape
    (9, 9)
    """
    t0 = time.perf_counter()
    v.choice(method, "method", HOMOGRAPHY_METHODS)
    big = v.MAX_COORDINATE
    x1, x2 = (None if x is None else v.as_points(x, name, max_abs=big) for x, name in ((x1, "x1"), (x2, "x2")))
    lines1, lines2 = (
        None if m is None else v.as_lines(m, name, max_abs=big) for m, name in ((lines1, "lines1"), (lines2, "lines2"))
    )
    prim = as_primitives(x1, x2, lines1, lines2)
    if len(prim) < 4:
        raise ValueError(f"x1/x2, lines1/lines2: need at least 4 primitives (points + lines), got {len(prim)}")
    usac = method == "usac"
    threshold = (3.0 if usac else 2.0) if threshold is None else threshold
    confidence = (0.999 if usac else 0.99) if confidence is None else confidence
    max_iter = (v.MAX_SAMPLES if usac else 5000) if max_iter is None else max_iter
    v.positive(threshold, "threshold")
    v.probability(confidence, "confidence")
    v.positive(sigma, "sigma")
    v.count(max_iter, "max_iter", cap=v.MAX_SAMPLES, what="subsamples")
    for value, name in ((lo_threshold, "lo_threshold"), (mask_threshold, "mask_threshold")):
        if value is not None:
            v.positive(value, name)
    v.choice(score, "score", ("msac", "magsac"))
    if not isinstance(refine, (bool, np.bool_)):
        raise ValueError(f"refine must be True or False, got {refine!r}")
    extra = {"lo_threshold": lo_threshold, "mask_threshold": mask_threshold, "score": score, "refine": bool(refine)}
    if n_samples is not None:
        v.count(n_samples, "n_samples", cap=v.MAX_SAMPLES, what="subsamples")
    gen = v.as_rng(rng)
    control = Control(progress, cancel)
    try:
        with np.errstate(all="ignore"):
            if usac:
                out = usac_homography(
                    prim, gen, control, threshold=threshold, confidence=confidence, max_iter=max_iter, **extra
                )
                if out is None:
                    out = Undetermined(DEGENERATE + "; or no four keep the orientation of their points")
            else:
                out = _run(
                    prim, method, gen, control, threshold, confidence, max_iter, n_samples, sigma, gate_confidence
                )
            reason = undetermined_reason(method, out)
            if reason is not None:
                return EstimationFailure(method, reason, time.perf_counter() - t0)
            return _finish(prim, method, out, t0)
    except Cancelled as exc:
        return EstimationFailure(method, str(exc), time.perf_counter() - t0)
    except np.linalg.LinAlgError as exc:
        return EstimationFailure(method, f"the linear algebra failed on these data ({exc})", time.perf_counter() - t0)


def _run(prim, method, gen, control, threshold, confidence, max_iter, n_samples, sigma, gate_confidence):
    if method in ("a33", "dlt"):
        H = linear_homography(prim, a33=method == "a33", normalize=method == "dlt")
        return Undetermined(DEGENERATE if method == "dlt" else A33_SINGULAR) if H is None else {"H": H}
    if method == "kalman":
        return _kalman(prim, sigma, gate_confidence)
    return _robust(prim, method, gen, control, threshold, confidence, max_iter, n_samples)


def _finish(prim, method, out, t0):
    H = out["H"]
    if not np.all(np.isfinite(H)) or not invertible(normalized_frame(H, prim)):
        return EstimationFailure(method, "the estimate is singular: " + DEGENERATE, time.perf_counter() - t0)
    s = np.sign(normalize_matrix(H).ravel() @ H.ravel())
    Hn = normalize_matrix(H)
    rp, rl = residuals(Hn, prim)
    inl = out.get("inliers", np.ones(len(prim), bool))
    cov = out.get("cov")
    if cov is not None:  # covariance of the unit-norm, sign-ruled H
        f = H.ravel()
        J = s * (np.eye(9) - np.outer(f, f) / (f @ f)) / np.linalg.norm(f)
        cov = J @ cov @ J.T
    return HomographyResult(
        Hn,
        inl[: prim.n_points],
        inl[prim.n_points :],
        rp,
        rl,
        method,
        int(out.get("iterations", 1)),
        time.perf_counter() - t0,
        (),
        cov,
        out.get("info", {}),
    )
