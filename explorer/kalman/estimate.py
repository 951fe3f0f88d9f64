"""The Kalman estimate of a plane's collineation from points, lines and segments (the appendix).

Faugeras & Lustman (1988), sections 7 and 9.1 and the appendix (eqs. 18-29): each match is
one implicit measurement (:mod:`explorer.kalman.measurements`) of the filter
(:class:`explorer.kalman.implicit_ekf.ImplicitEKF`), run in Hartley-normalized frames
(:mod:`explorer.kalman.filter_inputs`) and mapped back to pixels.
"""

from __future__ import annotations

import time

import numpy as np

from explorer import _validate as v
from explorer.failure import EstimationFailure
from explorer.geometry.homogeneous import normalize_matrix
from explorer.kalman.batch_equations import params_to_matrix
from explorer.kalman.filter_inputs import as_line_array, frame, line_covs, line_meas, line_side, to_frame
from explorer.kalman.implicit_ekf import RANK_TOL, ImplicitEKF, UndefinedAtEstimate, UpdateRecord
from explorer.kalman.measurements import line_measurement, point_measurement
from explorer.kalman.parameters import D_VEC_A, reparameterize, reparameterize_information
from explorer.kalman.priors import parse_prior
from explorer.kalman.result import METHOD, KalmanHomographyResult, MatchRecord
from explorer.kalman.square_root import information_root

LINE_EQUATIONS = ("auto", "eq6", "endpoints1", "endpoints2")


def _linear_start(meas, obs_pairs):
    """a (8,) of the unweighted a33 = 1 least squares of all linear equations (17, 6 and
    the image-1 endpoint equations; image-2 segments enter as their lines), or None."""
    rows, rhs = [], []
    zero = np.zeros(8)
    for _kind, j, m in meas:
        if m.kind == "segment2":
            o1, o2 = obs_pairs[j]
            m = line_measurement(o1.n, o2.n, o1.cov, o2.cov)
        f0, _, fa = m.linearize(zero)
        rows.append(fa)
        rhs.append(-f0)
    M, y = np.concatenate(rows), np.concatenate(rhs)
    if M.shape[0] < 8:
        return None
    sol, _, rank, s = np.linalg.lstsq(M, y, rcond=None)
    if rank < 8 or s[-1] <= 1e-10 * s[0]:
        return None
    return sol


def _validate_inputs(x1, x2, lines1, lines2, line_cov1, line_cov2, line_equation):
    if (x1 is None) != (x2 is None):
        raise ValueError("x1 and x2 must be given together")
    if (lines1 is None) != (lines2 is None):
        raise ValueError("lines1 and lines2 must be given together")
    p1, p2 = v.as_matches(x1, x2, max_abs=v.MAX_COORDINATE) if x1 is not None else (np.zeros((0, 2)), np.zeros((0, 2)))
    L1, L2 = as_line_array(lines1, "lines1"), as_line_array(lines2, "lines2")
    nl = 0 if L1 is None else len(L1)
    if L1 is not None and len(L1) != len(L2):
        raise ValueError(f"lines1 and lines2 must have the same length, got {len(L1)} and {len(L2)}")
    v.choice(line_equation, "line_equation", LINE_EQUATIONS)
    if nl and line_equation == "endpoints1" and L1.shape[1] != 4:
        raise ValueError("line_equation='endpoints1' needs segments (L, 4) in lines1")
    if nl and line_equation == "endpoints2" and L2.shape[1] != 4:
        raise ValueError("line_equation='endpoints2' needs segments (L, 4) in lines2")
    c1 = line_covs(line_cov1, nl, "line_cov1")
    c2 = line_covs(line_cov2, nl, "line_cov2")
    return p1, p2, L1, L2, c1, c2


def _measurements(p1, p2, L1, L2, c1, c2, sigma, line_length, line_equation, normalize):
    """The frames T1, T2 (3, 3), the measurements (kind, index, Measurement) in them, points
    first, and the line observations' pairs (:class:`~explorer.kalman.filter_inputs.LineObs`)."""
    (T1, centre1), (T2, centre2) = frame(p1, L1, normalize), frame(p2, L2, normalize)
    s1, s2 = T1[0, 0] * sigma, T2[0, 0] * sigma
    pc = (s1**2 * np.eye(2), s2**2 * np.eye(2))
    meas = [("point", i, point_measurement(to_frame(T1, p1[i]), to_frame(T2, p2[i]), cov=pc)) for i in range(len(p1))]
    pairs = []
    if L1 is not None and len(L1):
        o1 = line_side(L1, c1, T1, sigma, centre1, line_length, "lines1")
        o2 = line_side(L2, c2, T2, sigma, centre2, line_length, "lines2")
        pairs = list(zip(o1, o2))
        meas += [("line", j, line_meas(a, b, line_equation)) for j, (a, b) in enumerate(pairs)]
    return T1, T2, meas, pairs


