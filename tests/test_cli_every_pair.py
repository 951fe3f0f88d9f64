"""Every CLI subcommand on every bundled pair: exit status 0, or 1 with one line on stderr
and never a traceback; the numbers printed are the library's on the same rows.

The rows are read here from the manifests' explicit label roles (not through
``Pair.tentative``): the estimators see every match but the hand-annotated ground truth,
and scores use the hand-annotated matches, else the labelled inliers.
"""

import json
import re
from pathlib import Path

import numpy as np
import pytest

import explorer
import explorer.cli as cli
from explorer.cli import main
from explorer.geometry.epipolar import rms, symmetric_residuals

ROOT = Path(__file__).resolve().parent.parent
PAIRS = explorer.list_pairs()
FAST = ("normalized", "lmeds", "opencv_8point", "opencv_lmeds")  # one of each family, for --all


def roles(name) -> dict:
    """{label: role} straight from the manifest's JSON."""
    man = json.loads((ROOT / "sample_pairs" / name / "manifest.json").read_text())
    return {int(k): v["role"] for k, v in man["matches"]["labels"].items()}


def rows(name):
    """(pair, estimation mask (N,), scoring (x1, x2) or None), from the manifest's roles."""
    pair = explorer.load_pair(name)
    role = np.array([roles(name).get(int(k), "tentative") for k in pair.labels])
    est = role != "ground_truth"
    if np.any(~est):
        return pair, est, (pair.x1[~est], pair.x2[~est])
    right = np.isin(role, ["inlier", "plane"])
    if np.all(right | (role == "outlier")) and right.any():
        return pair, est, (pair.x1[right], pair.x2[right])
    return pair, est, None


def run(capsys, argv):
    """(exit status, stdout); checks the contract: 0, or 1 with one error line on stderr."""
    code = main(argv)
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err and "internal error" not in err, err
    assert code in (0, 1), (argv, code)
    if code == 1:
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("explorer: error: "), err
    return code, out


def number(pattern, text) -> tuple:
    m = re.search(pattern, text)
    assert m, (pattern, text)
    return m.groups()


def test_the_manifests_give_every_label_a_role():
    assert set(PAIRS) >= {"corridor", "unihouse", "elderhalla", "whiteboard", "fountain", "synthetic_points"}
    for name in PAIRS:
        r = roles(name)
        assert r and set(r.values()) <= set(explorer.manifest.ROLES), name
        assert explorer.load_pair(name).label_roles == r


def test_pairs_lists_every_pair(capsys):
    code, out = run(capsys, ["pairs"])
    assert code == 0 and out.split() == PAIRS


@pytest.mark.slow
@pytest.mark.parametrize("name", PAIRS)
def test_estimate(capsys, name):
    pair, est, score = rows(name)
    x1, x2 = pair.x1[est], pair.x2[est]
    code, out = run(capsys, ["estimate", name, "--method", "lmeds"])
    assert f"pair {pair.name}: {len(x1)} tentative matches" in out
    r = explorer.estimate_fundamental(x1, x2, "lmeds", rng=0)
    assert code == (0 if r else 1)
    if not r:
        return
    n, total, rms_in = number(r"inliers: (\d+) of (\d+); RMS epipolar distance on them ([\d.]+) px", out)
    assert (int(n), int(total), rms_in) == (r.n_inliers, len(x1), f"{r.rms:.3f}")
    if score is None:
        assert not re.search(r"RMS epipolar distance on the \d+", out)
        return
    (gt,) = number(r"RMS epipolar distance on the \d+ [a-z-]+ [a-z]+: ([\d.]+) px", out)
    assert gt == f"{rms(symmetric_residuals(r.F, *score)):.3f}"


@pytest.mark.slow
def test_unihouse_is_fitted_on_all_its_matches_not_its_outliers(capsys):
    """unihouse's label 0 means outlier: F comes from all 2,084 matches and fits its planes."""
    code, out = run(capsys, ["estimate", "unihouse", "--method", "lmeds"])
    assert code == 0 and "2084 tentative matches" in out
    (gt,) = number(r"RMS epipolar distance on the 1739 labelled inliers: ([\d.]+) px", out)
    assert float(gt) < 1.0


