"""From an image pair to a reconstruction in one call: F, triangulation, planes, colours.

:func:`reconstruct_pair` chains the core: a robust estimate of F on the pair's matches (any
method of ``explorer.FUNDAMENTAL_METHODS`` or an anchor), the metric pair when the pair has
intrinsics (else the canonical projective pair of A.2.1), triangulation of the inliers (A.3),
the first-order covariance of every point, and -- optionally -- the planes found by
:func:`explorer.grow_planes` as :class:`~explorer.reconstruction.model.PlanePatch` es.
"""

from __future__ import annotations

import numpy as np

from explorer import _validate as v
from explorer.failure import EstimationFailure
from explorer.fundamental import estimate_fundamental
from explorer.geometry.fundamental.uncertainty import covariance_analytic
from explorer.pairs import Pair, load_pair
from explorer.pipeline_options import ReconstructionOptions
from explorer.planar.growing import grow_planes
from explorer.planar.growth_options import GrowthOptions
from explorer.progress import Cancelled, Control
from explorer.reconstruction.model import plane_patches, reconstruct
from explorer.reconstruction.uncertainty import motion_covariance, point_covariances


def noise_level(result) -> float:
    """A robust pixel noise level from an estimate's inlier residuals (1.4826 MAD, >= 0.05 px)."""
    r = np.asarray(result.residuals)[np.asarray(result.inliers, bool)]
    return float(max(1.4826 * np.median(np.abs(r)) if len(r) else 1.0, 0.05))


def _motion_uncertainty(recon) -> None:
    """F's covariance (eq. 39-40 on the triangulated inliers) and, for a metric pair, the
    motion's (R, t); left None when F's cannot be computed (fewer than 8 matches)."""
    if len(recon.x1) < 9:
        return
    recon.F_cov = covariance_analytic(recon.F, recon.x1, recon.x2).cov_F
    c = recon.cameras
    if c.kind == "metric" and c.K1 is not None:
        recon.motion_cov = motion_covariance(recon.F, recon.F_cov, c.K1, c.K2, c.R, c.t)


def reconstruct_pair(
    pair,
    *,
    estimator: str = "usac",
    triangulation: str = "optimal",
    planes: bool = True,
    plane_sigma: float | None = None,
    metric: bool = True,
    rng=0,
    progress=None,
    cancel=None,
    options: ReconstructionOptions | None = None,
):
    """Reconstruct a pair: estimate F, grow the planes, choose the cameras, triangulate.

    Parameters
    ----------
    pair : Pair, str or pathlib.Path
        A :class:`~explorer.pairs.Pair`, a bundled pair's name or a pair folder.
    estimator : str
        The method of :func:`explorer.estimate_fundamental` that estimates F.
    triangulation : str
        One of ``TRIANGULATION_METHODS`` (:func:`explorer.triangulate`).
    planes : bool
        Whether to grow plane patches on the inliers (:func:`explorer.grow_planes`).
    plane_sigma : float, optional
        The pixel noise the planes are grown with (None: ``grow_planes``'s defaults, the
        noise marginalised; see :func:`reconstruct_matches`).
    metric : bool
        Use the pair's K1, K2 (when it has them) for a metric reconstruction.
    rng : None, int or numpy.random.Generator
        Seeds the robust estimation and the plane growth.
    progress : callable, optional
        ``progress(done, total)``, told of the four stages.
    cancel : callable or threading.Event, optional
        Stops between the stages (the result is then a failure saying so); see
        :mod:`explorer.progress`.
    options : ReconstructionOptions, optional
        A :class:`~explorer.pipeline_options.ReconstructionOptions` holding
        ``triangulation``, ``planes``, ``plane_sigma`` (its ``plane_options.sigma``) and
        ``metric`` instead of the keywords (a keyword that differs from its default must
        agree with it).

    Returns
    -------
    Reconstruction or EstimationFailure
        The :class:`~explorer.reconstruction.model.Reconstruction` of the inlier matches
        (pixels, image 1's top-left pixel centre at (0, 0)): points (N, 3) in camera 1's
        metric frame when the pair has K1, K2 and ``metric`` (X2 = R X1 + t, |t| = 1), else
        in the canonical projective frame; or the estimator's
        :class:`~explorer.failure.EstimationFailure` when F cannot be estimated.

    Examples
    --------
    >>> from explorer.pipeline import reconstruct_pair
    >>> recon = reconstruct_pair("corridor")  # no intrinsics: the canonical projective frame
    >>> recon.cameras.kind, recon.points.shape[1], bool(recon.valid.any())
    ('projective', 3, True)
    """
    opts = _options(options, triangulation, planes, plane_sigma, metric)
    pair = pair if isinstance(pair, Pair) else load_pair(pair)
    use_k = opts.metric and pair.K1 is not None and pair.K2 is not None
    images = pair.load_images() if all(p.exists() for p in pair.images) else None
    x1, x2 = pair.tentative()  # the estimator's matches: hand-annotated rows stay out
    return reconstruct_matches(
        x1,
        x2,
        estimator,
        K1=pair.K1 if use_k else None,
        K2=pair.K2 if use_k else None,
        image1=images[0].pixels if images else None,
        image_sizes=pair.image_sizes,
        image_paths=tuple(str(p) for p in pair.images) if images else None,
        rng=rng,
        source={"pair": pair.name},
        progress=progress,
        cancel=cancel,
        options=opts,
    )


