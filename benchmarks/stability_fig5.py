"""Fig. 5 of Faugeras & Lustman (1988), section 8.2: stability of the decomposition of a noisy A.

    python benchmarks/stability_fig5.py [--noise 1e-3] [--draws 200] [--step 2]

A frontal plane Z1 = 1 (n = (0, 0, -1) pointing towards camera 1, so n^T X1 = d with d = -1:
the paper's orientation c <= 0 makes d negative), camera 2 rotated 30 degrees about the
vertical (y) axis and translated by |t| = 0.5 in the horizontal (x, z) plane in direction
phi: t = 0.5 (cos phi, 0, sin phi) (camera 2's frame, X2 = R X1 + t). For each phi, A =
d R + t n^T is scaled to unit Frobenius norm, uniform noise in [-noise, noise] is added to
each entry, A is decomposed and pruned with 6 plane points (Propositions 4 and 5), and the
remaining candidate closest to the truth gives the error on the rotation angle
|angle(R) - 30 deg|, averaged over the draws (seeded). The two peaks must fall where t is
parallel to R n (Proposition 6: a double singular value): the script checks it and exits
with status 1 otherwise.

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
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from explorer.geometry.homogeneous import normalize_matrix  # noqa: E402
from explorer.planar.decomposition import (  # noqa: E402
    compose_homography,
    decompose_homography,
    prune,
    rotation_angle_deg,
)
from explorer.synthetic.scenes import rotation  # noqa: E402

ANGLE = 30.0
T_NORM = 0.5
N = np.array([0.0, 0.0, -1.0])
D = -1.0


def errors_at(phi_deg, noise, draws, rng, m1):
    """Mean errors (angle error, geodesic error) in degrees over ``draws`` noisy A."""
    R = rotation([0.0, 1.0, 0.0], np.radians(ANGLE))
    p = np.radians(phi_deg)
    t = T_NORM * np.array([np.cos(p), 0.0, np.sin(p)])
    A = normalize_matrix(compose_homography(R, t, N, D))
    out = []
    for _ in range(draws):
        dec = decompose_homography(A + rng.uniform(-noise, noise, (3, 3)))
        cands = prune(dec, m1).remaining or dec.candidates
        best = min(cands, key=lambda c: rotation_angle_deg(c.R.T @ R))
        out.append((abs(rotation_angle_deg(best.R) - ANGLE), rotation_angle_deg(best.R.T @ R)))
    return np.mean(out, axis=0)


def predicted_peaks():
    """phi (degrees, [0, 360)) where t is parallel to R n."""
    Rn = rotation([0.0, 1.0, 0.0], np.radians(ANGLE)) @ N
    a = np.degrees(np.arctan2(Rn[2], Rn[0])) % 360.0
    return sorted([a, (a + 180.0) % 360.0])


def find_peaks(phis, err):
    """The global maximum and the largest value more than 90 degrees (circularly) away."""
    i = int(np.argmax(err))
    far = np.abs((phis - phis[i] + 180.0) % 360.0 - 180.0) > 90.0
    j = int(np.flatnonzero(far)[np.argmax(err[far])])
    return sorted([(phis[i], err[i]), (phis[j], err[j])])


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--noise", type=float, default=1e-3)
    ap.add_argument("--draws", type=int, default=200)
    ap.add_argument("--step", type=float, default=2.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=str(ROOT / "docs/benchmarks"))
    a = ap.parse_args(argv)
    t0 = time.perf_counter()
    rng = np.random.default_rng(a.seed)
    m1 = rng.uniform(-0.3, 0.3, (6, 2))  # plane points Z1 = 1, in front of both cameras for every phi
    phis = np.arange(0.0, 360.0, a.step)
    err = np.array([errors_at(phi, a.noise, a.draws, rng, m1) for phi in phis])
    elapsed = time.perf_counter() - t0
    peaks = find_peaks(phis, err[:, 0])
    pred = predicted_peaks()
    ok = all(abs((p - q + 180.0) % 360.0 - 180.0) <= 2 * a.step for (p, _), q in zip(peaks, pred, strict=True))
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    _plot(phis, err, pred, a, out / "fig5_stability.png")
    _report(a, phis, err, peaks, pred, ok, elapsed, out / "fig5_stability.md")
    for (p, e), q in zip(peaks, pred, strict=True):
        print(f"peak at phi = {p:.1f} deg (mean error {e:.3f} deg); t parallel to R n at {q:.1f} deg")
    print(f"{'OK' if ok else 'FAILED'}: peaks {'at' if ok else 'not at'} t || R n ({elapsed:.1f} s)")
    return 0 if ok else 1


def _plot(phis, err, pred, a, path):
    fig, ax = plt.subplots(figsize=(7, 3.6))
    ax.plot(phis, err[:, 0], label="|angle(R) - 30°|")
    ax.plot(phis, err[:, 1], "--", label="angle of R_est^T R")
    for q in pred:
        ax.axvline(q, color="grey", lw=0.8, ls=":")
    ax.set_xlabel("direction of translation phi (degrees)")
    ax.set_ylabel("mean error (degrees)")
    ax.set_title(f"Fig. 5: noisy A (uniform ±{a.noise:g}), {a.draws} draws per phi; dotted: t ∥ R n")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _report(a, phis, err, peaks, pred, ok, elapsed, path):
    far = [i for i, p in enumerate(phis) if min(abs((p - q + 180) % 360 - 180) for q in pred) >= 45]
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
    for k, ((p, e), q) in enumerate(zip(peaks, pred, strict=True)):
        lines.append(f"| peak {k + 1} (t ∥ R n predicted at {q:.1f}) | {p:.1f} | {e:.3f} |")
    lines += [
        f"| median, >= 45 deg from both peaks | | {np.median(err[far, 0]):.3f} |",
        "",
        f"Check: {'the two peaks fall' if ok else 'FAILED, the peaks do not fall'} within {2 * a.step:g} deg of",
        "the directions where t is parallel to R n (the double singular value of Proposition 6).",
        "phi spans [0, 360): the two peaks are the two directions t = +-|t| R n / |R n| of one line",
        "(d2 = d3 at the first, d1 = d2 at the second); a sweep over [0, 180] holds only the first.",
        "",
    ]
    path.write_text("\n".join(lines))


if __name__ == "__main__":
    sys.exit(main())
