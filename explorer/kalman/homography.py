"""The implicit extended Kalman filter applied to the collineation A of a plane.

Faugeras & Lustman (1988), section 7 (eq. 17 for points, eq. 6 for lines), section 9.1
(a priori knowledge) and the appendix (eqs. 18-29). Conventions (docs/conventions.md):
x2 ~ A x1 (eq. 2), lines (a, b, c) with a x + b y + c = 0 map as n1 ~ A^T n2 (eq. 6),
motion X2 = R X1 + t, plane n^T X1 = d, A = d R + t n^T (eq. 3).

State: the paper's choice, the 8 coefficients a = (a11, a12, a13, a21, a22, a23, a31, a32)
of A with a33 = 1. Measurement equations f(x, a) = 0 (eq. 18):

* point (x1, y1) <-> (x2, y2): the two equations (17),
  a1 . m1 - x2 (a3 . m1) = 0 and a2 . m1 - y2 (a3 . m1) = 0, with m1 = (x1, y1, 1).
* homogeneous lines n1 <-> n2 (eq. 6, n1 ~ A^T n2): with l = A^T n2 and k the index of
  the largest |n1_k| (fixed per match), the two equations n1_k l_i - n1_i l_k = 0 (i != k):
  the two independent components of n1 x (A^T n2) = 0, i.e. l proportional to n1 once n1
  is normalized to n1_k = 1 -- the exact dual of (17), where m2 is normalized to z = 1.
* segments whose endpoints need not correspond. A point p of image 2 lies on the image of
  the line n1 of image 1 iff its preimage A^-1 p lies on n1. By (6) that image is
  n2 ~ A^-T n1, so each endpoint p of an image-2 segment gives n1^T A^-1 p = 0
  (``segment_image=2``: nonlinear in a). Dually, each endpoint q of an image-1 segment maps
  onto the image-2 line: n2^T A q = 0 (``segment_image=1``: linear in a, the analogue of 17).
  Note that (A^T n1) would be the wrong transfer here: A^T carries image-2 lines to image 1.

All Jacobians are analytic (tests compare them with finite differences).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from explorer import _validate as v
from explorer.failure import EstimationFailure, EstimationSuccess
from explorer.geometry.homogeneous import hartley_transform, normalize_matrix, skew
from explorer.geometry.rotations import rotation_vector
from explorer.kalman.batch_equations import params_to_matrix, point_jacobian_a, point_jacobian_x
from explorer.kalman.implicit_ekf import (
    ImplicitEKF,
    Measurement,
    UpdateRecord,
    as_covariance,
    as_vector,
)
from explorer.planar.primitives import as_lines

METHOD = "kalman_homography"
LINE_EQUATIONS = ("auto", "eq6", "endpoints1", "endpoints2")
_E = np.eye(9)[:, :8]  # d vec(A) / d a, row-major vec, a33 fixed at 1


# ----------------------------------------------------------------------------- parameters


def matrix_to_params(A) -> np.ndarray:
    """The 8 parameters (8,) of A / a33; ``ValueError`` when a33 = 0 (not representable)."""
    A = v.as_matrix3(A, "A")
    if abs(A[2, 2]) <= 1e-12 * np.abs(A).max():
        raise ValueError("A has a33 = 0: the a33 = 1 parameterization cannot represent it")
    return (A / A[2, 2]).ravel()[:8]


def _ratio_jacobian(B: np.ndarray) -> np.ndarray:
    """d vec8(B / B33) / d vec(B), (8, 9)."""
    b = B.ravel()
    J = np.zeros((8, 9))
    J[:, :8] = np.eye(8) / b[8]
    J[:, 8] = -(b[:8] / b[8]) / b[8]  # not b / b33^2: b33^2 underflows where b / b33 does not
    return J


def _to_params_grad(G: np.ndarray) -> np.ndarray:
    """Gradients (..., 3, 3) with respect to A -> (..., 8) with respect to a."""
    return G.reshape(G.shape[:-2] + (9,))[..., :8]


def _reparameterize(a, S, L, R):
    """Parameters and covariance (8,), (8, 8) of B = L A R (A from a), a33 = 1 again.

    Returns None when B has b33 = 0."""
    B = L @ params_to_matrix(a) @ R
    if abs(B[2, 2]) <= 1e-12 * np.abs(B).max():
        return None
    J = _ratio_jacobian(B) @ np.kron(L, R.T) @ _E
    return (B / B[2, 2]).ravel()[:8], J @ S @ J.T


# ----------------------------------------------------------------------------- measurements


def _block_cov(blocks) -> np.ndarray:
    size = sum(b.shape[0] for b in blocks)
    C, i = np.zeros((size, size)), 0
    for b in blocks:
        C[i : i + b.shape[0], i : i + b.shape[0]] = b
        i += b.shape[0]
    return C


def _point_cov(sigma, cov, size):
    """Covariance (size, size) of ``size // 2`` pixel points: sigma^2 I, a full matrix, or
    a sequence of (2, 2) blocks."""
    if cov is None:
        v.positive(sigma, "sigma")
        return float(sigma) ** 2 * np.eye(size)
    if isinstance(cov, (list, tuple)) and len(cov) == size // 2:
        return _block_cov([as_covariance(c, "cov", 2) for c in cov])
    return as_covariance(cov, "cov", size)


def point_measurement(x1, x2, *, sigma: float = 1.0, cov=None) -> Measurement:
    """The two equations (17) of a point match m1 (x1, y1) <-> m2 (x2, y2).

    f(x, a) = (a1.m1 - x2 a3.m1, a2.m1 - y2 a3.m1) with x = (x1, y1, x2, y2), m1 = (x1, y1, 1).

    Parameters
    ----------
    x1, x2 : (2,)  the matched points of image 1 and image 2.
    sigma : float  isotropic pixel noise when ``cov`` is None (Λ = sigma^2 I4).
    cov : (4, 4), or a pair of (2, 2) pixel covariances (image 1, image 2).
    """
    x = np.concatenate([as_vector(x1, "x1", 2), as_vector(x2, "x2", 2)])

    def jac_a(x, a):  # the batch's M (explorer.kalman.batch_equations), one row
        return point_jacobian_a(x[None, :2], x[None, 2:])[0]

    def f(x, a):  # affine in a: M a + c with c = -(x2, y2)
        return jac_a(x, a) @ a - x[2:4]

    def jac_x(x, a):
        return point_jacobian_x(a, x[None, :2], x[None, 2:])[0]

    return Measurement(f, jac_x, jac_a, x, _point_cov(sigma, cov, 4), kind="point")


def line_measurement(n1, n2, cov1, cov2) -> Measurement:
    """Two equations of a line match n1 <-> n2 from eq. (6), n1 ~ A^T n2.

    With l = A^T n2 and k = argmax |n1_k| (fixed at construction), f_i = n1_k l_i - n1_i l_k
    for the two i != k: the independent components of n1 x (A^T n2) = 0.

    Parameters
    ----------
    n1, n2 : (3,)  homogeneous lines (a, b, c) of image 1 and image 2.
    cov1, cov2 : (3, 3)  their covariances (PSD; rank 2 for unit-normal lines).
    """
    n1 = as_vector(n1, "n1", 3)
    n2 = as_vector(n2, "n2", 3)
    if not np.any(n1) or not np.any(n2):
        raise ValueError("n1, n2 must be nonzero lines")
    k = int(np.argmax(np.abs(n1)))
    others = [i for i in range(3) if i != k]
    x = np.concatenate([n1, n2])
    cov = _block_cov([as_covariance(cov1, "cov1", 3), as_covariance(cov2, "cov2", 3)])

    def f(x, a):
        l = params_to_matrix(a).T @ x[3:]
        return np.array([x[k] * l[i] - x[i] * l[k] for i in others])

    def jac_a(x, a):
        e = np.eye(3)
        G = np.stack([x[k] * np.outer(x[3:], e[i]) - x[i] * np.outer(x[3:], e[k]) for i in others])
        return _to_params_grad(G)

    def jac_x(x, a):
        A = params_to_matrix(a)
        l = A.T @ x[3:]
        e = np.eye(3)
        rows = [np.concatenate([l[i] * e[k] - l[k] * e[i], x[k] * A[:, i] - x[i] * A[:, k]]) for i in others]
        return np.array(rows)

    return Measurement(f, jac_x, jac_a, x, cov, kind="line")


def endpoint_measurement(
    line, segment, cov_line, *, sigma: float = 1.0, cov_segment=None, segment_image: int = 2
) -> Measurement:
    """Two equations of a line match given as a line in one image and a segment in the
    other, whose endpoints need not correspond to anything in the first image.

    ``segment_image=2`` (line n1 of image 1, endpoints p_a, p_b of image 2):
    f_j = n1^T A^-1 p_j (the preimage of each endpoint lies on n1; equivalently p_j lies on
    the transferred line A^-T n1 of eq. 6). ``segment_image=1`` (line n2 of image 2,
    endpoints q_a, q_b of image 1): f_j = n2^T A q_j (each endpoint maps onto n2).

    Parameters
    ----------
    line : (3,)  the homogeneous line of the other image. cov_line : (3, 3) its covariance.
    segment : (4,)  (x_a, y_a, x_b, y_b).
    sigma : float  endpoint pixel noise when ``cov_segment`` is None (sigma^2 I4).
    cov_segment : (4, 4) or a pair of (2, 2) endpoint covariances.
    segment_image : 1 or 2.

    Notes
    -----
    x = (line (3), p_a (2), p_b (2)), Λ = blockdiag(cov_line, cov_segment) (7, 7).
    """
    if segment_image not in (1, 2):
        raise ValueError(f"segment_image must be 1 or 2, got {segment_image!r}")
    n = as_vector(line, "line", 3)
    s = as_vector(segment, "segment", 4)
    if not np.any(n):
        raise ValueError("line must be a nonzero line")
    x = np.concatenate([n, s])
    cov = _block_cov([as_covariance(cov_line, "cov_line", 3), _point_cov(sigma, cov_segment, 4)])
    ends = ((3, 5), (5, 7))

    def parts(x, a):
        A = params_to_matrix(a)
        P = np.stack([np.append(x[i:j], 1.0) for i, j in ends])  # (2, 3) endpoints
        if segment_image == 1:
            return A, P, A @ P.T, A.T @ x[:3]  # A q_j (3, 2), A^T n2
        try:
            Ainv = np.linalg.inv(A)
        except np.linalg.LinAlgError:
            raise ValueError("meas: the estimate of A is singular") from None
        return A, P, Ainv @ P.T, Ainv.T @ x[:3]  # A^-1 p_j (3, 2), m = A^-T n1

    def f(x, a):
        _, _, Q, _ = parts(x, a)
        return x[:3] @ Q

    def jac_a(x, a):
        _, P, Q, m = parts(x, a)
        if segment_image == 1:
            G = np.stack([np.outer(x[:3], P[j]) for j in range(2)])
        else:
            G = np.stack([-np.outer(m, Q[:, j]) for j in range(2)])
        return _to_params_grad(G)

    def jac_x(x, a):
        _, _, Q, m = parts(x, a)
        J = np.zeros((2, 7))
        J[:, :3] = Q.T
        J[0, 3:5] = m[:2]
        J[1, 5:7] = m[:2]
        return J

    return Measurement(f, jac_x, jac_a, x, cov, kind=f"segment{segment_image}")


def line_from_segment(segment, *, sigma: float = 1.0, cov=None):
    """The unit-normal line (a^2 + b^2 = 1) through a segment, and its covariance.

    Parameters
    ----------
    segment : (4,)  (x_a, y_a, x_b, y_b) pixels.
    sigma : float  endpoint noise when ``cov`` is None. cov : (4, 4) or two (2, 2).

    Returns
    -------
    n : (3,), cov_n : (3, 3) (rank 2), first order: n = (p_a x p_b) / |(p_a x p_b)_{1:2}|.
    """
    s = as_vector(segment, "segment", 4)
    C = _point_cov(sigma, cov, 4)
    pa, pb = np.append(s[:2], 1.0), np.append(s[2:], 1.0)
    raw = np.cross(pa, pb)
    rho = float(np.hypot(raw[0], raw[1]))
    if rho <= 1e-12 * max(1.0, np.abs(s).max()):
        raise ValueError("segment has coincident endpoints")
    J_raw = np.concatenate([-skew(pb)[:, :2], skew(pa)[:, :2]], axis=1)  # d(pa x pb)/d(pa, pb)
    J_norm = np.eye(3) / rho - np.outer(raw, [raw[0], raw[1], 0.0]) / rho**3
    J = J_norm @ J_raw
    cn = J @ C @ J.T
    return raw / rho, 0.5 * (cn + cn.T)


# ----------------------------------------------------------------------------- data handling


@dataclass(frozen=True, eq=False)
class _LineObs:
    """One side of a line match in the filter's frame: line n (3,) with covariance (3, 3),
    and the segment (4,) with its (4, 4) covariance when it was measured as one."""

    n: np.ndarray
    cov: np.ndarray
    seg: np.ndarray | None = None
    cov_seg: np.ndarray | None = None


def _as_line_array(a, name):
    if a is None:
        return None
    arr = as_lines(a, name)
    if arr.shape[1] == 4 and np.any(np.all(arr[:, :2] == arr[:, 2:], axis=1)):
        raise ValueError(f"{name} contains a segment with coincident endpoints")
    return arr


def _line_covs(cov, count, name):
    if cov is None:
        return None
    arr = v.real_array(cov, name, "a (3, 3) or (L, 3, 3) array")
    if arr.shape == (3, 3):
        arr = np.broadcast_to(arr, (count, 3, 3))
    if arr.shape != (count, 3, 3):
        raise ValueError(f"{name} must be (3, 3) or ({count}, 3, 3), got {arr.shape}")
    return [as_covariance(c, name, 3) for c in arr]


def _anchors(points, lines):
    """Image points that fix the normalization: points and segment endpoints, else the
    feet of the homogeneous lines from the origin."""
    parts = [points]
    if lines is not None and lines.shape[1] == 4:
        parts += [lines[:, :2], lines[:, 2:]]
    p = np.concatenate(parts)
    if len(p) < 2 and lines is not None and lines.shape[1] == 3:
        u = lines / np.hypot(lines[:, 0], lines[:, 1])[:, None]
        p = np.concatenate([p, -u[:, :2] * u[:, 2:3]])
    return p


def _pt(T, x):
    return x @ T[:2, :2].T + T[:2, 2]


def _line_side(lines, covs, T, sigma, centre, length) -> list[_LineObs]:
    """Observations of one image's lines in the normalized frame x' = T x."""
    Lt = T[:2, :2]
    Ti = np.linalg.inv(T)
    c2 = sigma**2 * Lt @ Lt.T
    cseg = _block_cov([c2, c2])
    out = []
    for j, row in enumerate(lines):
        if row.shape[0] == 4:
            seg = np.concatenate([_pt(T, row[None, :2])[0], _pt(T, row[None, 2:])[0]])
            n, cn = line_from_segment(seg, cov=cseg)
            out.append(_LineObs(n, cn, seg, cseg))
        elif covs is not None:
            out.append(_LineObs(Ti.T @ row, Ti.T @ covs[j] @ Ti))
        else:  # default: as if measured by a segment of ``length`` px around the foot from the centre
            u = row / np.hypot(row[0], row[1])
            foot = centre - (u[:2] @ centre + u[2]) * u[:2]
            half = 0.5 * length * np.array([-u[1], u[0]])
            seg = np.concatenate([_pt(T, (foot - half)[None])[0], _pt(T, (foot + half)[None])[0]])
            n, cn = line_from_segment(seg, cov=cseg)
            out.append(_LineObs(n, cn))
    return out


def _line_meas(o1: _LineObs, o2: _LineObs, equation: str) -> Measurement:
    if equation == "auto":
        equation = "endpoints1" if o1.seg is not None else ("endpoints2" if o2.seg is not None else "eq6")
    if equation == "eq6":
        return line_measurement(o1.n, o2.n, o1.cov, o2.cov)
    if equation == "endpoints1":
        return endpoint_measurement(o2.n, o1.seg, o2.cov, cov_segment=o1.cov_seg, segment_image=1)
    return endpoint_measurement(o1.n, o2.seg, o1.cov, cov_segment=o2.cov_seg, segment_image=2)


# ----------------------------------------------------------------------------- results


@dataclass(frozen=True, eq=False)
class MatchRecord:
    """What the filter did with one primitive: ``kind`` ("point" or "line"), ``index`` in
    its input array, ``accepted``, the Mahalanobis distance (eq. 28) before its update and
    its degrees of freedom ``dof`` (0 while the state was still undetermined)."""

    kind: str
    index: int
    accepted: bool
    distance: float
    dof: int


@dataclass(frozen=True, eq=False)
class HomographyPrior:
    """An initial estimate of the 8 parameters: ``a`` (8,), ``S`` (8, 8), and ``A`` (3, 3)
    with a33 = 1, in the pixel frame given to :func:`prior_from_motion` (K)."""

    a: np.ndarray
    S: np.ndarray
    A: np.ndarray


@dataclass(frozen=True, eq=False)
class KalmanHomographyResult(EstimationSuccess):
    """A successful Kalman estimate of the collineation (truthy).

    Attributes
    ----------
    A : (3, 3)  x2 ~ A x1, unit Frobenius norm and the sign rule (``H`` is an alias).
    params : (8,) or None  a = (a11 ... a32) of A / a33 in pixels (None if a33 = 0).
    cov_params : (8, 8) or None  covariance of ``params``.
    cov_A : (9, 9)  covariance of A.ravel() (rank 8, tangent to the unit sphere).
    records : tuple of :class:`MatchRecord`, points first, then lines, in filter order.
    point_inliers : (N,) bool, line_inliers : (L,) bool  the accepted primitives.
    n_used : int  number of primitives used.
    updates : tuple of :class:`UpdateRecord`  the filter steps, in the normalized frame.
    a_normalized, S_normalized : (8,), (8, 8)  state and covariance in that frame.
    T1, T2 : (3, 3)  its Hartley transforms (x' = T x; A = T2^-1 A' T1).
    """

    A: np.ndarray
    params: np.ndarray | None
    cov_params: np.ndarray | None
    cov_A: np.ndarray
    records: tuple
    point_inliers: np.ndarray
    line_inliers: np.ndarray
    n_used: int
    updates: tuple
    a_normalized: np.ndarray
    S_normalized: np.ndarray
    T1: np.ndarray
    T2: np.ndarray
    elapsed: float = 0.0
    method: str = METHOD
    warnings: tuple = ()

    @property
    def H(self) -> np.ndarray:
        return self.A

    @property
    def n_rejected(self) -> int:
        return len(self.records) - self.n_used


# ----------------------------------------------------------------------------- estimator


def parse_prior(prior) -> tuple[np.ndarray, np.ndarray]:
    """(a0 (8,), S0 (8, 8)) of a :class:`HomographyPrior` or a pair (a0, S0): a finite vector
    and a symmetric positive semi-definite covariance, else ``ValueError`` naming them."""
    if isinstance(prior, HomographyPrior):
        a0, S0 = prior.a, prior.S
    else:
        try:
            a0, S0 = prior
        except (TypeError, ValueError):
            raise ValueError("prior must be a HomographyPrior or a pair (a0 (8,), S0 (8, 8))") from None
    return as_vector(a0, "prior a0", 8), as_covariance(S0, "prior S0", 8)


def _linear_start(meas, obs_pairs):
    """a (8,) of the unweighted a33 = 1 least squares of all linear equations (17, 6 and
    the image-1 endpoint equations; image-2 segments enter as their lines), or None."""
    rows, rhs = [], []
    zero = np.zeros(8)
    for kind, j, m in meas:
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
    L1, L2 = _as_line_array(lines1, "lines1"), _as_line_array(lines2, "lines2")
    nl = 0 if L1 is None else len(L1)
    if L1 is not None and len(L1) != len(L2):
        raise ValueError(f"lines1 and lines2 must have the same length, got {len(L1)} and {len(L2)}")
    v.choice(line_equation, "line_equation", LINE_EQUATIONS)
    if nl and line_equation == "endpoints1" and L1.shape[1] != 4:
        raise ValueError("line_equation='endpoints1' needs segments (L, 4) in lines1")
    if nl and line_equation == "endpoints2" and L2.shape[1] != 4:
        raise ValueError("line_equation='endpoints2' needs segments (L, 4) in lines2")
    c1 = _line_covs(line_cov1, nl, "line_cov1")
    c2 = _line_covs(line_cov2, nl, "line_cov2")
    return p1, p2, L1, L2, c1, c2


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
    x1, x2 : (N, 2) matched pixel points of image 1 and image 2, or None.
    lines1, lines2 : (L, 3) homogeneous lines (a x + b y + c = 0) or (L, 4) segments
        (x_a, y_a, x_b, y_b) of image 1 and image 2, or None; a segment's endpoints need not
        correspond to the other image's segment.
    sigma : float  pixel noise (standard deviation) of every point and endpoint.
    prior : :class:`HomographyPrior` or (a0 (8,), S0 (8, 8)) in pixels (a33 = 1), e.g. from
        :func:`prior_from_motion`; None: no prior, S0^-1 = 0 (information form, eq. 27), the
        filter linearizing first at the a33 = 1 linear least squares of all the primitives.
    confidence : float in (0, 1) or None  gate each match at this chi-square confidence
        (rejected ones are recorded and skipped); None accepts all. The first primitives,
        which the state cannot test yet (q = 0), form the hypothesis and are always accepted.
    line_cov1, line_cov2 : (3, 3) or (L, 3, 3) covariances of homogeneous lines (pixels);
        None: as if each line were fitted to a segment of ``line_length`` pixels centred at
        the foot of the perpendicular from the centroid of the image's points, with
        endpoint noise ``sigma``. Lines given as segments get the propagated covariance.
    line_equation : "auto" (eq. 6 for two homogeneous lines, image-1 endpoints when lines1
        are segments, image-2 endpoints when only lines2 are), "eq6", "endpoints1"
        (n2^T A q = 0) or "endpoints2" (n1^T A^-1 p = 0).
    linearize : "running", "start" or None. "running" is the paper's EKF: each equation is
        linearized at the current estimate â_{i-1} (at the start while the state is still
        undetermined). "start": every equation is linearized at the start point (the linear
        estimate, or the prior), which makes the result one Gauss-Newton step of criterion
        (27) from it, independent of the order; it is robust where the first primitives
        determine A poorly and an equation is nonlinear in a (``endpoints2``). None: "start"
        without prior and gate (the start then uses all the primitives), else "running".
    normalize : bool  Hartley normalization (default True).

    Returns
    -------
    :class:`KalmanHomographyResult`, or a falsy :class:`explorer.failure.EstimationFailure`
    when fewer than 4 primitives are given without a prior, or the primitives do not
    determine A.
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
        return EstimationFailure(METHOD, f"needs at least 4 primitives (points + lines), got {count}")

    T = []
    for pts, lines in ((p1, L1), (p2, L2)):
        anc = _anchors(pts, lines)
        centre = anc.mean(axis=0) if len(anc) else np.zeros(2)
        T.append((hartley_transform(anc) if normalize and len(anc) >= 2 else np.eye(3), centre))
    (T1, centre1), (T2, centre2) = T
    s1, s2 = T1[0, 0] * sigma, T2[0, 0] * sigma
    pc = (s1**2 * np.eye(2), s2**2 * np.eye(2))
    meas = [("point", i, point_measurement(_pt(T1, p1[i]), _pt(T2, p2[i]), cov=pc)) for i in range(len(p1))]
    pairs = []
    if nl:
        o1 = _line_side(L1, c1, T1, sigma, centre1, line_length)
        o2 = _line_side(L2, c2, T2, sigma, centre2, line_length)
        pairs = list(zip(o1, o2))
        meas += [("line", j, _line_meas(a, b, line_equation)) for j, (a, b) in enumerate(pairs)]

    if prior_ is not None:
        rep = _reparameterize(*prior_, T2, np.linalg.inv(T1))
        if rep is None:
            reason = "the prior maps the centre of image 1 to infinity (a33 = 0 after normalization)"
            return EstimationFailure(METHOD, reason)
        ekf = ImplicitEKF(*rep)
    else:
        a_lin = _linear_start(meas, pairs)
        if a_lin is None:
            return EstimationFailure(
                METHOD, "the primitives do not determine A (not projectively independent, e.g. collinear points)"
            )
        ekf = ImplicitEKF.from_information(a_lin)
    return _run_filter(ekf, meas, confidence, linearize, len(p1), nl, T1, T2, t0)


def _run_filter(ekf, meas, confidence, linearize, n_points, n_lines, T1, T2, t0):
    records, updates = [], []
    at = ekf.a if linearize == "start" else None
    for kind, idx, m in meas:
        if confidence is None:
            rec: UpdateRecord = ekf.update(m, linearize_at=at)
        else:
            rec = ekf.gate_and_update(m, confidence, linearize_at=at)
        updates.append(rec)
        records.append(MatchRecord(kind, idx, rec.accepted, rec.distance, rec.dof))
    if not ekf.determined:
        return EstimationFailure(METHOD, "the accepted primitives do not determine A", time.perf_counter() - t0)
    acc = np.array([r.accepted for r in records], dtype=bool)
    An = params_to_matrix(ekf.a)
    T2i = np.linalg.inv(T2)
    B = T2i @ An @ T1
    A = normalize_matrix(B)
    h = A.ravel()
    sign = np.sign(h @ B.ravel())
    J9 = sign * (np.eye(9) - np.outer(h, h)) / np.linalg.norm(B) @ np.kron(T2i, T1.T) @ _E
    cov_A = J9 @ ekf.S @ J9.T
    rep = _reparameterize(ekf.a, ekf.S, T2i, T1)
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


# ----------------------------------------------------------------------------- a priori knowledge


def _finite_number(x, name) -> float:
    try:
        val = float(x)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a finite number, got {x!r}") from None
    if isinstance(x, bool) or not np.isfinite(val):
        raise ValueError(f"{name} must be a finite number, got {x!r}")
    return val


def _as_rotation(R) -> np.ndarray:
    R = v.as_matrix3(R, "R")
    if np.abs(R @ R.T - np.eye(3)).max() > 1e-6 or np.linalg.det(R) < 0:
        raise ValueError("R must be a rotation matrix (orthonormal, det +1)")
    return R


def rotation_derivatives(r) -> np.ndarray:
    """dR/dr_i (3, 3, 3) of R = exp([r]x) for an axis-angle vector r (3,).

    dR/dr_i = (r_i [r]x + [r x (I - R) e_i]x) R / |r|^2 (Gallego & Yezzi 2015); [e_i]x at r = 0.
    """
    r = as_vector(r, "r", 3)
    th2 = float(r @ r)
    if th2 < 1e-16:
        return np.stack([skew(e) for e in np.eye(3)])
    from scipy.spatial.transform import Rotation

    R = Rotation.from_rotvec(r).as_matrix()
    I = np.eye(3)
    return np.stack([(r[i] * skew(r) + skew(np.cross(r, (I - R)[:, i]))) @ R / th2 for i in range(3)])


def homography_from_motion(R, t, n, d, K=None) -> np.ndarray:
    """A = d R + t n^T (eq. 3) of the plane n^T X1 = d under X2 = R X1 + t, mapped to pixels
    as K A K^-1 when intrinsics K (3, 3) are given (same camera in both views)."""
    R = _as_rotation(R)
    t, n = as_vector(t, "t", 3), as_vector(n, "n", 3)
    A = float(d) * R + np.outer(t, n)
    if K is None:
        return A
    K = v.as_matrix3(K, "K")
    return K @ A @ np.linalg.inv(K)


def prior_from_motion(
    R, t, n, d, cov_rotation_axis_angle, cov_t, cov_n, cov_d: float = 0.0, *, K=None
) -> HomographyPrior:
    """A priori estimate (a0, S0) of the 8 parameters of A from physical parameters
    (section 9.1), by first-order linearization of eq. (3), A = d R + t n^T, divided by a33.

    The rotation is parameterized by its axis-angle vector r (R = exp([r]x)); its
    covariance is ``cov_rotation_axis_angle`` (see :func:`vertical_axis_covariance`).
    With J = d a / d (r, t, n, d) (8, 10), S0 = J blockdiag(C_r, C_t, C_n, C_d) J^T.

    Parameters
    ----------
    R : (3, 3) rotation, t : (3,), n : (3,) plane normal, d : float, with X2 = R X1 + t and
        the plane n^T X1 = d in camera 1's frame (canonical coordinates, eq. 1).
    cov_rotation_axis_angle, cov_t, cov_n : (3, 3) covariances; cov_d : float variance of d.
    K : (3, 3) intrinsics (same in both views): the prior is then on K A K^-1, in pixels.

    Returns
    -------
    :class:`HomographyPrior` (a (8,), S (8, 8), A (3, 3) with a33 = 1); ``ValueError``
    when a33 = 0.
    """
    R = _as_rotation(R)
    t, n = as_vector(t, "t", 3), as_vector(n, "n", 3)
    d = _finite_number(d, "d")
    C = _block_cov(
        [
            as_covariance(cov_rotation_axis_angle, "cov_rotation_axis_angle", 3),
            as_covariance(cov_t, "cov_t", 3),
            as_covariance(cov_n, "cov_n", 3),
            np.array([[float(v.positive(cov_d, "cov_d", allow_zero=True))]]),
        ]
    )
    dR = rotation_derivatives(rotation_vector(R))
    cols = [d * dR[i].ravel() for i in range(3)]
    cols += [np.outer(e, n).ravel() for e in np.eye(3)]
    cols += [np.outer(t, e).ravel() for e in np.eye(3)]
    cols.append(R.ravel())
    J9 = np.stack(cols, axis=1)  # d vec(A) / d (r, t, n, d), (9, 10)
    A = d * R + np.outer(t, n)
    L = np.eye(3) if K is None else v.as_matrix3(K, "K")
    Li = np.linalg.inv(L)
    B = L @ A @ Li
    if abs(B[2, 2]) <= 1e-12 * np.abs(B).max():
        raise ValueError("the motion gives a33 = 0: the a33 = 1 parameterization cannot represent A")
    with np.errstate(over="ignore", invalid="ignore"):
        J = _ratio_jacobian(B) @ np.kron(L, Li.T) @ J9
        S = J @ C @ J.T
    if not np.all(np.isfinite(S)):
        raise ValueError("d R + t n^T is too small for its covariance: the prior on A / a33 overflows")
    return HomographyPrior((B / B[2, 2]).ravel()[:8], 0.5 * (S + S.T), B / B[2, 2])


def vertical_axis_covariance(eps: float, K: float, *, vertical=None, angle=None) -> np.ndarray:
    """The paper's S_vert = diag(eps, eps, K) (section 9.1) as a rotation-vector covariance.

    The paper puts S_vert on the rotation axis u = (0, 0, 1): its horizontal coordinates
    must stay small (eps) while the rest is free (K >> eps). We parameterize the rotation by
    its axis-angle vector r = theta u; near u = e_v (the vertical), r_h = theta u_h for the
    horizontal components and r_v ~ theta, so Var(r_h) = theta^2 Var(u_h) and Var(r_v) =
    Var(theta). This returns eps (I - e_v e_v^T) + K e_v e_v^T: eps is the variance of the
    horizontal components of r (rad^2; pass ``angle`` = theta to give eps as the paper's
    variance of the unit axis, scaled by theta^2), K the variance of the rotation angle about
    the vertical. ``vertical`` (3,) is the vertical in camera 1's frame: default (0, 0, 1)
    as in the paper, giving exactly diag(eps, eps, K); in our camera frame (y down, z along
    the optical axis) a vertical axis is (0, 1, 0).
    """
    eps = float(v.positive(eps, "eps", allow_zero=True))
    K = float(v.positive(K, "K"))
    e = np.array([0.0, 0.0, 1.0]) if vertical is None else as_vector(vertical, "vertical", 3)
    if not np.any(e):
        raise ValueError("vertical must be a nonzero vector")
    e = e / np.linalg.norm(e)
    if angle is not None:
        eps *= _finite_number(angle, "angle") ** 2
    P = np.outer(e, e)
    return eps * (np.eye(3) - P) + K * P
