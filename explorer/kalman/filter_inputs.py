"""The primitives of :func:`explorer.kalman.homography.kalman_homography` in the filter's frame.

The filter works in Hartley-normalized coordinates, x' = T x in each image. This module
checks the line arguments, chooses each image's T from its points and segment endpoints,
and builds the observations (line, covariance, segment) and their measurement equations
(:mod:`explorer.kalman.measurements`) in that frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from explorer import _validate as v
from explorer.geometry.homogeneous import hartley_transform
from explorer.kalman.implicit_ekf import Measurement, as_covariance
from explorer.kalman.measurements import block_cov, endpoint_measurement, line_from_segment, line_measurement
from explorer.planar.primitives import as_lines


@dataclass(frozen=True, eq=False)
class LineObs:
    """One side of a line match in the filter's frame.

    Attributes
    ----------
    n : (3,) ndarray
        The homogeneous line.
    cov : (3, 3) ndarray
        Its covariance.
    seg : (4,) ndarray or None
        The segment (x_a, y_a, x_b, y_b) when the line was measured as one.
    cov_seg : (4, 4) ndarray or None
        The segment's covariance.
    """

    n: np.ndarray
    cov: np.ndarray
    seg: np.ndarray | None = None
    cov_seg: np.ndarray | None = None


def as_line_array(a, name):
    """Line arguments as lines or segments, checked.

    Parameters
    ----------
    a : array_like or None
        (L, 3) homogeneous lines (a x + b y + c = 0) or (L, 4) segments (x_a, y_a, x_b, y_b),
        pixels.
    name : str
        The argument's name, for errors.

    Returns
    -------
    (L, 3) or (L, 4) ndarray, or None
        None when ``a`` is None; ``ValueError`` naming ``name`` for a bad array or a segment
        with coincident endpoints.
    """
    if a is None:
        return None
    arr = as_lines(a, name)
    if arr.shape[1] == 4 and np.any(np.all(arr[:, :2] == arr[:, 2:], axis=1)):
        raise ValueError(f"{name} contains a segment with coincident endpoints")
    return arr


def line_covs(cov, count, name):
    """Per-line covariances of a line-covariance argument, checked.

    Parameters
    ----------
    cov : (3, 3) or (count, 3, 3) array_like, or None
        One covariance for all lines, or one each (pixels).
    count : int
        The number of lines.
    name : str
        The argument's name, for errors.

    Returns
    -------
    list of (3, 3) ndarray, or None
        ``count`` symmetric positive semi-definite matrices; None when ``cov`` is None.
    """
    if cov is None:
        return None
    arr = v.real_array(cov, name, "a (3, 3) or (L, 3, 3) array")
    if arr.shape == (3, 3):
        arr = np.broadcast_to(arr, (count, 3, 3))
    if arr.shape != (count, 3, 3):
        raise ValueError(f"{name} must be (3, 3) or ({count}, 3, 3), got {arr.shape}")
    return [as_covariance(c, name, 3) for c in arr]


def anchors(points, lines):
    """Image points that fix the normalization of one image.

    Parameters
    ----------
    points : (N, 2) ndarray
        The image's points, pixels.
    lines : (L, 3) or (L, 4) ndarray, or None
        Its lines or segments.

    Returns
    -------
    (K, 2) ndarray
        The points and segment endpoints; with fewer than 2 of them and homogeneous lines,
        also the feet of the lines' perpendiculars from the origin.
    """
    parts = [points]
    if lines is not None and lines.shape[1] == 4:
        parts += [lines[:, :2], lines[:, 2:]]
    p = np.concatenate(parts)
    if len(p) < 2 and lines is not None and lines.shape[1] == 3:
        u = lines / np.hypot(lines[:, 0], lines[:, 1])[:, None]
        p = np.concatenate([p, -u[:, :2] * u[:, 2:3]])
    return p


def frame(points, lines, normalize):
    """The filter's frame of one image.

    Parameters
    ----------
    points, lines : ndarray
        As for :func:`anchors`.
    normalize : bool
        Whether to normalize at all.

    Returns
    -------
    T : (3, 3) ndarray
        The Hartley transform of :func:`anchors` (x' = T x); the identity when ``normalize``
        is False or there are fewer than 2 anchors.
    centre : (2,) ndarray
        The anchors' centroid (pixels; the origin without anchors).
    """
    anc = anchors(points, lines)
    centre = anc.mean(axis=0) if len(anc) else np.zeros(2)
    return (hartley_transform(anc) if normalize and len(anc) >= 2 else np.eye(3)), centre


def to_frame(T, x):
    """Points mapped by a similarity.

    Parameters
    ----------
    T : (3, 3) ndarray
        A similarity (:func:`frame`).
    x : (N, 2) ndarray
        Points, pixels.

    Returns
    -------
    (N, 2) ndarray
        x' = T x.
    """
    return x @ T[:2, :2].T + T[:2, 2]


def line_side(lines, covs, T, sigma, centre, length, name="lines") -> list[LineObs]:
    """Observations of one image's lines in the normalized frame x' = T x.

    Parameters
    ----------
    lines : (L, 3) or (L, 4) ndarray
        Homogeneous lines or segments, pixels.
    covs : list of (3, 3) or None
        The covariances of homogeneous lines (pixels); None: as if each line were fitted
        to a segment of ``length`` pixels around the foot of the perpendicular from
        ``centre`` (2,).
    T : (3, 3) ndarray
        The image's normalization.
    sigma : float
        Endpoint noise (pixels).
    centre : (2,) ndarray
        See ``covs``.
    length : float
        See ``covs``.
    name : str
        The argument's name, for errors.

    Returns
    -------
    list of :class:`LineObs`
        In the normalized frame; ``ValueError`` naming ``name`` for a segment too short to
        determine a line there.
    """
    Ti = np.linalg.inv(T)
    c2 = sigma**2 * T[:2, :2] @ T[:2, :2].T
    cseg = block_cov([c2, c2])
    out = []
    for j, row in enumerate(lines):
        if row.shape[0] == 3 and covs is not None:
            out.append(LineObs(Ti.T @ row, Ti.T @ covs[j] @ Ti))
            continue
        if row.shape[0] == 4:
            ends = row
        else:  # as if measured by a segment of ``length`` px around the foot from the centre
            u = row / np.hypot(row[0], row[1])
            foot = centre - (u[:2] @ centre + u[2]) * u[:2]
            half = 0.5 * length * np.array([-u[1], u[0]])
            ends = np.concatenate([foot - half, foot + half])
        seg = to_frame(T, ends.reshape(2, 2)).ravel()
        try:
            n, cn = line_from_segment(seg, cov=cseg)
        except ValueError:
            raise ValueError(f"{name}[{j}] is too short to determine a line: {row}") from None
        out.append(LineObs(n, cn, seg, cseg) if row.shape[0] == 4 else LineObs(n, cn))
    return out


def line_meas(o1: LineObs, o2: LineObs, equation: str) -> Measurement:
    """The measurement equation of one line match.

    Parameters
    ----------
    o1, o2 : LineObs
        The match's two sides in the filter's frames (:func:`line_side`).
    equation : {"auto", "eq6", "endpoints1", "endpoints2"}
        "eq6": n1 ~ A^T n2 (eq. 6); "endpoints1": n2^T A q = 0 on the image-1 segment's
        endpoints; "endpoints2": n1^T A^-1 p = 0 on the image-2 segment's; "auto": the
        endpoints of a measured segment where there is one, else eq. 6.

    Returns
    -------
    Measurement
        For :class:`~explorer.kalman.implicit_ekf.ImplicitEKF`.
    """
    if equation == "auto":
        equation = "endpoints1" if o1.seg is not None else ("endpoints2" if o2.seg is not None else "eq6")
    if equation == "eq6":
        return line_measurement(o1.n, o2.n, o1.cov, o2.cov)
    if equation == "endpoints1":
        return endpoint_measurement(o2.n, o1.seg, o2.cov, cov_segment=o1.cov_seg, segment_image=1)
    return endpoint_measurement(o1.n, o2.seg, o1.cov, cov_segment=o2.cov_seg, segment_image=2)
