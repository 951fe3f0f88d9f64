"""The measurement equations of the collineation A for K matches at once (numpy only).

Faugeras & Lustman (1988): eq. (17) for points, eq. (6) for lines, and the endpoint
equations of segments whose endpoints need not correspond; the appendix (eqs. 18-22) for
their linearization. The same equations as the one-match :class:`Measurement` objects of
:mod:`explorer.kalman.homography` (tests tie the two), vectorised over matches.

State: a (8,) = (a11, a12, a13, a21, a22, a23, a31, a32) of A with a33 = 1 (section 7).
Every equation here is affine in a,

    f(x, a) = M a + c,    M = df/da (K, p, 8),    c (K, p),

so M does not depend on a: a batch computes it once (per scene) and reuses it for every
state. The linear measurement of eq. (22) is then y = -f + M a = -c. What does depend on a
is df/dx, hence the measurement-noise covariance W = df/dx Λ df/dx^T (K, p, p) of the
appendix, A.2, which each batch gives in closed form. p = 2 equations per match.

Frames: whatever frames x1 and x2 are given in (the growth uses Hartley-normalized ones);
the variances Λ are in the same frames. The ``point_*`` functions take the state a (8,)
and the matches X1, X2 (K, 2) in those frames, x2 ~ A x1.
"""

from __future__ import annotations

import numpy as np

_E8 = np.eye(9)[:8]  # the 8 free entries of vec(A) (row-major), a33 fixed at 1


def _select(arr, idx):
    return arr if idx is None else arr[idx]


def params_to_matrix(a) -> np.ndarray:
    """The collineation of the filter's 8 parameters.

    Parameters
    ----------
    a : (8,) array_like
        (a11, a12, a13, a21, a22, a23, a31, a32), a33 = 1 (section 7).

    Returns
    -------
    (3, 3) ndarray
        A, row-major, with x2 ~ A x1.

    Examples
    --------
    >>> params_to_matrix([1, 0, 5, 0, 1, -2, 0, 0])
    array([[ 1.,  0.,  5.],
           [ 0.,  1., -2.],
           [ 0.,  0.,  1.]])
    """
    return np.append(np.asarray(a, dtype=np.float64), 1.0).reshape(3, 3)


def _sandwich(J, lam):
    """J diag(lam) J^T (K, p, p) for J (K, p, m), lam (m,) or (K, m)."""
    return np.einsum("kim,km,kjm->kij", J, np.broadcast_to(lam, (len(J), J.shape[2])), J)


class PointBatch:
    """Eq. (17) for K point matches m1 = (x1, y1) <-> m2 = (x2, y2).

    f = (a1 . m1 - x2 (a3 . m1),  a2 . m1 - y2 (a3 . m1)),  m1 = (x1, y1, 1), with a_i the rows
    of A (x2 ~ A x1). ``M`` (K, 2, 8) and ``c`` (K, 2) = -(x2, y2) are computed once.

    The methods take the state ``a`` (8,) and ``idx`` (K,) int, the matches to use (all when
    None).

    Parameters
    ----------
    X1, X2 : (K, 2) array_like
        The points of image 1 and image 2, in the filter's frames.
    lam : (4,) array_like
        The variances of (x1, y1, x2, y2) (the same for every match), in those frames.
    """

    def __init__(self, X1, X2, lam):
        self.X1, self.X2 = np.asarray(X1, float), np.asarray(X2, float)
        self.lam = np.asarray(lam, float)
        self.M = point_jacobian_a(self.X1, self.X2)
        self.c = -self.X2

    def __len__(self):
        return len(self.X1)

    def residuals(self, a, idx=None) -> np.ndarray:
        """The residuals f (K, 2) of eq. (17) at a, (A m1)_{1:2} - m2 (A m1)_3, from the points
        (M a + c without gathering M).
        """
        return point_residuals(a, _select(self.X1, idx), _select(self.X2, idx))

    def jacobian_x(self, a, idx=None) -> np.ndarray:
        """The Jacobians df/dx (K, 2, 4) at a, x = (x1, y1, x2, y2)."""
        return point_jacobian_x(a, _select(self.X1, idx), _select(self.X2, idx))

    def noise_cov(self, a, idx=None) -> np.ndarray:
        """The measurement-noise covariances W = df/dx Λ df/dx^T (K, 2, 2) in closed form
        (appendix, A.2).
        """
        return point_noise_cov(a, _select(self.X1, idx), _select(self.X2, idx), self.lam)

    def predicted(self, a, S, idx=None):
        """Residuals, noise and innovation covariances of matches under a state (a, S).

        From one gather of each match's coordinates and without forming M: each entry of M S M^T
        is a quadratic form of the rows (x1, y1, 1, 0, 0, 0, -x2 x1, -x2 y1) and
        (0, 0, 0, x1, y1, 1, -y2 x1, -y2 y1), a polynomial of degree 2 in (x1, y1) whose six
        coefficients come from S's blocks, weighted by 1, x2, y2 and their products.

        Parameters
        ----------
        a : (8,) ndarray
            The state.
        S : (8, 8) ndarray
            Its covariance.
        idx : (K,) int ndarray, optional
            The matches; all when None.

        Returns
        -------
        f : (K, 2) ndarray
            The residuals (eq. 17).
        W : (K, 2, 2) ndarray
            The measurement-noise covariances.
        Q : (K, 2, 2) ndarray
            The innovation covariances W + M S M^T (eq. 24).
        """
        if self._rows is None:
            x, y = self.X1[:, 0], self.X1[:, 1]
            self._rows = np.c_[self.X1, self.X2, x * x, x * y, y * y, x, y, np.ones(len(x))]
        R = _select(self._rows, idx)
        X1, X2, x2, y2 = R[:, 0:2], R[:, 2:4], R[:, 2], R[:, 3]
        f, W = point_residuals(a, X1, X2), point_noise_cov(a, X1, X2, self.lam)
        G = R[:, 4:] @ _quadratic_coefficients(S)  # (K, 6)
        Q = W.copy()
        Q[:, 0, 0] += G[:, 0] - 2 * x2 * G[:, 3] + x2 * x2 * G[:, 5]
        Q[:, 1, 1] += G[:, 1] - 2 * y2 * G[:, 4] + y2 * y2 * G[:, 5]
        q = G[:, 2] - y2 * G[:, 3] - x2 * G[:, 4] + x2 * y2 * G[:, 5]
        Q[:, 0, 1] += q
        Q[:, 1, 0] += q
        return f, W, Q

    _rows = None


