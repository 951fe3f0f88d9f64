"""The command line: ``explorer estimate PAIR --method lmeds`` and friends."""

from __future__ import annotations

import argparse
import sys

import numpy as np
from tqdm import tqdm

from explorer.fundamental import ALL_METHODS, estimate_fundamental
from explorer.geometry.epipolar import rms, symmetric_residuals
from explorer.pairs import list_pairs, load_pair
from explorer.reconstruction import TRIANGULATION_METHODS

ROBUST = {"lmeds", "ransac", "msac", "lo_ransac"}


def tqdm_progress(desc: str):
    """A ``progress(done, total)`` callable drawing a tqdm bar (command line)."""
    bar = {"bar": None}

    def update(done, total):
        if bar["bar"] is None:
            bar["bar"] = tqdm(total=total, desc=desc, leave=False)
        bar["bar"].total = total
        bar["bar"].n = done
        bar["bar"].refresh()
        if done >= total:
            bar["bar"].close()

    return update


def _estimate(pair, method, seed, progress=True):
    x1, x2 = pair.matches(0) if 1 in pair.label_meaning else pair.matches()
    opts = {"progress": tqdm_progress(method)} if progress and method in ROBUST and sys.stderr.isatty() else {}
    return estimate_fundamental(x1, x2, method, rng=seed, **opts), x1, x2


def _score(pair, F):
    """RMS epipolar distance on the hand-annotated (label 1) matches, or None."""
    if 1 not in pair.label_meaning:
        return None
    g1, g2 = pair.matches(1)
    return rms(symmetric_residuals(F, g1, g2)) if len(g1) else None


def _report(pair, method, seed) -> int:
    res, x1, x2 = _estimate(pair, method, seed)
    print(f"pair {pair.name}: {len(x1)} matches, method {method}")
    if not res:
        print(f"failed: {res.reason}")
        return 1
    np.set_printoptions(precision=6, suppress=False)
    print("F (x2^T F x1 = 0, unit Frobenius norm) =")
    print(res.F)
    e1, e2 = res.epipole_pixels
    print(f"epipoles: e1 = ({e1[0]:.2f}, {e1[1]:.2f}) px, e2 = ({e2[0]:.2f}, {e2[1]:.2f}) px")
    print(f"inliers: {res.n_inliers} of {len(x1)}; RMS epipolar distance on them {res.rms:.3f} px")
    gt = _score(pair, res.F)
    if gt is not None:
        print(f"RMS epipolar distance on the hand-annotated matches: {gt:.3f} px")
    print(f"iterations: {res.iterations}; time {res.elapsed * 1e3:.1f} ms")
    for w in res.warnings:
        print(f"warning: {w}")
    return 0


def _compare(pair, seed) -> int:
    print(f"pair {pair.name}: every method, RMS epipolar distance in pixels")
    print(f"{'method':16s} {'inliers':>8s} {'RMS in':>8s} {'RMS hand':>9s} {'ms':>8s}")
    for method in ALL_METHODS:
        res, x1, x2 = _estimate(pair, method, seed, progress=False)
        if not res:
            print(f"{method:16s} failed: {res.reason}")
            continue
        gt = _score(pair, res.F)
        gts = f"{gt:9.3f}" if gt is not None else f"{'-':>9s}"
        print(f"{method:16s} {res.n_inliers:8d} {res.rms:8.3f} {gts} {res.elapsed * 1e3:8.1f}")
    return 0


def _uncertainty(pair, method, trials, seed) -> int:
    from explorer.geometry.fundamental.uncertainty import covariance_analytic, covariance_monte_carlo

    res, x1, x2 = _estimate(pair, method, seed, progress=False)
    if not res:
        print(f"failed: {res.reason}")
        return 1
    x1, x2 = x1[res.inliers], x2[res.inliers]
    ca = covariance_analytic(res.F, x1, x2)
    cm = covariance_monte_carlo(
        res.F,
        x1,
        x2,
        lambda a, b: estimate_fundamental(a, b, method, rng=seed, degeneracy_check=False).F,
        n_trials=trials,
        rng=seed,
        progress=tqdm_progress("Monte Carlo") if sys.stderr.isatty() else None,
    )
    if not cm:
        print(f"Monte Carlo failed: {cm.reason}")
        return 1
    print(f"pair {pair.name}, method {method}, {len(x1)} inliers, noise sigma {ca.sigma:.3f} px")
    for image in (1, 2):
        e = res.epipole_pixels[image - 1]
        sa = np.sqrt(np.diag(ca.epipole_covariance(image)))
        sm = np.sqrt(np.diag(cm.epipole_covariance(image)))
        print(
            f"epipole {image}: ({e[0]:.1f}, {e[1]:.1f}) px; std analytic ({sa[0]:.2f}, {sa[1]:.2f}), "
            f"Monte Carlo over {cm.n_trials} trials ({sm[0]:.2f}, {sm[1]:.2f}) px"
        )
    return 0


def _match(pair, method, lines, out, max_size) -> int:
    from explorer.matches_io import save_matches
    from explorer.matching import match_points, match_segments

    im1, im2 = pair.load_images(max_size=max_size)
    pm = match_points(im1.pixels, im2.pixels, method)
    print(
        f"pair {pair.name}: {len(pm)} {method} matches from {pm.n_keypoints[0]} and {pm.n_keypoints[1]} keypoints "
        f"in {pm.elapsed * 1e3:.0f} ms"
    )
    seg = {}
    if lines:
        sm = match_segments(im1.pixels, im2.pixels)
        print(
            f"{len(sm)} segment matches from {sm.n_segments[0]} and {sm.n_segments[1]} segments "
            f"in {sm.elapsed * 1e3:.0f} ms"
        )
        seg = {"s1": sm.s1, "s2": sm.s2, "segment_scores": sm.scores}
    res = estimate_fundamental(pm.x1, pm.x2, "lmeds", rng=0) if len(pm) >= 8 else None
    if res:
        print(f"LMedS F: {res.n_inliers} inliers, RMS {res.rms:.3f} px")
        gt = _score(pair.scaled((im1.scale, im2.scale)), res.F)
        if gt is not None:
            print(f"RMS epipolar distance on the hand-annotated matches: {gt:.3f} px")
    if out:
        meta = {"pair": pair.name, "matcher": method, "scales": [list(im1.scale), list(im2.scale)]}
        path = save_matches(out, x1=pm.x1, x2=pm.x2, scores=pm.scores, meta=meta, **seg)
        print(f"saved to {path}")
    return 0


