"""A two-view reconstruction: cameras, points, colours, and where they came from."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from explorer import _validate as v
from explorer.reconstruction.cameras import CameraPair, cameras_from_fundamental, metric_cameras, metric_upgrade
from explorer.reconstruction.triangulation import triangulate


@dataclass
class Reconstruction:
    """A two-view reconstruction: cameras, points, and what they came from.

    Attributes
    ----------
    cameras : CameraPair
        'projective' or 'metric'.
    X : (N, 4) ndarray
        The points, homogeneous.
    points : (N, 3) ndarray
        Euclidean, in camera 1's frame (the projective frame for a projective pair).
    colors : (N, 3) uint8 ndarray
        Sampled from image 1 (grey repeated, or zeros).
    valid : (N,) bool ndarray
        Finite, projecting to finite pixels in both images, and for a metric pair in front
        of both cameras (a non-finite point is never valid, whatever it was marked).
    reprojection_errors : (N, 2) ndarray
        Pixels, image 1 and image 2.
    x1, x2 : (N, 2) ndarray
        The matches, pixels.
    F : (3, 3) ndarray
        x2^T F x1 = 0.
    method : str
        How the points were triangulated.
    source : dict
        Pair name, matcher, estimator ...
    to_metric : (4, 4) ndarray or None
        T with X_metric ~ T^-1 X_projective (the canonical frame of F) when the cameras are
        not the canonical pair (a metric pair, or another projective basis).
    covariances : (N, 3, 3) ndarray or None
        Of ``points`` (same frame), first-order propagation of the pixel noise
        (:func:`~explorer.reconstruction.uncertainty.point_covariances`).
    planes : list of PlanePatch
        The planes found.
    image_sizes : tuple or None
        ((w1, h1), (w2, h2)) pixels.
    image_paths : tuple or None
        The two image files (textures of frusta and planes).
    F_cov : (9, 9) ndarray or None
        The covariance of F.ravel() (unit norm, pixels) when known.
    motion_cov : (6, 6) ndarray or None
        That of the motion (rotation vector of R^T R_est, then the unit t), see
        :func:`~explorer.reconstruction.uncertainty.motion_covariance`.
    """

    cameras: CameraPair
    X: np.ndarray
    points: np.ndarray
    colors: np.ndarray
    valid: np.ndarray
    reprojection_errors: np.ndarray
    x1: np.ndarray
    x2: np.ndarray
    F: np.ndarray
    method: str
    source: dict = field(default_factory=dict)
    to_metric: np.ndarray | None = None
    covariances: np.ndarray | None = None
    planes: list = field(default_factory=list)
    image_sizes: tuple | None = None
    image_paths: tuple | None = None
    F_cov: np.ndarray | None = None
    motion_cov: np.ndarray | None = None

    def __post_init__(self):
        self.valid = finite_valid(self.valid, self.points)


def finite_valid(valid, points) -> np.ndarray:
    """A validity mask that excludes the points that are not finite.

    Parameters
    ----------
    valid : (N,) array_like of bool
        The mask as marked.
    points : (N, 3) array_like
        The points.

    Returns
    -------
    (N,) bool ndarray
        ``valid`` where ``points`` is finite: a point with a NaN or inf coordinate is never
        valid. ``ValueError`` naming ``valid`` when the shapes disagree.
    """
    valid, points = np.asarray(valid, bool), np.asarray(points, float)
    if points.ndim != 2 or valid.shape != points.shape[:1]:
        raise ValueError(f"valid must have shape ({len(points)},) to match points {points.shape}, got {valid.shape}")
    return valid & np.isfinite(points).all(axis=1)


@dataclass
class PlanePatch:
    """A found plane in a reconstruction's frame.

    Attributes
    ----------
    label : int
        >= 1, the plane growing's.
    normal : (3,) ndarray
        Unit, with normal . X = offset for the plane's points X (the reconstruction's frame).
    offset : float
        See ``normal``.
    polygon : (K, 3) ndarray
        The convex hull of its members projected onto the plane (counter-clockwise seen from
        the normal's side).
    members : (M,) int ndarray
        Indices into the reconstruction's matches.
    H : (3, 3) ndarray or None
        x2 ~ H x1 in pixels, when known.
    rms : float
        The members' distance to the plane (the frame's units).
    H_cov : (9, 9) ndarray or None
        The covariance of H.ravel() (unit norm, pixels), when known.
    """

    label: int
    normal: np.ndarray
    offset: float
    polygon: np.ndarray
    members: np.ndarray
    H: np.ndarray | None = None
    rms: float = 0.0
    H_cov: np.ndarray | None = None


def sample_colors(image, x) -> np.ndarray:
    """The colours of an image at pixels, nearest neighbour.

    Parameters
    ----------
    image : (H, W) or (H, W, 3 or 4) array_like, or None
        uint8, uint16 (scaled by 1 / 257) or float in [0, 1].
    x : (N, 2) ndarray
        Pixels (origin at the centre of the top-left pixel), clipped to the image.

    Returns
    -------
    (N, 3) uint8 ndarray
        RGB (grey repeated); zeros when ``image`` is None.

    Examples
    --------
    >>> img = np.zeros((2, 3), np.uint8); img[1, 2] = 200
    >>> sample_colors(img, np.array([[2.2, 0.9], [0.0, 0.0]]))
    array([[200, 200, 200],
           [  0,   0,   0]], dtype=uint8)
    """
    if image is None:
        return np.zeros((len(x), 3), np.uint8)
    a = np.asarray(image)
    r = np.clip(np.rint(x).astype(int), 0, [a.shape[1] - 1, a.shape[0] - 1])
    c = a[r[:, 1], r[:, 0]]
    if c.ndim == 1:
        c = np.repeat(c[:, None], 3, axis=1)
    c = c[:, :3].astype(float)
    if a.dtype == np.uint16:
        c = c / 257.0
    elif np.issubdtype(a.dtype, np.floating):
        c = c * 255.0
    return np.clip(np.rint(c), 0, 255).astype(np.uint8)


def reconstruct(
    F, x1, x2, *, K1=None, K2=None, cameras=None, method: str = "optimal", image1=None, source=None
) -> Reconstruction:
    """Triangulate matches under F into a two-view reconstruction.

    Parameters
    ----------
    F : (3, 3) array_like
        Fundamental matrix, x2^T F x1 = 0.
    x1, x2 : (N, 2) array_like
        Matches in pixels (origin at the centre of the top-left pixel), N >= 1.
    K1, K2 : (3, 3) array_like, optional
        Intrinsics, given together: the metric pair of
        :func:`~explorer.reconstruction.cameras.metric_cameras` (and the 4 x 4 to the
        canonical projective frame). Without them, the canonical projective pair (A.2.1).
    cameras : CameraPair, optional
        A pair of F to use instead (e.g. from
        :func:`~explorer.reconstruction.cameras.cameras_from_basis` or a plane).
    method : str
        Triangulation method, one of ``TRIANGULATION_METHODS`` (see
        :func:`~explorer.reconstruction.triangulation.triangulate`).
    image1 : ndarray, optional
        Image 1 (H, W) or (H, W, 3), for the points' colours.
    source : dict, optional
        Where the inputs came from (pair name, matcher, estimator ...), kept as given.

    Returns
    -------
    Reconstruction
        Points (N, 3) in camera 1's frame (a projective frame for a projective pair) with
        their validity, reprojection errors (N, 2) in pixels and colours (N, 3) uint8.

    Raises
    ------
    ValueError
        If only one of K1, K2 is given, an intrinsic matrix is singular, ``cameras`` is not a
        CameraPair, or F or the matches are malformed.
    """
    x1, x2 = v.as_matches(x1, x2, min_count=1)
    F = v.as_matrix3(F, "F")
    proj = cameras_from_fundamental(F)
    cams, T = proj, None
    if (K1 is None) != (K2 is None):
        raise ValueError("K1 and K2 must be given together")
    if cameras is not None:
        if not isinstance(cameras, CameraPair):
            raise ValueError(f"cameras must be a CameraPair, got {type(cameras).__name__}")
        cams = cameras
    elif K1 is not None:
        cams = metric_cameras(F, K1, K2, x1, x2)
    if cams is not proj:
        T = metric_upgrade(proj, cams)
    tri = triangulate(cams.P1, cams.P2, x1, x2, method)
    valid = ~tri.at_infinity & np.all(np.isfinite(tri.reprojection_errors), axis=1)  # not on a focal plane
    if cams.kind == "metric":  # in a projective frame "in front" has no meaning (the plane at infinity is free)
        valid &= tri.in_front.all(axis=1)
    return Reconstruction(
        cams,
        tri.X,
        tri.points,
        sample_colors(image1, x1),
        valid,
        tri.reprojection_errors,
        x1,
        x2,
        F,
        method,
        dict(source or {}),
        T,
    )


def _fit_plane(P, *, passes: int = 2):
    """Least-squares plane of (M, 3) points, refitted on the points within 3 robust sigmas
    (members near a crease may belong to the neighbouring plane): (centroid, rows of V^T
    (in-plane u, w and normal n), inlier mask), or None when they are collinear."""
    inl = np.ones(len(P), bool)
    for _ in range(passes):
        if inl.sum() < 3:
            return None
        c = P[inl].mean(axis=0)
        _, s, Vt = np.linalg.svd(P[inl] - c)
        if s[1] <= 1e-9 * max(s[0], 1e-300):
            return None
        dist = np.abs((P - c) @ Vt[2])
        inl = dist <= max(3 * 1.4826 * np.median(dist[inl]), 1e-12 * (np.abs(P).max() + 1))
    return c, Vt, inl


def plane_patches(points, labels, *, valid=None, homographies=None, covariances=None) -> list:
    """The plane patches of labelled points: a least-squares plane and its polygon per label.

    Parameters
    ----------
    points : (N, 3) array_like
        Points in a reconstruction's frame (camera 1's centre at the origin).
    labels : (N,) array_like of int
        Plane label per point; labels >= 1 are planes, 0 none.
    valid : (N,) array_like of bool, optional
        The points that may be members (default all).
    homographies : dict, optional
        Label -> its pixel homography H (3, 3), x2 ~ H x1, stored on the patch.
    covariances : dict, optional
        Label -> the (9, 9) covariance of that H.ravel().

    Returns
    -------
    list of PlanePatch
        One per label with three valid, non-collinear members: the least-squares plane of
        the members (SVD of the centred points, refitted without the outliers), the normal
        oriented towards camera 1's centre (Faugeras & Lustman, section 2, so ``offset`` < 0
        for a plane in front of it), and the convex hull of the members in the plane as its
        polygon (K, 3).
    """
    from scipy.spatial import ConvexHull, QhullError

    pts = v.as_matrix(points, "points", (None, 3))
    labels = np.asarray(labels)
    if labels.shape != (len(pts),):
        raise ValueError(f"labels must have shape ({len(pts)},), got {labels.shape}")
    ok = np.ones(len(pts), bool) if valid is None else np.asarray(valid, bool)
    out = []
    for label in np.unique(labels[labels >= 1]):
        members = np.flatnonzero((labels == label) & ok)
        if len(members) < 3:
            continue
        fit = _fit_plane(pts[members])
        if fit is None:
            continue
        c, (u, w, n), inl = fit
        P = pts[members][inl]
        if n @ c > 0:
            n = -n  # towards the origin
        w = np.cross(n, u)  # (u, w, n) right-handed: the hull is counter-clockwise seen from n's side
        uv = np.c_[(P - c) @ u, (P - c) @ w]
        try:
            hull = ConvexHull(uv).vertices
        except QhullError:
            continue
        polygon = c + uv[hull, :1] * u + uv[hull, 1:] * w
        rms = float(np.sqrt(np.mean(((P - c) @ n) ** 2)))
        H = None if homographies is None else homographies.get(int(label))
        H_cov = None if covariances is None else covariances.get(int(label))
        out.append(PlanePatch(int(label), n, float(n @ c), polygon, members, H, rms, H_cov))
    return out
