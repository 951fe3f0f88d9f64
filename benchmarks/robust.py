"""Robust F and H on data nobody tuned to, side by side with OpenCV, kornia, PoseLib and pycolmap.

    python benchmarks/robust.py [--seeds 10] [--scenes 10] [--quick]

F, real pairs: the bundled corridor (its 93 tentative matches; score on the 13 hand-annotated
correspondences) and the 8 pairs of ../shared/datasets/epipolar_dev/ (matched here with the
package's default SIFT matcher; score on the 7-12 hand-annotated correspondences). The score
is the RMS symmetric epipolar distance in pixels on the annotated points; more than 5 px,
or no F, is a failure. For each seed, the median over the pairs and the number of
failures; reported as the mean (and range) over the seeds.

F, synthetic: random scenes (640 x 480, focal 600) with 0.5-1 px noise and 30 / 50 / 70 %
outliers, a dominant plane (80 % of the inliers on one plane, 30 % outliers), 30 %
duplicated matches, a short baseline: ``--scenes`` new scenes per seed and case (the
median over them, like the median over the real pairs: one scene a seed is too noisy to
rank methods), scored on 20 noise-free correspondences of each scene; and a pure rotation,
where F does not exist: there the right answer is a failure or a model-selection verdict
of H.

H: the whiteboard pair (its tentative matches; the RMS transfer error of its hand-annotated
correspondences), the AdelaideRMF planes and synthetic planes with 30 / 50 / 70 % outliers
(the RMS transfer error of the noise-free inliers); more than 5 px is a failure. AdelaideRMF
planes: every plane with at least 15 labelled matches of the 11 multi-homography scenes
(unihouse and elderhalla of sample_pairs/, the 9 of ../shared/datasets/planes_dev/) is a
case: the input is that plane's matches and the scene's outliers (label 0), the error the RMS
transfer error of the plane's own labelled matches under the estimate -- a self-consistency
proxy, since those matches carry their own localisation noise (the floor: a DLT of them
alone). A harder variant adds the other planes' matches to the input as structured outliers.
Real images under known warps (benchmarks/h_warps.py): the first image of each real pair on
disk warped by a random homography, matched by SIFT, scored on a grid against the true warp --
a real detector's noise and a real matcher's outliers with an exact ground truth.
``--h-only`` runs the H sections alone (to --out), ``--f-only`` the F sections alone; with
``--keep-f`` (and --h-only) it keeps the F summary rows and F sections of the file already at
--out (from an earlier full run) and replaces its H ones, the header saying which command gave
which part.
``--methods ransac,lmeds`` keeps those F methods alone (explorer's by method name, the anchors by
their row name, e.g. ``"cv2 FM_RANSAC"``), to compare variants of a few methods quickly; the
summary rows and the pure rotation need the default and an anchor, and are left out without them.

A summary at the top says, case by case, whether the default is ahead of every anchor
(no worse median and no more failures). Writes docs/benchmarks/robust.md. Speed, side by side with the same anchors, is
benchmarks/speed.py (docs/benchmarks/speed.md).
"""

from __future__ import annotations

import argparse
import glob
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import cv2  # noqa: E402
from anchors import usac_params  # noqa: E402  (benchmarks/anchors.py)
from h_warps import warp_cases  # noqa: E402  (benchmarks/h_warps.py)
from planes import BUNDLED, load_scene  # noqa: E402  (benchmarks/planes.py)
from planes import DEV as PLANES_DEV  # noqa: E402

import explorer  # noqa: E402
import explorer.io  # noqa: E402
from explorer.geometry.epipolar import rms, symmetric_residuals  # noqa: E402
from explorer.images import load_image  # noqa: E402
from explorer.matching import match_points  # noqa: E402
from explorer.synthetic.scenes import intrinsics, make_scene, plane_scene, project, random_scene, rotation  # noqa: E402

DATA = ROOT.parent / "shared" / "datasets"
DEV = DATA / "epipolar_dev"
FAIL = 5.0
ANCHOR_THRESHOLD = 1.0


# ----------------------------------------------------------------------- methods of F
def explorer_method(method=None, **opts):
    def run(x1, x2, seed):
        kw = dict(opts)
        r = (
            explorer.estimate_fundamental(x1, x2, rng=seed, **kw)
            if method is None
            else (explorer.estimate_fundamental(x1, x2, method, rng=seed, **kw))
        )
        return r.F if r else None

    return run