def _start(prior, meas, pairs, T1, T2):
    """The filter at its start: the prior in the normalized frames, else the information form
    at the linear least squares of all the primitives; a failure's reason (str) when neither."""
    if prior is not None:
        return _prior_start(*prior, T2, np.linalg.inv(T1))
    a_lin = _linear_start(meas, pairs)
    if a_lin is None:
        return "the primitives do not determine A (not projectively independent, e.g. collinear points)"
    return ImplicitEKF.from_information(a_lin)


def _prior_start(a0, S0, L, R):
    """The filter started from the prior (a0, S0) in pixels, moved to the normalized frames
    by B = L A R. A prior regular in pixels enters as its information (eq. 26), mapped
    without inverting the normalized covariance, whose condition number the change of frame
    multiplies (:func:`~explorer.kalman.parameters.reparameterize_information`); a singular
    one as its covariance (exactly known directions). A failure's reason (str) when the
    prior maps the centre of image 1 to infinity."""
    root = information_root(S0, RANK_TOL)
    if root is None:
        rep = reparameterize(a0, S0, L, R)
    else:
        rep = reparameterize_information(a0, root.T @ root, L, R)
    if rep is None:
        return "the prior maps the centre of image 1 to infinity (a33 = 0 after normalization)"
    return ImplicitEKF(*rep) if root is None else ImplicitEKF.from_information(*rep)


def kalman_homography(
    x1=None,
    x2=None,
    lines1=None,
    lines2=None,
    *,
    sigma: float = 1.0,
    prior=None,
    confidence=None,
    line_cov1=None,
    line_cov2=None,
    line_equation: str = "auto",
    line_length: float = 100.0,
    linearize=None,
    normalize: bool = True,
):
    """Estimate the collineation x2 ~ A x1 of a plane by the Kalman filter (appendix).

    The matches are processed in order -- points, then lines -- each as one measurement of
    the implicit filter (:class:`explorer.kalman.implicit_ekf.ImplicitEKF`), optionally gated
    with the Mahalanobis test (eqs. 28-29). The filter works in Hartley-normalized
    coordinates (x' = T x in each image, a33' = 1 there), which keeps the 8 parameters of
    comparable size and a33' away from 0; state and covariance are mapped back at the end.

    Parameters
    ----------
    x1, x2 : (N, 2) array_like or None
        Matched pixel points of image 1 and image 2.
    lines1, lines2 : (L, 3) or (L, 4) array_like or None
        Homogeneous lines (a x + b y + c = 0) or segments (x_a, y_a, x_b, y_b) of image 1
        and image 2; a segment's endpoints need not correspond to the other image's segment.
    sigma : float
        Pixel noise (standard deviation) of every point and endpoint.
    prior : :class:`~explorer.kalman.priors.HomographyPrior` or tuple, optional
        (a0 (8,), S0 (8, 8)) in pixels (a33 = 1), e.g. from
        :func:`~explorer.kalman.priors.prior_from_motion`; None: no prior, S0^-1 = 0
        (information form, eq. 27), the filter linearizing first at the a33 = 1 linear least
        squares of all the primitives.
    confidence : float in (0, 1), optional
        Gate each match at this chi-square confidence (rejected ones are recorded and
        skipped); None accepts all. The first primitives, which the state cannot test yet
        (q = 0), form the hypothesis and are always accepted.
    line_cov1, line_cov2 : (3, 3) or (L, 3, 3) array_like, optional
        Covariances of homogeneous lines (pixels); None: as if each line were fitted to a
        segment of ``line_length`` pixels centred at the foot of the perpendicular from the
        centroid of the image's points, with endpoint noise ``sigma``. Lines given as
        segments get the propagated covariance.
    line_equation : {"auto", "eq6", "endpoints1", "endpoints2"}
        "auto": eq. 6 for two homogeneous lines, image-1 endpoints when lines1 are segments,
        image-2 endpoints when only lines2 are; "endpoints1": n2^T A q = 0; "endpoints2":
        n1^T A^-1 p = 0.
    line_length : float
        See ``line_cov1``.
    linearize : {"running", "start"} or None
        "running" is the paper's EKF: each equation is linearized at the current estimate
        â_{i-1} (at the start while the state is still undetermined). "start": every
        equation is linearized at the start point (the linear estimate, or the prior), which
        makes the result one Gauss-Newton step of criterion (27) from it, independent of the
        order; it is robust where the first primitives determine A poorly and an equation is
        nonlinear in a (``endpoints2``). None: "start" without prior and gate (the start
        then uses all the primitives), else "running".
    normalize : bool
        Hartley normalization (default True).

    Returns
    -------
    KalmanHomographyResult or EstimationFailure
        The estimate (:class:`~explorer.kalman.result.KalmanHomographyResult`), or a falsy
        :class:`explorer.failure.EstimationFailure` when the primitives do not determine A,
        the prior maps the centre of image 1 to infinity, or the running estimate leaves the
        domain of an equation. A caller's mistake raises ``ValueError`` naming the argument,
        fewer than 4 primitives without a prior included.
    """
    t0 = time.perf_counter()
    p1, p2, L1, L2, c1, c2 = _validate_inputs(x1, x2, lines1, lines2, line_cov1, line_cov2, line_equation)
    sigma = float(v.positive(sigma, "sigma"))
    v.positive(line_length, "line_length")
    if confidence is not None:
        confidence = v.probability(confidence, "confidence")
    if linearize is None:
        linearize = "start" if prior is None and confidence is None else "running"
    v.choice(linearize, "linearize", ("running", "start"))
    prior_ = None if prior is None else parse_prior(prior)
    nl = 0 if L1 is None else len(L1)
    count = len(p1) + nl
    if count < 4 and prior_ is None:
        raise ValueError(f"x1/x2, lines1/lines2: need at least 4 primitives (points + lines) or a prior, got {count}")
    T1, T2, meas, pairs = _measurements(p1, p2, L1, L2, c1, c2, sigma, line_length, line_equation, normalize)
    ekf = _start(prior_, meas, pairs, T1, T2)
    if isinstance(ekf, str):
        return EstimationFailure(METHOD, ekf, time.perf_counter() - t0)
    try:
        records, updates = _run_filter(ekf, meas, confidence, linearize)
    except UndefinedAtEstimate as exc:
        reason = f"the estimate of A left the domain of the equations while filtering ({exc})"
        return EstimationFailure(METHOD, reason, time.perf_counter() - t0)
    if not ekf.determined:
        return EstimationFailure(METHOD, "the accepted primitives do not determine A", time.perf_counter() - t0)
    return _result(ekf, records, updates, len(p1), nl, T1, T2, t0)


