"""Speed, side by side with OpenCV and kornia in one run, reported as ratios.

    python benchmarks/speed.py [--repeats 30]

Targets of the issue: ``lmeds`` (163 subsamples) on 1,000 matches within 2x of
cv2's FM_LMEDS; ``normalized`` on 1,000 matches under 1 ms; ``nonlinear`` on 500 matches
under 20 ms. Medians of ``--repeats`` runs after a warm-up; this machine is shared and
noisy, so only ratios measured in the same run are meaningful. Writes docs/benchmarks/speed.md.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import cv2  # noqa: E402
import torch  # noqa: E402
from kornia.geometry.epipolar import find_fundamental  # noqa: E402

import explorer  # noqa: E402
from explorer.synthetic import random_scene  # noqa: E402


def median_ms(fn, repeats):
    fn()
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return 1e3 * float(np.median(ts))


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent.parent / "docs/benchmarks/speed.md"))
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    s = random_scene(1000, rng=np.random.default_rng(0), noise=0.5, outlier_fraction=0.3)
    clean = random_scene(1000, rng=np.random.default_rng(1), noise=0.5)
    x1, x2 = s.x1, s.x2
    c1, c2 = clean.x1, clean.x2
    t1, t2 = torch.from_numpy(c1)[None], torch.from_numpy(c2)[None]
    est = explorer.estimate_fundamental
    rows = [
        (
            "lmeds, 163 subsamples, 1000 matches (30 % outliers)",
            median_ms(lambda: est(x1, x2, "lmeds", rng=0, degeneracy_check=False), a.repeats),
            "cv2 FM_LMEDS",
            median_ms(lambda: cv2.findFundamentalMat(x1, x2, cv2.FM_LMEDS), a.repeats),
        ),
        (
            "lmeds, same, with the degeneracy check",
            median_ms(lambda: est(x1, x2, "lmeds", rng=0), a.repeats),
            "cv2 FM_LMEDS",
            median_ms(lambda: cv2.findFundamentalMat(x1, x2, cv2.FM_LMEDS), a.repeats),
        ),
        (
            "ransac, 1000 matches (30 % outliers), threshold 1 px",
            median_ms(lambda: est(x1, x2, "ransac", rng=0, degeneracy_check=False), a.repeats),
            "cv2 FM_RANSAC",
            median_ms(lambda: cv2.findFundamentalMat(x1, x2, cv2.FM_RANSAC, 1.0, 0.99), a.repeats),
        ),
        (
            "lo_ransac, same",
            median_ms(lambda: est(x1, x2, "lo_ransac", rng=0, degeneracy_check=False), a.repeats),
            "kornia RANSAC('fundamental')",
            median_ms(lambda: est(x1, x2, "kornia_ransac", rng=0), max(3, a.repeats // 5)),
        ),
        (
            "normalized, 1000 matches",
            median_ms(lambda: est(c1, c2, "normalized", degeneracy_check=False), a.repeats),
            "cv2 FM_8POINT",
            median_ms(lambda: cv2.findFundamentalMat(c1, c2, cv2.FM_8POINT), a.repeats),
        ),
        (
            "normalized, 1000 matches",
            median_ms(lambda: est(c1, c2, "normalized", degeneracy_check=False), a.repeats),
            "kornia find_fundamental 8POINT",
            median_ms(lambda: find_fundamental(t1, t2, method="8POINT"), a.repeats),
        ),
        (
            "nonlinear, 500 matches",
            median_ms(lambda: est(c1[:500], c2[:500], "nonlinear", degeneracy_check=False), a.repeats),
            "cv2 FM_8POINT (500)",
            median_ms(lambda: cv2.findFundamentalMat(c1[:500], c2[:500], cv2.FM_8POINT), a.repeats),
        ),
        (
            "gradient, 500 matches",
            median_ms(lambda: est(c1[:500], c2[:500], "gradient", degeneracy_check=False), a.repeats),
            "cv2 USAC_MAGSAC (500)",
            median_ms(lambda: cv2.findFundamentalMat(c1[:500], c2[:500], cv2.USAC_MAGSAC, 1.0, 0.99, 1000), a.repeats),
        ),
    ]
    lines = [
        "# Speed, side by side",
        "",
        f"Command: `python benchmarks/speed.py --repeats {a.repeats}`; {platform.processor() or platform.machine()}, "
        f"numpy {np.__version__}, OpenCV {cv2.__version__}, torch {torch.__version__} (1 thread). Median of "
        f"{a.repeats} runs; ratio = ours / anchor (below 1: we are faster).",
        "",
        "| ours | ms | anchor | ms | ratio |",
        "|---|---:|---|---:|---:|",
        *[f"| {n} | {t:.2f} | {an} | {ta:.2f} | {t / ta:.2f} |" for n, t, an, ta in rows],
        "",
        "Targets: lmeds within 2x of FM_LMEDS (first row), normalized under 1 ms, nonlinear under 20 ms.",
        "",
    ]
    Path(a.out).write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
