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
    """Point matches, as every point matcher returns them.

    Row i of ``x1`` (image 1) matches row i of ``x2`` (image 2); pixels with the origin at
    the centre of the top-left pixel.

    Attributes
    ----------
    x1, x2 : (N, 2) ndarray
        The matched points of image 1 and image 2 (float64).
    scores : (N,) ndarray
        Higher is better (a similarity, or minus a distance ratio); its meaning is in
        ``info['score']``.
    method : str
        The matcher's name.
    elapsed : float
        Seconds.
    n_keypoints : tuple of int
        Keypoints found in (image 1, image 2).
    options : dict
        What the matcher ran with.
    info : dict
        Matcher-specific details.

    Raises ``ValueError`` when x1, x2 and scores differ in length.

    Examples
    --------
    >>> m = PointMatches([[0.0, 0.0], [10.0, 5.0]], [[1.0, 0.0], [11.0, 5.0]], [0.9, 0.8], "manual")
    >>> len(m), m.x1.shape
    (2, (2, 2))
    """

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
    """Matches of line segments: ``s1[i]`` (image 1) matches ``s2[i]`` (image 2).

    Attributes
    ----------
    s1, s2 : (N, 4) ndarray
        The segments' endpoints (x_a, y_a, x_b, y_b), pixels (origin at the centre of the
        top-left pixel); the endpoints of matched segments need not correspond.
    scores : (N,) ndarray
        In [0, 1], higher is better.
    method : str
        The matcher's name.
    elapsed : float
        Seconds.
    n_segments : tuple of int
        Segments detected in (image 1, image 2).
    options : dict
        What the matcher ran with.
    info : dict
        The score's parts.

    Raises ``ValueError`` when s1, s2 and scores differ in length.
    """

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
    """Homogeneous lines through segments.

    Parameters
    ----------
    segments : (N, 4) array_like
        Endpoints (x_a, y_a, x_b, y_b), pixels; real, finite and within
        :data:`explorer._validate.MAX_COORDINATE` (else ``ValueError`` naming ``segments``).

    Returns
    -------
    (N, 3) ndarray
        Lines (a, b, c) with a x + b y + c = 0 and a^2 + b^2 = 1 (a x + b y + c is then the
        signed distance in pixels); a zero-length segment gives the zero line (0, 0, 0).

    Examples
    --------
    >>> segments_to_lines(np.array([[0.0, 2.0, 10.0, 2.0]]))  # the horizontal line y = 2
    array([[ 0.,  1., -2.]])
    """
    s = v.as_matrix(segments, "segments", (None, 4))
    v.as_points(s.reshape(-1, 2), "segments", max_abs=v.MAX_COORDINATE)
    p = np.c_[s[:, :2], np.ones(len(s))]
    q = np.c_[s[:, 2:], np.ones(len(s))]
    lines = np.cross(p, q)
    n = np.hypot(lines[:, 0], lines[:, 1])
    return lines / np.where(n > 0, n, 1.0)[:, None]
