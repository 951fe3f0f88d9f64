"""The pyvista 3D scenes (explorer.view3d), rendered offscreen (EGL, llvmpipe here).

Reference images live in tests/images/view3d/; regenerate them with
``EXPLORER_UPDATE_IMAGES=1 python -m pytest tests/test_view3d.py``.
"""

import os
import re

os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")

from dataclasses import replace  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import pyvista as pv  # noqa: E402

import explorer  # noqa: E402
from explorer import view3d  # noqa: E402
from explorer.planar.decomposition import (  # noqa: E402
    compose_homography,
    decompose_homography,
    decompose_pixel_homography,
    prune,
)
from explorer.planar.disambiguation import by_second_plane  # noqa: E402
from explorer.reconstruction.model import reconstruct  # noqa: E402

IMAGES = Path(__file__).parent / "images" / "view3d"
UPDATE = os.environ.get("EXPLORER_UPDATE_IMAGES") == "1"
#: mean absolute difference (0-255, over all pixels and channels) allowed against a reference
#: image. llvmpipe's run-to-run noise measured here is 0.0 (repeated renders, in one process or
#: in two, are bit-identical); the changes this must catch are larger: one plane patch left out
#: of the corridor scene gives 0.93, camera 2 left out 0.66, a 2 degree turn of the view 6.9.
#: Another Mesa or a GPU may antialias differently: regenerate the references there.
IMAGE_TOLERANCE = 0.25


@pytest.fixture(scope="module")
def recon():
    from explorer.pipeline import reconstruct_pair

    return reconstruct_pair("synthetic_corridor")


@pytest.fixture(scope="module")
def scene(recon):
    p = view3d.reconstruction_plotter(recon, off_screen=True, window_size=(400, 300))
    yield p
    p.close()


def _normalized(K, x):
    return (np.c_[x, np.ones(len(x))] @ np.linalg.inv(K).T)[:, :2]


@pytest.fixture(scope="module")
def prunings():
    pair = explorer.load_pair("synthetic_corridor")
    H = pair.plane_homographies()
    out = {}
    for label in (1, 3):
        m = pair.labels == label
        dec = decompose_pixel_homography(H[label], pair.K1, pair.K2)
        out[label] = prune(dec, _normalized(pair.K1, pair.x1[m]), _normalized(pair.K2, pair.x2[m]))
    return out


def _rotation_y(deg):
    a = np.radians(deg)
    return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])


def _plane_views(R, t, rng=0):
    """Normalized coordinates of points of the plane z = 1 in both views."""
    g = np.random.default_rng(rng)
    X1 = np.c_[g.uniform(-0.4, 0.4, (12, 2)), np.ones(12)]
    X2 = X1 @ R.T + t
    return X1[:, :2], X2[:, :2] / X2[:, 2:]


def _texts(renderer) -> str:
    out = []
    for actor in renderer.actors.values():
        if hasattr(actor, "GetText") and not hasattr(actor, "input"):
            out += [actor.GetText(k) or "" for k in range(8)]
        elif hasattr(actor, "input"):
            out.append(str(actor.input))
    return "\n".join(out)


def _assert_not_empty(img):
    assert img.ndim == 3 and img.shape[2] == 3 and img.dtype == np.uint8
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 50
    assert img.std() > 10


# ---- meshes ----------------------------------------------------------------------------------


def test_frustum_apex_is_the_camera_centre_and_corners_back_project():
    R, t = _rotation_y(20), np.array([0.3, -0.1, 0.8])
    K = np.array([[500.0, 0, 319.5], [0, 480.0, 239.5], [0, 0, 1]])
    f = view3d.frustum(K, R, t, (640, 480), depth=2.5)
    np.testing.assert_allclose(f.centre, -R.T @ t, atol=1e-12)
    np.testing.assert_allclose(f.lines.points[0], -R.T @ t, atol=1e-12)
    Xc = np.asarray(f.image.points) @ R.T + t
    np.testing.assert_allclose(Xc[:, 2], 2.5, atol=1e-9)
    x = Xc @ K.T
    corners = [[-0.5, -0.5], [639.5, -0.5], [639.5, 479.5], [-0.5, 479.5]]
    np.testing.assert_allclose(x[:, :2] / x[:, 2:], corners, atol=1e-9)
    np.testing.assert_allclose(f.image.active_texture_coordinates, [[0, 1], [1, 1], [1, 0], [0, 0]], atol=1e-12)
    assert f.lines.n_lines == 8
    P = -3.0 * K @ np.c_[R, t]  # any scale and sign of P: the same frustum
    np.testing.assert_allclose(view3d.frustum_from_projection(P, (640, 480), 2.5).image.points, f.image.points)


