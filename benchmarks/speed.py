"""Speed, side by side with OpenCV and kornia in one run, reported as ratios.

    python benchmarks/speed.py [--repeats 30]

Targets (issue 11): at 1,000 matches with 30 % and 50 % outliers, the default robust F
(``usac``) within 3x of cv2's USAC_MAGSAC (configured as in benchmarks/robust.py), ``lmeds``
and ``ransac`` faster than FM_LMEDS and FM_RANSAC, ``normalized`` under 0.3 ms. Every call is
the public ``explorer.estimate_fundamental`` with its defaults (the degeneracy check and
model selection included) unless a row says otherwise. Medians of ``--repeats`` runs after
a warm-up; this machine is shared and noisy, so only ratios measured in the same run are
meaningful. Writes docs/benchmarks/speed.md.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import cv2  # noqa: E402
import torch  # noqa: E402
from anchors import usac_params  # noqa: E402  (benchmarks/anchors.py)
from kornia.geometry.epipolar import find_fundamental  # noqa: E402

import explorer  # noqa: E402
from explorer.synthetic import random_scene  # noqa: E402

#: Untimed calls of each before a timing (about 30 are needed here after importing cv2).
WARMUP = 30


def paired_ms(ours, anchor, repeats):
    """Medians (ms) of ``ours`` and ``anchor``, called alternately so both see the same
    machine state (this machine is shared: only such paired ratios are meaningful)."""
    for _ in range(WARMUP):  # the first calls after importing cv2 run slower (caches, page faults)
        ours(), anchor()
    a, b = [], []
    for _ in range(repeats):
        for fn, acc in ((ours, a), (anchor, b)):
            t = time.perf_counter()
            fn()
            acc.append(time.perf_counter() - t)
    return 1e3 * float(np.median(a)), 1e3 * float(np.median(b))


def robust_cases(eps: float) -> list:
    """(ours, its time, anchor, its time) rows of the robust defaults at ``eps`` outliers
    (1,000 matches, 0.5 px noise): usac / USAC_MAGSAC, lmeds / FM_LMEDS, ransac / FM_RANSAC."""
    s = random_scene(1000, rng=np.random.default_rng(0), noise=0.5, outlier_fraction=eps)
    x1, x2 = s.x1, s.x2
    est, pct = explorer.estimate_fundamental, f"{round(eps * 100)} % outliers"
    return [
        (
            f"usac (the default), 1000 matches ({pct})",
            lambda: est(x1, x2, rng=0),
            "cv2 USAC_MAGSAC",
            lambda: cv2.findFundamentalMat(x1, x2, usac_params("magsac", 0, 1.0)),
        ),
        (
            f"lmeds, 1000 matches ({pct})",
            lambda: est(x1, x2, "lmeds", rng=0),
            "cv2 FM_LMEDS",
            lambda: cv2.findFundamentalMat(x1, x2, cv2.FM_LMEDS, 1.0, 0.99),
        ),
        (
            f"ransac, 1000 matches ({pct})",
            lambda: est(x1, x2, "ransac", rng=0),
            "cv2 FM_RANSAC",
            lambda: cv2.findFundamentalMat(x1, x2, cv2.FM_RANSAC, 1.0, 0.99),
        ),
    ]


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--out", default=str(Path(__file__).resolve().parent.parent / "docs/benchmarks/speed.md"))
    a = ap.parse_args(argv)
    torch.set_num_threads(1)
    clean = random_scene(1000, rng=np.random.default_rng(1), noise=0.5)
    s = random_scene(1000, rng=np.random.default_rng(0), noise=0.5, outlier_fraction=0.3)
    x1, x2 = s.x1, s.x2
    c1, c2 = clean.x1, clean.x2
    t1, t2 = torch.from_numpy(c1)[None], torch.from_numpy(c2)[None]
    est = explorer.estimate_fundamental
    cases = [*robust_cases(0.3), *robust_cases(0.5)]
    cases += [
        (
            "lmeds, 1000 matches (30 % outliers), no degeneracy check",
            lambda: est(x1, x2, "lmeds", rng=0, degeneracy_check=False),
            "cv2 FM_LMEDS",
            lambda: cv2.findFundamentalMat(x1, x2, cv2.FM_LMEDS),
        ),
        (
            "ransac, 1000 matches (30 % outliers), no degeneracy check",
            lambda: est(x1, x2, "ransac", rng=0, degeneracy_check=False),
            "cv2 FM_RANSAC",
            lambda: cv2.findFundamentalMat(x1, x2, cv2.FM_RANSAC, 1.0, 0.99),
        ),
        (
            "lo_ransac, 1000 matches (30 % outliers), no degeneracy check",
            lambda: est(x1, x2, "lo_ransac", rng=0, degeneracy_check=False),
            "kornia RANSAC('fundamental')",
            lambda: est(x1, x2, "kornia_ransac", rng=0),
        ),
        (
            "normalized, 1000 matches (inliers only)",
            lambda: est(c1, c2, "normalized"),
            "cv2 FM_8POINT",
            lambda: cv2.findFundamentalMat(c1, c2, cv2.FM_8POINT),
        ),
        (
            "normalized, 1000 matches, no degeneracy check",
            lambda: est(c1, c2, "normalized", degeneracy_check=False),
            "cv2 FM_8POINT",
            lambda: cv2.findFundamentalMat(c1, c2, cv2.FM_8POINT),
        ),
        (
            "normalized, 1000 matches, no degeneracy check",
            lambda: est(c1, c2, "normalized", degeneracy_check=False),
            "kornia find_fundamental 8POINT",
            lambda: find_fundamental(t1, t2, method="8POINT"),
        ),
        (
            "nonlinear, 500 matches",
            lambda: est(c1[:500], c2[:500], "nonlinear", degeneracy_check=False),
            "cv2 FM_8POINT (500)",
            lambda: cv2.findFundamentalMat(c1[:500], c2[:500], cv2.FM_8POINT),
        ),
        (
            "gradient, 500 matches",
            lambda: est(c1[:500], c2[:500], "gradient", degeneracy_check=False),
            "cv2 USAC_MAGSAC (500)",
            lambda: cv2.findFundamentalMat(c1[:500], c2[:500], cv2.USAC_MAGSAC, 1.0, 0.99, 1000),
        ),
    ]
    load = os.getloadavg()[0]
    rows = [(n, *paired_ms(f, g, a.repeats), an) for n, f, an, g in cases]
    load = f"{load:.1f} at the start, {os.getloadavg()[0]:.1f} at the end"
    lines = [
        "# Speed, side by side",
        "",
        f"Command: `python benchmarks/speed.py --repeats {a.repeats}`; {platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} cores, load average {load} (other processes' too: only a quiet machine's ratios "
        f"compare with other runs), numpy {np.__version__}, OpenCV {cv2.__version__}, torch {torch.__version__} "
        f"(1 thread). Median of {a.repeats} runs, ours and the anchor called alternately; ratio = ours / anchor "
        "(below 1: we are faster).",
        "",
        "| ours | ms | anchor | ms | ratio |",
        "|---|---:|---|---:|---:|",
        *[f"| {n} | {t:.2f} | {an} | {ta:.2f} | {t / ta:.2f} |" for n, t, ta, an in rows],
        "",
        "Targets (issue 11): usac within 3x of USAC_MAGSAC, lmeds and ransac faster than FM_LMEDS and FM_RANSAC "
        "(30 % and 50 % outliers), normalized under 0.3 ms.",
        "",
    ]
    Path(a.out).write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
