"""Synthetic two-view scenes with exact ground truth (numpy only), seeded by ``rng``.

Frames: camera 1 is the world frame; a 3D point X1 in camera 1 is X2 = R X1 + t in
camera 2; pixels x ~ K X. The true F satisfies x2^T F x1 = 0: F = K2^-T [t]x R K1^-1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from explorer.geometry.homogeneous import normalize_matrix, skew
from explorer.geometry.rotations import rotation


@dataclass
class TwoViewScene:
    """A two-view scene. ``x1``, ``x2`` (N, 2) are the observed (noisy) pixels;
    ``x1_true``, ``x2_true`` the exact projections; ``outliers`` (N,) marks false matches
    and ``bad_location`` (N,) matches with a large localization error."""

    K1: np.ndarray
    K2: np.ndarray
    R: np.ndarray
    t: np.ndarray
    X: np.ndarray
    x1_true: np.ndarray
    x2_true: np.ndarray
    x1: np.ndarray
    x2: np.ndarray
    outliers: np.ndarray
    bad_location: np.ndarray
    image_size: tuple
    noise: float

    @property
    def F(self) -> np.ndarray:
        """The true F (unit norm, sign rule)."""
        return fundamental_from_motion(self.K1, self.K2, self.R, self.t)


def intrinsics(focal: float, image_size) -> np.ndarray:
    """Square pixels, principal point at the image centre (origin at the top-left pixel)."""
    w, h = image_size
    return np.array([[focal, 0.0, (w - 1) / 2.0], [0.0, focal, (h - 1) / 2.0], [0.0, 0.0, 1.0]])


def fundamental_from_motion(K1, K2, R, t) -> np.ndarray:
    """F = K2^-T [t]x R K1^-1 for X2 = R X1 + t, normalized."""
    return normalize_matrix(np.linalg.inv(K2).T @ skew(t) @ R @ np.linalg.inv(K1))


def project(K, X) -> np.ndarray:
    """Pixels (N, 2) of camera-frame points X (N, 3)."""
    p = X @ K.T
    return p[:, :2] / p[:, 2:3]


def _inside(x, size, margin=0.0):
    w, h = size
    return (x[:, 0] >= margin) & (x[:, 0] <= w - 1 - margin) & (x[:, 1] >= margin) & (x[:, 1] <= h - 1 - margin)


def _visible_points(rng, n, K1, K2, R, t, size, depth):
    pts = []
    count = 0
    while count < n:
        m = 4 * n
        z = rng.uniform(depth[0], depth[1], m)
        pix = rng.uniform([0, 0], [size[0] - 1, size[1] - 1], (m, 2))
        rays = np.concatenate([pix, np.ones((m, 1))], axis=1) @ np.linalg.inv(K1).T
        X = rays * z[:, None]
        X2 = X @ R.T + t
        ok = (X2[:, 2] > 0.1) & _inside(project(K2, X2), size)
        pts.append(X[ok])
        count += int(ok.sum())
    return np.concatenate(pts)[:n]


def make_scene(
    K1,
    K2,
    R,
    t,
    n: int,
    *,
    rng,
    image_size=(512, 512),
    depth=(2.0, 6.0),
    noise=0.0,
    outlier_fraction=0.0,
    n_bad_location=0,
    bad_location_error=5.0,
) -> TwoViewScene:
    """N matches of random points visible in both cameras, with exact ground truth.

    Parameters
    ----------
    K1, K2 : (3, 3) ndarray
        Intrinsics of cameras 1 and 2, pixels (origin at the centre of the top-left pixel).
    R : (3, 3) ndarray
        Rotation, camera 2 from camera 1 (X2 = R X1 + t).
    t : (3,) ndarray
        Translation, in the units of ``depth``.
    n : int
        Number of matches.
    rng : numpy.random.Generator
        The source of every random draw.
    image_size : tuple
        (w, h) of both images, pixels; the points project inside both.
    depth : tuple
        (near, far): the points' depths in camera 1, drawn uniformly.
    noise : float
        Standard deviation of the Gaussian noise on each pixel coordinate.
    outlier_fraction : float
        Share of false matches (the second point replaced by a random pixel).
    n_bad_location : int
        Matches displaced in image 2 by ``bad_location_error`` pixels in a random direction.
    bad_location_error : float
        Their displacement, pixels.

    Returns
    -------
    TwoViewScene
        Points X (N, 3) in camera 1's frame, exact projections ``x1_true``, ``x2_true``
        (N, 2), observed ``x1``, ``x2`` (N, 2), and the masks ``outliers`` and
        ``bad_location`` (N,).

    Examples
    --------
    >>> import numpy as np
    >>> from explorer.synthetic import fundamental_from_motion, intrinsics, make_scene, rotation
    >>> K = intrinsics(500.0, (640, 480))
    >>> R, t = rotation([0, 1, 0], 0.1), np.array([-1.0, 0.0, 0.0])
    >>> scene = make_scene(K, K, R, t, 50, rng=np.random.default_rng(0), image_size=(640, 480))
    >>> F = fundamental_from_motion(K, K, R, t)
    >>> h1, h2 = np.c_[scene.x1, np.ones(50)], np.c_[scene.x2, np.ones(50)]
    >>> scene.x1.shape, bool(np.abs(np.einsum("ij,jk,ik->i", h2, F, h1)).max() < 1e-9)
    ((50, 2), True)
    """
    X = _visible_points(rng, n, K1, K2, R, t, image_size, depth)
    x1t, x2t = project(K1, X), project(K2, X @ R.T + t)
    x1 = x1t + rng.normal(0.0, noise, x1t.shape)
    x2 = x2t + rng.normal(0.0, noise, x2t.shape)
    n_out = int(round(outlier_fraction * n))
    order = rng.permutation(n)
    outliers = np.zeros(n, bool)
    outliers[order[:n_out]] = True
    x2[outliers] = rng.uniform([0, 0], [image_size[0] - 1, image_size[1] - 1], (n_out, 2))
    bad = np.zeros(n, bool)
    bad[order[n_out : n_out + n_bad_location]] = True
    ang = rng.uniform(0, 2 * np.pi, n_bad_location)
    x2[bad] += bad_location_error * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    return TwoViewScene(K1, K2, R, t, X, x1t, x2t, x1, x2, outliers, bad, tuple(image_size), noise)


def random_scene(n: int = 100, *, rng, image_size=(640, 480), focal=600.0, noise=0.0, outlier_fraction=0.0, **kw):
    """A general two-view scene: random rotation of up to ~15 degrees and a translation
    of random direction (baseline 1 for depths 3 to 8)."""
    axis = rng.normal(size=3)
    R = rotation(axis, rng.uniform(0.05, 0.25))
    d = rng.normal(size=3)
    t = d / np.linalg.norm(d)
    K = intrinsics(focal, image_size)
    return make_scene(
        K,
        K,
        R,
        t,
        n,
        rng=rng,
        image_size=image_size,
        depth=(3.0, 8.0),
        noise=noise,
        outlier_fraction=outlier_fraction,
        **kw,
    )


def plane_scene(n: int = 100, *, rng, image_size=(640, 480), focal=600.0, noise=0.0, outlier_fraction=0.0):
    """Matches of ``n`` points of one plane (a 4 x 4 square 5 units ahead, tilted by up to
    ~17 degrees, seen at depths near 8), camera 2 turned by ~11 degrees and moved by a
    random vector of length ~1.7: a homography x2 ~ H x1 maps the exact projections.
    ``noise`` px of Gaussian noise on every coordinate of both images; a share
    ``outlier_fraction`` of false matches (a random pixel of image 2). A
    :class:`TwoViewScene` (``X`` (n, 3) in camera 1's frame)."""
    K = intrinsics(focal, image_size)
    R, t = rotation(rng.normal(size=3), 0.2), rng.normal(size=3)
    tilt = rotation(rng.normal(size=3), 0.3)
    X = np.c_[rng.uniform(-2, 2, (n, 2)), np.full(n, 5.0)] @ tilt.T + [0.0, 0.0, 3.0]
    a, b = project(K, X), project(K, X @ R.T + t)
    x1, x2, out = perturb_matches(a, b, rng=rng, noise=noise, outlier_fraction=outlier_fraction, image_size=image_size)
    return TwoViewScene(K, K, R, t, X, a, b, x1, x2, out, np.zeros(n, bool), tuple(image_size), float(noise))


def zhang_like_scene(*, rng, n=241, noise=0.6, n_bad_location=5, bad_location_error=6.0) -> TwoViewScene:
    """A calibrated pair built like the review's section 4 example: 512 x 512 images, the
    two cameras almost in one plane so that both epipoles lie far outside the images
    (near (5.2e3, -8.3e3) and (2.3e3, -2.3e3)), 241 matches, noise giving an RMS of about
    1 px under the true F (the Calib. row's 0.99), and 5 poorly localized points (6 px off;
    the review's LMedS found 5 such outliers)."""
    size = (512, 512)
    K1 = intrinsics(700.0, size)
    K2 = np.array([[690.0, 0.0, 250.0], [0.0, 695.0, 262.0], [0.0, 0.0, 1.0]])
    C2 = 0.4 * np.array([0.49, -0.86, 0.07])  # camera 2's centre in camera 1's frame
    R = rotation([0.3, 0.2, 1.0], np.deg2rad(9.0)) @ rotation([1.0, 0.6, 0.0], np.deg2rad(-11.0))
    t = -R @ C2
    return make_scene(
        K1,
        K2,
        R,
        t,
        n,
        rng=rng,
        image_size=size,
        depth=(1.5, 4.0),
        noise=noise,
        n_bad_location=n_bad_location,
        bad_location_error=bad_location_error,
    )


def perturb_matches(x1, x2, *, rng, noise=0.0, outlier_fraction=0.0, image_size=None):
    """Noisy copies of exact matches (N, 2): Gaussian noise of std ``noise`` px on every
    coordinate of both images, and a share ``outlier_fraction`` of false matches whose
    second point is a random pixel of ``image_size`` (w, h) (default: the bounding box of
    x2). Returns (x1, x2, outliers (N,) bool)."""
    x1 = np.asarray(x1, float) + rng.normal(0.0, noise, np.shape(x1))
    x2 = np.asarray(x2, float) + rng.normal(0.0, noise, np.shape(x2))
    n = len(x1)
    out = np.zeros(n, bool)
    out[rng.permutation(n)[: int(round(outlier_fraction * n))]] = True
    lo, hi = (np.zeros(2), np.asarray(image_size, float) - 1) if image_size is not None else (x2.min(0), x2.max(0))
    x2[out] = rng.uniform(lo, hi, (int(out.sum()), 2))
    return x1, x2, out
