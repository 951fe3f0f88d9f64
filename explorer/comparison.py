"""The review's Table 1 and Table 2 for any set of methods on any matches.

``compare_methods`` runs the chosen estimators (the review's methods and the anchor
libraries) on the same matches and returns, per method, Delta F against a reference, both
epipoles, the RMS point-to-epipolar-line distance and the time (Table 1), and the matrix
of Laveau distances between all of them and the reference (Table 2).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from explorer.fundamental import estimate_fundamental
from explorer.geometry.epipolar import epipole_pixels, epipoles, rms, symmetric_residuals
from explorer.geometry.fundamental.compare import frobenius_difference, fundamental_distance
from explorer.progress import Cancelled, Control


@dataclass
class MethodRow:
    """One row of Table 1. ``F`` is None when the method failed (``reason`` says why)."""

    name: str
    F: np.ndarray | None
    delta_F: float | None  # Frobenius difference to the reference (fraction)
    e1: np.ndarray | None  # epipole in image 1, pixels
    e2: np.ndarray | None  # epipole in image 2, pixels
    rms: float | None  # RMS distance of all the given matches to their epipolar lines, px
    seconds: float
    n_inliers: int = 0
    reason: str = ""


@dataclass
class Comparison:
    """Tables 1 and 2 of :func:`compare_methods`: a :class:`MethodRow` per method, and the
    (M, M) Laveau distances in pixels between the methods (and the reference when given)."""

    rows: list
    names: list  # row/column labels of ``distances`` (the reference first when given)
    distances: np.ndarray  # Laveau distances (pixels), symmetric, NaN-free (-1 where n/a)
    reference: str | None = None
    info: dict = field(default_factory=dict)

    def row(self, name: str) -> MethodRow:
        """The row of the method ``name``."""
        return next(r for r in self.rows if r.name == name)

    def distance(self, a: str, b: str) -> float:
        """The Laveau distance (pixels) between the methods (or reference) ``a`` and ``b``; -1 where n/a."""
        return float(self.distances[self.names.index(a), self.names.index(b)])


def _row(name, F, ref, x1, x2, seconds, n_inliers=0):
    e1, e2 = epipoles(F)
    return MethodRow(
        name,
        F,
        frobenius_difference(F, ref) if ref is not None else None,
        epipole_pixels(e1),
        epipole_pixels(e2),
        rms(symmetric_residuals(F, x1, x2)),
        seconds,
        n_inliers,
    )


def compare_methods(
    x1,
    x2,
    methods,
    image_size,
    *,
    reference=None,
    reference_name="Calib.",
    n_samples=50000,
    rng=0,
    options=None,
    progress=None,
    cancel=None,
) -> Comparison:
    """The review's Tables 1 and 2 for the given methods on the same matches.

    Parameters
    ----------
    x1, x2 : (N, 2) array_like
        Matches in pixels of images 1 and 2.
    methods : sequence of str
        Names of ``explorer.ALL_METHODS``.
    image_size : tuple
        (w, h) of both images, or ((w1, h1), (w2, h2)), pixels, for Laveau's distance.
    reference : (3, 3) array_like, optional
        A ground-truth F (x2^T F x1 = 0); its row comes first, named ``reference_name``.
    reference_name : str
        The name of the reference's row.
    n_samples : int
        Laveau's N (:func:`~explorer.geometry.fundamental.compare.fundamental_distance`).
    rng : None, int or numpy.random.Generator
        Seeds the estimators and the distances.
    options : dict, optional
        {method: {option: value}}.
    progress : callable, optional
        ``progress(done, total)``, called after each method and each distance (the total
        counts both).
    cancel : callable or threading.Event, optional
        Stops between them and inside a distance, raising
        :class:`~explorer.progress.Cancelled` (see :mod:`explorer.progress`).

    Returns
    -------
    Comparison
        A :class:`MethodRow` per method (Delta F, epipoles and RMS in pixels, time), and the
        symmetric Laveau distances in pixels between the methods that succeeded; a distance
        that cannot be measured (epipolar lines that never cross the other image) is -1.
    """
    options = options or {}
    control = Control(progress, cancel, total=len(methods))
    rows = []
    if reference is not None:
        rows.append(_row(reference_name, np.asarray(reference, float), reference, x1, x2, 0.0, len(x1)))
    for k, m in enumerate(methods):
        if control.cancelled():
            raise Cancelled(f"cancelled after {k} of {len(methods)} methods")
        res = estimate_fundamental(x1, x2, m, rng=rng, **options.get(m, {}))
        if res:
            rows.append(_row(m, res.F, reference, x1, x2, res.elapsed, res.n_inliers))
        else:
            rows.append(MethodRow(m, None, None, None, None, None, res.elapsed, 0, res.reason))
        control.step(k + 1)
    ok = [r for r in rows if r.F is not None]
    names = [r.name for r in ok]
    D = np.zeros((len(ok), len(ok)))
    pairs = [(i, j) for i in range(len(ok)) for j in range(i + 1, len(ok))]
    control.total = len(methods) + len(pairs)
    for k, (i, j) in enumerate(pairs):
        try:
            D[i, j] = D[j, i] = fundamental_distance(ok[i].F, ok[j].F, image_size, n_samples, rng=rng, cancel=cancel)
        except ValueError:
            D[i, j] = D[j, i] = -1.0
        control.step(len(methods) + k + 1)
    return Comparison(rows, names, D, reference_name if reference is not None else None)


def table1_markdown(c: Comparison) -> str:
    """Table 1 as Markdown (Delta F in percent, epipoles and RMS in pixels, time in ms)."""
    lines = [
        "| method | ΔF | e (x) | e (y) | e' (x) | e' (y) | RMS | inliers | time (ms) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in c.rows:
        if r.F is None:
            lines.append(f"| {r.name} | failed: {r.reason} |||||||| ")
            continue
        df = f"{100 * r.delta_F:.2f}%" if r.delta_F is not None else ""
        lines.append(
            f"| {r.name} | {df} | {r.e1[0]:.1f} | {r.e1[1]:.1f} | {r.e2[0]:.1f} | {r.e2[1]:.1f} | "
            f"{r.rms:.3f} | {r.n_inliers} | {1e3 * r.seconds:.1f} |"
        )
    return "\n".join(lines)


def table2_markdown(c: Comparison) -> str:
    """Table 2 as Markdown: the upper triangle of Laveau distances in pixels."""
    n = c.names
    lines = ["| | " + " | ".join(n[1:]) + " |", "|---" * len(n) + "|"]
    for i in range(len(n) - 1):
        cells = ["" if j <= i else f"{c.distances[i, j]:.2f}" for j in range(1, len(n))]
        lines.append(f"| {n[i]} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


# ------------------------------------------------ the review's section 4.1 (Tables 1 and 2)
#: The review's rows of Tables 1 and 2, in its order, with its names.
PAPER = {
    "eigen": "linear (eigen)",
    "normalized": "normal.",
    "nonlinear": "nonlinear",
    "gradient": "gradient",
    "m_estimator": "M-estim.",
    "reprojection": "reproj.",
    "lmeds": "LMedS",
}

NON_ROBUST = ("eigen", "normalized", "nonlinear", "gradient", "reprojection")


def ordering_checks(d):
    """The review's conclusions (section 4.1) as {check: bool} on the mean distances to Calib.
    ``d`` ({method of :data:`PAPER`: distance}, from :func:`mean_distances`)."""
    return {
        "linear far worst (> 3x normal.)": d["eigen"] > 3 * d["normalized"],
        "normal. better than linear": d["normalized"] < d["eigen"],
        "nonlinear ~ gradient ~ reproj. (within 10 %)": max(d["nonlinear"], d["gradient"], d["reprojection"])
        < 1.1 * min(d["nonlinear"], d["gradient"], d["reprojection"]),
        "M-estim. best of the non-robust and normal.": d["m_estimator"] < min(d[m] for m in NON_ROBUST),
        "LMedS best of the non-robust and normal.": d["lmeds"] < min(d[m] for m in NON_ROBUST),
    }


def mean_distances(seeds: int, samples: int) -> dict:
    """Mean Laveau distance to Calib. (the true F) of every method of :data:`PAPER` over
    ``seeds`` pairs built like the review's (``explorer.synthetic.zhang_like_scene``, seeds
    0..seeds-1), each distance from ``samples`` points (review section 4.1)."""
    from explorer.synthetic import zhang_like_scene

    acc = {}
    for seed in range(seeds):
        s = zhang_like_scene(rng=np.random.default_rng(seed))
        c = compare_methods(s.x1, s.x2, list(PAPER), s.image_size, reference=s.F, n_samples=samples, rng=seed)
        for m in PAPER:
            acc.setdefault(m, []).append(c.distance("Calib.", m))
    return {m: float(np.mean(v)) for m, v in acc.items()}
