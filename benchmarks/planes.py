"""Plane growing (Faugeras & Lustman section 9) side by side with a sequential-RANSAC
baseline, in one run.

    python benchmarks/planes.py [--seeds 5]

Grouping mode on AdelaideRMF's unihouse and elderhalla (labels: 0 outlier, k plane k):
misclassification error after the best one-to-one assignment of found to true planes,
against sequential RANSAC on cv2.findHomography (fit, remove the inliers, repeat while a
homography has at least 20 inliers; threshold 3 px). Matching mode on the rendered
corridor: SIFT keypoints of both images (unmatched) and 40 seed matches; precision and
recall of the matches found, and the error of the motion from the largest plane's
decomposition. Writes docs/benchmarks/planes.md.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import explorer  # noqa: E402
from explorer.matching import detect_segments, match_points, planar_truth, score_matches  # noqa: E402
from explorer.matching.evaluate import misclassification, score_segment_matches, segment_homographies  # noqa: E402
from explorer.matching.result import PointMatches, SegmentMatches  # noqa: E402


def sequential_ransac(x1, x2, seed, threshold=3.0, min_inliers=20, max_planes=8):
    cv2.setRNGSeed(seed)
    labels = np.zeros(len(x1), int)
    for k in range(1, max_planes + 1):
        free = np.flatnonzero(labels == 0)
        if len(free) < min_inliers:
            break
        H, mask = cv2.findHomography(x1[free], x2[free], cv2.RANSAC, threshold, maxIters=5000)
        if H is None or mask.sum() < min_inliers:
            break
        labels[free[mask.ravel().astype(bool)]] = k
    return labels


def grouping_rows(seeds):
    rows = []
    for name in ("elderhalla", "unihouse"):
        p = explorer.load_pair(name)
        ours, base, t_ours, t_base, n_planes = [], [], [], [], []
        for seed in range(seeds):
            t = time.perf_counter()
            g = explorer.grow_planes(p.x1, p.x2, sigma=1.0, rng=seed)
            t_ours.append(time.perf_counter() - t)
            ours.append(misclassification(g.labels, p.labels))
            n_planes.append(len(g.planes))
            t = time.perf_counter()
            base.append(misclassification(sequential_ransac(p.x1, p.x2, seed), p.labels))
            t_base.append(time.perf_counter() - t)
        true_planes = len(set(p.labels.tolist()) - {0})
        rows.append(
            f"| {name} | {len(p.x1)} | {true_planes} | {100 * np.mean(ours):.1f} [{100 * min(ours):.1f}, "
            f"{100 * max(ours):.1f}] | {np.mean(n_planes):.1f} | {1e3 * np.mean(t_ours):.0f} | "
            f"{100 * np.mean(base):.1f} [{100 * min(base):.1f}, {100 * max(base):.1f}] | "
            f"{1e3 * np.mean(t_base):.0f} |"
        )
    return rows


def matching_rows(seeds):
    p = explorer.load_pair("synthetic_corridor")
    im1, im2 = p.load_images()
    m = match_points(im1.pixels, im2.pixels, "sift")
    k1, k2 = m.info["keypoints1"], m.info["keypoints2"]
    sg1, sg2 = detect_segments(im1.pixels)[0], detect_segments(im2.pixels)[0]
    l1, l2 = p.load_label_maps()
    R, t = p.reference["R"], p.reference["t"]
    Hs = p.plane_homographies()
    truth = planar_truth(l1, l2, Hs)
    rows = []
    for seed in range(seeds):
        pick = np.random.default_rng(seed).choice(len(m), 40, replace=False)
        t0 = time.perf_counter()
        g = explorer.grow_planes(
            m.x1[pick],
            m.x2[pick],
            mode="matching",
            keypoints1=k1,
            keypoints2=k2,
            sigma=0.3,
            ambiguity=0.1,
            rng=seed,
            hypotheses=10,
            K1=p.K1,
            K2=p.K2,
            segments1=sg1,
            segments2=sg2,
        )
        dt = time.perf_counter() - t0
        sm = g.info["segment_matches"]
        seg = score_segment_matches(
            SegmentMatches(sg1[sm[:, 0]], sg2[sm[:, 1]], np.ones(len(sm)), "grow"),
            segment_homographies(l1, l2, p.plane_homographies()),
        )
        pm = PointMatches(
            k1[g.matches[:, 0]],
            k2[g.matches[:, 1]],
            np.ones(len(g.matches)),
            "grow",
            info={"keypoints1": k1, "keypoints2": k2},
        )
        s = score_matches(pm, truth)
        big = max(g.planes, key=lambda q: len(q.members))
        motion = g.info.get("motion")
        best = (np.nan, np.nan)
        if motion:
            c = motion["choice"].chosen[0]
            ang = np.degrees(np.arccos(np.clip((np.trace(c.R.T @ R) - 1) / 2, -1, 1)))
            tdir = np.degrees(np.arccos(np.clip(abs(c.t @ t) / np.linalg.norm(c.t) / np.linalg.norm(t), -1, 1)))
            best = (ang, tdir)
        rows.append(
            f"| {seed} | {len(g.planes)} | {s.precision:.3f} | {s.recall:.3f} | {s.n_correct} / {s.n_matches} | "
            f"{len(big.pruning.remaining) if big.pruning else 0} | {best[0]:.3f} | {best[1]:.2f} | "
            f"{seg.precision:.3f} ({seg.n_correct} / {seg.n_matches}) | {1e3 * dt:.0f} |"
        )
    return rows, len(k1), len(k2)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=5)
    a = ap.parse_args(argv)
    g_rows = grouping_rows(a.seeds)
    m_rows, n1, n2 = matching_rows(a.seeds)
    text = "\n".join(
        [
            "# Growing planes, side by side",
            "",
            f"Command: `python benchmarks/planes.py --seeds {a.seeds}`.",
            "",
            "## Grouping mode: tentative matches split into planes",
            "",
            "Misclassification error (%) after the best one-to-one assignment of found planes to true planes "
            f"(outliers are label 0), mean [min, max] over seeds 0..{a.seeds - 1}. Ours: `grow_planes(sigma=1.0)` "
            "(100 hypotheses per plane, 99 % Mahalanobis gate, at least 20 matches a plane). Baseline: sequential "
            "RANSAC with cv2.findHomography (3 px, at least 20 inliers).",
            "",
            "| pair | matches | true planes | ours (%) | planes found | ours (ms) | sequential RANSAC (%) "
            "| baseline (ms) |",
            "|---|---:|---:|---:|---:|---:|---:|---:|",
            *g_rows,
            "",
            "## Matching mode on the rendered corridor",
            "",
            f"SIFT keypoints ({n1} and {n2}), unmatched; hypotheses from 40 random SIFT matches; sigma 0.3 px, "
            "ambiguity 0.1. Precision and recall at 3 px against the render's exact truth; `candidates left`: of the "
            "largest plane after Propositions 4 and 5 (with a forward motion every point is nearer to camera 2, so "
            "Proposition 5 cannot decide and noise may pick wrongly); the motion is the one the two largest planes "
            "share (section 6, by a second plane): its rotation error and translation-direction error in degrees. "
            "Segments: LSD segments of both images (unmatched), matched plane by plane; precision at 2 px with half "
            "overlap (model-free matching of the same segments: 0.58, docs/benchmarks/matching.md).",
            "",
            "| seed | planes | precision | recall | correct / matches | candidates left | rotation err. "
            "| t dir. err. | segments: precision | ms |",
            "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
            *m_rows,
            "",
        ]
    )
    out = Path(__file__).resolve().parent.parent / "docs/benchmarks/planes.md"
    out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
