"""What every matcher returns: matches with scores, how long it took, how it was made.

Coordinates are pixels with the origin at the centre of the top-left pixel (OpenCV's
convention, docs/conventions.md); row i of ``x1`` (image 1) matches row i of ``x2``.
Segments are (N, 4) arrays (x_a, y_a, x_b, y_b) of their two endpoints.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from explorer import _validate as v


@dataclass
class PointMatches:
    """Point matches. ``scores`` (N,): higher is better (a similarity, or minus a distance
    ratio); its meaning is in ``info['score']``. ``elapsed`` in seconds; ``method`` the
    matcher's name; ``options`` what it ran with; ``n_keypoints`` (image 1, image 2)."""

    x1: np.ndarray
    x2: np.ndarray
    scores: np.ndarray
    method: str
    elapsed: float = 0.0
    n_keypoints: tuple = (0, 0)
    options: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.x1.shape[0])

    def __post_init__(self):
        self.x1 = np.asarray(self.x1, np.float64).reshape(-1, 2)
        self.x2 = np.asarray(self.x2, np.float64).reshape(-1, 2)
        self.scores = np.asarray(self.scores, np.float64).reshape(-1)
        if not (len(self.x1) == len(self.x2) == len(self.scores)):
            raise ValueError("x1, x2 and scores must have the same length")


@dataclass
class SegmentMatches:
    """Matches of line segments: ``s1[i]`` (image 1) matches ``s2[i]`` (image 2), each
    (N, 4) endpoints (x_a, y_a, x_b, y_b); endpoints need not correspond. ``scores`` (N,)
    in [0, 1], higher is better; ``info`` holds the score's parts."""

    s1: np.ndarray
    s2: np.ndarray
    scores: np.ndarray
    method: str
    elapsed: float = 0.0
    n_segments: tuple = (0, 0)
    options: dict = field(default_factory=dict)
    info: dict = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.s1.shape[0])

    def __post_init__(self):
        self.s1 = np.asarray(self.s1, np.float64).reshape(-1, 4)
        self.s2 = np.asarray(self.s2, np.float64).reshape(-1, 4)
        self.scores = np.asarray(self.scores, np.float64).reshape(-1)
        if not (len(self.s1) == len(self.s2) == len(self.scores)):
            raise ValueError("s1, s2 and scores must have the same length")


def segments_to_lines(segments: np.ndarray) -> np.ndarray:
    """Homogeneous lines (N, 3), a x + b y + c = 0 with a^2 + b^2 = 1, through (N, 4) segments
    (x_a, y_a, x_b, y_b) pixels; a zero-length segment gives the zero line (0, 0, 0).
    ``ValueError`` naming ``segments`` unless they are real, finite, (N, 4) and within
    :data:`explorer._validate.MAX_COORDINATE`."""
    s = v.as_matrix(segments, "segments", (None, 4))
    v.as_points(s.reshape(-1, 2), "segments", max_abs=v.MAX_COORDINATE)
    p = np.c_[s[:, :2], np.ones(len(s))]
    q = np.c_[s[:, 2:], np.ones(len(s))]
    lines = np.cross(p, q)
    n = np.hypot(lines[:, 0], lines[:, 1])
    return lines / np.where(n > 0, n, 1.0)[:, None]
