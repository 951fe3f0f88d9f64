"""Reproduce Tables 1 and 2 of Zhang's review (section 4) on a synthetic calibrated pair
built like the paper's: 512 x 512 images, cameras almost in one plane (both epipoles far
outside the images), 241 matches, noise giving an RMS of about 1 px under the true F,
5 poorly localized points; the true F is the "Calib." row. The anchors (OpenCV, kornia)
are extra rows. Writes docs/benchmarks/zhang_tables.md.

    python benchmarks/zhang_tables.py [--seeds 10] [--samples 50000]

Besides the single pair of the tables, the distances to Calib. are averaged over
``--seeds`` pairs, and the ordering the paper reports is checked on those means.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from explorer.comparison import (  # noqa: E402
    PAPER,
    compare_methods,
    mean_distances,
    ordering_checks,
    table1_markdown,
    table2_markdown,
)
from explorer.synthetic import zhang_like_scene  # noqa: E402

LABELS = {"linear": "linear (f_k = -1)"}
EXTRA = ["linear", "analytic_rank2", "iterative_linear", "ransac", "msac", "lo_ransac"]
ANCHORS = ["opencv_8point", "opencv_lmeds", "opencv_ransac", "opencv_magsac", "kornia_ransac"]
# the robust anchors' thresholds in pixels, as for ours
OPTIONS = {m: {"threshold": 1.5} for m in ["ransac", "msac", "lo_ransac", *ANCHORS[1:]]}


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--samples", type=int, default=50000)
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent.parent / "docs/benchmarks/zhang_tables.md"))
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    s = zhang_like_scene(rng=np.random.default_rng(1996))
    methods = list(PAPER) + EXTRA + ANCHORS
    c = compare_methods(
        s.x1, s.x2, methods, s.image_size, reference=s.F, n_samples=args.samples, rng=0, options=OPTIONS
    )
    label = {**PAPER, **LABELS}
    for r in c.rows:
        r.name = label.get(r.name, r.name)
    c.names = [label.get(n, n) for n in c.names]
    means = mean_distances(args.seeds, min(args.samples, 20000))
    checks = ordering_checks(means)
    text = [
        "# Tables 1 and 2 of Zhang's review, reproduced",
        "",
        f"Command: `python benchmarks/zhang_tables.py --seeds {args.seeds} --samples {args.samples}` "
        f"({time.perf_counter() - t0:.0f} s). Synthetic pair of `explorer.synthetic.zhang_like_scene` "
        "(seed 1996): 512 x 512, both epipoles far outside the images, 241 matches, Gaussian noise of "
        "0.6 px on each coordinate (RMS about 1 px under the true F, as the Calib. row's 0.99), 5 matches "
        "displaced by 6 px. Rows named as in the review (its linear is the eigen analysis on pixel "
        "coordinates); then our other methods and the anchors, whose thresholds are 1.5 px.",
        "",
        "## Table 1: comparison of the methods (ΔF, epipoles and RMS in pixels, time)",
        "",
        table1_markdown(c),
        "",
        f"## Table 2: Laveau distances between the estimates (pixels, N = {args.samples})",
        "",
        table2_markdown(c),
        "",
        f"## The review's conclusions, on the mean distance to Calib. over {args.seeds} pairs",
        "",
        "| method | mean distance to Calib. (px) |",
        "|---|---:|",
        *[f"| {PAPER[m]} | {v:.2f} |" for m, v in means.items()],
        "",
        *[f"- {'holds' if ok else 'FAILS'}: {name}" for name, ok in checks.items()],
        "",
    ]
    Path(args.out).write_text("\n".join(text))
    print("\n".join(text))
    return 0 if all(checks.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
