"""The command line: ``explorer estimate PAIR [--method usac]`` and friends.

Estimates use a pair's tentative matches (:meth:`explorer.pairs.Pair.tentative`: outliers
included, hand-annotated ground truth kept out) and are scored on
:meth:`explorer.pairs.Pair.score_matches`. Every failure is one line on stderr,
``explorer: error: ...``: exit status 2 for a usage mistake, 1 when the command could not
do its work (a bad pair, too few matches, an estimate that fails, a file that cannot be
written), 130 on Ctrl-C; never a traceback (``EXPLORER_TRACEBACK=1`` shows one for an
internal error).
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np
from tqdm import tqdm

from explorer.fundamental import ALL_METHODS, estimate_fundamental
from explorer.geometry.epipolar import rms, symmetric_residuals
from explorer.manifest import MAX_IMAGE_SIDE
from explorer.pairs import list_pairs, load_pair
from explorer.reconstruction import TRIANGULATION_METHODS

ROBUST = {"lmeds", "ransac", "msac", "lo_ransac", "usac"}
#: Most Monte Carlo trials ``explorer uncertainty`` runs.
MAX_TRIALS = 100_000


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


def _progress(desc: str):
    return tqdm_progress(desc) if sys.stderr.isatty() else None


def fail(message) -> int:
    """Print ``explorer: error: message`` as one line on stderr; returns 1 (exit status)."""
    print(f"explorer: error: {' '.join(str(message).split())}", file=sys.stderr)
    return 1


def _written(path, write):
    """``write()`` (which writes ``path``), its OSError said as "cannot write PATH: why"."""
    try:
        return write()
    except OSError as exc:
        raise OSError(f"cannot write {path}: {exc.strerror or exc}") from None


def _estimate(pair, method, seed, progress=True):
    """The estimate of F by ``method`` on the pair's tentative matches, and those matches."""
    x1, x2 = pair.tentative()
    bar = _progress(method) if progress and method in ROBUST else None
    try:
        res = estimate_fundamental(x1, x2, method, rng=seed, **({"progress": bar} if bar else {}))
    except ValueError as exc:
        raise ValueError(f"pair {pair.name} ({len(x1)} tentative matches), {method}: {exc}") from None
    return res, x1, x2


def _score(pair, F):
    """(what, RMS epipolar distance of F) on the pair's scoring matches, or None."""
    rows = pair.score_matches()
    if rows is None:
        return None
    g1, g2, what = rows
    return what, rms(symmetric_residuals(F, g1, g2))


def _label_check(pair, res) -> str | None:
    """How many of the labelled outliers the estimate took as inliers, when labels say."""
    known = pair.inlier_mask()
    if known is None or known.all():
        return None
    wrong = int(np.sum(res.inliers & ~known))
    return f"labelled outliers taken as inliers: {wrong} of {int(np.sum(~known))}"


def _report(pair, method, seed) -> int:
    res, x1, x2 = _estimate(pair, method, seed)
    print(f"pair {pair.name}: {len(x1)} tentative matches, method {method}")
    if not res:
        return fail(f"{method} failed on pair {pair.name}: {res.reason}")
    np.set_printoptions(precision=6, suppress=False)
    print("F (x2^T F x1 = 0, unit Frobenius norm) =")
    print(res.F)
    e1, e2 = res.epipole_pixels
    print(f"epipoles: e1 = ({e1[0]:.2f}, {e1[1]:.2f}) px, e2 = ({e2[0]:.2f}, {e2[1]:.2f}) px")
    print(f"inliers: {res.n_inliers} of {len(x1)}; RMS epipolar distance on them {res.rms:.3f} px")
    check = _label_check(pair, res)
    if check:
        print(check)
    gt = _score(pair, res.F)
    if gt is not None:
        print(f"RMS epipolar distance on {gt[0]}: {gt[1]:.3f} px")
    print(f"iterations: {res.iterations}; time {res.elapsed * 1e3:.1f} ms")
    for w in res.warnings:
        print(f"warning: {w}")
    return 0


def _compare(pair, seed) -> int:
    rows = pair.score_matches()
    scored = f"scored on {rows[2]}" if rows else "no ground truth to score on"
    print(f"pair {pair.name}: every method on {len(pair.tentative()[0])} tentative matches, {scored}")
    print(f"{'method':16s} {'inliers':>8s} {'RMS in':>8s} {'RMS gt':>9s} {'ms':>8s}")
    done = 0
    for method in ALL_METHODS:
        try:
            res = _estimate(pair, method, seed, progress=False)[0]
        except ValueError as exc:
            print(f"{method:16s} refused: {exc}")
            continue
        if not res:
            print(f"{method:16s} failed: {res.reason}")
            continue
        done += 1
        gt = _score(pair, res.F)
        gts = f"{gt[1]:9.3f}" if gt is not None else f"{'-':>9s}"
        print(f"{method:16s} {res.n_inliers:8d} {res.rms:8.3f} {gts} {res.elapsed * 1e3:8.1f}")
    return 0 if done else fail(f"no method could estimate F on pair {pair.name}")


