"""The bundled pairs load with their ground truth; their matches agree with it."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

import explorer

ROOT = Path(__file__).resolve().parent.parent
EXPECTED = {
    "corridor",
    "unihouse",
    "elderhalla",
    "fountain",
    "whiteboard",
    "synthetic_corridor",
    "synthetic_grid",
    "synthetic_points",
}


def test_all_pairs_listed_and_attributed():
    assert EXPECTED <= set(explorer.list_pairs())
    for name in EXPECTED:
        folder = ROOT / "sample_pairs" / name
        man = json.loads((folder / "manifest.json").read_text())
        assert (folder / "README.md").is_file() and man.get("license")
        assert man.get("citation") or man.get("synthetic")


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_pair_loads_with_images_of_the_stated_size(name):
    p = explorer.load_pair(name)
    ims = p.load_images()
    assert tuple(im.size for im in ims) == p.image_sizes
    assert len(p.x1) == len(p.x2) == len(p.labels) > 0
    for (w, h), x in zip(p.image_sizes, (p.x1, p.x2), strict=True):
        assert np.all((x >= -0.5) & (x <= [w - 0.5, h - 0.5]))


def test_plane_labels_of_the_multi_plane_pairs():
    assert set(explorer.load_pair("unihouse").labels) == {0, 1, 2, 3, 4, 5}
    assert set(explorer.load_pair("elderhalla").labels) == {0, 1, 2}


def test_whiteboard_reference_homography_fits_the_validation_points():
    p = explorer.load_pair("whiteboard")
    v1, v2 = p.validation
    q = np.c_[v1, np.ones(len(v1))] @ p.reference["H"].T
    assert np.median(np.linalg.norm(q[:, :2] / q[:, 2:] - v2, axis=1)) < 3.0


def test_fountain_intrinsics_survive_the_downscale():
    """Robust F from the (scaled) matches, E = K2^T F K1 with the scaled K: an essential
    matrix has two equal singular values, which a wrong K or scale would break."""
    p = explorer.load_pair("fountain")
    r = explorer.estimate_fundamental(p.x1, p.x2, "lmeds", rng=0)
    E = p.K2.T @ r.F @ p.K1
    s = np.linalg.svd(E, compute_uv=False)
    assert s[1] / s[0] > 0.8 and r.rms < 1.0


@pytest.mark.parametrize("name", ["synthetic_corridor", "synthetic_grid", "synthetic_points"])
def test_synthetic_matches_are_exact(name):
    p = explorer.load_pair(name)
    assert explorer.epipolar_rms(p.reference["F"], p.x1, p.x2) < 1e-5
    K1, K2, R, t = p.K1, p.K2, p.reference["R"], p.reference["t"]
    F = np.linalg.inv(K2).T @ np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]]) @ R @ np.linalg.inv(K1)
    assert explorer.frobenius_difference(F, p.reference["F"]) < 1e-9
    for pl in p.reference.get("planes", []):
        m = p.labels == pl["label"]
        if np.any(m) and name != "synthetic_points":
            H = K2 @ (R + np.outer(t, pl["n"]) / pl["d"]) @ np.linalg.inv(K1)
            q = np.c_[p.x1[m], np.ones(m.sum())] @ H.T
            assert np.abs(q[:, :2] / q[:, 2:] - p.x2[m]).max() < 1e-4


def test_synthetic_label_maps_agree_with_the_matches():
    p = explorer.load_pair("synthetic_corridor")
    l1, l2 = p.load_label_maps()
    r1 = np.rint(p.x1).astype(int)
    assert np.mean(l1[r1[:, 1], r1[:, 0]] == p.labels) > 0.98


@pytest.mark.slow
def test_rendering_reproduces_the_bundled_files(tmp_path):
    spec = importlib.util.spec_from_file_location("render", ROOT / "scripts" / "render_sample_pairs.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    mod.grid(tmp_path)
    mod.points(tmp_path)
    for name in ("synthetic_grid", "synthetic_points"):
        for f in (tmp_path / name).iterdir():
            assert f.read_bytes() == (ROOT / "sample_pairs" / name / f.name).read_bytes(), f.name


def test_user_pair_from_two_images_and_errors(tmp_path):
    p = explorer.load_pair((ROOT / "sample_pairs/corridor/corrA.png", ROOT / "sample_pairs/corridor/corrB.png"))
    assert p.image_sizes == ((512, 512), (512, 512)) and len(p.x1) == 0
    with pytest.raises(ValueError, match="two image paths"):
        explorer.load_pair((ROOT / "sample_pairs/corridor/corrA.png",))
    with pytest.raises(ValueError, match="no such image"):
        explorer.load_pair((tmp_path / "a.png", tmp_path / "b.png"))


def test_scaled_pair_keeps_the_geometry():
    p = explorer.load_pair("synthetic_corridor")
    q = p.scaled(((0.5, 0.5), (0.5, 0.5)))
    assert explorer.epipolar_rms(q.reference["F"], q.x1, q.x2) < 1e-5
    assert q.image_sizes == ((320, 240), (320, 240))


def test_a_file_of_the_wrong_size_is_refused(tmp_path):
    import shutil

    src = ROOT / "sample_pairs" / "corridor"
    for f in src.iterdir():
        shutil.copy(f, tmp_path / f.name)
    from PIL import Image

    Image.new("L", (300, 200)).save(tmp_path / "corrB.png")
    with pytest.raises(ValueError, match="expects 512 x 512"):
        explorer.load_pair(tmp_path).load_images()


def test_perturbed_synthetic_matches_for_experiments(rng):
    from explorer.synthetic import perturb_matches

    p = explorer.load_pair("synthetic_corridor")
    x1, x2, out = perturb_matches(p.x1, p.x2, rng=rng, noise=0.5, outlier_fraction=0.3, image_size=p.image_sizes[1])
    assert out.sum() == round(0.3 * len(p.x1))
    r = explorer.estimate_fundamental(x1, x2, "lmeds", rng=0)
    assert r and np.mean(r.inliers[~out]) > 0.9 and np.mean(r.inliers[out]) < 0.1
    # the error of F at the exact matches: about 0.5 sqrt(14 / 420) = 0.09 px for an efficient fit
    assert explorer.epipolar_rms(r.F, p.x1, p.x2) < 0.3
