"""Variants of the robust H default on every H case of benchmarks/robust.py, side by side.

    python benchmarks/h_variants.py [--seeds 10] [--scenes 10] [--out FILE] [--only TEXT] [--cache-loop]

Each variant is the default (``explorer.estimate_homography``) with options or module
constants of :mod:`explorer.planar.usac_homography` (or, named ``lv.NAME``, of
:mod:`explorer.robust.least_variance`) set for its calls only (its final stage,
``final_refinement``, among them: the noise-adaptive ones of
benchmarks/h_final_variants.py); the tables are those of benchmarks/robust.py's H sections
(whiteboard, AdelaideRMF planes and scenes, real images under known warps, synthetic
planes), with USAC_MAGSAC as the one anchor. How the H default's changes were measured
(docs/estimators.md). ``--only``: the default and the variants whose name holds TEXT.
``--cache-loop``: the USAC loop's outcome is computed once per input, options, score and
random state and reused by every variant (the same results: the loop reads nothing else; its
times are then not comparable).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
import robust  # noqa: E402  (benchmarks/robust.py; puts the project on sys.path)
from h_final_variants import FINAL_STAGES, AdaptiveLoKernel  # noqa: E402

import explorer  # noqa: E402
import explorer.io  # noqa: E402
import explorer.planar.usac_homography as uh  # noqa: E402
import explorer.robust.least_variance as lv  # noqa: E402

#: name: (options of estimate_homography, {constant of usac_homography: value})
VARIANTS = {
    "default": ({}, {}),
    "transfer LM, 10,000 samples (before)": ({"max_iter": 10_000}, {"POLISH_COST": "transfer"}),
    "transfer LM": ({}, {"POLISH_COST": "transfer"}),
    "refinement threshold 1.5x": ({}, {"REFINE_FACTOR": 1.5}),
    "refinement threshold 1x": ({}, {"REFINE_FACTOR": 1.0}),
    "20 inner LO samples": ({}, {"LO_INNER": 20}),
    "MAGSAC++ score": ({"score": "magsac"}, {}),
    "no final refinement": ({"refine": False}, {}),
    **{name: ({}, {"final_refinement": final}) for name, final in FINAL_STAGES.items()},
    "LO's reweighting within k_0.99 s_hat": ({}, {"UsacHomographyKernel": AdaptiveLoKernel}),
    "least-variance weights untested (the smallest factor wins)": ({}, {"lv.Z_TEST": -np.inf}),
    "least-variance weights, Huber alone": ({}, {"lv.M_CONSTANTS": {"huber": 1.345}}),
    "least-variance weights, Cauchy alone": ({}, {"lv.M_CONSTANTS": {"cauchy": 2.385}}),
}


def variant(options, constants):
    """A method (x1, x2, seed) -> H of robust.py: the default with ``options`` and the module
    ``constants`` set during the call (a name of :mod:`explorer.planar.usac_homography`, or
    ``lv.NAME`` of :mod:`explorer.robust.least_variance`)."""

    def where(k):
        return (lv, k[3:]) if k.startswith("lv.") else (uh, k)

    def run(x1, x2, seed):
        saved = {k: getattr(*where(k)) for k in constants}
        try:
            for k, value in constants.items():
                setattr(*where(k), value)
            r = explorer.estimate_homography(x1, x2, rng=seed, **options)
        finally:
            for k, value in saved.items():
                setattr(*where(k), value)
        return r.H if r else None

    return run


def cache_loop():
    """Memoize :func:`explorer.robust.usac.usac_loop` as usac_homography calls it, by its
    inputs: the matches, the score, the options and the random generator's state."""
    loop, memo = uh.usac_loop, {}

    def cached(kernel, score, options, rng, control=None):
        p = kernel.prim
        key = tuple(a.tobytes() for a in (p.x1, p.x2, p.l1, p.l2)) + (type(kernel).__name__, score.name, score.t2)
        key += (repr(options), repr(rng.bit_generator.state))
        if key not in memo:
            memo[key] = loop(kernel, score, options, rng, control)
        return memo[key]

    uh.usac_loop = cached


def _cell(err, adelaide):
    """Mean over the seeds of the median over the cases (4 decimals); AdelaideRMF: / failures
    a seed / the mean of min(error, 5 px); synthetic: +- the seeds' standard deviation."""
    med = np.median(err, axis=1)
    if adelaide:
        fails = float((err > robust.FAIL).sum(axis=1).mean())
        return f"{med.mean():.4f} / {fails:.1f} / {np.minimum(err, robust.FAIL).mean():.3f}"
    return f"{med.mean():.4f}" + (f" ± {med.std():.4f}" if err.shape[1] > 1 else "")


def summary_table(results):
    """Rows of one table: a variant a row, an H case group a column (:func:`_cell`)."""
    cases = list(results)
    rows = ["", "| variant | " + " | ".join(cases) + " |", "|---|" + "---|" * len(cases)]
    for name in next(iter(results.values())):
        cells = (_cell(results[c][name], c.startswith("AdelaideRMF")) for c in cases)
        rows.append(f"| {name.removeprefix('explorer ')} | " + " | ".join(cells) + " |")
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--scenes", type=int, default=10)
    ap.add_argument("--out", default="h_variants.md")
    ap.add_argument("--only", default="", help="the default and the variants whose name holds this text")
    ap.add_argument("--cache-loop", action="store_true", help="compute the USAC loop once per input and state")
    a = ap.parse_args(argv)
    from threadpoolctl import threadpool_limits

    if a.cache_loop:
        cache_loop()
    chosen = {k: v for k, v in VARIANTS.items() if k == "default" or a.only in k}
    methods = {f"explorer {k}": variant(*v) for k, v in chosen.items()}
    methods["cv2 USAC_MAGSAC"] = robust.h_methods()["cv2 USAC_MAGSAC"]
    cmd = f"python benchmarks/h_variants.py --seeds {a.seeds} --scenes {a.scenes}"
    cmd += (f" --only '{a.only}'" if a.only else "") + (" --cache-loop" if a.cache_loop else "")
    lines, verdicts = [f"# H variants: `{cmd}`"], []
    with threadpool_limits(1):
        results = robust.h_sections(methods, a.seeds, a.scenes, lines, verdicts)
    lines[1:1] = summary_table(results)
    explorer.io.atomic_write_text(a.out, "\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
