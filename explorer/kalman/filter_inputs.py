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
    """``a`` as (L, 3) lines or (L, 4) segments in pixels, or None; ``ValueError`` naming ``name``."""
    if a is None:
        return None
    arr = as_lines(a, name)
    if arr.shape[1] == 4 and np.any(np.all(arr[:, :2] == arr[:, 2:], axis=1)):
        raise ValueError(f"{name} contains a segment with coincident endpoints")
    return arr


def line_covs(cov, count, name):
    """``count`` (3, 3) line covariances of a (3, 3) or (count, 3, 3) ``cov``, or None."""
    if cov is None:
        return None
    arr = v.real_array(cov, name, "a (3, 3) or (L, 3, 3) array")
    if arr.shape == (3, 3):
        arr = np.broadcast_to(arr, (count, 3, 3))
    if arr.shape != (count, 3, 3):
        raise ValueError(f"{name} must be (3, 3) or ({count}, 3, 3), got {arr.shape}")
    return [as_covariance(c, name, 3) for c in arr]


def anchors(points, lines):
    """Image points (K, 2) that fix the normalization of one image.

    Its points and segment endpoints, else the feet of the homogeneous lines from the origin.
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
    """(T (3, 3), centre (2,)) of one image: its Hartley transform (identity when
    ``normalize`` is False or fewer than 2 anchors) and the centroid of its anchors."""
    anc = anchors(points, lines)
    centre = anc.mean(axis=0) if len(anc) else np.zeros(2)
    return (hartley_transform(anc) if normalize and len(anc) >= 2 else np.eye(3)), centre


def to_frame(T, x):
    """Points x (N, 2) mapped by the similarity T (3, 3): x' = T x."""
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
    """The measurement of one line match, by ``equation`` ("auto", "eq6", "endpoints1" or
    "endpoints2"; "auto": the endpoints of a measured segment where there is one, else eq. 6)."""
    if equation == "auto":
        equation = "endpoints1" if o1.seg is not None else ("endpoints2" if o2.seg is not None else "eq6")
    if equation == "eq6":
        return line_measurement(o1.n, o2.n, o1.cov, o2.cov)
    if equation == "endpoints1":
        return endpoint_measurement(o2.n, o1.seg, o2.cov, cov_segment=o1.cov_seg, segment_image=1)
    return endpoint_measurement(o1.n, o2.seg, o1.cov, cov_segment=o2.cov_seg, segment_image=2)
