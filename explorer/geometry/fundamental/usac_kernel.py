"""The fundamental-matrix kernel of the USAC loop (:mod:`explorer.robust.usac`).

Models live in the Hartley-normalized frame of the (unique) matches; residuals are Sampson
distances in pixels (the first-order geometric distance of a match to F, review 3.5).

* Sample check: the oriented epipolar constraint (Chum, Werner and Matas, "Epipolar
  geometry estimation via RANSAC benefits from the oriented epipolar constraint", ICPR
  2004): for points in front of both cameras, e2 x x2 and F x1 point the same way (up to
  one sign shared by all matches), so a 7-point model whose sample mixes the signs is
  rejected before it is scored.
* Degeneracy: DEGENSAC (Chum, Werner and Matas, "Two-view geometry estimation unaffected
  by a dominant plane", CVPR 2005): if 5 of the 7 sample points are related by a
  homography compatible with F (computed from F and 3 of them, H = [e2]x F - e2 v^T with
  v from the 3 points), the sample is H-degenerate; the homography is refitted on every
  match it transfers, and F is recovered by plane and parallax, F = [e2]x H with e2 the
  intersection of the lines x2 x H x1 of two matches off the plane (sampled), which
  maximises the support off the plane. A degenerate model that cannot be recovered is
  dropped.
"""

from __future__ import annotations

import copy

import numpy as np
from scipy.linalg import lapack

from explorer.geometry.fundamental.design import Normalization, design_matrix, svd3
from explorer.geometry.fundamental.residual_forms import EpipolarForms
from explorer.geometry.fundamental.seven_point import seven_point_batch
from explorer.geometry.fundamental.usac_polish import _Points, polish_points
from explorer.geometry.homogeneous import PRODUCT_MONOMIAL, quadratic_monomials, to_homogeneous
from explorer.geometry.homography_dlt import dlt_homographies
from explorer.robust.sampling import distinct_subsets