def test_point_cloud_drops_non_finite_rows_and_keeps_colours():
    pts = np.array([[0.0, 1, 2], [np.nan, 0, 0], [3, 4, 5]])
    cols = np.array([[255, 0, 0], [0, 255, 0], [0, 0, 255]], np.uint8)
    c = view3d.point_cloud(pts, cols)
    assert c.n_points == 2
    np.testing.assert_array_equal(c.point_data["rgb"], cols[[0, 2]])
    np.testing.assert_array_equal(c.point_data["index"], [0, 2])
    with pytest.raises(ValueError, match="colors"):
        view3d.point_cloud(pts, cols[:2])


@pytest.mark.slow
def test_plane_patch_texture_coordinates_come_from_image_1(recon):
    P1, (w, h) = recon.cameras.P1, recon.image_sizes[0]
    for patch in recon.planes:
        fan = view3d.plane_patch_mesh(patch, subdivisions=0)
        assert fan.n_points == len(patch.polygon) and fan.n_cells == len(patch.polygon) - 2
        mesh = view3d.plane_patch_mesh(patch, P1, (w, h))
        assert mesh.n_cells == 4**3 * fan.n_cells
        np.testing.assert_allclose((mesh.points - patch.polygon[0]) @ patch.normal, 0, atol=1e-6)  # in the plane
        tc = np.asarray(mesh.active_texture_coordinates)
        assert tc.min() >= 0 and tc.max() <= 1
        x = np.c_[mesh.points, np.ones(len(tc))] @ P1.T
        expected = np.c_[(x[:, 0] / x[:, 2] + 0.5) / w, 1 - (x[:, 1] / x[:, 2] + 0.5) / h]
        np.testing.assert_allclose(tc, np.clip(expected, 0, 1), atol=1e-6)


def test_ellipsoid_sizes_are_the_chi_square_quantile_times_the_standard_deviations():
    from scipy.stats import chi2

    centre = np.array([1.0, -2.0, 5.0])
    sd = np.array([0.1, 0.2, 0.3])
    mesh = view3d.ellipsoids(centre[None], np.diag(sd**2)[None], confidence=0.95)
    k = np.sqrt(chi2.ppf(0.95, 3))
    lo, hi = np.asarray(mesh.bounds).reshape(3, 2).T
    np.testing.assert_allclose(lo, centre - k * sd, atol=1e-6)
    np.testing.assert_allclose(hi, centre + k * sd, atol=1e-6)


def test_ellipsoids_skip_non_finite_rows_and_cap_the_count():
    pts = np.arange(30.0).reshape(10, 3)
    cov = np.tile(np.eye(3) * 0.01, (10, 1, 1))
    cov[1] = np.inf
    mesh = view3d.ellipsoids(pts, cov, max_count=3)
    rows = np.unique(mesh.point_data["index"])
    assert 1 not in rows and len(rows) == 3
    assert view3d.ellipsoids(pts, np.full((10, 3, 3), np.inf)).n_points == 0


# ---- the reconstruction scene ---------------------------------------------------------------


def test_scene_has_its_actors_by_name(scene, recon):
    names = set(scene.renderer.actors)
    assert {"points", "camera1", "camera2", "camera1_image", "camera2_image"} <= names
    planes = sorted(n for n in names if n.startswith("plane_"))
    assert planes == [f"plane_{p.label}" for p in recon.planes] and len(planes) == 4
    assert scene.renderer.actors["plane_1"].prop.opacity == pytest.approx(0.4)
    assert scene.renderer.actors["camera1_image"].texture is not None