def _reconstruct(pair, args) -> int:
    from explorer.export import export
    from explorer.pipeline import reconstruct_pair

    r = reconstruct_pair(
        pair,
        estimator=args.method,
        triangulation=args.triangulation,
        planes=not args.no_planes,
        metric=not args.projective,
        rng=args.seed,
        progress=tqdm_progress("reconstruct") if sys.stderr.isatty() else None,
    )
    if not r:
        print(f"no reconstruction: {r.reason}")
        return 1
    c, ok = r.cameras, r.valid
    err = np.sqrt(np.mean(r.reprojection_errors[ok] ** 2)) if ok.any() else float("nan")
    print(
        f"pair {pair.name}: {c.kind} reconstruction of {len(ok)} inlier matches ({args.method}, {args.triangulation})"
    )
    print(f"valid points: {int(ok.sum())}, reprojection RMS {err:.3f} px, noise level {r.source['sigma_px']:.3f} px")
    if c.kind == "metric":
        angle = np.degrees(np.arccos(np.clip((np.trace(c.R) - 1) / 2, -1, 1)))
        print(f"motion: rotation {angle:.2f} deg, t = {np.array2string(c.t, precision=4)} (|t| = 1)")
    for q in r.planes:
        normal = np.array2string(q.normal, precision=3)
        print(f"plane {q.label}: {len(q.members)} points, normal {normal}, offset {q.offset:.3f}, rms {q.rms:.2g}")
    for path in args.export or []:
        print(f"wrote {export(r, path)}")
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="explorer", description="Two-view geometry explorer")
    sub = parser.add_subparsers(dest="command", required=True)
    est = sub.add_parser("estimate", help="estimate F on a pair's matches")
    est.add_argument("pair", help=f"a bundled pair ({', '.join(list_pairs())}) or a pair folder")
    est.add_argument("--method", default="lmeds", choices=ALL_METHODS)
    est.add_argument("--seed", type=int, default=0, help="seed of the robust methods' sampling")
    est.add_argument("--all", action="store_true", help="run every method and print a table")
    unc = sub.add_parser("uncertainty", help="covariance of F: analytic (eq. 39-40) and Monte Carlo (eq. 32)")
    unc.add_argument("pair")
    unc.add_argument("--method", default="nonlinear", choices=ALL_METHODS)
    unc.add_argument("--trials", type=int, default=100)
    unc.add_argument("--seed", type=int, default=0)
    mat = sub.add_parser("match", help="match points (and segments) between a pair's images")
    mat.add_argument("pair", help="a bundled pair, a pair folder, or two image files")
    mat.add_argument("image2", nargs="?", help="with two image files: the second")
    mat.add_argument("--method", default="sift", help="point matcher (sift, orb, akaze, kornia_sift, harris_zncc, ...)")
    mat.add_argument("--lines", action="store_true", help="also detect and match line segments")
    mat.add_argument("--out", help="save the matches (.csv, .npz or .json)")
    mat.add_argument("--max-size", type=int, default=None, help="downscale images to this longer side first")
    rec = sub.add_parser("reconstruct", help="triangulate a pair's matches (metric with K, else projective)")
    rec.add_argument("pair", help="a bundled pair or a pair folder with matches")
    rec.add_argument("--method", default="lmeds", choices=ALL_METHODS, help="estimator of F")
    rec.add_argument("--triangulation", default="optimal", choices=TRIANGULATION_METHODS)
    rec.add_argument("--projective", action="store_true", help="ignore the intrinsics: the projective frame of F")
    rec.add_argument("--no-planes", action="store_true", help="skip the plane growing")
    rec.add_argument(
        "--export", action="append", metavar="PATH", help="write the result (.ply, .json, ...); repeatable"
    )
    rec.add_argument("--seed", type=int, default=0)
    sub.add_parser("pairs", help="list the bundled sample pairs")
    lab = sub.add_parser("lab", help="start JupyterLab (127.0.0.1, token on) with the app on the corridor pair")
    lab.add_argument("--port", type=int, default=None, help="default: a free port")
    lab.add_argument("--no-browser", action="store_true", help="print the URL, open no browser")
    args = parser.parse_args(argv)
    if args.command == "pairs":
        print("\n".join(list_pairs()))
        return 0
    if args.command == "lab":
        from explorer.app.launch import lab as start_lab

        return int(start_lab(args.port, open_browser=not args.no_browser) or 0)
    try:
        pair = load_pair((args.pair, args.image2) if getattr(args, "image2", None) else args.pair)
        if args.command == "match":
            return _match(pair, args.method, args.lines, args.out, args.max_size)
        if args.command == "reconstruct":
            return _reconstruct(pair, args)
    except (ValueError, FileNotFoundError) as exc:
        parser.error(str(exc))
    if args.command == "uncertainty":
        return _uncertainty(pair, args.method, args.trials, args.seed)
    return _compare(pair, args.seed) if args.all else _report(pair, args.method, args.seed)


if __name__ == "__main__":
    sys.exit(main())