def _options(options, triangulation, planes, plane_sigma, metric) -> ReconstructionOptions:
    """The settings of a reconstruction from ``options`` and the front door's keywords
    (``planes`` may also be a PlaneGrowth, kept apart by the caller: True here)."""
    if plane_sigma is not None:
        v.positive(plane_sigma, "plane_sigma")
    settings = {"triangulation": triangulation, "planes": planes is not False, "metric": metric}
    if plane_sigma is not None and options is None:
        settings["plane_options"] = GrowthOptions(sigma=plane_sigma)
    opts = ReconstructionOptions.merged(options, settings)
    if plane_sigma is not None and opts.plane_options.sigma != plane_sigma:
        raise ValueError("plane_sigma: given both in options (plane_options.sigma) and as a keyword, differently")
    return opts


def reconstruct_matches(
    x1,
    x2,
    estimate="usac",
    *,
    K1=None,
    K2=None,
    image1=None,
    image_sizes=None,
    image_paths=None,
    triangulation: str = "optimal",
    planes=True,
    plane_sigma: float | None = None,
    rng=0,
    source=None,
    progress=None,
    cancel=None,
    options: ReconstructionOptions | None = None,
):
    """:func:`reconstruct_pair` on matches instead of a pair.

    Parameters
    ----------
    x1, x2 : (N, 2) array_like
        Matches in pixels of images 1 and 2 (origin at the centre of the top-left pixel).
    estimate : str or FundamentalResult
        A method name (F is estimated here) or an estimate of F on these matches (its
        inliers are triangulated).
    K1, K2 : (3, 3) array_like, optional
        Intrinsics in the matches' pixel frame: metric when both are given, else projective.
    image1 : ndarray, optional
        Image 1's pixels (H, W) or (H, W, 3), colouring the points.
    image_sizes : tuple, optional
        ((w1, h1), (w2, h2)) in pixels, stored on the result (frusta).
    image_paths : tuple, optional
        The two image files, stored on the result (textures).
    triangulation : str
        One of ``TRIANGULATION_METHODS``.
    planes : bool or PlaneGrowth
        True (grow them on the inliers), False, or a ``PlaneGrowth`` of these N matches
        (its labels are used).
    plane_sigma : float, optional
        The pixel noise ``grow_planes`` forces (None: its defaults, the noise marginalised).
    rng : None, int or numpy.random.Generator
        Seeds the estimation of F and the plane growth.
    source : dict, optional
        Where the matches came from, stored on the result.
    progress, cancel : callable, optional
        As in :func:`reconstruct_pair` (:mod:`explorer.progress`).
    options : ReconstructionOptions, optional
        A :class:`~explorer.pipeline_options.ReconstructionOptions` instead of
        ``triangulation``, ``planes`` (when a bool) and ``plane_sigma``.

    Returns
    -------
    Reconstruction or EstimationFailure
        The reconstruction of the inliers (points (M, 3) in camera 1's frame, metric or
        projective), or a failure saying why (also when cancelled).
    """
    control = Control(progress, cancel, total=4)
    planes = False if planes is None else planes
    grown = None if isinstance(planes, bool) else planes  # a PlaneGrowth of these matches
    opts = _options(options, triangulation, True if grown is not None else planes, plane_sigma, True)
    try:
        x1, x2 = v.as_matches(x1, x2)
        est = estimate_fundamental(x1, x2, estimate, rng=rng) if isinstance(estimate, str) else estimate
        if not est:
            return est
        control.step(1)
        keep = np.asarray(est.inliers, bool)
        if len(keep) != len(x1):
            raise ValueError(f"estimate: its {len(keep)} inlier flags do not fit the {len(x1)} matches")
        if keep.sum() < 2:
            return EstimationFailure(est.method, f"only {int(keep.sum())} inliers: nothing to triangulate")
        info = {"estimator": est.method, "triangulation": opts.triangulation, "matches": int(len(x1))}
        recon = reconstruct(
            est.F,
            x1[keep],
            x2[keep],
            K1=K1,
            K2=K2,
            method=opts.triangulation,
            image1=image1,
            source={**(source or {}), **info},
        )
        control.step(2)
        sigma = noise_level(est)
        recon.covariances = point_covariances(
            recon.cameras.P1, recon.cameras.P2, recon.points, sigma, valid=recon.valid
        )
        recon.source["sigma_px"] = sigma
        _motion_uncertainty(recon)
        recon.image_sizes = None if image_sizes is None else tuple(tuple(int(s) for s in size) for size in image_sizes)
        recon.image_paths = None if image_paths is None else tuple(str(p) for p in image_paths)
        control.step(3)
        g = grown
        if grown is None and opts.planes:
            c = recon.cameras
            g = grow_planes(recon.x1, recon.x2, K1=c.K1, K2=c.K2, rng=rng, options=opts.plane_options)
        if g is not None and g:
            labels = np.asarray(g.labels)[keep] if grown is not None else np.asarray(g.labels)
            recon.planes = plane_patches(
                recon.points,
                labels,
                valid=recon.valid,
                homographies={p.label: p.H for p in g.planes},
                covariances={p.label: p.H_cov for p in g.planes if p.H_cov is not None},
            )
            recon.source["plane_labels"] = labels.tolist()
        control.step(4)
        return recon
    except Cancelled as exc:
        return EstimationFailure("reconstruct", str(exc))
