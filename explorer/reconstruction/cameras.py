"""Cameras of a two-view reconstruction (Zhang's review, appendix A.2; metric paths).

Convention (docs/conventions.md): x2^T F x1 = 0 and the world frame is camera 1's (the
review puts it on its second camera and writes the transpose of our F). Cameras are (3, 4)
projection matrices, x ~ P X.

* :func:`cameras_from_fundamental` -- A.2.1, factorization F = [e2]x M with the epipole
  normalized, M = -[e2]x F / |e2|^2: P1 = [I | 0], P2 = [M | e2] (the canonical pair).
* :func:`cameras_from_basis` -- A.2.2, five points of image 1 and five points on their
  epipolar lines in image 2 as the projective basis (1,0,0,0), ..., (1,1,1,1).
* :func:`motions_from_essential` / :func:`choose_motion` -- E = K2^T F K1, its four
  (R, t) and the cheirality choice.
* :func:`metric_upgrade` -- the 4 x 4 that takes a projective reconstruction to the metric
  one once K1, K2 (and so R, t) are known.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from explorer import _validate as v
from explorer.geometry.epipolar import epipoles
from explorer.geometry.homogeneous import normalize_matrix, skew


@dataclass
class CameraPair:
    """The two cameras of a reconstruction, x1 ~ P1 X and x2 ~ P2 X.

    Attributes
    ----------
    P1, P2 : (3, 4) ndarray
        The projection matrices, pixels (origin at the centre of the top-left pixel).
    kind : str
        'projective' or 'metric'.
    K1, K2 : (3, 3) ndarray or None
        Intrinsics of a metric pair.
    R : (3, 3) ndarray or None
        Rotation of a metric pair, X2 = R X1 + t (camera 2 from camera 1).
    t : (3,) ndarray or None
        Its translation, |t| = 1 (the scale of a two-view reconstruction is free); a pair
        from a plane has |t| in units of the plane's distance to camera 1 instead.
    basis : tuple of two (5, 2) ndarray, or None
        The image points of a projective basis (A.2.2) when the pair was chosen so.
    """

    P1: np.ndarray
    P2: np.ndarray
    kind: str
    K1: np.ndarray | None = None
    K2: np.ndarray | None = None
    R: np.ndarray | None = None
    t: np.ndarray | None = None
    basis: tuple | None = None


def cameras_from_fundamental(F) -> CameraPair:
    """The canonical projective pair of F (A.2.1): P1 = [I | 0], P2 = [M | e2].

    Parameters
    ----------
    F : (3, 3) array_like
        Fundamental matrix of rank 2, x2^T F x1 = 0 (pixels of docs/conventions.md).

    Returns
    -------
    CameraPair
        ``kind`` 'projective'; P1, P2 (3, 4) with F = [e2]x M, e2 the unit epipole of image 2
        (F^T e2 = 0) and M = -[e2]x F. The world frame is projective, camera 1's up to a
        4 x 4 homography.

    Raises
    ------
    ValueError
        If F is not (3, 3), not finite or not of rank 2.
    """
    F = normalize_matrix(v.as_matrix3(F, "F"))
    if np.linalg.matrix_rank(F, tol=1e-9) != 2:
        raise ValueError("F must have rank 2 (enforce it first, e.g. explorer.geometry.homogeneous.enforce_rank2)")
    _, e2 = epipoles(F)
    M = -skew(e2) @ F
    return CameraPair(np.hstack([np.eye(3), np.zeros((3, 1))]), np.hstack([M, e2[:, None]]), "projective")


def motions_from_essential(E) -> list:
    """The four motions of an essential matrix.

    Parameters
    ----------
    E : (3, 3) array_like
        Essential matrix, E = [t]x R (normalized camera coordinates, n2^T E n1 = 0).

    Returns
    -------
    list of tuple
        Four (R, t): R (3, 3) a rotation and t (3,) with |t| = 1, camera 2 from camera 1
        (X2 = R X1 + t); the two rotations of the twisted pair each with t and -t.
        :func:`choose_motion` picks one by cheirality.
    """
    U, _, Vt = np.linalg.svd(v.as_matrix3(E, "E"))
    if np.linalg.det(U) < 0:
        U = -U
    if np.linalg.det(Vt) < 0:
        Vt = -Vt
    W = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    t = U[:, 2]
    return [(U @ W @ Vt, t), (U @ W @ Vt, -t), (U @ W.T @ Vt, t), (U @ W.T @ Vt, -t)]


def _depths(R, t, n1, n2):
    """Depths of the midpoint triangulation of normalized rays n1, n2 (N, 3) in both cameras."""
    d2 = n2
    d1 = n1 @ R.T  # ray 1 in camera 2's frame
    # solve z1 d1 - z2 d2 = -t in least squares for each point
    A = np.stack([d1, -d2], axis=2)  # (N, 3, 2): z1 d1 - z2 d2 = -t
    AtA = np.einsum("nki,nkj->nij", A, A)
    Atb = np.einsum("nki,k->ni", A, -t)
    z = np.linalg.solve(AtA + 1e-15 * np.eye(2), Atb[:, :, None])[:, :, 0]
    return z[:, 0], z[:, 1]


def choose_motion(E, x1n, x2n):
    """The motion of E that puts the most points in front of both cameras (cheirality).

    Parameters
    ----------
    E : (3, 3) array_like
        Essential matrix, E = [t]x R.
    x1n, x2n : (N, 2) array_like
        Matches in normalized camera coordinates K1^-1 x1 and K2^-1 x2 (see
        :func:`normalized_coordinates`).

    Returns
    -------
    R : (3, 3) ndarray
        Rotation, camera 2 from camera 1 (X2 = R X1 + t).
    t : (3,) ndarray
        Unit translation.
    counts : list of int
        For each of the four motions of :func:`motions_from_essential`, how many matches
        triangulate in front of both cameras.
    """
    n1 = np.c_[v.as_points(x1n, "x1n"), np.ones(len(x1n))]
    n2 = np.c_[v.as_points(x2n, "x2n"), np.ones(len(x2n))]
    counts = []
    motions = motions_from_essential(E)
    for R, t in motions:
        z1, z2 = _depths(R, t, n1, n2)
        counts.append(int(np.count_nonzero((z1 > 0) & (z2 > 0))))
    R, t = motions[int(np.argmax(counts))]
    return R, t, counts


#: Condition number above which intrinsics count as singular (no camera is that ill-conditioned).
MAX_K_CONDITION = 1e12


def as_intrinsics(K, name: str) -> np.ndarray:
    """Intrinsics, checked.

    Parameters
    ----------
    K : (3, 3) array_like
        Finite, upper triangular and invertible (condition number below
        ``MAX_K_CONDITION``, third diagonal entry nonzero), pixels.
    name : str
        Its name, for the error.

    Returns
    -------
    (3, 3) ndarray
        K; ``ValueError`` naming ``name`` otherwise.
    """
    K = v.as_matrix3(K, name)
    if np.any(K[np.tril_indices(3, -1)] != 0):
        raise ValueError(f"{name} must be upper triangular (intrinsics), got {K.tolist()}")
    if K[2, 2] == 0 or not np.linalg.cond(K) < MAX_K_CONDITION:
        raise ValueError(f"{name} is singular or nearly so: no camera has these intrinsics, got {K.tolist()}")
    return K


def normalized_coordinates(K, x) -> np.ndarray:
    """Normalized camera coordinates of pixels.

    Parameters
    ----------
    K : (3, 3) ndarray
        Intrinsics from :func:`as_intrinsics` (upper triangular, so K^-1 x keeps a third
        coordinate of 1 / k33).
    x : (N, 2) ndarray
        Pixels (origin at the centre of the top-left pixel).

    Returns
    -------
    (N, 2) ndarray
        K^-1 x, dehomogenized.

    Examples
    --------
    >>> K = np.array([[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]])
    >>> normalized_coordinates(K, np.array([[320.0, 240.0], [820.0, 240.0]]))
    array([[0., 0.],
           [1., 0.]])
    """
    n = np.c_[x, np.ones(len(x))] @ np.linalg.inv(K).T
    return n[:, :2] / n[:, 2:]


def metric_cameras(F, K1, K2, x1, x2) -> CameraPair:
    """The metric camera pair from F and the intrinsics.

    E = K2^T F K1 is projected onto the essential manifold, and of its four motions the one
    that puts the most matches in front of both cameras is kept (:func:`choose_motion`).

    Parameters
    ----------
    F : (3, 3) array_like
        Fundamental matrix, x2^T F x1 = 0.
    K1, K2 : (3, 3) array_like
        Intrinsics of cameras 1 and 2, upper triangular, in pixels (:func:`as_intrinsics`).
    x1, x2 : (N, 2) array_like
        Matches in pixels, N >= 1, for the cheirality choice.

    Returns
    -------
    CameraPair
        ``kind`` 'metric'; P1 = K1 [I | 0] and P2 = K2 [R | t] (3, 4), with R, t camera 2
        from camera 1 (X2 = R X1 + t, |t| = 1: the scale is free). Camera 1 is the world
        frame.

    Raises
    ------
    ValueError
        If K1 or K2 is singular or not upper triangular, or the matches are malformed.
    """
    K1, K2 = as_intrinsics(K1, "K1"), as_intrinsics(K2, "K2")
    x1, x2 = v.as_matches(x1, x2, min_count=1, max_abs=v.MAX_COORDINATE)
    E = K2.T @ v.as_matrix3(F, "F") @ K1
    U, _, Vt = np.linalg.svd(E)
    E = U @ np.diag([1.0, 1.0, 0.0]) @ Vt
    R, t, _ = choose_motion(E, normalized_coordinates(K1, x1), normalized_coordinates(K2, x2))
    P1 = K1 @ np.hstack([np.eye(3), np.zeros((3, 1))])
    P2 = K2 @ np.hstack([R, t[:, None]])
    return CameraPair(P1, P2, "metric", K1, K2, R, t)


def metric_upgrade(projective: CameraPair, metric: CameraPair) -> np.ndarray:
    """The 4 x 4 homography of space that takes a projective reconstruction to a metric one.

    Parameters
    ----------
    projective : CameraPair
        A projective pair of F (e.g. :func:`cameras_from_fundamental`).
    metric : CameraPair
        The metric pair of the same F (e.g. :func:`metric_cameras`).

    Returns
    -------
    (4, 4) ndarray
        T with P1_metric ~ P1_proj T and P2_metric ~ P2_proj T, unit Frobenius norm, so that a
        projective point X (homogeneous, (4,)) maps to the metric T^-1 X in camera 1's frame.
        Found by linear least squares on the 24 entries of both cameras (each camera up to
        its own scale).
    """
    A = np.zeros((24, 18))  # Pp T - s_k Pm = 0: unknowns vec(T) (16) and one scale per camera
    for k, (Pp, Pm) in enumerate(((projective.P1, metric.P1), (projective.P2, metric.P2))):
        for i in range(3):
            for j in range(4):
                r = 12 * k + 4 * i + j
                A[r, j:16:4] = Pp[i]  # (Pp T)_ij = sum_l Pp_il T_lj
                A[r, 16 + k] = -Pm[i, j]
    x = np.linalg.svd(A)[2][-1]
    T = x[:16].reshape(4, 4)
    return T / np.linalg.norm(T)


def image_corners(image_size) -> np.ndarray:
    """The corners of an image, in pixels.

    With the pixel-centre origin of docs/conventions.md: the frusta of the 3D scenes and of
    the exports.

    Parameters
    ----------
    image_size : tuple
        (w, h) pixels.

    Returns
    -------
    (4, 2) ndarray
        Top-left (-0.5, -0.5), top-right, bottom-right (w - 0.5, h - 0.5), bottom-left.

    Examples
    --------
    >>> image_corners((4, 3))
    array([[-0.5, -0.5],
           [ 3.5, -0.5],
           [ 3.5,  2.5],
           [-0.5,  2.5]])
    """
    w, h = (float(s) for s in image_size)
    return np.array([[-0.5, -0.5], [w - 0.5, -0.5], [w - 0.5, h - 0.5], [-0.5, h - 0.5]])


def pentagon(size, *, radius: float = 0.35, phase_deg: float = 90.0) -> np.ndarray:
    """The vertices of a regular pentagon inscribed in an image.

    Well spread and with no three points collinear (so no four basis points are coplanar by
    construction in image 1).

    Parameters
    ----------
    size : tuple
        (w, h) pixels.
    radius : float
        The circumradius as a fraction of w (horizontally) and h (vertically).
    phase_deg : float
        The angle of the first vertex, degrees counter-clockwise from +x (90: straight up,
        y being down).

    Returns
    -------
    (5, 2) ndarray
        Pixels.
    """
    w, h = size
    a = np.deg2rad(phase_deg + 72.0 * np.arange(5))
    return np.c_[(w - 1) / 2 + radius * w * np.cos(a), (h - 1) / 2 - radius * h * np.sin(a)]


def _on_lines(lines, near) -> np.ndarray:
    """The points of the lines (N, 3) nearest to the points ``near`` (N, 2)."""
    ab = lines[:, :2]
    k = (np.einsum("ij,ij->i", ab, near) + lines[:, 2]) / np.einsum("ij,ij->i", ab, ab)
    return near - k[:, None] * ab


def _basis_frame(X) -> tuple[np.ndarray, float]:
    """The 4 x 4 M with M E_i ~ X_i for the standard basis E_1..E_4, E_5 = (1, 1, 1, 1) and
    the five homogeneous points X (5, 4), and its conditioning (0 when four are coplanar)."""
    Xn = X / np.linalg.norm(X, axis=1, keepdims=True)
    A = Xn[:4].T
    s = np.linalg.svd(A, compute_uv=False)
    if s[-1] <= 1e-10 * s[0]:
        return A, 0.0
    lam = np.linalg.solve(A, Xn[4])
    quality = float(min(s[-1] / s[0], np.abs(lam).min() / np.abs(lam).max()))
    return A * lam, quality


def cameras_from_basis(F, basis1=None, basis2=None, *, image_size=(1000, 1000), min_quality: float = 1e-6):
    """Projective cameras in a basis of five points (Zhang's review, A.2.2).

    Parameters
    ----------
    F : (3, 3) array_like
        Fundamental matrix of rank 2, x2^T F x1 = 0.
    basis1 : (5, 2) array_like, optional
        Pixels of image 1, well spread (default: a pentagon over ``image_size``).
    basis2 : (5, 2) array_like, optional
        Pixels of image 2; each is moved onto the epipolar line F m_i of its basis1 point
        (nearest point), so the five pairs satisfy the epipolar constraint exactly.
        Default: a pentagon turned by 36 degrees, i.e. no plane-induced choice.
    image_size : (2,) tuple
        (w, h) of the images in pixels, for the defaults.
    min_quality : float
        Smallest conditioning of the five space points (ratio of singular values and of
        the barycentric weights) below which four of them count as coplanar.

    Returns
    -------
    CameraPair or EstimationFailure
        ``kind`` 'projective', P1, P2 (3, 4) and ``basis`` the (5, 2) + (5, 2) image points
        used; the failure in the cases listed below.

    Notes
    -----
    The five space points get the coordinates (1,0,0,0), (0,1,0,0), (0,0,1,0), (0,0,0,1) and
    (1,1,1,1). Each camera then has ten constraints and one free parameter, which F fixes
    (the review, after Faugeras 1992). In closed form: triangulate the five pairs exactly
    with the canonical pair of A.2.1 (any pair of F will do: Proposition 2), take the 4 x 4 M
    mapping the standard basis to them, and P_k = P_k,canonical M. Raises ``ValueError`` for
    bad input; returns an :class:`~explorer.failure.EstimationFailure` when four of the five
    points are (nearly) coplanar, two basis points of image 1 coincide, or a basis point of
    image 1 is the epipole (its epipolar line is undefined)."""
    from explorer.failure import EstimationFailure
    from explorer.reconstruction.triangulation import triangulate

    canon = cameras_from_fundamental(F)
    F = normalize_matrix(v.as_matrix3(F, "F"))
    image_size = v.image_size(image_size, "image_size")
    m1 = pentagon(image_size) if basis1 is None else v.as_points(basis1, "basis1")
    guess = pentagon(image_size, phase_deg=126.0) if basis2 is None else v.as_points(basis2, "basis2")
    if m1.shape != (5, 2) or guess.shape != (5, 2):
        raise ValueError("basis1 and basis2 must have shape (5, 2)")
    gaps = np.linalg.norm(m1[:, None] - m1[None], axis=2)[np.triu_indices(5, 1)]
    if gaps.min() <= 1e-9 * max(np.abs(m1).max(), 1.0):
        return EstimationFailure("basis", "two basis points of image 1 coincide: their space points are one")
    lines = np.c_[m1, np.ones(5)] @ F.T
    ab = np.linalg.norm(lines[:, :2], axis=1)
    if np.any(ab <= 1e-12 * np.linalg.norm(lines, axis=1).max()):
        return EstimationFailure("basis", "a basis point of image 1 is the epipole: its epipolar line is undefined")
    m2 = _on_lines(lines, guess)
    X = triangulate(canon.P1, canon.P2, m1, m2, "linear_eigen").X
    M, quality = _basis_frame(X)
    if quality < min_quality:
        return EstimationFailure("basis", f"four of the five basis points are coplanar (quality {quality:.1e})")
    P1, P2 = canon.P1 @ M, canon.P2 @ M
    return CameraPair(P1 / np.linalg.norm(P1), P2 / np.linalg.norm(P2), "projective", basis=(m1, m2))
