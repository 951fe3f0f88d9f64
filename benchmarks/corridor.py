"""Every method on a real pair: the Oxford corridor (sample_pairs/corridor).

    python benchmarks/corridor.py [--seeds 10]

Estimate F from the 93 tentative (label-0) matches; score the RMS symmetric epipolar
distance on the 13 hand-annotated (label-1) correspondences, which no method sees. Robust
methods are run with ``--seeds`` seeds: mean, min and max. Writes docs/benchmarks/corridor.md.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import explorer  # noqa: E402
from explorer.geometry.epipolar import rms, symmetric_residuals  # noqa: E402

RANDOM = {"lmeds", "ransac", "msac", "lo_ransac", "opencv_lmeds", "opencv_ransac", "opencv_magsac", "kornia_ransac"}
OPTIONS = {m: {"threshold": 1.5} for m in RANDOM - {"lmeds"}}


def run(seeds):
    pair = explorer.load_pair("corridor")
    x1, x2 = pair.matches(0)
    g1, g2 = pair.matches(1)
    rows = []
    for m in explorer.ALL_METHODS:
        scores, inl, ms, reason = [], [], [], ""
        for seed in range(seeds if m in RANDOM else 1):
            r = explorer.estimate_fundamental(x1, x2, m, rng=seed, **OPTIONS.get(m, {}))
            if not r:
                reason = r.reason
                continue
            scores.append(rms(symmetric_residuals(r.F, g1, g2)))
            inl.append(r.n_inliers)
            ms.append(1e3 * r.elapsed)
        rows.append((m, scores, inl, ms, reason))
    return pair, len(x1), len(g1), rows


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent.parent / "docs/benchmarks/corridor.md"))
    a = ap.parse_args(argv)
    pair, n, ng, rows = run(a.seeds)
    lines = [
        "# Every estimator on the corridor pair",
        "",
        f"Command: `python benchmarks/corridor.py --seeds {a.seeds}`. F from the {n} tentative matches "
        f"(label 0); score: RMS symmetric epipolar distance (pixels) on the {ng} hand-annotated "
        f"correspondences (label 1). Methods that sample ran with seeds 0..{a.seeds - 1} (mean [min, max]); "
        "thresholds 1.5 px for RANSAC-type methods.",
        "",
        "| method | RMS on hand-annotated (px) | inliers | time (ms) |",
        "|---|---:|---:|---:|",
    ]
    for m, s, inl, ms, reason in rows:
        if not s:
            lines.append(f"| {m} | failed: {reason} | | |")
            continue
        spread = f" [{min(s):.3f}, {max(s):.3f}]" if len(s) > 1 else ""
        lines.append(f"| {m} | {np.mean(s):.3f}{spread} | {np.mean(inl):.0f} | {np.mean(ms):.1f} |")
    lines.append("")
    Path(a.out).write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
