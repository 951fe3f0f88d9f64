"""What a view of plane growing draws at a step of its history (pure numpy, no drawing).

Shared by the matplotlib figures (:mod:`explorer.figures`) and the app's planes view
(:mod:`explorer.app.planes`): the hypothesis alive after k events and its latest pass with
rejected candidates, the hypothesis' current H, predictions H x1 and their Mahalanobis
gates (ellipses from pixel noise), as numbers.
"""

from __future__ import annotations

import numpy as np

from explorer.kalman.batch_equations import point_jacobian_a
from explorer.kalman.batch_filter import innovation_cov, mahalanobis


def growth_context(growth, k):
    """The hypothesis event and the latest pass with rejected candidates of the hypothesis
    alive after the first k events (None, None when none is)."""
    hyp_event, last_pass = None, None
    for ev in growth.events[:k]:
        if ev.kind == "hypothesis":
            hyp_event, last_pass = ev, None
        elif ev.kind in ("plane", "abandon", "degenerate", "assignment", "stop"):
            hyp_event, last_pass = None, None
        elif ev.kind == "pass" and "rejected" in ev.data and hyp_event is not None:
            last_pass = ev
    return hyp_event, last_pass


def transfer(H, x):
    """H x (K, 2) for pixels x (K, 2) and the Jacobians (K, 2, 2) of the map."""
    H = np.asarray(H, float)
    q = np.c_[x, np.ones(len(x))] @ H.T
    p = q[:, :2] / q[:, 2:3]
    J = (H[None, :2, :2] - p[:, :, None] * H[None, 2:3, :2]) / q[:, 2, None, None]
    return p, J


def _gate_covariances(H, x1, sigma, H_cov=None):
    """Predictions H x1 (K, 2) and the covariance (K, 2, 2) of x2 - H x1: pixel noise in both
    images, sigma^2 (I + J J^T), plus, with ``H_cov`` (9, 9) of H.ravel(), the state's own
    uncertainty G H_cov G^T with G = M / w (2, 9) the derivative of H x1 in H: eq. (17)'s
    Jacobian M at x2 = H x1 (explorer.kalman's, with its a33 column) over w = h3 . m1 --
    eq. 28 in pixels, the innovation covariance of the filter divided by w^2."""
    x1 = np.asarray(x1, float).reshape(-1, 2)
    p, J = transfer(H, x1)
    C = sigma**2 * (np.eye(2)[None] + J @ np.swapaxes(J, 1, 2))
    if H_cov is not None and len(x1):
        w = np.c_[x1, np.ones(len(x1))] @ np.asarray(H, float)[2]
        G = np.concatenate([point_jacobian_a(x1, p), -p[:, :, None]], axis=2) / w[:, None, None]
        C = innovation_cov(G, C, np.asarray(H_cov, float))
    return p, C


def gate_ellipses(H, x1, sigma: float, gate: float, H_cov=None):
    """Gates of the predictions H x1 in image 2: from pixel noise alone, or with ``H_cov``
    (9, 9) the filter's own (the state's uncertainty added).

    With noise ``sigma`` (pixels, every coordinate of both images), x2 - H x1 has covariance
    sigma^2 (I + J J^T) to first order (J the Jacobian of x1 -> H x1): the gate
    r^T C^-1 r < ``gate`` (the chi-square threshold of eq. 29) is an ellipse. The filter's
    gate adds the state's covariance (eq. 28): without ``H_cov`` these are its smallest size.

    Returns
    -------
    (centres (K, 2), widths (K,), heights (K,), angles (K,) degrees): full axis lengths in
    pixels, for matplotlib's EllipseCollection.
    """
    p, C = _gate_covariances(H, x1, sigma, H_cov)
    lam, vec = np.linalg.eigh(C)
    width, height = 2 * np.sqrt(gate * lam[:, 1]), 2 * np.sqrt(gate * lam[:, 0])
    return p, width, height, np.degrees(np.arctan2(vec[:, 1, 1], vec[:, 0, 1]))


def gate_polygons(H, x1, sigma: float, gate: float, n: int = 32, H_cov=None) -> np.ndarray:
    """The gates of :func:`gate_ellipses` as closed polygons (K, n + 1, 2) in pixels of
    image 2: the points r with r^T C^-1 r = ``gate`` around each prediction H x1."""
    p, C = _gate_covariances(H, x1, sigma, H_cov)
    if len(p) == 0:
        return np.zeros((0, n + 1, 2))
    L = np.linalg.cholesky(C)  # C = L L^T: r = sqrt(gate) L u, |u| = 1
    t = np.linspace(0.0, 2 * np.pi, n + 1)
    u = np.stack([np.cos(t), np.sin(t)], 1)  # (n + 1, 2)
    return p[:, None, :] + np.sqrt(gate) * np.einsum("kij,tj->kti", L, u)


def mahalanobis_pixels(H, x1, x2, sigma: float, H_cov=None) -> np.ndarray:
    """(K,) squared Mahalanobis distances of the observed x2 (K, 2) from the predictions
    H x1 with the gate covariance of :func:`gate_ellipses` (eq. 28 in pixels; +inf where
    that covariance is singular)."""
    p, C = _gate_covariances(H, x1, sigma, H_cov)
    return mahalanobis(np.asarray(x2, float).reshape(-1, 2) - p, C)


def current_homography(state, x1, x2) -> np.ndarray:
    """The hypothesis' H (3, 3), x2 ~ H x1 in pixels, for a state of ``PlaneGrowth.replay``:
    the least-squares (normalized DLT) fit to its current point support when it has at least
    4 matches -- the estimate the Kalman filter converges to on the same matches (eq. 27) --
    otherwise the A recorded in the events (the seed's)."""
    support = state["support"][state["support"] < len(x1)]
    if len(support) >= 4:
        from explorer.planar.homography import estimate_homography

        fit = estimate_homography(x1[support], x2[support], method="dlt")
        if fit:
            return fit.H
    return np.asarray(state["A"], float)
