"""Triangulation (review A.3): accuracy of every method against the truth, and speed beside OpenCV.

    python benchmarks/reconstruction.py [--points 1000] [--repeats 20]

On seeded random scenes (explorer.synthetic.random_scene, 640 x 480, f = 600) with Gaussian
pixel noise sigma, each method of ``explorer.TRIANGULATION_METHODS`` triangulates the noisy
matches with the true cameras; reported: the image RMS (the reprojection error the method
minimizes or not) and the median 3D error relative to the scene's median depth. The OpenCV anchor is
cv2.correctMatches + cv2.triangulatePoints (the same optimal correction, then the linear
method). Timings are medians of paired runs (ours and the anchor alternately), reported as
ratios: this machine is shared and noisy. Also the point covariances' calibration: the
fraction of true points inside their predicted 95 % ellipsoid. Writes
docs/benchmarks/reconstruction.md.
"""

from __future__ import annotations

import argparse
import platform
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import cv2  # noqa: E402
from speed import paired_ms  # noqa: E402

from explorer.reconstruction import TRIANGULATION_METHODS, triangulate  # noqa: E402
from explorer.reconstruction.uncertainty import point_covariances  # noqa: E402
from explorer.synthetic import random_scene  # noqa: E402


def _cameras(s):
    return s.K1 @ np.eye(3, 4), s.K2 @ np.c_[s.R, s.t]


def _opencv(P1, P2, F, x1, x2):
    a, b = cv2.correctMatches(F, x1[None], x2[None])
    X = cv2.triangulatePoints(P1, P2, a[0].T, b[0].T).T
    return X[:, :3] / X[:, 3:]


def accuracy_rows(n, noises, seeds=5):
    rows = []
    for sigma in noises:
        acc = {m: [[], []] for m in [*TRIANGULATION_METHODS, "opencv"]}
        inside = []
        for seed in range(seeds):
            s = random_scene(n, rng=np.random.default_rng(seed), noise=sigma)
            P1, P2 = _cameras(s)
            depth = np.median(s.X[:, 2])
            for m in TRIANGULATION_METHODS:
                t = triangulate(P1, P2, s.x1, s.x2, m)
                acc[m][0].append(np.sqrt(np.mean(t.reprojection_errors**2)))
                acc[m][1].append(_space_error(t.points, s.X, depth))
            X = _opencv(P1, P2, s.F, s.x1, s.x2)
            err = np.r_[_reproj(P1, X, s.x1), _reproj(P2, X, s.x2)]
            acc["opencv"][0].append(np.sqrt(np.mean(err**2)))
            acc["opencv"][1].append(_space_error(X, s.X, depth))
            t = triangulate(P1, P2, s.x1, s.x2, "optimal")
            C = point_covariances(P1, P2, t.points, sigma)
            d = t.points - s.X
            inside.append(np.mean(np.einsum("ni,nij,nj->n", d, np.linalg.inv(C), d) <= 7.8147))
        for m, (img, space) in acc.items():
            rows.append((sigma, m, float(np.mean(img)), float(np.mean(space))))
        rows.append((sigma, "95 % ellipsoids hold the truth", float(np.mean(inside)), float("nan")))
    return rows


def _space_error(X, truth, depth):
    """Median 3D error relative to the depth (points near the baseline make RMS meaningless)."""
    return float(np.median(np.linalg.norm(X - truth, axis=1)) / depth)


def _reproj(P, X, x):
    h = np.c_[X, np.ones(len(X))] @ P.T
    return np.linalg.norm(h[:, :2] / h[:, 2:] - x, axis=1)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--points", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent.parent / "docs/benchmarks/reconstruction.md"))
    a = ap.parse_args(argv)
    lines = [
        "# Triangulation: accuracy and speed (`python benchmarks/reconstruction.py`)",
        "",
        f"Machine: {platform.processor() or platform.machine()}, numpy {np.__version__}, OpenCV {cv2.__version__}.",
        "",
        f"## Accuracy (true cameras, noisy matches, 5 seeded scenes of {a.points} points)",
        "",
        "| sigma (px) | method | image RMS (px) | median 3D error / depth |",
        "| --- | --- | --- | --- |",
    ]
    for sigma, m, img, space in accuracy_rows(a.points, (0.5, 2.0)):
        if np.isnan(space):
            lines.append(f"| {sigma} | {m} | {img:.3f} (fraction) | |")
        else:
            lines.append(f"| {sigma} | {m} | {img:.4f} | {space:.2e} |")
    s = random_scene(a.points, rng=np.random.default_rng(7), noise=0.5)
    P1, P2 = _cameras(s)
    lines += [
        "",
        f"## Speed ({a.points} matches, medians of {a.repeats} paired runs)",
        "",
        "| ours | ms | anchor | ms | ratio |",
        "| --- | --- | --- | --- | --- |",
    ]
    anchor = lambda: _opencv(P1, P2, s.F, s.x1, s.x2)  # noqa: E731
    for m in TRIANGULATION_METHODS:
        ours, theirs = paired_ms(lambda m=m: triangulate(P1, P2, s.x1, s.x2, m), anchor, a.repeats)
        lines.append(
            f"| {m} | {ours:.2f} | cv2 correctMatches + triangulatePoints | {theirs:.2f} | {ours / theirs:.2f} |"
        )
    Path(a.out).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