def _uncertainty(pair, method, trials, seed) -> int:
    from explorer.geometry.fundamental.uncertainty import covariance_analytic, covariance_monte_carlo

    res, x1, x2 = _estimate(pair, method, seed, progress=False)
    if not res:
        return fail(f"{method} failed on pair {pair.name}: {res.reason}")
    x1, x2 = x1[res.inliers], x2[res.inliers]
    if len(x1) < 9:
        return fail(f"{method} kept {len(x1)} inliers on pair {pair.name}: a covariance of F needs at least 9")
    ca = covariance_analytic(res.F, x1, x2)
    cm = covariance_monte_carlo(
        res.F,
        x1,
        x2,
        lambda a, b: estimate_fundamental(a, b, method, rng=seed, degeneracy_check=False).F,
        n_trials=trials,
        rng=seed,
        progress=_progress("Monte Carlo"),
    )
    if not cm:
        return fail(f"Monte Carlo failed on pair {pair.name}: {cm.reason}")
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
    res = estimate_fundamental(pm.x1, pm.x2, rng=0) if len(pm) >= 8 else None
    if res:
        print(f"F ({res.method}): {res.n_inliers} inliers, RMS {res.rms:.3f} px")
        gt = _score(pair.scaled((im1.scale, im2.scale)), res.F)
        if gt is not None:
            print(f"RMS epipolar distance on {gt[0]}: {gt[1]:.3f} px")
    if out:
        meta = {"pair": pair.name, "matcher": method, "scales": [list(im1.scale), list(im2.scale)]}
        path = _written(out, lambda: save_matches(out, x1=pm.x1, x2=pm.x2, scores=pm.scores, meta=meta, **seg))
        print(f"saved to {path}")
    return 0


def _reconstruct(pair, args) -> int:
    from explorer.export import export
    from explorer.pipeline import reconstruct_pair

    r = reconstruct_pair(
        pair.select(pair.tentative_mask()),
        estimator=args.method,
        triangulation=args.triangulation,
        planes=not args.no_planes,
        metric=not args.projective,
        rng=args.seed,
        progress=_progress("reconstruct"),
    )
    if not r:
        return fail(f"no reconstruction of pair {pair.name}: {r.reason}")
    c, ok = r.cameras, r.valid
    print(
        f"pair {pair.name}: {c.kind} reconstruction of {len(ok)} inlier matches ({args.method}, {args.triangulation})"
    )
    err = f"{np.sqrt(np.mean(r.reprojection_errors[ok] ** 2)):.3f} px" if ok.any() else "-"
    print(f"valid points: {int(ok.sum())}, reprojection RMS {err}, noise level {r.source['sigma_px']:.3f} px")
    if c.kind == "metric":
        angle = np.degrees(np.arccos(np.clip((np.trace(c.R) - 1) / 2, -1, 1)))
        print(f"motion: rotation {angle:.2f} deg, t = {np.array2string(c.t, precision=4)} (|t| = 1)")
    for q in r.planes:
        normal = np.array2string(q.normal, precision=3)
        print(f"plane {q.label}: {len(q.members)} points, normal {normal}, offset {q.offset:.3f}, rms {q.rms:.2g}")
    for path in args.export or []:
        print(f"wrote {_written(path, lambda p=path: export(r, p))}")
    return 0


class _Parser(argparse.ArgumentParser):
    """argparse whose usage errors are one line, ``explorer: error: ...``, exit status 2."""

    def error(self, message):
        self.exit(2, f"explorer: error: {' '.join(message.split())} (see {self.prog} --help)\n")


