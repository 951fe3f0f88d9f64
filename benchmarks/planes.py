"""Plane growing (Faugeras & Lustman section 9) on the 11 development scenes, side by side
with sequential RANSAC on OpenCV's USAC_MAGSAC and (when its package installs) Progressive-X,
in one run.

    python benchmarks/planes.py [--seeds 5] [--data ../shared/datasets]

Grouping mode on the 11 AdelaideRMF multi-homography development scenes -- unihouse and
elderhalla (sample_pairs/) and the 9 of ``DATA/planes_dev`` (labels: 0 outlier, k plane
k): the misclassification error after the best one-to-one assignment of found to true
planes, per scene (mean [min, max] over the seeds) and overall (the mean of the scenes'
means), and the time per scene. The baseline is sequential RANSAC: cv2.findHomography with
USAC_MAGSAC (benchmarks/anchors.py, seeded), fit, remove the inliers, repeat while a
homography has at least 20 inliers at 3 px. Matching mode on the rendered corridor: SIFT
keypoints of both images (unmatched) and 40 seed matches; precision and recall of the
matches found, and the error of the motion from the largest plane's decomposition. Writes
docs/benchmarks/planes.md.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from anchors import usac_params  # noqa: E402

import explorer  # noqa: E402
import explorer.io  # noqa: E402
from explorer.matching import detect_segments, match_points, planar_truth, score_matches  # noqa: E402
from explorer.matching.evaluate import misclassification, score_segment_matches, segment_homographies  # noqa: E402
from explorer.matching.result import PointMatches, SegmentMatches  # noqa: E402
from explorer.planar import growth_noise, growth_stopping  # noqa: E402

BUNDLED = ("unihouse", "elderhalla")
DEV = ("barrsmith", "bonython", "hartley", "johnssonb", "library", "napierb", "nese", "physics", "unionhouse")
PROGRESSIVE_X = "pyprogressivex"
LABEL_COSTS = (5.0, 10.0, 20.0)  # the energy's label cost: the default (10) and half and twice it
SIGMA_MAXES = (2.0, 4.0)  # the marginalisation's upper noise beside its default (3 px): a sensitivity, not a choice
RUNS = {  # column key: grow_planes options ("patch": module constants set for that run only)
    "greedy": {"grouping": "greedy", "sigma": 1.0},
    "fixed": {"grouping": "energy", "sigma": 1.0},
    **{f"energy{c:g}": {"grouping": "energy", "label_cost": c} for c in LABEL_COSTS},
    **{f"smax{m:g}": {"grouping": "energy", "patch": {(growth_noise, "SIGMA_MAX"): m}} for m in SIGMA_MAXES},
    # the fixed budget of 100 hypotheses a round (no adaptive stop), and the 3 px rescue rounds after
    # every round that lowered the energy no further (the rule before: not only while no plane is chosen)
    "budget": {"grouping": "energy", "patch": {(growth_stopping, "STOP_CONFIDENCE"): 1.0}},
    "rescue": {"grouping": "energy", "patch": {(growth_noise, "RESCUE_WITHOUT_PLANES_ONLY"): False}},
}


def load_scene(name, data):
    """(x1 (N, 2), x2 (N, 2), labels (N,)) of a development scene: pixels, 0 = outlier."""
    if name in BUNDLED:
        p = explorer.load_pair(name)
        return p.x1, p.x2, p.labels
    rows = np.loadtxt(Path(data) / "planes_dev" / name / f"{name}_pts.txt")  # x1 y1 1 x2 y2 1 label
    return rows[:, 0:2], rows[:, 3:5], rows[:, 6].astype(int)


def sequential_magsac(x1, x2, seed, threshold=3.0, min_inliers=20, max_planes=8):
    """Labels (N,) of sequential RANSAC on cv2.findHomography(USAC_MAGSAC), seeded."""
    labels = np.zeros(len(x1), int)
    for k in range(1, max_planes + 1):
        free = np.flatnonzero(labels == 0)
        if len(free) < min_inliers:
            break
        params = usac_params("magsac", seed + 1000 * k, threshold)
        H, mask = cv2.findHomography(x1[free].astype(np.float64), x2[free].astype(np.float64), params)
        if H is None or mask is None or mask.sum() < min_inliers:
            break
        labels[free[mask.ravel().astype(bool)]] = k
    return labels


def _grow(x1, x2, seed, opts):
    """grow_planes with ``opts``; a ``patch`` among them, {(module, name): value}, sets those
    module constants (explorer.planar.growth_noise.SIGMA_MAX, ...) for this call only."""
    opts = dict(opts)
    patch = opts.pop("patch", {})
    saved = {key: getattr(*key) for key in patch}
    for (module, name), value in patch.items():
        setattr(module, name, value)
    try:
        return explorer.grow_planes(x1, x2, rng=seed, **opts)
    finally:
        for (module, name), value in saved.items():
            setattr(module, name, value)


def _timed(fn):
    """(fn(), wall seconds, CPU seconds of this process): on a shared machine the wall time
    grows with the other processes' load, the CPU time much less (every thread of the
    process is counted, so BLAS threads cannot hide work)."""
    t, c = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - t, time.process_time() - c


def scene_results(name, data, seeds):
    """Per-seed errors, times and plane counts of ours and the baseline on one scene."""
    x1, x2, truth = load_scene(name, data)
    r = {"n": len(x1), "planes": len(set(truth.tolist()) - {0}), "outliers": float(np.mean(truth == 0))}
    for key in ("base", "t_base", "c_base", *(f"{p}{k}" for k in RUNS for p in ("", "t_", "c_", "found_", "hyp_"))):
        r[key] = []
    for seed in range(seeds):
        for key, opts in RUNS.items():
            g, dt, dc = _timed(lambda seed=seed, opts=opts: _grow(x1, x2, seed, opts))
            r[key].append(misclassification(g.labels, truth))
            r[f"t_{key}"].append(dt)
            r[f"c_{key}"].append(dc)
            r[f"found_{key}"].append(len(g.planes))
            r[f"hyp_{key}"].append(g.info["hypotheses"])
        labels, dt, dc = _timed(lambda seed=seed: sequential_magsac(x1, x2, seed))
        r["base"].append(misclassification(labels, truth))
        r["t_base"].append(dt)
        r["c_base"].append(dc)
    return r


def _spread(errors):
    e = 100 * np.asarray(errors)
    return f"{e.mean():.1f} [{e.min():.1f}, {e.max():.1f}]"


def _ms(r, key):
    """'wall / CPU' medians over the seeds (ms) of run ``key``."""
    return f"{1e3 * np.median(r['t_' + key]):.0f} / {1e3 * np.median(r['c_' + key]):.0f}"


def _ours(r, key):
    return f"{_spread(r[key])} | {np.mean(r['found_' + key]):.1f} | {_ms(r, key)}"


def grouping_rows(seeds, data):
    """Markdown rows per scene, then the overall rows (greedy, energy and the baseline), the
    label-cost rows, and the results."""
    results = {name: scene_results(name, data, seeds) for name in BUNDLED + DEV}
    rows = [
        f"| {name} | {r['n']} | {r['planes']} | {100 * r['outliers']:.0f} | {_ours(r, 'greedy')} | "
        f"{_ours(r, 'fixed')} | {_ours(r, 'energy10')} | {_spread(r['base'])} | {_ms(r, 'base')} |"
        for name, r in results.items()
    ]
    cost_rows = [f"| {name} | " + " | ".join(_spread(r[k]) for k in SIDE) + " |" for name, r in results.items()]
    round_rows = [f"| {name} | " + " | ".join(_rounds(r, k) for k in ROUNDS) + " |" for name, r in results.items()]
    for label, names in (("**all 11**", BUNDLED + DEV), ("planes_dev (9)", DEV)):
        mean = {k: 100 * np.mean([np.mean(results[n][k]) for n in names]) for k in (*RUNS, "base")}
        t = {
            k: " / ".join(f"{1e3 * np.median([np.median(results[n][f'{p}_{k}']) for n in names]):.0f}" for p in "tc")
            for k in (*RUNS, "base")
        }
        ours = " | ".join(f"**{mean[k]:.1f}** | | {t[k]}" for k in ("greedy", "fixed", "energy10"))
        rows.append(f"| {label} | | | | {ours} | **{mean['base']:.1f}** | {t['base']} |")
        cost_rows.append(f"| {label} | " + " | ".join(f"**{mean[k]:.1f}**" for k in SIDE) + " |")
        hyp = {k: np.mean([np.mean(results[n][f"hyp_{k}"]) for n in names]) for k in ROUNDS}
        round_rows.append(
            f"| {label} | " + " | ".join(f"**{mean[k]:.1f}** | {hyp[k]:.0f} | {t[k]}" for k in ROUNDS) + " |"
        )
    return rows, cost_rows, round_rows, results


SIDE = (*(f"energy{c:g}" for c in LABEL_COSTS), "smax2", "energy10", "smax4")  # the side table's columns
ROUNDS = ("energy10", "budget", "rescue")  # the table of the stopping rule and the 3 px rounds


def _rounds(r, key):
    return f"{_spread(r[key])} | {np.mean(r['hyp_' + key]):.0f} | {_ms(r, key)}"


def progressive_x_note():
    """Whether Progressive-X can run here (its package is an optional anchor)."""
    if importlib.util.find_spec(PROGRESSIVE_X) is None:
        return (
            f"Progressive-X: not run. `pip install {PROGRESSIVE_X}` finds no distribution in the package registry "
            "these machines use (no wheel, no source), so the strong anchor is only the published figure: "
            "6.4-6.7 % mean on AdelaideRMF-H (its public notebook; 0.08 s a scene in C++), not measured here."
        )
    return f"Progressive-X: `{PROGRESSIVE_X}` is importable but this benchmark has no runner for it yet."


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


def time_defaults(seeds, data) -> str:
    """The defaults' time alone (wall and CPU per scene, medians over ``seeds``) beside the
    baseline's, for a quiet machine: the full run grows ten variants and takes long enough
    that other work shares the machine. Returns the markdown section."""
    rows, medians = [], {"ours": [], "base": []}
    for name in BUNDLED + DEV:
        x1, x2, truth = load_scene(name, data)
        t = {"ours": [], "base": []}
        for seed in range(seeds):
            _, dt, dc = _timed(lambda seed=seed, x1=x1, x2=x2: explorer.grow_planes(x1, x2, rng=seed))
            t["ours"].append((dt, dc))
            _, dt, dc = _timed(lambda seed=seed, x1=x1, x2=x2: sequential_magsac(x1, x2, seed))
            t["base"].append((dt, dc))
        cells = {k: np.median(np.asarray(v), axis=0) * 1e3 for k, v in t.items()}
        for k in medians:
            medians[k].append(cells[k])
        rows.append(f"| {name} | {len(x1)} | {cells['ours'][0]:.0f} / {cells['ours'][1]:.0f} | "
                    f"{cells['base'][0]:.0f} / {cells['base'][1]:.0f} |")  # fmt: skip
    mid = {k: np.median(np.asarray(v), axis=0) for k, v in medians.items()}
    rows.append(f"| **median of the 11** | | **{mid['ours'][0]:.0f} / {mid['ours'][1]:.0f}** | "
                f"{mid['base'][0]:.0f} / {mid['base'][1]:.0f} |")  # fmt: skip
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return "\n".join(
        [
            "## The defaults' time on a quiet machine",
            "",
            f"Command: `python benchmarks/planes.py --time-only --seeds {seeds}` (load average {load:.1f} at the "
            f"end): `grow_planes` with its defaults and the sequential MAGSAC baseline, alternately, seeds "
            f"0..{seeds - 1}; medians over the seeds of wall / CPU ms (issue 12's aim: at most 1 s a scene, median).",
            "",
            "| scene | matches | defaults (ms, wall / CPU) | sequential MAGSAC (ms, wall / CPU) |",
            "|---|---:|---:|---:|",
            *rows,
            "",
        ]
    )


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--data", default=str(ROOT.parent / "shared" / "datasets"), help="holds planes_dev/")
    ap.add_argument("--time-only", action="store_true", help="time the defaults alone (docs/benchmarks/planes_time.md)")
    a = ap.parse_args(argv)
    if a.time_only:
        text = time_defaults(a.seeds, a.data)
        explorer.io.atomic_write_text(ROOT / "docs/benchmarks/planes_time.md", "# Growing planes: time\n\n" + text)
        print(text)
        return
    g_rows, cost_rows, round_rows, _ = grouping_rows(a.seeds, a.data)
    m_rows, n1, n2 = matching_rows(a.seeds)
    text = "\n".join(
        [
            "# Growing planes, side by side",
            "",
            f"Command: `python benchmarks/planes.py --seeds {a.seeds}` (one run: every row below comes from it).",
            "",
            "## Grouping mode: tentative matches split into planes",
            "",
            "The 11 AdelaideRMF multi-homography development scenes: unihouse and elderhalla (sample_pairs/) and "
            "the 9 of `../shared/datasets/planes_dev/`. Misclassification error (%) after the best one-to-one "
            "assignment of found planes to true planes (outliers are label 0), mean [min, max] over seeds "
            f"0..{a.seeds - 1}; time: the median over the seeds, in ms, wall / CPU (the process's CPU time, every "
            "thread counted: on this shared 2-core machine the wall time grows with other processes' load, the "
            "CPU time much less), one process. "
            "Overall rows: the mean of the scenes' mean errors and the median of their times. Ours: "
            "`grow_planes` with rounds of at most 100 hypotheses, each stopped once a plane of the label cost's "
            "10 matches would have been seeded with 99 % probability (explorer/planar/growth_stopping.py), and the "
            "99 % Mahalanobis gate; "
            'greedy: `grouping="greedy", sigma=1.0` (the largest of each plane\'s hypotheses extracted, at least 20 '
            'matches a plane); energy, 1 px: `grouping="energy", sigma=1.0` (the previous default: robust re-growth, '
            "a proposal pool, the planes chosen by a data cost truncated at the 1 px gate, a Potts term over the "
            "Delaunay graph and a label cost of 10, refit and re-assignment; docs/planar.md); energy, marginalised: "
            "the defaults (`sigma=None`: the data cost MAGSAC++'s loss of the noise-only residual with sigma "
            "uniform on [0, 3 px], the filter at 1 px, and, while no plane is chosen, a round after one that "
            "lowered the energy no further grown at 3 px; explorer/planar/growth_noise.py). Baseline: sequential "
            "RANSAC on cv2.findHomography with USAC_MAGSAC (benchmarks/anchors.py: seeded, 3 px, confidence "
            "0.999), fit, remove the inliers, repeat while a homography has at least 20 inliers. Nothing is tuned "
            "to a scene.",
            "",
            "| scene | matches | true planes | outliers (%) | greedy (%) | planes | greedy (ms) | energy, 1 px (%) "
            "| planes | ms | energy, marginalised (%) | planes | ms | sequential MAGSAC (%) | baseline (ms) |",
            "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
            *g_rows,
            "",
            "### The marginalised energy's label cost and upper noise",
            "",
            "The same run, the defaults with the label cost at half, once and twice its default (the cost of a "
            "plane, in matches' worth of an outlier's cost: the model selection), and with sigma_max at 2 and "
            "4 px beside its 3 px. Not chosen by these numbers: 10 and 3 px were fixed before the run.",
            "",
            "| scene | "
            + " | ".join(f"label cost {c:g} (%)" for c in LABEL_COSTS)
            + " | sigma_max 2 px (%) | sigma_max 3 px (%) | sigma_max 4 px (%) |",
            "|---|" + "---:|" * len(SIDE),
            *cost_rows,
            "",
            "### The adaptive stop and the 3 px rounds",
            "",
            "The same run: the defaults; the fixed budget (every round 100 hypotheses, no adaptive stop: "
            "`growth_stopping.STOP_CONFIDENCE = 1`); and the 3 px rounds of the rule before (a round after every "
            "round that lowered the energy no further grown at 3 px, not only while no plane is chosen: "
            "`growth_noise.RESCUE_WITHOUT_PLANES_ONLY = False`). Hypotheses: the mean number grown per run.",
            "",
            "| scene | default (%) | hypotheses | ms | fixed budget (%) | hypotheses | ms "
            "| 3 px rounds always (%) | hypotheses | ms |",
            "|---|" + "---:|" * 9,
            *round_rows,
            "",
            progressive_x_note(),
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
    explorer.io.atomic_write_text(ROOT / "docs/benchmarks/planes.md", text)
    print(text)


if __name__ == "__main__":
    main()
