"""Fig. 5 of Faugeras & Lustman (1988), section 8.2: stability of the decomposition of a noisy A.

    python benchmarks/stability_fig5.py [--noise 1e-3] [--draws 200] [--step 2]

The experiment is :func:`explorer.planar.stability.fig5_sweep` (its docstring gives the setup:
a frontal plane, R = 30 degrees about the vertical, t = 0.5 (cos phi, 0, sin phi), uniform
noise on the entries of A, decomposition and pruning with 6 plane points, the remaining
candidate closest to the truth). The two peaks must fall where t is parallel to R n
(Proposition 6: a double singular value): the script checks it and exits with status 1
otherwise.

phi spans [0, 360): t and -t are two different translations along the same line, and the
two peaks are the two directions of that line (t = +-|t| R n / |R n|: d2 = d3 at one,
d1 = d2 at the other). On [0, 180] only one of them appears.

Writes docs/benchmarks/fig5_stability.png and docs/benchmarks/fig5_stability.md.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from explorer.figures import fig5_figure  # noqa: E402
from explorer.planar.stability import fig5_sweep  # noqa: E402


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--noise", type=float, default=1e-3)
    ap.add_argument("--draws", type=int, default=200)
    ap.add_argument("--step", type=float, default=2.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=str(ROOT / "docs/benchmarks"))
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    res = fig5_sweep(np.arange(0.0, 360.0, a.step), noise=a.noise, draws=a.draws, rng=np.random.default_rng(a.seed))
    elapsed = time.perf_counter() - t0
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    fig5_figure(res).savefig(out / "fig5_stability.png", dpi=120)
    _report(a, res, elapsed, out / "fig5_stability.md")
    for (p, e), q in zip(res.peaks, res.predicted, strict=True):
        print(f"peak at phi = {p:.1f} deg (mean error {e:.3f} deg); t parallel to R n at {q:.1f} deg")
    print(f"{'OK' if res.ok else 'FAILED'}: peaks {'at' if res.ok else 'not at'} t || R n ({elapsed:.1f} s)")
    return 0 if res.ok else 1


def _report(a, res, elapsed, path):
    lines = [
        "# Fig. 5: stability of the decomposition (Faugeras & Lustman 1988, section 8.2)",
        "",
        f"Command: `python benchmarks/stability_fig5.py --noise {a.noise:g} --draws {a.draws} --step {a.step:g}`"
        f" (seed {a.seed}, {elapsed:.1f} s).",
        "",
        "Setup: frontal plane Z1 = 1, i.e. n = (0, 0, -1) pointing towards camera 1 and d = -1 in",
        "n^T X1 = d (the paper's orientation c <= 0 makes d negative); R = 30 degrees about the",
        "vertical y axis; t = 0.5 (cos phi, 0, sin phi) in camera 2's frame (X2 = R X1 + t). A = d R + t n^T",
        f"at unit Frobenius norm plus uniform noise in [-{a.noise:g}, {a.noise:g}] on every entry; decomposition",
        "(section 4), pruning with 6 plane points (Propositions 4, 5), the remaining candidate closest",
        "to the truth; error on the rotation angle |angle(R) - 30 deg|, mean over the draws.",
        "",
        "![Fig. 5](fig5_stability.png)",
        "",
        "| | phi (deg) | mean angle error (deg) |",
        "|---|---|---|",
    ]
    for k, ((p, e), q) in enumerate(zip(res.peaks, res.predicted, strict=True)):
        lines.append(f"| peak {k + 1} (t ∥ R n predicted at {q:.1f}) | {p:.1f} | {e:.3f} |")
    lines += [
        f"| median, >= 45 deg from both peaks | | {res.far_median(45.0):.3f} |",
        "",
        f"Check: {'the two peaks fall' if res.ok else 'FAILED, the peaks do not fall'} within {res.tolerance:g} deg of",
        "the directions where t is parallel to R n (the double singular value of Proposition 6).",
        "phi spans [0, 360): the two peaks are the two directions t = +-|t| R n / |R n| of one line",
        "(d2 = d3 at the first, d1 = d2 at the second); a sweep over [0, 180] holds only the first.",
        "",
    ]
    path.write_text("\n".join(lines))


if __name__ == "__main__":
    sys.exit(main())