def opencv_usac(kind):
    def run(x1, x2, seed):
        F, _ = cv2.findFundamentalMat(x1, x2, usac_params(kind, seed, ANCHOR_THRESHOLD))
        return None if F is None else F[:3]

    return run


def opencv_flag(flag):
    def run(x1, x2, seed):
        cv2.setRNGSeed(int(seed))
        F, _ = cv2.findFundamentalMat(x1, x2, flag, ANCHOR_THRESHOLD, 0.999, 10000)
        return None if F is None else F[:3]

    return run


def kornia_ransac(x1, x2, seed):
    r = explorer.estimate_fundamental(x1, x2, "kornia_ransac", rng=seed, threshold=ANCHOR_THRESHOLD, max_iter=10)
    return r.F if r else None


def poselib_f(x1, x2, seed):
    import poselib

    F, _ = poselib.estimate_fundamental(x1, x2, {"max_epipolar_error": ANCHOR_THRESHOLD, "seed": int(seed)}, {})
    return F


def pycolmap_f(x1, x2, seed):
    import pycolmap

    o = pycolmap.RANSACOptions()
    o.max_error, o.random_seed = ANCHOR_THRESHOLD, int(seed)
    r = pycolmap.estimate_fundamental_matrix(x1, x2, o)
    return None if r is None else r["F"]


def f_methods():
    out = {
        "explorer default": explorer_method(),
        "explorer lmeds": explorer_method("lmeds"),
        "explorer ransac": explorer_method("ransac"),
        "explorer msac": explorer_method("msac"),
        "explorer lo_ransac": explorer_method("lo_ransac"),
        "cv2 USAC_MAGSAC": opencv_usac("magsac"),
        "cv2 USAC_ACCURATE": opencv_usac("accurate"),
        "cv2 USAC_DEFAULT": opencv_usac("default"),
        "cv2 FM_LMEDS": opencv_flag(cv2.FM_LMEDS),
        "cv2 FM_RANSAC": opencv_flag(cv2.FM_RANSAC),
        "kornia RANSAC": kornia_ransac,
    }
    for name, fn, module in (("PoseLib", poselib_f, "poselib"), ("pycolmap", pycolmap_f, "pycolmap")):
        try:
            __import__(module)
            out[name] = fn
        except ImportError:
            print(f"{name}: not installed ({module}), left out", file=sys.stderr)
    return out


# ------------------------------------------------------------------------- data
def real_pairs():
    """[(name, x1, x2, g1, g2)]: tentative matches and hand-annotated correspondences."""
    pair = explorer.load_pair("corridor")
    t1, t2 = pair.tentative()
    g1, g2 = pair.matches(1)
    out = [("corridor", t1, t2, g1, g2)]
    for folder in sorted(p for p in DEV.iterdir() if p.is_dir()) if DEV.is_dir() else []:
        name = folder.name
        ims = sorted(glob.glob(str(folder / f"{name}[AB].*")))
        a, b = (load_image(p).pixels for p in ims)
        m = match_points(a, b, "sift")
        v = np.loadtxt(folder / f"{name}_validation.txt", comments="#")
        out.append((name, m.x1, m.x2, v[:, :2] / v[:, 2:3], v[:, 3:5] / v[:, 5:6]))
    return out


def _gt(sc, rng, m=20):
    g = make_scene(sc.K1, sc.K2, sc.R, sc.t, m, rng=rng, image_size=sc.image_size, depth=(3.0, 8.0))
    return g.x1_true, g.x2_true


def _plane_points(K, R, t, n, rng, size=(640, 480)):
    nrm = np.array([0.1, -0.2, -1.0]) / np.linalg.norm([0.1, -0.2, -1.0])
    X = np.zeros((0, 3))
    while len(X) < n:
        pix = rng.uniform([0, 0], [size[0] - 1, size[1] - 1], (4 * n, 2))
        rays = np.c_[pix, np.ones(len(pix))] @ np.linalg.inv(K).T
        Y = rays * (-5.0 / (rays @ nrm))[:, None]
        y2 = Y @ R.T + t
        p2 = project(K, y2)
        ok = (y2[:, 2] > 0.1) & np.all((p2 >= 0) & (p2 <= np.array(size) - 1), axis=1)
        X = np.r_[X, Y[ok]]
    return X[:n]


