"""From an image pair to a reconstruction in one call: F, triangulation, planes, colours.

:func:`reconstruct_pair` chains the core: a robust estimate of F on the pair's matches (any
method of ``explorer.FUNDAMENTAL_METHODS`` or an anchor), the metric pair when the pair has
intrinsics (else the canonical projective pair of A.2.1), triangulation of the inliers (A.3),
the first-order covariance of every point, and -- optionally -- the planes found by
:func:`explorer.grow_planes` as :class:`~explorer.reconstruction.model.PlanePatch` es.
"""

from __future__ import annotations

import numpy as np

from explorer.failure import EstimationFailure
from explorer.fundamental import estimate_fundamental
from explorer.pairs import Pair, load_pair
from explorer.planar.growing import grow_planes
from explorer.progress import Cancelled, Control
from explorer.reconstruction.model import plane_patches, reconstruct
from explorer.reconstruction.uncertainty import point_covariances


def noise_level(result) -> float:
    """A robust pixel noise level from an estimate's inlier residuals (1.4826 MAD, >= 0.05 px)."""
    r = np.asarray(result.residuals)[np.asarray(result.inliers, bool)]
    return float(max(1.4826 * np.median(np.abs(r)) if len(r) else 1.0, 0.05))


def reconstruct_pair(
    pair,
    *,
    estimator: str = "lmeds",
    triangulation: str = "optimal",
    planes: bool = True,
    metric: bool = True,
    rng=0,
    progress=None,
    cancel=None,
):
    """Reconstruct a pair (a :class:`~explorer.pairs.Pair`, a bundled name or a folder).

    Returns a :class:`~explorer.reconstruction.model.Reconstruction` of the inlier matches
    (pixels, image 1's top-left pixel centre at (0, 0)) in camera 1's metric frame when the
    pair has K1, K2 and ``metric`` (|t| = 1), else in the canonical projective frame; or the
    estimator's :class:`~explorer.failure.EstimationFailure` when F cannot be estimated.
    ``progress(done, total)`` is told of the four stages; ``cancel`` stops between them
    (the result is then a failure saying so)."""
    pair = pair if isinstance(pair, Pair) else load_pair(pair)
    control = Control(progress, cancel, total=4)
    try:
        return _reconstruct(pair, estimator, triangulation, planes, metric, rng, control)
    except Cancelled as exc:
        return EstimationFailure("reconstruct", str(exc))


def _reconstruct(pair, estimator, triangulation, planes, metric, rng, control):
    x1, x2 = pair.x1, pair.x2
    est = estimate_fundamental(x1, x2, estimator, rng=rng)
    if not est:
        return est
    control.step(1)
    keep = np.asarray(est.inliers, bool)
    if keep.sum() < 2:
        return EstimationFailure(estimator, f"only {int(keep.sum())} inliers: nothing to triangulate")
    use_k = metric and pair.K1 is not None and pair.K2 is not None
    images = pair.load_images() if all(p.exists() for p in pair.images) else None
    recon = reconstruct(
        est.F,
        x1[keep],
        x2[keep],
        K1=pair.K1 if use_k else None,
        K2=pair.K2 if use_k else None,
        method=triangulation,
        image1=images[0].pixels if images else None,
        source={"pair": pair.name, "estimator": estimator, "triangulation": triangulation, "matches": int(len(x1))},
    )
    control.step(2)
    sigma = noise_level(est)
    recon.covariances = point_covariances(recon.cameras.P1, recon.cameras.P2, recon.points, sigma, valid=recon.valid)
    recon.source["sigma_px"] = sigma
    recon.image_sizes = tuple(tuple(int(s) for s in size) for size in pair.image_sizes)
    recon.image_paths = tuple(str(p) for p in pair.images) if images else None
    control.step(3)
    if planes:
        g = grow_planes(recon.x1, recon.x2, sigma=max(sigma, 0.3), K1=recon.cameras.K1, K2=recon.cameras.K2, rng=rng)
        if g:
            recon.planes = plane_patches(
                recon.points, g.labels, valid=recon.valid, homographies={p.label: p.H for p in g.planes}
            )
            recon.source["plane_labels"] = g.labels.tolist()
    control.step(4)
    return recon