# the triplets of DEGENSAC: five points of seven on one plane contain one of them
_TRIPLETS = np.array([[0, 1, 2], [3, 4, 5], [0, 1, 6], [3, 4, 6], [2, 5, 6]])
_PARALLAX_SAMPLES = 64
#: Models whose residuals on all matches the kernel remembers, at most, and the values it
#: holds at most (two float64 per match and model: 8 MB; at least 4 models).
_MEMO, _MEMO_VALUES = 16, 2**20


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross products, without np.cross's overhead.

    Parameters
    ----------
    a, b : ndarray, shape (..., 3)
        Stacks of 3-vectors (broadcast against each other).

    Returns
    -------
    ndarray, shape (..., 3)
        a x b row by row.
    """
    return np.stack(
        [
            a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1],
            a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2],
            a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0],
        ],
        axis=-1,
    )


def _cross_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross products along the first axis of (3, ...) arrays (broadcasting the rest)."""
    return np.stack([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _skew_stack(e: np.ndarray) -> np.ndarray:
    S = np.zeros((len(e), 3, 3))
    S[:, 0, 1], S[:, 0, 2], S[:, 1, 2] = -e[:, 2], e[:, 1], -e[:, 0]
    return S - np.swapaxes(S, 1, 2)


def rank2_least_squares(U: np.ndarray, w=None) -> np.ndarray:
    """Weighted least-squares F of stacked design systems, rank 2 and unit norm.

    The least eigenvector of each 9 x 9 normal matrix U^T diag(w) U (well conditioned in
    the Hartley frame), made rank 2 by the closest matrix in the Frobenius norm. One system
    (the reweighted fits) by 2-d products and decompositions (the same values, less
    overhead).

    Parameters
    ----------
    U : ndarray, shape (S, n, 9)
        Design rows kron(x2, x1) of S systems of n >= 8 matches (normalized frame).
    w : ndarray, shape (S, n), optional
        Row weights.

    Returns
    -------
    ndarray, shape (S, 3, 3)
        The fits, in the frame of U.
    """
    if len(U) == 1:
        return _rank2_one(U[0], None if w is None else w[0])[None]
    Uw = U if w is None else U * w[..., None]
    _, vec = np.linalg.eigh(np.swapaxes(Uw, 1, 2) @ U)  # batched: faster than one dsyevr a system
    u, s, vt = np.linalg.svd(vec[:, :, 0].reshape(-1, 3, 3))
    s[:, 2] = 0.0
    F = (u * s[:, None, :]) @ vt
    return F / np.linalg.norm(F, axis=(1, 2), keepdims=True)


def least_eigenvector(N: np.ndarray) -> np.ndarray:
    """The unit eigenvector (k,) of the least eigenvalue of one symmetric matrix N (k, k):
    LAPACK's dsyevr asked for that one eigenpair only (a third less time than all of them
    by dsyevd: the same vector to rounding, up to sign); numpy's eigh where N is not finite
    or the routine reports an error (numpy raises as before)."""
    if np.isfinite(N).all():
        _, z, _, _, info = lapack.dsyevr(N, compute_v=1, range="I", il=1, iu=1)
        if not info:
            return z[:, 0]
    return np.linalg.eigh(N)[1][:, 0]


def _rank2_one(U: np.ndarray, w) -> np.ndarray:
    """:func:`rank2_least_squares` of one system U (n, 9), weights w (n,) or None: F (3, 3).
    By :func:`least_eigenvector` and :func:`~explorer.geometry.fundamental.design.svd3`
    (LAPACK called directly, less overhead)."""
    u, s, vt = svd3(least_eigenvector((U if w is None else U * w[:, None]).T @ U).reshape(3, 3))
    s[2] = 0.0
    F = (u * s) @ vt
    return F / np.sqrt(np.sum(F * F))


def _solve_each(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """x (K, 3) with A[k] x[k] = b[k] for a stack A (K, 3, 3); NaN rows where A[k] is singular."""
    try:
        return np.linalg.solve(A, b[..., None])[..., 0]
    except np.linalg.LinAlgError:  # one singular system in the stack: solve one by one
        out = np.full(b.shape, np.nan)
        for k in range(len(A)):
            try:
                out[k] = np.linalg.solve(A[k], b[k])
            except np.linalg.LinAlgError:
                pass
        return out


#: Reweighted fits of more matches than this take their normal matrix from moments
#: (:meth:`UsacFundamentalKernel._fit_moments`).
_MOMENT_FIT = 64
#: Entry (3 i + j, 3 k + l) of kron(x2, x1) kron(x2, x1)^T is x2_i x2_k x1_j x1_l: the moment
#: (image 2's PRODUCT_MONOMIAL[i, k], image 1's PRODUCT_MONOMIAL[j, l]).
_I, _J, _K, _L = np.indices((3, 3, 3, 3)).reshape(4, 81)
_KRON_ROWS, _KRON_COLS = PRODUCT_MONOMIAL[_I, _K], PRODUCT_MONOMIAL[_J, _L]


#: Eight bytes of 1, read as one word (whatever the byte order).
_ALL_ONES = np.frombuffer(np.ones(8, bool).tobytes(), np.uint64)[0]


def _same_signs(v: np.ndarray) -> np.ndarray:
    """(B, m) bool: all of the 7 values v (B, m, 7) > 0, or all < 0 (NaN: neither)."""
    buf = np.ones(v.shape[:-1] + (8,), bool)
    words = buf.view(np.uint64)[..., 0]
    np.greater(v, 0.0, out=buf[..., :7])
    ok = words == _ALL_ONES
    np.less(v, 0.0, out=buf[..., :7])
    ok |= words == _ALL_ONES
    return ok


class UsacFundamentalKernel:
    """The F kernel of :func:`~explorer.robust.usac.usac_loop` (a :class:`~explorer.robust.usac.UsacKernel`).

    Models are (3, 3) in the Hartley-normalized frame of the matches (:attr:`norm`);
    residuals are Sampson distances in pixels.

    Parameters
    ----------
    x1, x2 : ndarray, shape (N, 2)
        Matched points, pixels of image 1 and image 2; unique rows (the caller removes
        duplicates).
    lo_threshold : float
        Pixels: the LO threshold, whose ``homography_factor`` multiple is the
        transfer-error tolerance (pixels of image 2) of the degeneracy test.
    homography_factor : float
        See ``lo_threshold``.
    """

    sample_size = 7
    min_fit = 8
    #: :meth:`residuals_sq` takes a slice as its subset too (a view of the points).
    slice_subsets = True
    #: The float32 residuals of a model are the same whatever models it is scored with
    #: (:func:`explorer.robust.usac._block_size`).
    block_values = True

    def __init__(self, x1: np.ndarray, x2: np.ndarray, lo_threshold: float, homography_factor: float = 2.0):
        self.x1, self.x2, self.n = x1, x2, len(x1)
        self.norm = Normalization(x1, x2)
        self.U = design_matrix(self.norm.x1, self.norm.x2)
        self.h1, self.h2 = to_homogeneous(self.norm.x1), to_homogeneous(self.norm.x2)
        self.h1T, self.h2T = np.ascontiguousarray(self.h1.T), np.ascontiguousarray(self.h2.T)
        self.h1T32, self.h2T32 = self.h1T.astype(np.float32), self.h2T.astype(np.float32)
        self.scales = (float(self.norm.T1[0, 0]), float(self.norm.T2[0, 0]))
        self.q2T = self.h2T[:2] / self.scales[1]  # x2's coordinates over s2 (residuals_sq)
        self.q2T32 = self.q2T.astype(np.float32)
        self._polish_rows = np.concatenate([self.h1T, self.h2T, self.q2T])  # (8, N): :meth:`polish` gathers them
        self._h12T, self._B = self._polish_rows[:6], np.zeros((5, 6))  # :meth:`_sampson_one`
        self._row_scales = np.array([self.scales[1], self.scales[1], 1.0])  # of F's rows in _sampson
        self.forms = EpipolarForms(self.norm.x1, self.norm.x2, self.scales)
        self._mono1 = np.ascontiguousarray(quadratic_monomials(*self.h1T[:2]).T)  # (N, 6): :meth:`_fit_moments`
        self._mono2 = quadratic_monomials(*self.h2T[:2])  # (6, N)
        self.h_t2 = (homography_factor * lo_threshold) ** 2
        self._memo = {}
        self._last_subset = None  # (indices, their forms): :meth:`_subset_forms`
        self.memo_size = max(4, min(_MEMO, _MEMO_VALUES // (2 * max(1, self.n))))

    # ------------------------------------------------------------ the loop's needs
    def fit_minimal(self, idx: np.ndarray):
        """Seven-point models of minimal samples.

        Parameters
        ----------
        idx : ndarray of int, shape (B, 7)
            The samples' match indices.

        Returns
        -------
        F : ndarray, shape (B, 3, 3, 3)
            Up to three unit-norm models per sample, normalized frame.
        valid : ndarray of bool, shape (B, 3)
            The real solutions.
        """
        U = self.U[idx]
        self._last_sample = (idx, U)  # :meth:`check_sample` of the same samples reuses the rows
        return seven_point_batch(U, repeats=False)  # the kernel's matches are unique (usac)

    def check_sample(self, F: np.ndarray, idx: np.ndarray) -> np.ndarray:
        """Check the oriented epipolar constraint on the 7 points of each sample.

        The sign of (e2 x x2) . (F x1) is that of -x2^T [e2]x F x1, a bilinear form: the
        rows kron(x2, x1) of the design matrix (those :meth:`fit_minimal` gathered) times
        the row-major [e2]x F, one (7, 9) by (9, m) product per sample. The entries of the
        B m models are laid out as (9, B m) rows, so that the cross products run over long
        rows.

        Parameters
        ----------
        F : ndarray, shape (B, m, 3, 3)
            Models of each sample, normalized frame (NaN models fail).
        idx : ndarray of int, shape (B, 7)
            The samples.

        Returns
        -------
        ndarray of bool, shape (B, m)
            Whether all seven points of the sample lie on one side for the model.
        """
        B, m = F.shape[:2]
        last = getattr(self, "_last_sample", None)
        U = last[1] if last is not None and last[0] is idx else self.U[idx]
        f = np.ascontiguousarray(F.reshape(-1, 9).T).reshape(3, 3, -1)  # f[i, j]: F_ij of every model
        e = _cross_rows(f[:, 0], f[:, 1])  # (3, B m): e2 = F_:0 x F_:1, F^T e2 = 0 for a rank-2 F
        A = _cross_rows(e[:, None], f)  # A[i, j] = (e2 x F_:j)_i = ([e2]x F)_ij
        sgn = U @ A.reshape(9, B, m).transpose(1, 0, 2)  # (B, 7, m)
        return _same_signs(np.swapaxes(sgn, 1, 2))

    def residuals_sq(self, F: np.ndarray, subset=None) -> np.ndarray:
        """Squared Sampson distances of models, pixels^2.

        Float32 when ranking three or more models (from the linear forms of
        :class:`~explorer.geometry.fundamental.residual_forms.EpipolarForms`: a residual
        and a gradient product, a third of the passes of :meth:`_sampson`'s lines), inf
        where undefined. Those of one model on all matches are remembered (read-only, with
        their gradients for :meth:`irls_weights`): the loop, the recovery, the polish and
        the mask ask again for the same models.

        Parameters
        ----------
        F : ndarray, shape (K, 3, 3)
            Models, normalized frame.
        subset : index array or slice, optional
            The n matches (default: all N).

        Returns
        -------
        ndarray, shape (K, N) or (K, n)
            The squared distances.
        """
        if subset is None and F.shape[0] == 1:
            return self._single(F)[0]
        if F.shape[0] > 2:  # many models: the float32 linear forms (two products, no lines)
            if subset is not None and not isinstance(subset, slice):
                return np.fmin(self._subset_forms(subset).sampson_sq(F), np.inf)
            return np.fmin(self.forms.sampson_sq(F, subset), np.inf)  # 0 / 0 (NaN) as inf
        return self._sampson(F, subset)[0]

    def _subset_forms(self, subset: np.ndarray):
        """The linear forms of the matches ``subset`` (an index array), their basis gathered
        once for the calls with the same indices (the blocks of models that a screening
        scores on one random subset), not once per call and product."""
        last = self._last_subset
        if last is None or not np.array_equal(last[0], subset):
            forms = last[1] if last is not None else copy.copy(self.forms)  # one copy a kernel, rebased
            forms.basis = self.forms.basis[:, subset]
            last = self._last_subset = (np.array(subset), forms)
        return last[1]

    def _single(self, F: np.ndarray):
        """(r2 (1, N), den (1, N)) of :meth:`_sampson` for one model (1, 3, 3), memoized on
        its bytes (the last ``memo_size`` models)."""
        key = F.tobytes()
        hit = self._memo.get(key)
        if hit is None:
            hit = self._sampson(F, None)
            for a in hit:
                a.flags.writeable = False
            if len(self._memo) >= self.memo_size:
                del self._memo[next(iter(self._memo))]
            self._memo[key] = hit
        return hit

    def _sampson(self, F: np.ndarray, subset):
        """(r2, den) (K, N): squared Sampson distances in pixels and the squared norms of
        their gradients in pixels (the denominators).

        r = x2^T F x1 over the gradient's norm in pixels, sqrt(s2^2 |(F x1)_xy|^2 + s1^2
        |(F^T x2)_xy|^2): the rows of F x1 and F^T x2 that the gradient uses are computed
        scaled (s2 F_0, s2 F_1, F_2 against x1; s1 F^T_0, s1 F^T_1 against x2), and x2's
        coordinates divided by s2 once, so r and the gradient come from two products."""
        K = F.shape[0]
        if K == 1 and subset is None:
            return self._sampson_one(F[0])
        dt = np.float32 if K > 2 else np.float64
        h1, h2 = (self.h1T32, self.h2T32) if dt == np.float32 else (self.h1T, self.h2T)
        q2 = self.q2T32 if dt == np.float32 else self.q2T
        if subset is not None:
            h1, h2, q2 = h1[:, subset], h2[:, subset], q2[:, subset]
        s1, s2 = self.scales
        if K == 1:  # the same two products, without the stacking of many models
            a = ((F[0] * self._row_scales[:, None]) @ h1)[:, None]  # s2 (F x1)_xy, (F x1)_w
            b = ((F[0, :, :2].T * s1) @ h2)[:, None]  # s1 (F^T x2)_xy
        else:  # the models' rows grouped by row index, so that each product's (K, n) blocks are contiguous
            G = (F.astype(dt) * np.array([s2, s2, 1.0], dt)[:, None]).transpose(1, 0, 2)
            H = (np.swapaxes(F[:, :, :2], 1, 2).astype(dt) * dt(s1)).transpose(1, 0, 2)
            a = (np.ascontiguousarray(G).reshape(3 * K, 3) @ h1).reshape(3, K, -1)
            b = (np.ascontiguousarray(H).reshape(2 * K, 3) @ h2).reshape(2, K, -1)
        r = a[0] * q2[0]
        r += a[1] * q2[1]
        r += a[2]
        den = np.multiply(a[0], a[0], out=a[0])
        den += np.multiply(a[1], a[1], out=a[1])
        den += np.multiply(b[0], b[0], out=b[0])
        den += np.multiply(b[1], b[1], out=b[1])
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            r *= r
            r /= den
        return np.fmin(r, np.inf, out=r), den  # 0 / 0 (NaN) as inf

    def _sampson_one(self, F: np.ndarray):
        """:meth:`_sampson` of one model F (3, 3) on all matches, its products as one (5, 6) by
        (6, N) product (s2 F_0, s2 F_1, s1 F^T_0, s1 F^T_1 and F_2 against the stacked x1, x2;
        the zero blocks add exact zeros) and the denominator as one sum of four squares: the
        same values as the two products and seven passes."""
        B = self._B
        s1, s2 = self.scales
        np.multiply(F[:2], s2, out=B[:2, :3])
        np.multiply(F[:, :2].T, s1, out=B[2:4, 3:])
        B[4, :3] = F[2]
        a = B @ self._h12T
        r = a[0] * self.q2T[0]
        r += a[1] * self.q2T[1]
        r += a[4]
        den = np.einsum("in,in->n", a[:4], a[:4])
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            r *= r
            r /= den
        return np.fmin(r, np.inf, out=r)[None], den[None]  # 0 / 0 (NaN) as inf

    def fit_weighted(self, idx: np.ndarray, w) -> np.ndarray:
        """Least-squares fits of non-minimal samples (:func:`rank2_least_squares`).

        Parameters
        ----------
        idx : ndarray of int, shape (S, s)
            Match indices of S samples of s >= 8 matches.
        w : ndarray, shape (S, s), or None
            Weights of the matches (scaled to a largest of 1).

        Returns
        -------
        ndarray, shape (S, 3, 3)
            Rank-2 unit-norm models, normalized frame.
        """
        if w is not None and len(idx) == 1 and idx.shape[1] > _MOMENT_FIT:
            return self._fit_moments(idx[0], w[0])[None]
        return rank2_least_squares(self.U[idx], None if w is None else w / w.max(axis=1, keepdims=True))

    def _fit_moments(self, idx: np.ndarray, w: np.ndarray) -> np.ndarray:
        """:func:`rank2_least_squares` of one weighted sample (the reweighted fits, on hundreds
        of matches), its normal matrix U^T diag(w) U from the 36 moments
        sum_i w_i m2_a(x2_i) m1_b(x1_i) of the monomials m(x) = (u^2, u v, u, v^2, v, 1) of both
        images' points (kron(x2, x1) kron(x2, x1)^T = kron(x2 x2^T, x1 x1^T)): one (6, N) by
        (N, 6) product over all matches (zero weights elsewhere) instead of gathering and
        weighting the sample's (n, 9) rows and their (9, n) by (n, 9) product. The same fit
        to rounding (the sums grouped otherwise)."""
        full = np.zeros(self.n)
        full[idx] = w / w.max()
        m = (self._mono2 * full) @ self._mono1  # (6, 6): image 2's monomial, image 1's
        N = m[_KRON_ROWS, _KRON_COLS].reshape(9, 9)
        u, s, vt = svd3(least_eigenvector(N).reshape(3, 3))
        s[2] = 0.0
        F = (u * s) @ vt
        return F / np.sqrt(np.sum(F * F))

    def irls_weights(self, F: np.ndarray, r2: np.ndarray, score) -> np.ndarray:
        """Weights of a reweighted fit: the score's weights over the squared Sampson gradient.

        The weighted algebraic fit then minimises the weighted Sampson distances (review
        3.5). The gradients are those that :meth:`residuals_sq` computed for F (remembered).

        Parameters
        ----------
        F : ndarray, shape (3, 3)
            The model, normalized frame.
        r2 : ndarray, shape (N,)
            Its squared Sampson distances, pixels^2.
        score : MsacScore or MagsacScore
            Gives the weights of ``r2``.

        Returns
        -------
        ndarray, shape (N,)
            The weights (0 where the gradient vanishes).
        """
        w = score.weights(r2)
        g2 = self._single(F[None])[1][0]
        return np.divide(w, g2, out=np.zeros_like(w), where=g2 > 0)

    # ------------------------------------------------------------- degeneracy
    def transfer_sq(self, H: np.ndarray) -> np.ndarray:
        """Squared transfer errors |x2 - H x1|^2 of every match.

        Parameters
        ----------
        H : ndarray, shape (3, 3)
            Homography of the normalized frames (image 1 to image 2).

        Returns
        -------
        ndarray, shape (N,)
            Pixels^2 of image 2; inf where undefined.
        """
        y = self.h1 @ H.T
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            d = np.sum((y[:, :2] / y[:, 2:3] - self.h2[:, :2]) ** 2, axis=1) / self.scales[1] ** 2
        return np.where(np.isfinite(d), d, np.inf)

    def sample_homography(self, F: np.ndarray, sample: np.ndarray):
        """Find the homography compatible with F that 5 or more of the 7 sample points obey.

        HZ eq. 13.6 from each triplet of DEGENSAC, the five solved at once; a point obeys
        within the kernel's transfer tolerance.

        Parameters
        ----------
        F : ndarray, shape (3, 3)
            The minimal model, normalized frame.
        sample : ndarray of int, shape (7,)
            Its sample.

        Returns
        -------
        ndarray, shape (3, 3), or None
            The homography (normalized frames), None when no triplet's homography explains 5 points.
        """
        e2 = cross(F[:, 0], F[:, 1])
        e2 = e2 / np.linalg.norm(e2)
        A = cross(e2, F.T).T  # [e2]x F
        p1, p2 = self.h1[sample], self.h2[sample]
        q1, q2 = p1[_TRIPLETS], p2[_TRIPLETS]  # (5, 3, 3)
        c = cross(q2, e2)
        b = np.sum(cross(q2, q1 @ A.T) * c, axis=2) / np.sum(c * c, axis=2)
        v = _solve_each(q1, b)  # (5, 3), NaN where a triplet's points are collinear
        H = A[None] - e2[None, :, None] * v[:, None, :]
        y = np.einsum("tij,kj->tki", H, p1)
        with np.errstate(all="ignore"):
            d2 = np.sum((y[..., :2] / y[..., 2:3] - p2[None, :, :2]) ** 2, axis=2) / self.scales[1] ** 2
        n = np.count_nonzero(d2 <= self.h_t2, axis=1)
        j = int(np.argmax(n))
        return H[j] if n[j] > 4 else None

    def refit_homography(self, H: np.ndarray, rounds: int = 2) -> np.ndarray:
        """Refit H by the DLT on the matches it transfers within the tolerance.

        Parameters
        ----------
        H : ndarray, shape (3, 3)
            Homography of the normalized frames.
        rounds : int
            Refits (each on the matches of the previous one).

        Returns
        -------
        ndarray, shape (3, 3)
            The refitted homography (H itself with fewer than 8 such matches).
        """
        for _ in range(rounds):
            m = self.transfer_sq(H) <= self.h_t2
            if m.sum() < 8:
                break
            Hn, ok = dlt_homographies(self.h1[m][None, :, :2], self.h2[m][None, :, :2])
            if not ok[0]:
                break
            H = Hn[0]
        return H

    def plane_and_parallax(self, H: np.ndarray, rng, n_samples: int = _PARALLAX_SAMPLES):
        """Plane-and-parallax models F = [e2]x H, e2 from pairs of matches off the plane of H.

        Parameters
        ----------
        H : ndarray, shape (3, 3)
            The plane's homography, normalized frames.
        rng : numpy.random.Generator
            Draws the pairs.
        n_samples : int
            Pairs drawn.

        Returns
        -------
        ndarray, shape (S, 3, 3)
            Unit-norm models, normalized frame (S = 0 when fewer than two matches are off
            the plane).
        """
        off = np.flatnonzero(self.transfer_sq(H) > self.h_t2)
        if off.size < 2:
            return np.zeros((0, 3, 3))
        pairs = off[distinct_subsets(rng, off.size, 2, n_samples)]
        la = cross(self.h2[pairs[:, 0]], self.h1[pairs[:, 0]] @ H.T)
        lb = cross(self.h2[pairs[:, 1]], self.h1[pairs[:, 1]] @ H.T)
        e2 = cross(la, lb)
        norm = np.linalg.norm(e2, axis=1)
        e2 = e2[norm > 1e-12] / norm[norm > 1e-12, None]
        F = _skew_stack(e2) @ H
        return F / np.linalg.norm(F, axis=(1, 2), keepdims=True)

    def degeneracy(self, F: np.ndarray, sample: np.ndarray, rng, score):
        """DEGENSAC's test of a minimal model, and its plane-and-parallax replacements.

        Parameters
        ----------
        F : ndarray, shape (3, 3)
            The model, normalized frame.
        sample : ndarray of int, shape (7,)
            Its sample.
        rng : numpy.random.Generator
            Draws the parallax pairs.
        score : MsacScore or MagsacScore
            Unused (the protocol's signature).

        Returns
        -------
        ndarray, shape (S, 3, 3), or None
            None when the sample is not H-degenerate, else the models that replace F.
        """
        H = self.sample_homography(F, sample)
        if H is None:
            return None
        return self.plane_and_parallax(self.refit_homography(H), rng)

    # --------------------------------------------------------------- frames
    def to_pixels(self, F: np.ndarray) -> np.ndarray:
        """F of the normalized frame (3, 3) as the unit-norm F (3, 3) of pixel coordinates."""
        P = self.norm.denormalize(F)
        return P / np.linalg.norm(P)

    def from_pixels(self, F: np.ndarray) -> np.ndarray:
        """F of pixel coordinates (3, 3) as the unit-norm F (3, 3) of the normalized frame."""
        P = self.norm.normalize(F)
        return P / np.linalg.norm(P)

    def polish(self, F: np.ndarray, mask: np.ndarray, weights=None, max_iter: int = 10) -> np.ndarray:
        """Refine F by the review's gradient criterion on the masked matches.

        The squared Sampson distances in pixels (review 3.5), optionally weighted,
        minimised by the vectorised Levenberg-Marquardt of
        :mod:`~explorer.geometry.fundamental.usac_polish`.

        Parameters
        ----------
        F : ndarray, shape (3, 3)
            Rank-2 start, normalized frame.
        mask : ndarray of bool, shape (N,)
            The matches refitted (F itself with fewer than 8).
        weights : ndarray, shape (N,), optional
            Weights of the matches.
        max_iter : int
            Levenberg-Marquardt steps at most.

        Returns
        -------
        ndarray, shape (3, 3)
            The refined F, rank 2, unit norm, normalized frame.
        """
        if np.count_nonzero(mask) < self.min_fit:
            return F
        cols = np.flatnonzero(mask)
        w = None if weights is None else weights[cols]
        pts = _Points.from_stacked(self._polish_rows.take(cols, axis=1), self.scales)  # one gather of 8 rows
        return polish_points(F, pts, w, max_iter=max_iter)