def synthetic_f(case, seed, scene=0, n=300):
    """(x1, x2, g1, g2) of a synthetic case: scene ``scene`` of seed ``seed`` (g: noise-free
    correspondences for the score; None for the pure rotation)."""
    rng = np.random.default_rng((10_000, seed, scene))
    noise = rng.uniform(0.5, 1.0)
    if case.startswith("outliers"):
        sc = random_scene(n, rng=rng, noise=noise, outlier_fraction=int(case[8:]) / 100)
        return (sc.x1, sc.x2, *_gt(sc, rng))
    if case == "dominant plane":
        sc = random_scene(n, rng=rng)
        n_in = int(0.7 * n)
        n_plane = int(0.8 * n_in)
        off = make_scene(sc.K1, sc.K2, sc.R, sc.t, n_in - n_plane, rng=rng, image_size=(640, 480), depth=(3.0, 8.0))
        X = np.r_[_plane_points(sc.K1, sc.R, sc.t, n_plane, rng), off.X]
        x1 = project(sc.K1, X) + rng.normal(0, noise, (len(X), 2))
        x2 = project(sc.K2, X @ sc.R.T + sc.t) + rng.normal(0, noise, (len(X), 2))
        o = rng.uniform([0, 0], [639, 479], (2, n - n_in, 2))
        p = rng.permutation(n)
        return (np.r_[x1, o[0]][p], np.r_[x2, o[1]][p], *_gt(sc, rng))
    if case == "duplicates":
        sc = random_scene(n, rng=rng, noise=noise, outlier_fraction=0.4)
        k = rng.choice(n, int(0.3 * n))
        return (np.r_[sc.x1, sc.x1[k]], np.r_[sc.x2, sc.x2[k]], *_gt(sc, rng))
    K = intrinsics(600.0, (640, 480))
    R = rotation(rng.normal(size=3), rng.uniform(0.02, 0.05) if case == "short baseline" else rng.uniform(0.05, 0.2))
    t = rng.normal(size=3)
    t = 0.1 * t / np.linalg.norm(t) if case == "short baseline" else 0.0 * t
    sc = make_scene(K, K, R, t, n, rng=rng, image_size=(640, 480), depth=(3.0, 8.0), noise=noise, outlier_fraction=0.3)
    return (sc.x1, sc.x2, *(_gt(sc, rng) if case == "short baseline" else (None, None)))


F_CASES = ("outliers30", "outliers50", "outliers70", "dominant plane", "duplicates", "short baseline")


# --------------------------------------------------------------------- scoring
def f_error(F, g1, g2):
    """RMS symmetric epipolar distance (px) of the correspondences g under F; inf for no F."""
    if F is None or np.shape(F) != (3, 3) or not np.all(np.isfinite(F)) or np.linalg.norm(F) == 0:
        return np.inf
    return rms(symmetric_residuals(F / np.linalg.norm(F), g1, g2))


def score(fn, data, seeds, error=None):
    """errors (seeds, items) in px (inf for no answer) and the median time per call (ms);
    ``data(seed)`` lists the (name, x1, x2, g1, g2) of a seed, ``error(model, g1, g2)``
    scores an answer (:func:`f_error` by default)."""
    error = error or f_error
    n_items = len(data(0))
    err, times = np.full((seeds, n_items), np.inf), []
    for s in range(seeds):
        for j, (_name, x1, x2, g1, g2) in enumerate(data(s)):
            t0 = time.perf_counter()
            try:
                model = fn(np.asarray(x1, float), np.asarray(x2, float), s)
            except Exception:  # an anchor's own error on hard data counts as no answer
                model = None
            times.append(time.perf_counter() - t0)
            err[s, j] = error(model, g1, g2)
    return err, 1e3 * float(np.median(times))


def summary(err):
    med = np.median(err, axis=1)
    fails = (err > FAIL).sum(axis=1)
    return (
        float(np.mean(med)),
        float(med.min()),
        float(med.max()),
        float(fails.mean()),
        float(fails.min()),
        float(fails.max()),
    )


def fmt_row(name, err, ms):
    m, lo, hi, f, flo, fhi = summary(err)
    return f"| {name} | {m:.3f} [{lo:.3f}, {hi:.3f}] | {f:.2f} [{flo:.0f}, {fhi:.0f}] | {ms:.1f} |"