def _coefficient_map() -> np.ndarray:
    """(36, 64): vec((6, 6) coefficients) = map @ vec(S) for :func:`_quadratic_coefficients`."""
    out = np.zeros((6, 6, 8, 8))
    u = ((0, 0), (0, 1), (1, 1), (0, 2), (1, 2), (2, 2))  # feature f: the pair (i, j) with u_i u_j = f
    for col, (r, c, nc) in enumerate(((0, 0, 3), (3, 3, 3), (0, 3, 3), (0, 6, 2), (3, 6, 2), (6, 6, 2))):
        nr = 2 if r == 6 else 3
        for f, (i, j) in enumerate(u):
            for p, q in {(i, j), (j, i)}:  # S_pq u_p u_q (u_2 = 1 where the block has that row or column)
                if p < nr and q < nc:
                    out[f, col, r + p, c + q] += 1.0
    return out.reshape(36, 64)


_COEFFICIENTS = _coefficient_map()


def _quadratic_coefficients(S) -> np.ndarray:
    """(6, 6): column j the coefficients on (x^2, xy, y^2, x, y, 1) of u^T S11 u, u^T S22 u,
    u^T S12 u, u^T S13 v, u^T S23 v and v^T S33 v, with u = (x, y, 1), v = (x, y) and S's
    blocks S11 = S[0:3, 0:3], S22 = S[3:6, 3:6], S12 = S[0:3, 3:6], S13 = S[0:3, 6:8],
    S23 = S[3:6, 6:8], S33 = S[6:8, 6:8] (a linear map of S)."""
    return (_COEFFICIENTS @ np.asarray(S, float).reshape(64)).reshape(6, 6)


def point_residuals(a, X1, X2) -> np.ndarray:
    """f (K, 2) of eq. (17) at a for points X1, X2 (K, 2): (A m1)_{1:2} - m2 (A m1)_3 (M a + c
    without forming M)."""
    w = X1 @ a[6:8] + 1.0
    return X1 @ np.array([[a[0], a[3]], [a[1], a[4]]]) + a[[2, 5]] - X2 * w[:, None]


def point_jacobian_a(X1, X2) -> np.ndarray:
    """df/da (K, 2, 8) of eq. (17): rows (x1, y1, 1, 0, 0, 0, -x2 x1, -x2 y1) and
    (0, 0, 0, x1, y1, 1, -y2 x1, -y2 y1); independent of a."""
    k = len(X1)
    M = np.zeros((k, 2, 8))
    M[:, 0, 0:2] = X1
    M[:, 0, 2] = 1.0
    M[:, 1, 3:5] = X1
    M[:, 1, 5] = 1.0
    M[:, :, 6:8] = -X2[:, :, None] * X1[:, None, :]
    return M