def _run_filter(ekf, meas, confidence, linearize):
    """Run ``ekf`` over ``meas`` (gated at ``confidence`` unless None): records and updates."""
    records, updates = [], []
    at = ekf.a if linearize == "start" else None
    for kind, idx, m in meas:
        if confidence is None:
            rec: UpdateRecord = ekf.update(m, linearize_at=at)
        else:
            rec = ekf.gate_and_update(m, confidence, linearize_at=at)
        updates.append(rec)
        records.append(MatchRecord(kind, idx, rec.accepted, rec.distance, rec.dof))
    return records, updates


def _result(ekf, records, updates, n_points, n_lines, T1, T2, t0):
    """The filter's final state mapped back to pixels, as a :class:`KalmanHomographyResult`."""
    acc = np.array([r.accepted for r in records], dtype=bool)
    An = params_to_matrix(ekf.a)
    T2i = np.linalg.inv(T2)
    B = T2i @ An @ T1
    A = normalize_matrix(B)
    h = A.ravel()
    sign = np.sign(h @ B.ravel())
    J9 = sign * (np.eye(9) - np.outer(h, h)) / np.linalg.norm(B) @ np.kron(T2i, T1.T) @ D_VEC_A
    cov_A = J9 @ ekf.S @ J9.T
    rep = reparameterize(ekf.a, ekf.S, T2i, T1)
    warnings = () if rep is not None else ("a33 = 0 in pixels: params and cov_params are None",)
    params, cov_params = rep if rep is not None else (None, None)
    return KalmanHomographyResult(
        A=A,
        params=params,
        cov_params=None if cov_params is None else 0.5 * (cov_params + cov_params.T),
        cov_A=0.5 * (cov_A + cov_A.T),
        records=tuple(records),
        point_inliers=acc[:n_points],
        line_inliers=acc[n_points : n_points + n_lines],
        n_used=int(acc.sum()),
        updates=tuple(updates),
        a_normalized=ekf.a,
        S_normalized=ekf.S,
        T1=T1,
        T2=T2,
        elapsed=time.perf_counter() - t0,
        warnings=warnings,
    )