def rotation_verdicts(seeds, scenes):
    """The share of pure-rotation scenes where the default says 'no F' or GRIC says H."""
    ok = 0
    for s in range(seeds):
        for k in range(scenes):
            x1, x2, _, _ = synthetic_f("pure rotation", s, k)
            r = explorer.estimate_fundamental(x1, x2, rng=s)
            ms = getattr(r, "model_selection", None) if r else None
            ok += (not r) or (ms is not None and ms.verdict == "H")
    return ok / (seeds * scenes)


# ---------------------------------------------------------------------------- H
def transfer_rms(H, g1, g2):
    """RMS transfer error (px) of the correspondences g under H; inf for no H."""
    if H is None or np.shape(H) != (3, 3) or not np.all(np.isfinite(H)):
        return np.inf
    y = np.c_[g1, np.ones(len(g1))] @ np.asarray(H, float).T
    with np.errstate(all="ignore"):
        e = np.sqrt(np.mean(np.sum((y[:, :2] / y[:, 2:3] - g2) ** 2, axis=1)))
    return float(e) if np.isfinite(e) else np.inf


def h_methods():
    def ours(method=None, **kw):
        def run(x1, x2, seed):
            r = (
                explorer.estimate_homography(x1, x2, rng=seed, **kw)
                if method is None
                else explorer.estimate_homography(x1, x2, method=method, rng=seed, **kw)
            )
            return r.H if r else None

        return run

    def cv(flag, seed_usac=False):
        def run(x1, x2, seed):
            cv2.setRNGSeed(int(seed))
            H, _ = cv2.findHomography(x1, x2, flag, 3.0, maxIters=10000, confidence=0.999)
            return H

        return run

    def poselib_h(x1, x2, seed):
        import poselib

        H, _ = poselib.estimate_homography(x1, x2, {"max_reproj_error": 3.0, "seed": int(seed)}, {})
        return H

    def pycolmap_h(x1, x2, seed):
        import pycolmap

        o = pycolmap.RANSACOptions()
        o.max_error, o.random_seed = 3.0, int(seed)
        r = pycolmap.estimate_homography_matrix(x1, x2, o)
        return None if r is None else r["H"]

    out = {
        "explorer default": ours(),
        "explorer ransac": ours("ransac"),
        "explorer lmeds": ours("lmeds"),
        "explorer dlt": ours("dlt"),
        "cv2 USAC_MAGSAC": cv(cv2.USAC_MAGSAC),
        "cv2 USAC_ACCURATE": cv(cv2.USAC_ACCURATE),
        "cv2 RANSAC": cv(cv2.RANSAC),
        "cv2 LMEDS": cv(cv2.LMEDS),
    }
    for name, fn, module in (("PoseLib", poselib_h, "poselib"), ("pycolmap", pycolmap_h, "pycolmap")):
        try:
            __import__(module)
            out[name] = fn
        except ImportError:
            pass
    return out


def synthetic_h(eps, seed, scene=0, n=400):
    """(x1, x2, g1, g2) of a plane with 0.5-1 px noise and ``eps`` outliers (g: the
    noise-free inliers, for the score)."""
    rng = np.random.default_rng((20_000, seed, scene))
    sc = plane_scene(n, rng=rng, noise=rng.uniform(0.5, 1.0), outlier_fraction=eps)
    return sc.x1, sc.x2, sc.x1_true[~sc.outliers], sc.x2_true[~sc.outliers]


#: A plane of an AdelaideRMF scene is an H case when it has at least this many labelled matches.
MIN_PLANE = 15


def _adelaide_scenes():
    """[(name, x1, x2, labels, planes)] of the 11 AdelaideRMF scenes on disk; planes: the
    labels of at least MIN_PLANE matches."""
    out = []
    for name in BUNDLED + PLANES_DEV:
        if name in BUNDLED or (DATA / "planes_dev" / name).is_dir():
            x1, x2, labels = load_scene(name, DATA)
            k, count = np.unique(labels[labels > 0], return_counts=True)
            out.append((name, x1, x2, labels, k[count >= MIN_PLANE]))
    return out


