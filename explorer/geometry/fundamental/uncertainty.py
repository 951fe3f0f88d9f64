"""The uncertainty of F (review section 3.8) and the epipolar band (Csurka et al. 1996).

* :func:`covariance_analytic`: eq. (39), Lambda_f7 = 2 S / (n - 7) H^-1 with the
  Gauss-Newton Hessian H = 2 J^T J of the criterion in the 7-parameter map chosen for F
  (so Lambda_f7 = S / (n - 7) (J^T J)^-1), then eq. (40), Lambda_F = dF/df7 Lambda_f7
  dF/df7^T, for the unit-norm F of our sign rule.
* :func:`covariance_monte_carlo`: the statistical method, eq. (32), re-estimating F on
  matches drawn around the fitted ones with the estimated (or given) noise.
* :func:`epipolar_band`: the conic bounding the epipolar lines of a point within a
  chi-square confidence, l l^T - k^2 Lambda_l.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from explorer import _validate as v
from explorer.failure import EstimationFailure
from explorer.geometry.epipolar import sampson_residuals
from explorer.geometry.epipolar_correction import correct_matches
from explorer.geometry.fundamental.contract import rank_problem
from explorer.geometry.fundamental.criteria import gradient_criterion
from explorer.geometry.fundamental.design import Normalization
from explorer.geometry.fundamental.parameterization import Map, choose_map, from_params, to_params
from explorer.geometry.homogeneous import normalize_matrix, to_homogeneous, unit_norm_jacobian
from explorer.kalman.batch_filter import chi2_quantile
from explorer.progress import Control

#: Most trials of :func:`covariance_monte_carlo` (each runs the estimator once; the review uses 100).
MAX_TRIALS = 10_000


@dataclass
class FundamentalCovariance:
    """Covariance of an estimate of F.

    F : (3, 3) unit norm (sign rule). cov_F : (9, 9) covariance of F.ravel() (row-major),
    rank 7. cov_params : (7, 7) covariance of the map parameters ``params`` in ``map``
    (normalized frame, see parameterization). sigma : the pixel noise used (estimated
    or given). method : 'analytic' or 'monte_carlo'; n_trials for the latter.
    """

    F: np.ndarray
    cov_F: np.ndarray
    cov_params: np.ndarray
    params: np.ndarray
    map: Map
    sigma: float
    method: str
    n_trials: int = 0

    def epipole_covariance(self, image: int = 1) -> np.ndarray:
        """(2, 2) covariance of the pixel epipole of image 1 or 2 (first order)."""
        return _epipole_cov(self.F, self.cov_F, image)


def _setup(F, x1, x2):
    x1, x2 = v.as_matches(x1, x2, min_count=8, max_abs=v.MAX_COORDINATE)
    F = normalize_matrix(v.as_matrix3(F, "F"))
    norm = Normalization(x1, x2)
    Fn = norm.normalize(F)
    problem = rank_problem(Fn, allow_rank3=True)  # judged in the frame of the matches
    if problem:
        raise ValueError(f"F must be a fundamental matrix of these matches: {problem.split(':')[0]}")
    m = choose_map(Fn)
    return x1, x2, norm, m, to_params(Fn / np.linalg.norm(Fn), m)


def _pixel_F(p, m, norm):
    Fn, dFn = from_params(p, m, jacobian=True)
    return norm.denormalize(Fn), norm.jacobian() @ dFn


def covariance_analytic(F, x1, x2) -> FundamentalCovariance:
    """First-order covariance of F estimated from matches (x1, x2) (N, 2) pixels, by
    eq. (39)-(40) with the gradient-weighted criterion (review 3.5), whose terms
    f_i / g_i each have the variance sigma^2 of the pixel noise.

    It is the covariance of the minimizer of that criterion (the ``gradient`` and, to
    first order, ``nonlinear`` methods) on these matches: pass the inliers. Estimators
    that use the data less efficiently (LMedS's minimal samples, the linear methods) vary
    more; :func:`covariance_monte_carlo` measures any estimator."""
    x1, x2, norm, m, p = _setup(F, x1, x2)
    Fp, dF = _pixel_F(p, m, norm)
    r, J = gradient_criterion(Fp, dF, to_homogeneous(x1), to_homogeneous(x2))
    n = len(x1)
    S = float(r @ r)
    cov_p = S / (n - 7) * np.linalg.pinv(J.T @ J)
    Ju = unit_norm_jacobian(Fp) @ dF
    return FundamentalCovariance(
        normalize_matrix(Fp), Ju @ cov_p @ Ju.T, cov_p, p, m, float(np.sqrt(S / (n - 7))), "analytic"
    )


def covariance_monte_carlo(
    F, x1, x2, estimator, *, sigma=None, n_trials: int = 100, rng=None, progress=None, cancel=None
) -> FundamentalCovariance:
    """Statistical covariance (eq. 32) of the estimator ``estimator(x1, x2) -> F`` (any
    callable returning a (3, 3) matrix, e.g. ``lambda a, b: estimate_fundamental(a, b,
    'nonlinear').F``) around the estimate F of the matches (x1, x2).

    Each trial adds Gaussian noise of std ``sigma`` (default: the RMS gradient-weighted
    residual of F, n / (n - 7) corrected) to the matches corrected onto F. Trials whose
    estimator fails are skipped (fewer than two successes give an EstimationFailure).
    ``n_trials`` is a whole number in [2, MAX_TRIALS].
    Raises :class:`explorer.progress.Cancelled` if cancelled.
    """
    x1, x2, norm, m, p_ref = _setup(F, x1, x2)
    if not callable(estimator):
        raise ValueError(f"estimator must be callable(x1, x2) -> F, got {type(estimator).__name__}")
    v.count(n_trials, "n_trials", cap=MAX_TRIALS, what="trials")
    if n_trials < 2:
        raise ValueError("n_trials must be at least 2")
    Fref = normalize_matrix(v.as_matrix3(F, "F"))
    if sigma is None:
        s = sampson_residuals(Fref, x1, x2)
        sigma = float(np.sqrt(s @ s / (len(x1) - 7)))
    else:
        sigma = float(v.positive(sigma, "sigma"))
    gen = v.as_rng(rng)
    c1, c2 = correct_matches(Fref, x1, x2)
    control = Control(progress, cancel, total=n_trials)
    fs, ps = [], []
    for k in range(n_trials):
        try:
            G = estimator(c1 + gen.normal(0, sigma, c1.shape), c2 + gen.normal(0, sigma, c2.shape))
        except Exception:  # a failed estimation is one skipped trial, reported by count
            G = None
        if G is not None and np.all(np.isfinite(G)) and np.linalg.matrix_rank(G) >= 2:
            G = normalize_matrix(G)
            G = G if G.ravel() @ Fref.ravel() >= 0 else -G
            fs.append(G.ravel())
            Gn = norm.normalize(G)
            ps.append(to_params(Gn / np.linalg.norm(Gn), m))
        control.step(k + 1)
    if len(fs) < 2:
        return EstimationFailure("monte_carlo", f"the estimator failed on {n_trials - len(fs)} of {n_trials} trials")
    fs, ps = np.array(fs), np.array(ps)
    return FundamentalCovariance(Fref, np.cov(fs.T), np.cov(ps.T), p_ref, m, sigma, "monte_carlo", len(fs))


def _epipole_cov(F, cov_F, image):
    """First-order covariance of the pixel epipole, from the null vector of F or F^T."""

    def epi(f):
        M = f.reshape(3, 3) if image == 1 else f.reshape(3, 3).T
        e = np.linalg.svd(M)[2][-1]
        return e[:2] / e[2]

    f0 = F.ravel()
    e0 = epi(f0)
    h = 1e-7
    J = np.stack([(epi(f0 + h * np.eye(9)[k]) - e0) / h for k in range(9)], axis=1)
    return J @ cov_F @ J.T


@dataclass
class EpipolarBand:
    """The band of epipolar lines of one point within a confidence (Csurka et al. 1996).

    line : (3,) the epipolar line (a, b, c) in the other image; cov_line : (3, 3) its
    covariance; conic : (3, 3) C = l l^T - k^2 Lambda_l, whose zero set x^T C x = 0 bounds
    the band (points with x^T C x <= 0 lie inside it); k2 : the chi-square quantile.
    """

    line: np.ndarray
    cov_line: np.ndarray
    conic: np.ndarray
    k2: float

    def contains(self, x: np.ndarray) -> np.ndarray:
        """(N,) bool: which (N, 2) pixel points of the other image lie inside the band."""
        h = to_homogeneous(v.as_points(x, "x"))
        return np.einsum("ij,jk,ik->i", h, self.conic, h) <= 0.0

    def boundary(self, image_size, n: int = 200) -> tuple[np.ndarray, np.ndarray]:
        """Two (n, 2) polylines bounding the band, sampled along the central line across
        the image (NaN-free: samples where the band is unbounded are dropped)."""
        from explorer.geometry.fundamental.compare import _clip_lines

        w, h = v.image_size(image_size)
        p0, d, t0, t1, ok = _clip_lines(self.line[None], w, h)
        if not ok[0]:
            return np.zeros((0, 2)), np.zeros((0, 2))
        t = np.linspace(t0[0], t1[0], n)
        q = p0[0] + t[:, None] * d[0]
        nrm = np.array([d[0, 1], -d[0, 0]])
        qh = to_homogeneous(q)
        nh = np.array([nrm[0], nrm[1], 0.0])
        C = self.conic
        a = nh @ C @ nh
        b = 2.0 * qh @ C @ nh
        c = np.einsum("ij,jk,ik->i", qh, C, qh)
        disc = b * b - 4 * a * c
        good = (disc >= 0) & (np.abs(a) > 1e-300)
        sq = np.sqrt(np.where(good, disc, 0.0))
        u1 = np.where(good, (-b - sq) / (2 * np.where(good, a, 1.0)), 0.0)
        u2 = np.where(good, (-b + sq) / (2 * np.where(good, a, 1.0)), 0.0)
        return q[good] + u1[good, None] * nrm, q[good] + u2[good, None] * nrm


def epipolar_band(
    F, cov_F, x, *, from_image: int = 1, confidence: float = 0.95, k: float | None = None
) -> EpipolarBand:
    """The epipolar band of the pixel point x (2,) of image ``from_image`` in the other
    image, from F (3, 3) and the (9, 9) covariance of F.ravel() (e.g. ``cov.cov_F``).

    The band holds the lines within k standard deviations of the epipolar line: give
    ``k`` directly, or ``confidence``, whose k^2 is the chi-square quantile with 2 degrees
    of freedom (a line has two), -2 ln(1 - confidence)."""
    F = normalize_matrix(v.as_matrix3(F, "F"))
    cov_F = np.asarray(cov_F, float)
    if cov_F.shape != (9, 9) or not np.all(np.isfinite(cov_F)):
        raise ValueError(f"cov_F must be a finite (9, 9) matrix, got shape {cov_F.shape}")
    xh = np.append(v.as_points(np.reshape(x, (1, 2)), "x")[0], 1.0)
    v.choice(from_image, "from_image", (1, 2))
    conf = v.probability(confidence, "confidence")
    if k is not None:
        v.positive(k, "k")
    # l = F x (from image 1) or F^T x (from image 2); dl/dvec(F), row-major
    J = np.kron(np.eye(3), xh) if from_image == 1 else np.kron(xh, np.eye(3))
    line = (F @ xh) if from_image == 1 else (F.T @ xh)
    cov_l = J @ cov_F @ J.T
    k2 = float(k) ** 2 if k is not None else chi2_quantile(conf, 2)  # the band's conic at that confidence
    return EpipolarBand(line, cov_l, np.outer(line, line) - k2 * cov_l, k2)
