"""``match_points``: every point matcher behind one call.

Matchers: OpenCV's ``sift``, ``orb``, ``akaze`` (ratio test, mutual check); ``kornia_sift``
(DoG + SIFT descriptor on the torch CPU path, no weights); ``harris_zncc`` (Harris corners
and correlation, Zhang et al. 1995); and the learned ``loftr``, ``disk``, ``lightglue_disk``
only when their weights are already on disk (see
:func:`explorer.matching.kornia_features.learned_matcher_status`). :func:`available_matchers`
says which can run here: a classic one when its detector could be built (an OpenCV without
AKAZE, a torch without kornia), a learned one when its weights are on disk.
"""

from __future__ import annotations

import functools
import inspect

from explorer import _validate as v

CLASSIC = ("sift", "orb", "akaze", "kornia_sift", "harris_zncc")
LEARNED = ("loftr", "lightglue_disk", "disk")
POINT_MATCHERS = CLASSIC + LEARNED


def match_points(image1, image2, method: str = "sift", **options):
    """Match points between two images with any of the point matchers.

    Parameters
    ----------
    image1, image2 : (H, W) or (H, W, 3) ndarray
        The two images, uint8, uint16 or float in [0, 1].
    method : str
        One of :data:`POINT_MATCHERS`: ``"sift"``, ``"orb"``, ``"akaze"`` (OpenCV),
        ``"kornia_sift"``, ``"harris_zncc"``, or a learned ``"loftr"``, ``"disk"``,
        ``"lightglue_disk"`` (weights on disk only).
    **options
        The matcher's own keyword options (see each matcher's function, e.g.
        :func:`explorer.matching.harris.match_harris`).

    Returns
    -------
    PointMatches
        ``x1``, ``x2`` (N, 2) matched points in pixels of images 1 and 2 (origin at the
        centre of the top-left pixel), ``scores`` (N,), ``method``, the keypoint counts and
        the time taken.

    Raises
    ------
    ValueError
        For an unknown method or option, or a bad image.
    FileNotFoundError
        For a learned matcher without its weights on disk, saying which file is missing and
        where it was looked for (nothing is ever downloaded).

    Examples
    --------
    >>> import explorer
    >>> from explorer.matching import match_points
    >>> im1, im2 = explorer.load_pair("corridor").load_images()
    >>> m = match_points(im1.pixels, im2.pixels, "harris_zncc")
    >>> m.method, m.x1.shape == m.x2.shape, len(m.x1) > 100
    ('harris_zncc', True, True)
    """
    v.choice(method, "method", POINT_MATCHERS)
    run, args = _runner(method)
    try:  # an unknown keyword is a caller's mistake; a TypeError inside a matcher is a bug
        inspect.signature(run).bind(image1, image2, *args, **options)
    except TypeError as exc:
        raise ValueError(f"bad option for {method!r}: {exc}") from None
    return run(image1, image2, *args, **options)


def _runner(method: str):
    """(the function that runs ``method``, its arguments after the two images)."""
    if method in ("sift", "orb", "akaze"):
        from explorer.matching.points_opencv import match_opencv

        return match_opencv, (method,)
    if method == "kornia_sift":
        from explorer.matching.kornia_features import match_kornia_sift

        return match_kornia_sift, ()
    if method == "harris_zncc":
        from explorer.matching.harris import match_harris

        return match_harris, ()
    from explorer.matching.kornia_features import match_learned

    return match_learned, (method,)


# why a classic matcher may be missing, said with the probe's error
_HINTS = {
    "sift": "an OpenCV without cv2.SIFT_create",
    "orb": "an OpenCV without cv2.ORB_create",
    "akaze": "an OpenCV without AKAZE (cv2.AKAZE_create, or cv2.xfeatures2d's in a contrib build)",
    "kornia_sift": "kornia (and torch) missing or too old for SIFTFeatureScaleSpace",
    "harris_zncc": "an OpenCV without cv2.goodFeaturesToTrack or cv2.matchTemplate",
}


def _probe_image():
    """A (48, 48) uint8 texture and the same shifted by (2, 3) px: enough corners for a probe."""
    import numpy as np

    rng = np.random.default_rng(0)
    a = (rng.random((12, 12)) * 255).astype(np.uint8).repeat(4, 0).repeat(4, 1)
    return a, np.roll(a, (3, 2), (0, 1))


def _build(method: str) -> None:
    """Build the detector of a classic matcher (and run OpenCV's on a small texture); raises
    what the library raises when it is missing."""
    if method in ("sift", "orb", "akaze"):
        from explorer.matching.points_opencv import _detector

        detector, _norm = _detector(method, 16)
        detector.detectAndCompute(_probe_image()[0], None)
    elif method == "kornia_sift":
        from explorer.matching.kornia_features import kornia_sift_detector

        kornia_sift_detector(16)
    else:
        from explorer.matching.harris import match_harris

        match_harris(*_probe_image(), max_corners=16)


@functools.cache
def probe_matcher(method: str) -> tuple[bool, str]:
    """(available, message) of a classic matcher (one of ``CLASSIC``), found by building its
    detector once per process (cached; ``available_matchers(refresh=True)`` probes again).
    The message says why it cannot run: the library's error and what it means."""
    v.choice(method, "method", CLASSIC)
    try:
        _build(method)
    except Exception as exc:  # noqa: BLE001 (whatever the library raises means: not usable here)
        return False, f"{method} cannot run here ({_HINTS[method]}): {type(exc).__name__}: {exc}"
    return True, ""


def available_matchers(*, refresh: bool = False) -> dict:
    """{method: (available, message)} for every name of :data:`POINT_MATCHERS`.

    A classic matcher is available when its detector could be built (:func:`probe_matcher`,
    cached; ``refresh=True`` probes again); a learned one when its weights are on disk
    (:func:`explorer.matching.kornia_features.learned_matcher_status`, looked up each call).
    The message of an unavailable one says why."""
    from explorer.matching.kornia_features import learned_matcher_status

    if refresh:
        probe_matcher.cache_clear()
    out = {m: probe_matcher(m) for m in CLASSIC}
    out.update({m: learned_matcher_status(m) for m in LEARNED})
    return out