def point_jacobian_x(a, X1, X2) -> np.ndarray:
    """df/dx (K, 2, 4) of eq. (17) at a, with x = (x1, y1, x2, y2) and w = a3 . m1:
    rows (a11 - x2 a31, a12 - x2 a32, -w, 0) and (a21 - y2 a31, a22 - y2 a32, 0, -w)."""
    w = X1 @ a[6:8] + 1.0
    J = np.zeros((len(X1), 2, 4))
    J[:, 0, 0:2] = a[0:2] - X2[:, 0:1] * a[6:8]
    J[:, 1, 0:2] = a[3:5] - X2[:, 1:2] * a[6:8]
    J[:, 0, 2] = J[:, 1, 3] = -w
    return J


def point_noise_cov(a, X1, X2, lam) -> np.ndarray:
    """W = df/dx diag(lam) df/dx^T (K, 2, 2) of eq. (17) at a, in closed form; ``lam`` (4,)
    the variances of (x1, y1, x2, y2)."""
    x2, y2 = X2[:, 0], X2[:, 1]
    u, v = a[0] - x2 * a[6], a[1] - x2 * a[7]
    s, t = a[3] - y2 * a[6], a[4] - y2 * a[7]
    w2 = (X1 @ a[6:8] + 1.0) ** 2
    W = np.empty((len(X1), 2, 2))
    W[:, 0, 0] = lam[0] * u * u + lam[1] * v * v + lam[2] * w2
    W[:, 0, 1] = W[:, 1, 0] = lam[0] * u * s + lam[1] * v * t
    W[:, 1, 1] = lam[0] * s * s + lam[1] * t * t + lam[3] * w2
    return W


def _skew_cols(v):
    """[v]x[:, :2] for each row v (K, 3): (K, 3, 2)."""
    S = np.zeros((len(v), 3, 2))
    S[:, 0, 1], S[:, 1, 0] = -v[:, 2], v[:, 2]
    S[:, 2, 0], S[:, 2, 1] = -v[:, 1], v[:, 0]
    return S


def unit_lines(P):
    """The unit-normal lines through segments, and their Jacobians.

    l = (p_a x p_b) / |(p_a x p_b)_{1:2}|, first order, as
    :func:`explorer.kalman.homography.line_from_segment`.

    Parameters
    ----------
    P : (K, 4) ndarray
        The endpoints (p_a, p_b) = (x_a, y_a, x_b, y_b).

    Returns
    -------
    l : (K, 3) ndarray
        Lines (a, b, c), a x + b y + c = 0, a^2 + b^2 = 1.
    J : (K, 3, 4) ndarray
        dl/d(p_a, p_b).
    """
    k = len(P)
    pa, pb = np.c_[P[:, :2], np.ones(k)], np.c_[P[:, 2:], np.ones(k)]
    raw = np.cross(pa, pb)
    rho = np.maximum(np.hypot(raw[:, 0], raw[:, 1]), 1e-300)
    J_raw = np.concatenate([-_skew_cols(pb), _skew_cols(pa)], axis=2)  # d raw / d(pa, pb)
    rr = np.c_[raw[:, :2], np.zeros(k)]
    J_norm = np.eye(3)[None] / rho[:, None, None] - raw[:, :, None] * rr[:, None, :] / (rho**3)[:, None, None]
    return raw / rho[:, None], J_norm @ J_raw


class SegmentBatch:
    """The endpoint equations of K segment matches whose endpoints need not correspond.

    Each endpoint q_e (e = a, b) of the image-1 segment maps onto the line l2 of the image-2
    segment, f_e = l2^T A q_e (the image-1 form of
    :func:`explorer.kalman.homography.endpoint_measurement`, linear in a like eq. 17).
    x = (q_a, q_b, p_a, p_b) (8,).

    The methods take the state ``a`` (8,) and ``idx`` (K,) int, the matches to use (all when
    None).

    Parameters
    ----------
    Q1 : (K, 4) array_like
        The image-1 segments (q_a, q_b).
    P2 : (K, 4) array_like
        The image-2 segments, whose line l2 (unit normal) is measured through its endpoints.
    lam : (8,) array_like
        The variances of (q_a, q_b, p_a, p_b).
    """

    def __init__(self, Q1, P2, lam):
        self.Q1, self.P2 = np.asarray(Q1, float), np.asarray(P2, float)
        self.lam = np.asarray(lam, float)
        self.l2, self.J_l = unit_lines(self.P2)
        k = len(self.Q1)
        self.M = np.zeros((k, 2, 8))
        for e in (0, 1):
            q = self.Q1[:, 2 * e : 2 * e + 2]
            self.M[:, e, 0:2], self.M[:, e, 2] = self.l2[:, 0:1] * q, self.l2[:, 0]
            self.M[:, e, 3:5], self.M[:, e, 5] = self.l2[:, 1:2] * q, self.l2[:, 1]
            self.M[:, e, 6:8] = self.l2[:, 2:3] * q
        self.c = np.repeat(self.l2[:, 2:3], 2, axis=1)  # the a33 = 1 term l2_z

    def __len__(self):
        return len(self.Q1)

    def residuals(self, a, idx=None) -> np.ndarray:
        """The residuals (l2^T A q_a, l2^T A q_b) (K, 2) at a."""
        return _select(self.M, idx) @ a + _select(self.c, idx)

    def jacobian_x(self, a, idx=None) -> np.ndarray:
        """The Jacobians df/dx (K, 2, 8) at a: l2^T A[:, :2] on the own endpoint, (A q_e)^T dl2/dp
        on the image-2 endpoints.
        """
        A = params_to_matrix(a)
        Q1, l2, J_l = _select(self.Q1, idx), _select(self.l2, idx), _select(self.J_l, idx)
        J = np.zeros((len(Q1), 2, 8))
        for e in (0, 1):
            Aq = Q1[:, 2 * e : 2 * e + 2] @ A[:, :2].T + A[:, 2]
            J[:, e, 2 * e : 2 * e + 2] = l2 @ A[:, :2]
            J[:, e, 4:] = np.einsum("ki,kij->kj", Aq, J_l)
        return J

    def noise_cov(self, a, idx=None) -> np.ndarray:
        """The measurement-noise covariances W = df/dx Λ df/dx^T (K, 2, 2) at a."""
        return _sandwich(self.jacobian_x(a, idx), self.lam)