@pytest.mark.slow
@pytest.mark.parametrize("name", PAIRS)
def test_estimate_all(capsys, monkeypatch, name):
    monkeypatch.setattr(cli, "ALL_METHODS", FAST)
    pair, est, score = rows(name)
    x1, x2 = pair.x1[est], pair.x2[est]
    code, out = run(capsys, ["estimate", name, "--all"])
    table = {line.split()[0]: line.split()[1:] for line in out.splitlines()[2:]}
    assert set(table) == set(FAST)
    succeeded = 0
    for method in FAST:
        r = explorer.estimate_fundamental(x1, x2, method, rng=0)
        if not r:
            assert table[method][0] == "failed:", method
            continue
        succeeded += 1
        n, rms_in, gt = table[method][:3]
        assert (int(n), rms_in) == (r.n_inliers, f"{r.rms:.3f}"), method
        want = "-" if score is None else f"{rms(symmetric_residuals(r.F, *score)):.3f}"
        assert gt == want, method
    assert code == (0 if succeeded else 1)


@pytest.mark.slow
@pytest.mark.parametrize("name", PAIRS)
def test_uncertainty(capsys, name):
    pair, est, _ = rows(name)
    code, out = run(capsys, ["uncertainty", name, "--method", "normalized", "--trials", "3"])
    r = explorer.estimate_fundamental(pair.x1[est], pair.x2[est], "normalized", rng=0)
    assert code == (0 if r else 1)
    if not r:
        return
    (n,) = number(r"(\d+) inliers, noise sigma", out)
    assert int(n) == r.n_inliers
    for image, e in zip((1, 2), r.epipole_pixels, strict=True):
        x, y, trials = number(rf"epipole {image}: \((-?[\d.]+), (-?[\d.]+)\) px.*over (\d+) trials", out)
        assert (x, y) == (f"{e[0]:.1f}", f"{e[1]:.1f}") and 2 <= int(trials) <= 3


@pytest.mark.slow
@pytest.mark.parametrize("name", PAIRS)
def test_match(capsys, name, tmp_path):
    from explorer.matching import match_points

    out_file = tmp_path / "m.npz"
    code, out = run(capsys, ["match", name, "--method", "orb", "--max-size", "320", "--out", str(out_file)])
    assert code == 0
    pair = explorer.load_pair(name)
    im1, im2 = pair.load_images(max_size=320)
    pm = match_points(im1.pixels, im2.pixels, "orb")
    (n,) = number(r": (\d+) orb matches", out)
    assert int(n) == len(pm) and len(explorer.load_matches(out_file)["x1"]) == len(pm)
    r = explorer.estimate_fundamental(pm.x1, pm.x2, rng=0) if len(pm) >= 8 else None
    if r:
        k, e = number(r"F \(usac\): (\d+) inliers, RMS ([\d.]+) px", out)
        assert (int(k), e) == (r.n_inliers, f"{r.rms:.3f}")


@pytest.mark.slow
@pytest.mark.parametrize("name", PAIRS)
def test_reconstruct(capsys, name, tmp_path):
    from explorer.pipeline import reconstruct_pair

    pair, est, _ = rows(name)
    ply = tmp_path / "cloud.ply"
    code, out = run(capsys, ["reconstruct", name, "--no-planes", "--export", str(ply)])
    r = reconstruct_pair(pair.select(est), planes=False, rng=0)
    assert code == (0 if r else 1)
    if not r:
        return
    (n,) = number(r"reconstruction of (\d+) inlier matches", out)
    (valid,) = number(r"valid points: (\d+)", out)
    assert (int(n), int(valid)) == (len(r.valid), int(r.valid.sum()))
    assert ply.is_file() and f"wrote {ply}" in out


@pytest.mark.slow
def test_reconstruct_with_planes_prints_the_library_planes(capsys):
    from explorer.pipeline import reconstruct_pair

    pair, est, _ = rows("corridor")
    code, out = run(capsys, ["reconstruct", "corridor"])
    r = reconstruct_pair(pair.select(est), rng=0)
    printed = re.findall(r"^plane (\d+): (\d+) points", out, re.M)
    assert code == 0 and len(r.planes) >= 1
    assert printed == [(str(q.label), str(len(q.members))) for q in r.planes]
