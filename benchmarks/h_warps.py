"""H cases with real matching noise and an exact ground truth: real images under known warps.

The whiteboard is the only real H pair with hand-annotated points (8 of them), and the
AdelaideRMF planes are scored on their own noisy labelled matches (a proxy that rewards a
least-squares fit of those matches). These cases add a real detector's noise and a real
matcher's outliers with a ground truth that is exact: the first image of every real pair on
disk (../shared/datasets, the whiteboard left out, at most 1,024 px a side), warped by a
random homography H_true (the four corners moved by up to ``strength`` of the image's size,
then a rotation of up to 30 degrees and a scale of exp(+-0.3) about the centre — viewpoint
changes of the kind of the homogr set), with Gaussian pixel noise of 3 grey levels; matched by
the package's default SIFT matcher (explorer.matching.match_points). Each case is fixed (the
seed of benchmarks/robust.py varies the estimators only); the score is the RMS transfer
error under the estimate, against H_true, of a 20 x 20 grid of image 1 (5-95 % of its size):
its points inside the convex hull of the true inliers (within 3 px of H_true: where the data
determine an H, as a real pair's hand-annotated points lie on the matched plane) whose true
image lies inside image 2.

    python benchmarks/h_warps.py     # prints the cases: matches, share within 3 px, median error
"""

from __future__ import annotations

import functools
import sys
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT.parent / "shared" / "datasets"
sys.path.insert(0, str(ROOT))

from explorer.matching import match_points  # noqa: E402

#: Warps per image, the largest corner move (a share of the image's size), pixel noise (grey levels).
WARPS, STRENGTH, PIXEL_NOISE, MAX_SIDE = 2, (0.15, 0.35), 3.0, 1024
#: The warps' random stream (another value: a fresh set of cases, to check a result on data not seen).
SEED = 40_000
#: The score's grid (GRID x GRID over image 1) and the true inliers' largest error (px), whose hull it fills.
GRID, INLIER = 20, 3.0
#: A case needs this many true inliers (a warp that SIFT cannot match is left out).
MIN_INLIERS = 8


def images() -> list[Path]:
    """The first image of every real pair on disk, the whiteboard left out, and fountain1."""
    found = sorted(p for pat in ("*/*A.*", "*/*/*A.*") for p in DATA.glob(pat) if "WhiteBoard" not in p.name)
    return found + [DATA / "fountain" / "fountain1.jpg"]


def gray(path: Path) -> np.ndarray:
    """The image in grey levels, at most MAX_SIDE pixels a side (area-averaged)."""
    im = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    s = MAX_SIDE / max(im.shape)
    return cv2.resize(im, None, fx=s, fy=s, interpolation=cv2.INTER_AREA) if s < 1 else im


def random_warp(shape, rng) -> np.ndarray:
    """A homography (3, 3) of the image's corners moved by up to a random share in STRENGTH of
    its size, rotated by up to 30 degrees and scaled by exp(+-0.3) about its centre; the moved
    corners stay a convex quadrilateral (the orientation kept)."""
    h, w = shape
    c = np.array([[0, 0], [w - 1, 0], [w - 1, h - 1], [0, h - 1]], float)
    centre = c.mean(axis=0)
    strength = rng.uniform(*STRENGTH)
    while True:
        a, s = np.deg2rad(rng.uniform(-30, 30)), np.exp(rng.uniform(-0.3, 0.3))
        rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        q = (c + rng.uniform(-strength, strength, (4, 2)) * [w, h] - centre) @ rot.T * s + centre
        if cv2.isContourConvex(q.astype(np.float32)):
            return cv2.getPerspectiveTransform(c.astype(np.float32), q.astype(np.float32))


def transfer(H, x):
    y = np.c_[x, np.ones(len(x))] @ H.T
    return y[:, :2] / y[:, 2:]


def grid(H, shape, x1, x2):
    """(g1, g2): the GRID x GRID points of image 1 (5-95 % of its size) inside the convex hull
    of the matches x1 that H maps within INLIER px of x2 (where the data determine an H: the
    hand-annotated points of a real pair lie on the matched plane too), whose image under H
    lies inside image 2 (the same size); and those images."""
    h, w = shape
    u, v = np.meshgrid(np.linspace(0.05, 0.95, GRID) * (w - 1), np.linspace(0.05, 0.95, GRID) * (h - 1))
    g1 = np.c_[u.ravel(), v.ravel()]
    g2 = transfer(H, g1)
    hull = cv2.convexHull(x1[np.linalg.norm(transfer(H, x1) - x2, axis=1) < INLIER].astype(np.float32))
    within = np.array([cv2.pointPolygonTest(hull, (float(a), float(b)), False) >= 0 for a, b in g1])
    inside = within & (g2[:, 0] >= 0) & (g2[:, 0] <= w - 1) & (g2[:, 1] >= 0) & (g2[:, 1] <= h - 1)
    return g1[inside], g2[inside]


@functools.cache
def warp_cases() -> tuple:
    """((name, x1, x2, g1, g2), ...): every image's WARPS warped copies, matched (x: (N, 2)
    pixels) and their grid (g) to score on; computed once a process (about 15 s)."""
    out = []
    for i, path in enumerate(images()):
        im = gray(path)
        for j in range(WARPS):
            rng = np.random.default_rng((SEED, i, j))
            H = random_warp(im.shape, rng)
            im2 = cv2.warpPerspective(im, H, (im.shape[1], im.shape[0]), flags=cv2.INTER_LINEAR)
            im2 = np.clip(im2 + rng.normal(0.0, PIXEL_NOISE, im2.shape), 0, 255).astype(np.uint8)
            m = match_points(im, im2)
            if np.count_nonzero(np.linalg.norm(transfer(H, m.x1) - m.x2, axis=1) < INLIER) < MIN_INLIERS:
                continue  # no H is determined: nothing to score (none in the default set)
            out.append((f"{path.stem}/{j}", m.x1, m.x2, *grid(H, im.shape, m.x1, m.x2), H))
    return tuple(c[:5] for c in out), tuple(c[5] for c in out)


def main():
    cases, truths = warp_cases()
    print("| case | matches | within 3 px | median error (px) | grid points |")
    print("| --- | --- | --- | --- | --- |")
    for (name, x1, x2, g1, _), H in zip(cases, truths, strict=True):
        e = np.linalg.norm(transfer(H, x1) - x2, axis=1)
        print(f"| {name} | {len(x1)} | {np.mean(e < 3):.2f} | {np.median(e):.2f} | {len(g1)} |")


if __name__ == "__main__":
    main()
