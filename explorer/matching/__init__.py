"""Automatic matching of points and line segments (OpenCV, kornia; outside the numpy core).

- :func:`match_points` (:data:`POINT_MATCHERS`), :func:`available_matchers`;
- :func:`detect_segments`, :func:`segment_candidates`, :func:`match_segments`;
- :func:`score_matches` with :func:`homography_truth` / :func:`planar_truth` for evaluation.
Heavy libraries load on first use.
"""

from explorer.matching.evaluate import homography_truth, planar_truth, score_matches
from explorer.matching.points import POINT_MATCHERS, available_matchers, match_points
from explorer.matching.result import PointMatches, SegmentMatches, segments_to_lines


def detect_segments(image, **options):
    """Line segments (N, 4) of an image and an info dict; see :mod:`explorer.matching.lines`."""
    from explorer.matching.lines import detect_segments as run

    return run(image, **options)


def segment_candidates(image1, image2, s1, s2, **options):
    """Scored candidate segment matches; see :mod:`explorer.matching.lines`."""
    from explorer.matching.lines import segment_candidates as run

    return run(image1, image2, s1, s2, **options)


def match_segments(image1, image2, s1=None, s2=None, **options):
    """One-to-one segment matches (SegmentMatches); see :mod:`explorer.matching.lines`."""
    from explorer.matching.lines import match_segments as run

    return run(image1, image2, s1, s2, **options)


__all__ = [
    "POINT_MATCHERS",
    "PointMatches",
    "SegmentMatches",
    "available_matchers",
    "detect_segments",
    "homography_truth",
    "match_points",
    "match_segments",
    "planar_truth",
    "score_matches",
    "segment_candidates",
    "segments_to_lines",
]