class LineBatch:
    """Eq. (6), n1 ~ A^T n2, for K homogeneous line matches.

    With l = A^T n2 and k the index of the largest |n1_k| (fixed per match), the two
    equations f_i = n1_k l_i - n1_i l_k, i != k (as
    :func:`explorer.kalman.homography.line_measurement`). x = (n1, n2) (6,).

    The methods take the state ``a`` (8,) and ``idx`` (K,) int, the matches to use (all when
    None).

    Parameters
    ----------
    n1, n2 : (K, 3) array_like
        Lines (a, b, c), a x + b y + c = 0, of image 1 and image 2.
    cov1, cov2 : (K, 3, 3) or (3, 3) array_like
        Their covariances.
    """

    def __init__(self, n1, n2, cov1, cov2):
        self.n1, self.n2 = np.asarray(n1, float), np.asarray(n2, float)
        k = len(self.n1)
        self.cov = np.zeros((k, 6, 6))
        self.cov[:, :3, :3], self.cov[:, 3:, 3:] = cov1, cov2
        rows = np.arange(k)
        self.kk = np.argmax(np.abs(self.n1), axis=1)
        self.ii = np.sort(np.c_[(self.kk + 1) % 3, (self.kk + 2) % 3], axis=1)  # (K, 2) the i != k
        G = np.zeros((k, 2, 3, 3))  # df_i / dA, row-major
        for j in (0, 1):
            i = self.ii[:, j]
            G[rows, j, :, i] = self.n1[rows, self.kk][:, None] * self.n2
            G[rows, j, :, self.kk] -= self.n1[rows, i][:, None] * self.n2
        vecG = G.reshape(k, 2, 9)
        self.M, self.c = vecG @ _E8.T, vecG[:, :, 8]

    def __len__(self):
        return len(self.n1)

    def residuals(self, a, idx=None) -> np.ndarray:
        """The residuals (K, 2) of eq. (6) at a."""
        return _select(self.M, idx) @ a + _select(self.c, idx)

    def jacobian_x(self, a, idx=None) -> np.ndarray:
        """The Jacobians df/dx (K, 2, 6) at a: (l_i e_k - l_k e_i, n1_k A[:, i] - n1_i A[:, k])."""
        A = params_to_matrix(a)
        n1, n2 = _select(self.n1, idx), _select(self.n2, idx)
        kk, ii = _select(self.kk, idx), _select(self.ii, idx)
        rows = np.arange(len(n1))
        l = n2 @ A  # A^T n2 per row
        J = np.zeros((len(n1), 2, 6))
        for j in (0, 1):
            i = ii[:, j]
            J[rows, j, kk] += l[rows, i]
            J[rows, j, i] -= l[rows, kk]
            J[:, j, 3:] = n1[rows, kk][:, None] * A[:, i].T - n1[rows, i][:, None] * A[:, kk].T
        return J

    def noise_cov(self, a, idx=None) -> np.ndarray:
        """The measurement-noise covariances W = df/dx Λ df/dx^T (K, 2, 2) at a,
        Λ = blockdiag(cov1, cov2).
        """
        J = self.jacobian_x(a, idx)
        return J @ _select(self.cov, idx) @ np.swapaxes(J, 1, 2)