def _integer(lo: int, hi: int):
    """An argparse type: an integer from ``lo`` to ``hi``."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text[:40]!r} is not an integer") from None
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"must be an integer from {lo} to {hi}, got {value}")
        return value

    return parse


SEED = _integer(0, 2**63 - 1)


def parser() -> argparse.ArgumentParser:
    """The argument parser of ``explorer``."""
    top = _Parser(prog="explorer", description="Two-view geometry explorer")
    sub = top.add_subparsers(dest="command", required=True)
    est = sub.add_parser("estimate", help="estimate F on a pair's tentative matches")
    est.add_argument("pair", help=f"a bundled pair ({', '.join(list_pairs())}) or a pair folder")
    est.add_argument("--method", default="usac", choices=ALL_METHODS)
    est.add_argument("--seed", type=SEED, default=0, help="seed of the robust methods' sampling")
    est.add_argument("--all", action="store_true", help="run every method and print a table")
    unc = sub.add_parser("uncertainty", help="covariance of F: analytic (eq. 39-40) and Monte Carlo (eq. 32)")
    unc.add_argument("pair")
    unc.add_argument("--method", default="nonlinear", choices=ALL_METHODS)
    unc.add_argument("--trials", type=_integer(2, MAX_TRIALS), default=100)
    unc.add_argument("--seed", type=SEED, default=0)
    mat = sub.add_parser("match", help="match points (and segments) between a pair's images")
    mat.add_argument("pair", help="a bundled pair, a pair folder, or two image files")
    mat.add_argument("image2", nargs="?", help="with two image files: the second")
    mat.add_argument("--method", default="sift", help="point matcher (sift, orb, akaze, kornia_sift, harris_zncc, ...)")
    mat.add_argument("--lines", action="store_true", help="also detect and match line segments")
    mat.add_argument("--out", help="save the matches (.csv, .npz or .json)")
    mat.add_argument(
        "--max-size", type=_integer(1, MAX_IMAGE_SIDE), default=None, help="downscale images to this longer side first"
    )
    rec = sub.add_parser("reconstruct", help="triangulate a pair's matches (metric with K, else projective)")
    rec.add_argument("pair", help="a bundled pair or a pair folder with matches")
    rec.add_argument("--method", default="usac", choices=ALL_METHODS, help="estimator of F")
    rec.add_argument("--triangulation", default="optimal", choices=TRIANGULATION_METHODS)
    rec.add_argument("--projective", action="store_true", help="ignore the intrinsics: the projective frame of F")
    rec.add_argument("--no-planes", action="store_true", help="skip the plane growing")
    rec.add_argument(
        "--export", action="append", metavar="PATH", help="write the result (.ply, .json, ...); repeatable"
    )
    rec.add_argument("--seed", type=SEED, default=0)
    sub.add_parser("pairs", help="list the bundled sample pairs")
    lab = sub.add_parser("lab", help="JupyterLab (127.0.0.1, token on) in your workspace, the app shown on a pair")
    _server_arguments(lab)
    app = sub.add_parser("app", help="the app alone in a browser window (Voila; 127.0.0.1, token on)")
    _server_arguments(app)
    return top


def _server_arguments(p) -> None:
    """The arguments of ``explorer lab`` and ``explorer app``."""
    p.add_argument(
        "pair",
        nargs="*",
        help="a bundled pair (default corridor), a pair folder, a folder of two images, or two image files",
    )
    p.add_argument("--port", type=_integer(1, 65535), default=None, help="default: a free port")
    p.add_argument("--no-browser", action="store_true", help="print the URL, open no browser")
    p.add_argument(
        "--workspace",
        default=None,
        help="the folder of your notebooks and exports (default: ./explorer-workspace, else ~/explorer)",
    )


def _serve(args) -> int:
    """``explorer lab`` or ``explorer app``: the pair checked first, then the server."""
    from explorer.app import launch
    from explorer.app.pair_args import checked_pair_spec
    from explorer.app.workspace import check_workspace

    spec = checked_pair_spec(args.pair)
    if args.workspace is not None:
        check_workspace(args.workspace)
    kw = {"open_browser": not args.no_browser, "workspace": args.workspace}
    if args.command == "app":
        return int(launch.app(spec, args.port, **kw) or 0)
    return int(launch.lab(args.port, pair=spec, **kw) or 0)


def _run(args) -> int:
    if args.command == "pairs":
        print("\n".join(list_pairs()))
        return 0
    if args.command in ("lab", "app"):
        return _serve(args)
    pair = load_pair((args.pair, args.image2) if getattr(args, "image2", None) else args.pair)
    if args.command == "match":
        return _match(pair, args.method, args.lines, args.out, args.max_size)
    if args.command == "reconstruct":
        return _reconstruct(pair, args)
    if args.command == "uncertainty":
        return _uncertainty(pair, args.method, args.trials, args.seed)
    return _compare(pair, args.seed) if args.all else _report(pair, args.method, args.seed)


def main(argv=None) -> int:
    """Run the ``explorer`` command line.

    Parameters
    ----------
    argv : list of str, optional
        The arguments after the program's name (default ``sys.argv[1:]``), e.g.
        ``["estimate", "corridor", "--method", "usac"]``; ``explorer --help`` lists the
        commands.

    Returns
    -------
    int
        The exit status: 0 on success, 1 after a one-line ``explorer: error: ...`` on
        stderr (a bad file or option, an estimation that failed), 130 when interrupted.
        argparse's usage errors exit with 2 through SystemExit.
    """
    args = parser().parse_args(argv)
    try:
        return _run(args)
    except KeyboardInterrupt:
        print("explorer: interrupted", file=sys.stderr)
        return 130
    except (ValueError, OSError) as exc:
        return fail(exc)
    except Exception as exc:
        if os.environ.get("EXPLORER_TRACEBACK"):
            raise
        return fail(f"internal error, {type(exc).__name__}: {exc} (EXPLORER_TRACEBACK=1 shows where)")


if __name__ == "__main__":
    sys.exit(main())
