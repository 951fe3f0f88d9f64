"""Measures that compare two fundamental matrices (review section 4 and 4.1)."""

from __future__ import annotations

import numpy as np

from explorer import _validate as v
from explorer.geometry.epipolar import rms, symmetric_residuals
from explorer.geometry.homogeneous import normalize_matrix
from explorer.progress import Control


def frobenius_difference(F1, F2) -> float:
    """Delta F of Table 1: || F1 - F2 || of the unit-norm matrices, the sign that makes it
    smallest (a fraction; x100 for the table's percent)."""
    A = normalize_matrix(v.as_matrix3(F1, "F1"))
    B = normalize_matrix(v.as_matrix3(F2, "F2"))
    return float(min(np.linalg.norm(A - B), np.linalg.norm(A + B)))


def epipolar_rms(F, x1, x2) -> float:
    """RMS distance (pixels) of the matches to their epipolar lines in both images."""
    x1, x2 = v.as_matches(x1, x2, min_count=1)
    return rms(symmetric_residuals(v.as_matrix3(F, "F"), x1, x2))


def _clip_lines(lines, w, h):
    """Parameter interval [t0, t1] of each line (a, b, c) inside [0, w-1] x [0, h-1],
    written p(t) = p0 + t d with p0 the foot of the origin and d = (-b, a) / |(a, b)|.
    Returns (p0, d, t0, t1, ok)."""
    n = np.hypot(lines[:, 0], lines[:, 1])
    ok = n > 0
    n = np.where(ok, n, 1.0)
    t0 = np.full(len(lines), -np.inf)
    t1 = np.full(len(lines), np.inf)
    with np.errstate(all="ignore"):  # a line nearly at infinity overflows: not inside (ok False)
        a, b, c = lines[:, 0] / n, lines[:, 1] / n, lines[:, 2] / n
        p0 = np.stack([-a * c, -b * c], axis=1)
        d = np.stack([-b, a], axis=1)
        for k, hi in ((0, w - 1.0), (1, h - 1.0)):
            dk, pk = d[:, k], p0[:, k]
            par = np.abs(dk) < 1e-15
            ok &= ~par | ((pk >= 0) & (pk <= hi))
            ta, tb = (0.0 - pk) / dk, (hi - pk) / dk
            lo_k, hi_k = np.where(par, -np.inf, np.minimum(ta, tb)), np.where(par, np.inf, np.maximum(ta, tb))
            t0, t1 = np.maximum(t0, lo_k), np.minimum(t1, hi_k)
    ok &= np.isfinite(p0).all(axis=1) & np.isfinite(t0) & np.isfinite(t1)
    return p0, d, t0, t1, ok & (t1 > t0)


def _point_line_distance(p, lines):
    return np.abs(np.einsum("ij,ij->i", lines[:, :2], p) + lines[:, 2]) / np.maximum(
        np.hypot(lines[:, 0], lines[:, 1]), 1e-300
    )


#: Most points drawn at once by :func:`fundamental_distance` (memory bounded for any N).
DRAW_CHUNK = 2**18
#: Most samples ``n_samples`` of :func:`fundamental_distance` (per role; 50,000 by default).
MAX_DISTANCE_SAMPLES = 10_000_000


def _one_role(Fa, Fb, size1, size2, n, rng, control, done0, max_draws):
    """Steps 1-6 with Fa drawing the epipolar lines, n valid samples: (n, 2) distances."""
    out, have, draws = [], 0, 0
    while have < n:
        m = min(max(1024, 2 * (n - have)), DRAW_CHUNK)
        draws += m
        if draws > max_draws:
            return None
        pts = rng.uniform([0.0, 0.0], [size1[0] - 1.0, size1[1] - 1.0], (m, 2))  # step 1
        ph = np.concatenate([pts, np.ones((m, 1))], axis=1)
        lines = ph @ Fa.T  # step 2: epipolar lines in image 2 under Fa
        p0, d, t0, t1, ok = _clip_lines(lines, *size2)  # step 3
        pts, ph, p0, d, t0, t1 = pts[ok], ph[ok], p0[ok], d[ok], t0[ok], t1[ok]
        t = t0 + rng.random(len(t0)) * (t1 - t0)  # step 4: m' uniform on the visible line
        q = p0 + t[:, None] * d
        qh = np.concatenate([q, np.ones((len(q), 1))], axis=1)
        d2 = _point_line_distance(q, ph @ Fb.T)  # step 5: m' to Fb m
        d1 = _point_line_distance(pts, qh @ Fb)  # step 6: m to Fb^T m'
        out.append(np.stack([d1, d2], axis=1))
        have += len(q)
        control.step(done0 + min(have, n))
    return np.concatenate(out)[:n]


def fundamental_distance(F1, F2, image_size, n_samples: int = 50000, rng=None, *, progress=None, cancel=None) -> float:
    """Laveau's distance between two fundamental matrices (review 4.1, steps 1-9), pixels.

    Parameters
    ----------
    F1, F2 : (3, 3) array_like
        Fundamental matrices, x2^T F x1 = 0 (any scale, rank >= 2).
    image_size : tuple
        (width, height) of both images, or ((w1, h1), (w2, h2)). Points are drawn in
        [0, w-1] x [0, h-1] (pixel centres; origin at the top-left pixel).
    n_samples : int
        N of step 8, for each of the two roles (F1 drawing, then F2 drawing); at most
        ``MAX_DISTANCE_SAMPLES`` (drawn in chunks: memory 16 bytes a sample).
    rng : None, int or numpy.random.Generator
        The two roles use two streams spawned from it and assigned in a canonical order of
        (F1, F2), so the result is exactly symmetric for a given seed.
    progress, cancel : callable, optional
        See :mod:`explorer.progress`.

    Returns
    -------
    float
        The mean of the 4 N distances d1, d1', d2, d2' (step 9), pixels.

    Raises
    ------
    ValueError
        When the epipolar lines of one matrix essentially never cross the other image, or
        for a malformed argument.
    """
    A = normalize_matrix(v.as_matrix3(F1, "F1"))
    B = normalize_matrix(v.as_matrix3(F2, "F2"))
    if np.linalg.matrix_rank(A) < 2 or np.linalg.matrix_rank(B) < 2:
        raise ValueError("F1 and F2 must have rank >= 2")
    size = tuple(image_size)
    if len(size) == 2 and np.ndim(size[0]) == 1:
        size1, size2 = v.image_size(size[0]), v.image_size(size[1])
    else:
        size1 = size2 = v.image_size(size)
    v.count(n_samples, "n_samples", cap=MAX_DISTANCE_SAMPLES, what="samples")
    if isinstance(rng, np.random.Generator):
        streams = rng.spawn(2)
    else:
        streams = [np.random.default_rng(s) for s in np.random.SeedSequence(rng).spawn(2)]
    swap = A.tobytes() > B.tobytes()
    first, second = (B, A) if swap else (A, B)
    control = Control(progress, cancel, total=2 * n_samples)
    max_draws = 200 * n_samples + 100000
    r1 = _one_role(first, second, size1, size2, n_samples, streams[0], control, 0, max_draws)
    r2 = _one_role(second, first, size1, size2, n_samples, streams[1], control, n_samples, max_draws)
    if r1 is None or r2 is None:
        which = "F1" if (r1 is None) != swap else "F2"
        raise ValueError(f"the epipolar lines of {which} almost never cross the second image ({size2})")
    return float((r1.mean() + r2.mean()) / 2.0)
