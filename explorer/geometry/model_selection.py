"""Which model the matches support: F (a general scene), or H (a plane, or a camera that
only rotated), by Torr's geometric robust information criterion (GRIC).

P. H. S. Torr, "An assessment of information criteria for motion model selection", CVPR
1997, and "Geometric motion segmentation and model selection", Phil. Trans. R. Soc. A 1998:

    GRIC = sum_i rho(e_i^2 / sigma^2) + lambda1 d n + lambda2 k,
    rho(x) = min(x, lambda3 (r - d)),

for n matches in the r = 4 dimensional joint image space, a model of dimension d (F: 3, a
3-dimensional variety; H: 2) and k parameters (F: 7, H: 8), with lambda1 = log r,
lambda2 = log(r n), lambda3 = 2; e_i is the geometric residual (the Sampson distance of
the match to the model, first-order in the 4-dimensional space) and sigma the noise of one
coordinate. The lower GRIC wins: H wins on a plane, or a pure rotation, where F is not
determined (review section 5.2) — without intrinsics the two cannot be told apart.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from explorer.geometry.epipolar import sampson_residuals
from explorer.geometry.fundamental.configuration import WARN_SHARE
from explorer.geometry.homography_dlt import normalized_dlt
from explorer.geometry.plane_search import plane_support
from explorer.robust.losses import median

R_DIM = 4
LAMBDA3 = 2.0
MODELS = {"F": (3, 7), "H": (2, 8)}  # (dimension d, parameters k)


def gric(residuals_sq: np.ndarray, sigma: float, model: str) -> float:
    """GRIC of a model ('F' or 'H') from the squared geometric residuals (N,) in pixels^2
    and the noise sigma (pixels, one coordinate)."""
    d, k = MODELS[model]
    n = residuals_sq.size
    rho = np.minimum(residuals_sq / sigma**2, LAMBDA3 * (R_DIM - d))
    return float(rho.sum() + np.log(R_DIM) * d * n + np.log(R_DIM * n) * k)


def homography_residuals_sq(H: np.ndarray, x1: np.ndarray, x2: np.ndarray):
    """(Sampson (N,), transfer (N,)) squared residuals of matches to x2 ~ H x1, pixels^2:
    the Sampson distance in the 4-dimensional joint space (the algebraic error
    e = (y_1 - u y_3, y_2 - v y_3) for y = H x1, over its 2 x 4 Jacobian J: e^T (J J^T)^-1 e)
    and the transfer error |x2 - H x1|^2 in image 2; inf where undefined. From contiguous
    (2, N) rows of x2 and one (3, 2) by (2, N) product for y."""
    u, v = x2T = np.array(x2.T, dtype=np.float64, order="C")
    y1, y2, y3 = H[:, :2] @ x1.T + H[:, 2:]
    e1, e2 = y1 - u * y3, y2 - v * y3
    # J's rows: (H_11 - u H_31, H_12 - u H_32, -y_3, 0) and (H_21 - v H_31, H_22 - v H_32, 0, -y_3)
    j1 = H[0, :2, None] - H[2, :2, None] * x2T[0]  # (2, N): j11, j12
    j2 = H[1, :2, None] - H[2, :2, None] * x2T[1]
    w = y3 * y3
    a, b, c = np.einsum("kn,kn->n", j1, j1) + w, np.einsum("kn,kn->n", j1, j2), np.einsum("kn,kn->n", j2, j2) + w
    with np.errstate(all="ignore"):
        d2 = (c * e1 * e1 - 2.0 * b * e1 * e2 + a * e2 * e2) / (a * c - b * b)
        t2 = (e1 * e1 + e2 * e2) / w
    return np.where(d2 >= 0, d2, np.inf), np.fmin(t2, np.inf)  # NaN: inf


def sampson_sq(F: np.ndarray, x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """Squared Sampson residuals (N,) of (N, 2) matches to F (pixels, x2^T F x1 = 0), pixels^2:
    :func:`~explorer.geometry.epipolar.sampson_residuals` squared, from the epipolar lines
    as contiguous (3, N) rows; its guarded form (0 for a point at the epipole) when some
    gradient vanishes next to its lines or a ratio is not finite."""
    x1t, x2t = x1.T, x2.T
    l2 = F[:, :2] @ x1t + F[:, 2:]  # (3, N) lines F x1 in image 2
    l1 = F[:2, :].T @ x2t + F[2:, :].T  # (3, N) lines F^T x2 in image 1
    r = l2[0] * x2t[0] + l2[1] * x2t[1] + l2[2]
    g = l1[0] * l1[0] + l1[1] * l1[1] + l2[0] * l2[0] + l2[1] * l2[1]
    big = max(float(np.abs(l1).max(initial=0.0)), float(np.abs(l2).max(initial=0.0)))
    if g.size and float(g.min()) > (1e-12 * big) ** 2:
        with np.errstate(over="ignore"):
            out = r * r / g
        if np.isfinite(out).all():
            return out
    return sampson_residuals(F, x1, x2) ** 2


@dataclass(frozen=True)
class ModelSelection:
    """The verdict of GRIC between F and H on the matches.

    verdict : 'F' or 'H' (a plane or a pure rotation). gric : {'F': value, 'H': value}.
    sigma : the noise used (pixels). H : the homography fitted to the dominant plane
    (pixels, x2 ~ H x1) or None; plane : (N,) bool, the matches it transfers within the
    tolerance; share : the share of F's inliers among them.
    """

    verdict: str
    gric: dict
    sigma: float
    H: np.ndarray | None = None
    plane: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    share: float = 0.0

    def summary(self) -> str:
        """One sentence for the app and the command line."""
        gf, gh = self.gric["F"], self.gric["H"]
        what = "a general scene (F)" if self.verdict == "F" else "a plane or a pure rotation (H)"
        return (
            f"GRIC prefers {what}: F {gf:.1f}, H {gh:.1f}; the dominant plane holds "
            f"{int(self.plane.sum())} matches ({100 * self.share:.0f}% of the inliers of F)"
        )


def select_model(x1, x2, F, inliers, rng, *, sigma=None, tolerance=None, plane=None):
    """GRIC between F and the homography of the dominant plane of its inliers.

    Parameters
    ----------
    x1, x2 : (N, 2) ndarray
        All the matches, pixels of images 1 and 2.
    F : (3, 3) ndarray
        Fundamental matrix in pixels, x2^T F x1 = 0.
    inliers : (N,) array_like of bool
        F's inliers.
    rng : numpy.random.Generator
        Draws the 4-point samples of the plane search.
    sigma : float, optional
        The noise of one coordinate (pixels); by default 1.4826 times the median absolute
        Sampson residual of the inliers (at least 0.1 px).
    tolerance : float, optional
        The transfer error (pixels) within which a match is on the plane; by default
        3.5 sigma (the 95 % quantile of a transfer error).
    plane : (N,) array_like of bool, optional
        The dominant plane's matches when already found (e.g. by
        :func:`explorer.geometry.fundamental.configuration.dominant_plane`); else it is
        searched for, down to the check's WARN_SHARE of the inliers (H wins far above). Its
        homography (x2 ~ H x1) is then fitted to them.

    Returns
    -------
    ModelSelection
        The verdict ('F' or 'H'), both GRIC values, sigma, H and the plane's matches.
    """
    inliers = np.asarray(inliers, bool)
    rF = sampson_sq(F, x1, x2)
    if sigma is None:
        base = np.sqrt(rF[inliers]) if inliers.any() else np.sqrt(rF)
        sigma = max(1.4826 * median(base) if base.size else 1.0, 0.1)
    tol = 3.5 * sigma if tolerance is None else float(tolerance)
    idx = np.flatnonzero(inliers)
    H, share = None, 0.0
    if plane is None and idx.size >= 4:
        plane = np.zeros(len(x1), bool)
        plane[idx[plane_support(x1[idx], x2[idx], tol, rng, min_share=WARN_SHARE).mask]] = True
    plane = np.zeros(len(x1), bool) if plane is None else np.asarray(plane, bool)
    if plane.sum() >= 4:
        H = normalized_dlt(x1[plane], x2[plane])
    if H is None:
        return ModelSelection("F", {"F": gric(rF, sigma, "F"), "H": float("inf")}, sigma, None, plane, 0.0)
    rH, transfer = homography_residuals_sq(H, x1, x2)
    plane = transfer <= tol * tol
    share = float(plane[idx].mean()) if idx.size else 0.0
    g = {"F": gric(rF, sigma, "F"), "H": gric(rH, sigma, "H")}
    return ModelSelection("H" if g["H"] < g["F"] else "F", g, sigma, H / np.linalg.norm(H), plane, share)
