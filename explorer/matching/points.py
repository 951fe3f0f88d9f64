"""``match_points``: every point matcher behind one call.

Matchers: OpenCV's ``sift``, ``orb``, ``akaze`` (ratio test, mutual check); ``kornia_sift``
(DoG + SIFT descriptor on the torch CPU path, no weights); ``harris_zncc`` (Harris corners
and correlation, Zhang et al. 1995); and the learned ``loftr``, ``disk``, ``lightglue_disk``
only when their weights are already on disk (see
:func:`explorer.matching.kornia_features.learned_matcher_status`).
"""

from __future__ import annotations

from explorer import _validate as v

CLASSIC = ("sift", "orb", "akaze", "kornia_sift", "harris_zncc")
LEARNED = ("loftr", "lightglue_disk", "disk")
POINT_MATCHERS = CLASSIC + LEARNED


def match_points(image1, image2, method: str = "sift", **options):
    """Match points between two images; returns :class:`explorer.matching.result.PointMatches`
    (pixels, origin at the centre of the top-left pixel; scores and timing included).

    image1, image2 : (H, W) or (H, W, 3) arrays. method : one of :data:`POINT_MATCHERS`.
    options : the matcher's own (see each function); an unknown one raises ``ValueError``.
    A learned matcher without its weights on disk raises ``FileNotFoundError`` saying which
    file is missing and where it was looked for (nothing is ever downloaded).
    """
    v.choice(method, "method", POINT_MATCHERS)
    try:
        if method in ("sift", "orb", "akaze"):
            from explorer.matching.points_opencv import match_opencv

            return match_opencv(image1, image2, method, **options)
        if method == "kornia_sift":
            from explorer.matching.kornia_features import match_kornia_sift

            return match_kornia_sift(image1, image2, **options)
        if method == "harris_zncc":
            from explorer.matching.harris import match_harris

            return match_harris(image1, image2, **options)
        from explorer.matching.kornia_features import match_learned

        return match_learned(image1, image2, method, **options)
    except TypeError as exc:  # an unknown keyword is a caller's mistake
        raise ValueError(f"bad option for {method!r}: {exc}") from None


def available_matchers() -> dict:
    """{method: (available, message)}: the classic matchers always; learned ones only
    where their weights are on disk."""
    from explorer.matching.kornia_features import learned_matcher_status

    out = {m: (True, "") for m in CLASSIC}
    out.update({m: learned_matcher_status(m) for m in LEARNED})
    return out