def adelaide_h_cases():
    """[(name, x1, x2, g1, g2)]: one case per plane of >= MIN_PLANE labelled matches of the
    AdelaideRMF scenes; x: the plane's matches and the scene's outliers (label 0), in a fixed
    random order; g: the plane's labelled matches, to score on."""
    out = []
    for i, (name, x1, x2, labels, planes) in enumerate(_adelaide_scenes()):
        for k in planes:
            plane = labels == k
            keep = np.random.default_rng((30_000, i, int(k))).permutation(np.flatnonzero(plane | (labels == 0)))
            out.append((f"{name}/{k}", x1[keep], x2[keep], x1[plane], x2[plane]))
    return out


def adelaide_scene_cases():
    """[(name, x1, x2, g1s, g2s)]: one case per AdelaideRMF scene, every match its input (the
    other planes are structured outliers to any one plane); g: the tuples of the labelled
    matches of its planes (>= MIN_PLANE), scored by :func:`nearest_plane_rms`."""
    out = []
    for name, x1, x2, labels, planes in _adelaide_scenes():
        g1s, g2s = tuple(x1[labels == k] for k in planes), tuple(x2[labels == k] for k in planes)
        out.append((name, x1, x2, g1s, g2s))
    return out


def nearest_plane_rms(H, g1s, g2s):
    """The least :func:`transfer_rms` of H over the planes (g1s[i], g2s[i]): an H of one true
    plane scores that plane's error, one bridging planes fails them all."""
    return min(transfer_rms(H, g1, g2) for g1, g2 in zip(g1s, g2s, strict=True))


def _floor(g1, g2):
    """The error of the DLT of the labelled matches alone (px): the proxy's own noise."""
    if isinstance(g1, tuple):
        return min(_floor(a, b) for a, b in zip(g1, g2, strict=True))
    return transfer_rms(explorer.estimate_homography(g1, g2, method="dlt").H, g1, g2)


def _plane_table(cases, results, floors):
    """Per plane (or scene): its labelled matches and input, the floor and each method's
    median error over the seeds (px)."""
    rows = [
        "",
        "Per case (median over the seeds, px; floor: the DLT of the labelled matches alone):",
        "",
        "| case | labelled / input | floor | " + " | ".join(results) + " |",
        "| --- | --- | --- |" + " --- |" * len(results),
    ]
    for j, (name, x1, _x2, g1, _g2) in enumerate(cases):
        n = "+".join(str(len(g)) for g in g1) if isinstance(g1, tuple) else str(len(g1))
        cells = " | ".join(f"{np.median(v[:, j]):.2f}" for v in results.values())
        rows.append(f"| {name} | {n} / {len(x1)} | {floors[j]:.2f} | {cells} |")
    return rows


def h_cases(seeds, scenes):
    """{case: (data(seed) -> [(name, x1, x2, g1, g2)], what is scored, error, per-case floors or None)}."""
    wb = explorer.load_pair("whiteboard")
    w1, w2 = wb.tentative()
    v1, v2 = wb.validation
    out = {"whiteboard": (lambda s: [("whiteboard", w1, w2, v1, v2)], "the hand-annotated points", transfer_rms, None)}
    planes, scenes_ = adelaide_h_cases(), adelaide_scene_cases()
    out["AdelaideRMF planes"] = (
        lambda s: planes,
        f"the plane's labelled matches ({len(planes)} planes, each with its scene's outliers)",
        transfer_rms,
        [_floor(g1, g2) for *_, g1, g2 in planes],
    )
    out["AdelaideRMF scenes"] = (
        lambda s: scenes_,
        f"the labelled matches of the plane the estimate fits best ({len(scenes_)} scenes, every match)",
        nearest_plane_rms,
        [_floor(g1, g2) for *_, g1, g2 in scenes_],
    )
    warps = warp_cases()[0]
    out["real images under known warps"] = (
        lambda s: warps,
        f"a grid of image 1 against the true warp ({len(warps)} warped real images, SIFT matches; "
        "benchmarks/h_warps.py)",
        transfer_rms,
        None,
    )
    for e in (0.3, 0.5, 0.7):
        data = [[(e, *synthetic_h(e, s, k)) for k in range(scenes)] for s in range(seeds)]
        get = lambda s, d=data: d[s]  # noqa: E731
        out[f"planes, {round(100 * e)} % outliers"] = (get, "the noise-free inliers", transfer_rms, None)
    return out


