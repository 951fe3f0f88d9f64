"""Every matcher on pairs with ground truth, in one table.

    python benchmarks/matching.py

Points: precision, correct count and recall (3 px) on the rendered corridor
(sample_pairs/synthetic_corridor, truth from its plane labels and homographies); on the
real corridor, the RMS epipolar distance of an LMedS F from the matches on the 13
hand-annotated correspondences; on the whiteboard, the median transfer error of a RANSAC
homography (cv2.findHomography, 3 px) on its 8 hand-annotated correspondences. Segments:
precision on the rendered corridor (2 px, half overlap). Writes docs/benchmarks/matching.md.
"""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import explorer  # noqa: E402
from explorer.matching import available_matchers, match_points, match_segments, planar_truth, score_matches  # noqa: E402
from explorer.matching.evaluate import score_segment_matches, segment_homographies  # noqa: E402


def _planar(pair):
    return pair.plane_homographies()


def main():
    syn = explorer.load_pair("synthetic_corridor")
    s1, s2 = (im.pixels for im in syn.load_images())
    l1, l2 = syn.load_label_maps()
    truth = planar_truth(l1, l2, _planar(syn))
    cor = explorer.load_pair("corridor")
    c1, c2 = (im.pixels for im in cor.load_images())
    g1, g2 = cor.matches(1)
    wb = explorer.load_pair("whiteboard")
    w1, w2 = (im.pixels for im in wb.load_images())
    v1, v2 = wb.validation
    rows = []
    for method, (ok, why) in available_matchers().items():
        if not ok:
            rows.append(f"| {method} | not available: weights not on disk | | | | | |")
            continue
        m = match_points(s1, s2, method)
        sc = score_matches(m, truth)
        mc = match_points(c1, c2, method)
        f = explorer.estimate_fundamental(mc.x1, mc.x2, "lmeds", rng=0)
        rms = f"{explorer.epipolar_rms(f.F, g1, g2):.3f}" if f else f"failed: {f.reason}"
        mw = match_points(w1, w2, method)
        H = cv2.findHomography(mw.x1, mw.x2, cv2.RANSAC, 3.0)[0] if len(mw) >= 4 else None
        if H is not None:
            q = np.c_[v1, np.ones(len(v1))] @ H.T
            wb_err = f"{np.median(np.linalg.norm(q[:, :2] / q[:, 2:] - v2, axis=1)):.2f}"
        else:
            wb_err = "no H"
        rec = f"{sc.recall:.2f}" if sc.recall is not None else "-"
        rows.append(
            f"| {method} | {sc.precision:.3f} | {sc.n_correct} / {sc.n_matches} | {rec} | "
            f"{1e3 * m.elapsed:.0f} | {rms} | {wb_err} |"
        )
    seg_rows = []
    hom = segment_homographies(l1, l2, _planar(syn))
    for min_score in (0.5, 0.7, 0.8):
        m = match_segments(s1, s2, min_score=min_score)
        sc = score_segment_matches(m, hom)
        seg_rows.append(
            f"| lsd, min_score {min_score} | {sc.precision:.3f} | {sc.n_correct} / {sc.n_matches} | "
            f"{m.n_segments[0]}, {m.n_segments[1]} | {1e3 * m.elapsed:.0f} |"
        )
    text = "\n".join(
        [
            "# Matchers, side by side",
            "",
            "Command: `python benchmarks/matching.py`. Points: precision / correct / recall at 3 px on the rendered "
            "corridor (synthetic_corridor, 640 x 480, forward motion); `corridor RMS`: an LMedS F from the matches "
            "of the real corridor, RMS epipolar distance (px) on its 13 hand-annotated correspondences; "
            "`whiteboard`: median transfer error (px) of a RANSAC homography on its 8 hand-annotated "
            "correspondences (two very different views). Default options everywhere.",
            "",
            "| matcher | precision | correct / matches | recall | ms (synthetic) | corridor RMS | whiteboard |",
            "|---|---:|---:|---:|---:|---:|---:|",
            *rows,
            "",
            "Segments on the rendered corridor (correct: both endpoints carried by the true plane homography within "
            "2 px of the matched line, half overlap). Matching here uses no geometric model; the planar engine "
            "guides it with a predicted homography or F.",
            "",
            "| matcher | precision | correct / matches | segments | ms |",
            "|---|---:|---:|---:|---:|",
            *seg_rows,
            "",
        ]
    )
    out = Path(__file__).resolve().parent.parent / "docs/benchmarks/matching.md"
    out.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
