"""A reconstruction from F (and K), exported and read back by an independent reader."""

import json
import os

import numpy as np
import pytest
import pyvista as pv

import explorer
from explorer.export import export
from explorer.reconstruction.model import reconstruct


@pytest.fixture(scope="module")
def recon():
    p = explorer.load_pair("synthetic_corridor")
    im1, _ = p.load_images()
    return p, reconstruct(p.reference["F"], p.x1, p.x2, K1=p.K1, K2=p.K2, image1=im1.pixels, source={"pair": p.name})


def test_metric_reconstruction_matches_the_scene_up_to_scale(recon):
    p, r = recon
    assert r.valid.all() and np.abs(r.reprojection_errors).max() < 1e-6
    # depths of the exact matches: the scene's, scaled by 1/|t|
    t = p.reference["t"]
    ray = np.c_[p.x1, np.ones(len(p.x1))] @ np.linalg.inv(p.K1).T
    assert np.allclose(r.points / r.points[:, 2:3], ray, atol=1e-6)
    assert r.to_metric.shape == (4, 4) and r.colors.dtype == np.uint8
    assert np.linalg.norm(r.cameras.t) == pytest.approx(1.0) and np.allclose(r.cameras.R, p.reference["R"], atol=1e-9)
    assert np.allclose(r.cameras.t, t / np.linalg.norm(t), atol=1e-9)


def test_ply_round_trip_with_pyvista(recon, tmp_path):
    _, r = recon
    path = export(r, tmp_path / "cloud.ply")
    mesh = pv.read(path)
    assert mesh.n_points == int(r.valid.sum())
    assert np.allclose(mesh.points, r.points[r.valid], rtol=1e-6, atol=1e-6)
    rgb = mesh.point_data[mesh.point_data.keys()[0]]
    assert np.array_equal(np.asarray(rgb)[:, :3], r.colors[r.valid])


def test_json_matrices_round_trip(recon, tmp_path):
    _, r = recon
    d = json.loads(export(r, tmp_path / "m.json").read_text())
    assert d["kind"] == "metric" and np.allclose(d["R"], r.cameras.R) and np.allclose(d["F"], r.F)
    assert d["source"] == {"pair": "synthetic_corridor"}


def test_projective_reconstruction_and_bad_input(tmp_path, monkeypatch):
    p = explorer.load_pair("synthetic_points")
    r = reconstruct(p.reference["F"], p.x1, p.x2)
    assert r.cameras.kind == "projective" and r.to_metric is None
    with pytest.raises(ValueError, match="suffix"):
        export(r, tmp_path / "x.xyz")
    with pytest.raises(ValueError, match="K1 and K2"):
        reconstruct(p.reference["F"], p.x1, p.x2, K1=p.K1)
    good = export(r, tmp_path / "m.json").read_bytes()
    monkeypatch.setattr(os, "replace", lambda a, b: (_ for _ in ()).throw(OSError("disk full")))
    with pytest.raises(OSError):
        export(r, tmp_path / "m.json")
    assert (tmp_path / "m.json").read_bytes() == good


def test_explorer_export_is_callable_and_keeps_its_modules(recon, tmp_path):
    import explorer.export.gltf as gltf_module

    _, r = recon
    assert explorer.export(r, tmp_path / "a.ply") == tmp_path / "a.ply"
    assert explorer.export.gltf is gltf_module and callable(explorer.export.export)