def h_sections(hm, seeds, scenes, lines, verdicts):
    """The H tables (whiteboard, AdelaideRMF planes and scenes, synthetic planes) appended to
    ``lines`` and their summary rows to ``verdicts``; returns {case: {method: errors (seeds,
    items)}}."""
    h_anchors = [k for k in hm if not k.startswith("explorer")]
    out = {}
    for case, (data, what, error, floors) in h_cases(seeds, scenes).items():
        lines += _table(f"H: {case}", f"RMS transfer error of {what}.")
        res = out[case] = _run(hm, data, seeds, lines, error=error)
        verdicts.append(_verdict(f"H, {case}", res, h_anchors))
        if floors is not None:
            lines.append(fmt_row("floor: DLT of the labelled matches", np.array([floors]), 0.0))
            lines += _plane_table(data(0), res, floors)
    return out


# ------------------------------------------------------------------------- main
def selected(methods, names):
    """The entries of ``methods`` named in ``names`` (row names, or explorer's method names
    such as ``ransac`` for "explorer ransac"), in their order; ``SystemExit`` naming an unknown one."""
    keys = [n if n in methods else f"explorer {n}" for n in names]
    unknown = [n for n, k in zip(names, keys) if k not in methods]
    if unknown:
        raise SystemExit(f"--methods: unknown {unknown}; known: {sorted(methods)}")
    return {k: methods[k] for k in keys}


def f_sections(seeds, scenes, quick, lines, verdicts, only=None):
    """The F tables (real pairs, synthetic cases, the pure rotation) appended to ``lines``
    and their summary rows to ``verdicts``; ``only``: the method names kept (:func:`selected`)."""
    methods = f_methods()
    if quick:
        methods = {k: methods[k] for k in ("explorer default", "explorer lmeds", "cv2 USAC_MAGSAC")}
    if only:
        methods = selected(methods, only)
    anchors = [k for k in methods if not k.startswith("explorer")]
    ranked = "explorer default" in methods and bool(anchors)  # a summary row needs both
    real = real_pairs()
    lines += _table("F on real pairs", "Pairs: " + ", ".join(f"{n} ({len(x1)} matches)" for n, x1, *_ in real))
    res = _run(methods, lambda s: real, seeds, lines)
    verdicts += [_verdict("F, real pairs", res, anchors)] if ranked else []
    lines += [
        "",
        "Per pair (median over the seeds, px):",
        "",
        "| method | " + " | ".join(n for n, *_ in real) + " |",
        "| --- |" + " --- |" * len(real),
    ]
    lines += [f"| {k} | " + " | ".join(f"{e:.2f}" for e in np.median(v, axis=0)) + " |" for k, v in res.items()]
    for case in F_CASES:
        data = [[(case, *synthetic_f(case, s, k)) for k in range(scenes)] for s in range(seeds)]
        lines += _table(f"F, synthetic: {case}")
        res = _run(methods, lambda s, d=data: d[s], seeds, lines)
        verdicts += [_verdict(f"F, {case}", res, anchors)] if ranked else []
    if "explorer default" not in methods:
        return
    share = rotation_verdicts(seeds, scenes)
    lines += [
        "",
        "## F, synthetic: a pure rotation",
        "",
        f"The default returns a failure or GRIC's verdict H (no F exists) on {100 * share:.0f} % of "
        f"{seeds * scenes} scenes.",
    ]


def _table(title, note=""):
    return [
        "",
        f"## {title}",
        "",
        *([note, ""] if note else []),
        "| method | median RMS (px) | failures per seed | ms |",
        "| --- | --- | --- | --- |",
    ]


def _verdict(section, results, anchors):
    """A row of the summary: the default against the best anchor of a section (by the mean
    median, then failures) -- ahead only when no worse on both."""
    m, *_, f, _, _ = summary(results["explorer default"])
    rivals = {k: summary(v) for k, v in results.items() if k in anchors}
    best = min(rivals, key=lambda k: (rivals[k][0], rivals[k][3]))
    bm, bf = rivals[best][0], rivals[best][3]
    most = min(rivals, key=lambda k: (rivals[k][3], rivals[k][0]))
    ahead = all(m <= r[0] and f <= r[3] for r in rivals.values())
    return (
        f"| {section} | {m:.3f} / {f:.2f} | {best}: {bm:.3f} / {bf:.2f} | "
        f"{most}: {rivals[most][0]:.3f} / {rivals[most][3]:.2f} | {'yes' if ahead else 'no'} |"
    )