def test_point_cloud_actor_bounds_are_the_valid_points_extent(scene, recon):
    pts = recon.points[recon.valid]
    b = np.asarray(scene.renderer.actors["points"].bounds).reshape(3, 2)
    np.testing.assert_allclose(b[:, 0], pts.min(axis=0), rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(b[:, 1], pts.max(axis=0), rtol=1e-6, atol=1e-9)


def test_camera_actors_sit_at_the_camera_centres(scene, recon):
    cams = recon.cameras
    np.testing.assert_allclose(scene.renderer.actors["camera1"].mapper.dataset.points[0], 0, atol=1e-9)
    np.testing.assert_allclose(scene.renderer.actors["camera2"].mapper.dataset.points[0], -cams.R.T @ cams.t, atol=1e-9)
    tc = scene.renderer.actors["camera1_image"].mapper.dataset.active_texture_coordinates
    assert tc.min() >= 0 and tc.max() <= 1


def test_scene_renders_with_the_default_view(scene):
    _assert_not_empty(view3d.screenshot(scene))
    cam = scene.camera
    d = np.subtract(cam.focal_point, cam.position)
    assert d[2] > 0 and np.dot(cam.up, [0, -1, 0]) > 0.7  # looking along +Z, image y down


def test_scene_with_ellipsoids_and_without_textures(recon):
    p = view3d.reconstruction_plotter(recon, off_screen=True, ellipsoids=True, textures=False, window_size=(300, 200))
    assert "ellipsoids" in p.renderer.actors
    assert p.renderer.actors["camera1_image"].texture is None
    _assert_not_empty(view3d.screenshot(p))
    p.close()


def test_projective_scene_notes_a_camera_at_infinity(recon):
    proj = reconstruct(recon.F, recon.x1, recon.x2)
    proj.image_sizes, proj.image_paths = recon.image_sizes, recon.image_paths
    p = view3d.reconstruction_plotter(proj, off_screen=True, window_size=(300, 200))
    assert "camera1" in p.renderer.actors and "camera2" not in p.renderer.actors  # [M | e2]: M has rank 2
    assert "centre at infinity" in _texts(p.renderer)
    _assert_not_empty(view3d.screenshot(p))
    p.close()


def test_side_by_side_has_the_projective_and_the_metric_frame(recon):
    p = view3d.side_by_side(recon, off_screen=True, window_size=(600, 250))
    assert len(p.renderers) == 2
    left, right = p.renderers
    assert "projective" in _texts(left) and "metric" in _texts(right)
    for r in (left, right):
        assert "points" in r.actors and "camera1" in r.actors
    _assert_not_empty(view3d.screenshot(p))
    p.close()
    q = view3d.side_by_side(replace(recon, to_metric=None), off_screen=True, window_size=(400, 200))
    assert "no metric frame" in _texts(q.renderers[1])
    q.close()


# ---- the candidate gallery -----------------------------------------------------------------


@pytest.mark.slow
def test_gallery_of_eight_candidates_shows_each_verdict(prunings):
    pr = prunings[1]
    choice = by_second_plane(prunings[1], prunings[3])
    g = view3d.candidate_gallery(pr, chosen=choice, off_screen=True)
    assert g.shape == (2, 4) and len(g.renderers) == 8
    for verdict, r in zip(pr.verdicts, g.renderers):
        text = _texts(r).replace("\n", " ")
        assert verdict.candidate.label() in text
        if verdict.candidate is choice.candidate:
            assert "CHOSEN" in text
        elif verdict.kept:
            assert "kept" in text
        else:
            assert "rejected:" in text and verdict.reason.split(":")[0] in text
        assert {"camera1", "camera2", "plane", "normal"} <= set(r.actors)
    _assert_not_empty(view3d.screenshot(g))
    g.close()


@pytest.mark.slow
def test_gallery_of_a_double_singular_value_has_four_subplots():
    R, n = _rotation_y(10), np.array([0.0, 0.0, -1.0])
    t = 0.3 * R @ n  # t parallel to R n: a double singular value (Proposition 6)
    dec = decompose_homography(compose_homography(R, t, n, -1.0))
    assert dec.case == "double"
    g = view3d.candidate_gallery(prune(dec, *_plane_views(R, t)), off_screen=True)
    assert g.shape == (1, 4) and len(g.renderers) == 4
    _assert_not_empty(view3d.screenshot(g))
    g.close()


def test_gallery_of_a_pure_rotation_notes_the_transparent_plane_family():
    dec = decompose_homography(_rotation_y(15))
    assert dec.case == "triple"
    g = view3d.candidate_gallery(dec, off_screen=True)
    assert g.shape == (1, 1)
    text = " ".join(_texts(g.renderers[0]).split())
    assert "transparent-plane family" in text and "not pruned" in text
    assert "plane" not in g.renderers[0].actors  # a pure rotation has no normal
    g.close()


# ---- display helpers -----------------------------------------------------------------------


def test_screenshot_writes_a_png_and_show_static_returns_an_image(scene, tmp_path):
    from PIL import Image

    img = view3d.screenshot(scene, tmp_path / "s.png")
    np.testing.assert_array_equal(np.asarray(Image.open(tmp_path / "s.png").convert("RGB")), img)
    shown = view3d.show(scene, backend="static")
    assert shown.data[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ValueError, match="backend"):
        view3d.show(scene, backend="bogus")


def test_pyvista_backends_first_point_the_wasm_folder_at_an_empty_folder(monkeypatch):
    from explorer.view3d import display

    monkeypatch.delenv("VTK_WASM_DIR_OVERRIDE", raising=False)
    display._no_wasm_download()
    folder = Path(os.environ["VTK_WASM_DIR_OVERRIDE"])
    assert folder.is_dir() and not any(folder.iterdir())
    folder.rmdir()


# ---- image regression ----------------------------------------------------------------------


def _corridor_scene(recon):
    return view3d.reconstruction_plotter(recon, off_screen=True, window_size=(400, 300), point_size=4)


def _gallery(prunings):
    return view3d.candidate_gallery(
        prunings[1], chosen=prunings[1].remaining[0], off_screen=True, window_size=(800, 400)
    )


def _render(build):
    p = build()
    img = view3d.screenshot(p)
    p.close()
    return img


@pytest.mark.slow
@pytest.mark.parametrize("name", ["corridor_scene", "gallery"])
def test_image_regression(name, recon, prunings):
    build = {"corridor_scene": lambda: _corridor_scene(recon), "gallery": lambda: _gallery(prunings)}[name]
    first, second = _render(build), _render(build)
    noise = np.abs(first.astype(float) - second.astype(float)).mean()
    assert noise < IMAGE_TOLERANCE / 3, f"run-to-run noise {noise:.3f} too close to the tolerance"
    ref = IMAGES / f"{name}.png"
    if UPDATE or not ref.exists():
        if not UPDATE:
            pytest.skip(f"no reference {ref}; set EXPLORER_UPDATE_IMAGES=1 to write it")
        from PIL import Image

        IMAGES.mkdir(parents=True, exist_ok=True)
        Image.fromarray(first).save(ref)
    from PIL import Image

    expected = np.asarray(Image.open(ref).convert("RGB"))
    assert expected.shape == first.shape
    diff = np.abs(first.astype(float) - expected.astype(float)).mean()
    assert diff <= IMAGE_TOLERANCE, f"{name}: mean absolute difference {diff:.3f} > {IMAGE_TOLERANCE}"


def test_planes_seen_from_camera_1_reproduce_image_1(recon):
    """The texture mapping is right: rendered from camera 1, the opaque textured planes give
    back image 1 where they cover it (the synthetic corridor is made of these four planes)."""
    from explorer.images import load_image

    cams, (w, h) = recon.cameras, recon.image_sizes[0]
    p = view3d.reconstruction_plotter(recon, off_screen=True, window_size=(w, h))
    for name in ("points", "camera1", "camera1_image", "camera2", "camera2_image", "title"):
        p.remove_actor(name)
    for name in [n for n in p.renderer.actors if n.startswith("plane_")]:
        p.renderer.actors[name].prop.opacity = 1.0
    view3d.view_from_camera(p, cams.K1, np.eye(3), np.zeros(3), (w, h))
    img = view3d.screenshot(p).astype(float)
    p.close()
    ref = load_image(recon.image_paths[0]).pixels.astype(float)
    ref = ref if ref.ndim == 3 else np.repeat(ref[:, :, None], 3, axis=2)
    background = pv.Color(view3d.scene.BACKGROUND).int_rgb
    covered = (img != background).any(axis=2)
    assert covered.mean() > 0.4
    err = np.abs(img - ref)[covered].mean()
    assert err < 20, err  # the edges of the flat-coloured rectangles differ by a pixel


def test_html_page_is_self_contained(recon):
    from explorer.view3d import html_page, reconstruction_plotter

    page = html_page(reconstruction_plotter(recon, off_screen=True, textures=False))
    assert page.lstrip().lower().startswith("<!doctype html") or "<html" in page[:500].lower()
    assert not re.search(r"""(?:src|href)\\s*=\\s*["']?https?://""", page)  # nothing fetched from outside
    assert len(page) > 100_000  # vtk.js and the scene are inside