def _run(methods, data, seeds, lines, error=None):
    results = {}
    for name, fn in methods.items():
        err, ms = score(fn, data, seeds, error)
        results[name] = err
        lines.append(fmt_row(name, err, ms))
        print(lines[-1], flush=True)
    return results


def kept_f_parts(text):
    """(the sentence saying which command gave its F parts, the F summary rows, the F sections)
    of an earlier robust.md (its own "F parts from" sentence where it kept them too)."""
    rows = text.split("\n")
    command = next((r.split(" (")[0] for r in rows if r.startswith("Command: ")), "Command: unknown")
    kept = next((r.split(". H parts: ")[0] + "." for r in rows if r.startswith("F parts from ")), None)
    f_rows = [r for r in rows if r.startswith("| F, ")]
    start = next(i for i, r in enumerate(rows) if r.startswith("## F"))
    stop = next(i for i, r in enumerate(rows) if r.startswith("## H"))
    while rows[stop - 1] == "":
        stop -= 1
    return kept or f"F parts from {command.removeprefix('Command: ')}.", f_rows, [""] + rows[start:stop]


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--scenes", type=int, default=10, help="synthetic scenes per seed and case")
    ap.add_argument("--quick", action="store_true", help="3 seeds, 5 scenes, no anchors beyond USAC_MAGSAC")
    ap.add_argument("--out", default=str(ROOT / "docs/benchmarks/robust.md"))
    ap.add_argument("--h-only", action="store_true", help="the H sections alone")
    ap.add_argument("--f-only", action="store_true", help="the F sections alone")
    ap.add_argument("--keep-f", action="store_true", help="with --h-only: keep the F parts of the file at --out")
    ap.add_argument("--methods", default="", help="comma-separated F methods kept (e.g. ransac,lmeds)")
    a = ap.parse_args(argv)
    seeds, scenes = (3, 5) if a.quick else (a.seeds, a.scenes)
    from threadpoolctl import threadpool_limits

    if a.h_only and a.f_only:
        raise SystemExit("--h-only and --f-only: choose one")
    cmd = f"python benchmarks/robust.py --seeds {seeds} --scenes {scenes}"
    cmd += (" --h-only" if a.h_only else "") + (" --f-only" if a.f_only else "") + (" --keep-f" if a.keep_f else "")
    cmd += f" --methods {a.methods}" if a.methods else ""
    head = [
        "# Robust F and H on data nobody tuned to",
        "",
        f"Command: `{cmd}` ({os.cpu_count()} cores; anchors at {ANCHOR_THRESHOLD:g} px for F and 3 px for H). "
        "Each cell: the mean over the seeds of the median error over the pairs or scenes (pixels), [min, max] "
        f"over the seeds; failures (> {FAIL:g} px or no answer) per seed, mean [min, max]; median time per call. "
        f"Every synthetic case is {scenes} new scenes per seed.",
        "",
    ]
    lines, verdicts = [], []
    if a.keep_f:
        if not a.h_only:
            raise SystemExit("--keep-f: only with --h-only")
        note, f_verdicts, lines = kept_f_parts(Path(a.out).read_text())
        head[3:3] = ["", f"{note} H parts: `{cmd}`, which kept those F parts and ran the H ones."]
        verdicts += f_verdicts
    with threadpool_limits(1):
        if not a.h_only:
            f_sections(seeds, scenes, a.quick, lines, verdicts, [m for m in a.methods.split(",") if m])
        if not a.f_only:
            hm = h_methods()
            if a.quick:
                hm = {k: hm[k] for k in ("explorer default", "cv2 USAC_MAGSAC")}
            h_sections(hm, seeds, scenes, lines, verdicts)
    summary_lines = [
        "## Summary: the default against every anchor",
        "",
        "Median (px) / failures per seed, means over the seeds; 'ahead': no worse than every anchor on both.",
        "",
        "| case | explorer default | best anchor by median | fewest failures | ahead |",
        "| --- | --- | --- | --- | --- |",
        *verdicts,
    ]
    text = "\n".join(head + summary_lines + lines) + "\n"
    explorer.io.atomic_write_text(a.out, text)
    print("\n".join(summary_lines))


if __name__ == "__main__":
    main()
