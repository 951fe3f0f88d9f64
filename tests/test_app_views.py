"""The app's 3D, export and comparison views without a browser: the jobs through the app's
runner, the rendered page and image, the candidates' gallery, every export read back, and
the review's tables on the user's matches."""

import base64
import html
import io
import json
import re
import threading
import time

import numpy as np
import pytest
import pyvista  # noqa: F401  (a hard dependency: a broken install fails here, not skips)

from explorer.app import ExplorerApp
from explorer.export import FORMATS


def make_app(name, tmp_path_factory):
    sessions = tmp_path_factory.mktemp("sessions")
    return ExplorerApp(name, session_path=sessions / "s.json", autosave=False)


@pytest.fixture(scope="module")
def corridor(tmp_path_factory):
    app = make_app("corridor", tmp_path_factory)
    t0 = time.perf_counter()
    assert app.scene3d.reconstruct()
    app.jobs.wait(120)
    app.seconds = time.perf_counter() - t0
    return app


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    app = make_app("synthetic_corridor", tmp_path_factory)
    app.scene3d.reconstruct(wait=True)
    return app


def colours(png: bytes) -> int:
    from PIL import Image

    a = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).reshape(-1, 3)
    return len(np.unique(a, axis=0))


def srcdoc(panel) -> str:
    m = re.search(r'srcdoc="([^"]*)"', panel.view.value)
    assert m, panel.view.value[:300]
    return html.unescape(m.group(1))


@pytest.mark.slow
def test_views_are_tabs_of_the_app(corridor):
    titles = [corridor.views.get_title(i) for i in range(len(corridor.views.children))]
    assert {"3D", "Compare", "Export"} <= set(titles)


def test_corridor_is_projective_through_the_runner(corridor):
    s = corridor.scene3d
    assert s.recon is not None and s.recon.cameras.kind == "projective"
    assert "only a projective reconstruction is possible" in s.status
    assert corridor.jobs.message.startswith("reconstruct: done")
    assert corridor.jobs.done == corridor.jobs.total == 4
    page = srcdoc(corridor.view3d_panel)
    assert page.lstrip().lower().startswith("<!doctype html") or "<html" in page[:500].lower()
    assert "vtk" in page.lower() and len(page) > 100_000
    print(f"\ncorridor: reconstruct job {corridor.seconds:.2f} s, page {len(page) / 1e6:.2f} MB")


@pytest.mark.slow
def test_static_image_is_not_blank_and_toggles_switch_the_plotter(synthetic):
    s, panel = synthetic.scene3d, synthetic.view3d_panel
    assert s.recon.cameras.kind == "metric" and len(s.recon.planes) >= 2
    panel.display.value = "static image"
    assert s.html == "" and colours(s.png) > 200
    assert panel.image.value == s.png and panel.view.layout.display == "none"
    s.ellipsoids = True
    p = s.plotter()
    assert p.shape == (1, 1) and "ellipsoids" in p.actors and "camera1" in p.actors
    p.close()
    panel.mode.value = "side by side"
    p = s.plotter()
    assert p.shape == (1, 2)
    p.close()
    assert colours(s.png) > 200
    panel.mode.value = "projective"
    p = s.plotter()
    assert p.shape == (1, 1) and "ellipsoids" not in p.actors and "points" in p.actors
    p.close()
    assert "metric frame only" in s.status
    panel.textures.value = False
    assert colours(s.png) > 50
    panel.mode.value, panel.display.value, s.ellipsoids, panel.textures.value = "metric", "interactive", False, True
    assert "vtk" in srcdoc(panel).lower() and s.png == b""


@pytest.mark.slow
def test_gallery_of_a_plane_has_eight_subplots_with_verdicts(synthetic):
    s, panel = synthetic.scene3d, synthetic.view3d_panel
    assert len(panel.plane.options) >= 2
    panel._gallery()
    assert s.gallery_shape == (2, 4), s.gallery_status
    assert len(s.verdicts) == 8 and colours(s.gallery_png) > 50
    kinds = [v["verdict"] for v in s.verdicts]
    assert kinds.count("chosen") == 1 and "rejected" in kinds
    assert all(v["reason"] for v in s.verdicts)
    assert "second plane" in s.gallery_status
    assert panel.verdicts.value.count('class="ex-verdict"') == 8


def test_gallery_without_intrinsics_says_candidates_need_k(corridor):
    assert not corridor.scene3d.gallery()
    assert "need K" in corridor.scene3d.gallery_status


@pytest.mark.slow
def test_gallery_of_the_current_homography(synthetic):
    s, c = synthetic.scene3d, synthetic.controller
    c.set_method("ransac", "homography")
    try:
        keys = [k for _, k in s.plane_choices()]
        assert ("H", 0) in keys
        assert s.gallery(("H", 0)) and len(s.verdicts) == 8
    finally:
        c.set_method("lmeds", "fundamental")


@pytest.mark.slow
def test_gallery_chooses_by_a_known_angle_without_a_second_plane(tmp_path_factory):
    """Section 6, known angle: two segments on the floor at 90 degrees in space choose the
    candidate whose rotation is the true one (no second plane in the app)."""
    import explorer

    app = make_app("synthetic_corridor", tmp_path_factory)
    pair = explorer.load_pair("synthetic_corridor")
    R, t = pair.reference["R"], pair.reference["t"]
    P1, P2 = pair.K1 @ np.eye(3, 4), pair.K2 @ np.c_[R, t]
    floor = pair.labels == 1
    c, s = app.controller, app.scene3d
    c.set_matches(pair.x1[floor], pair.x2[floor])
    ends = np.array([[-0.8, 1.2, 4.0, 1], [0.8, 1.2, 4.0, 1], [-0.5, 1.2, 3.0, 1], [-0.5, 1.2, 6.0, 1]])  # y = 1.2
    proj = {k: (h := ends @ P.T)[:, :2] / h[:, 2:] for k, P in ((1, P1), (2, P2))}
    for i in (0, 2):  # a segment across the floor, one along it: 90 degrees apart
        c.add_segment(np.r_[proj[1][i], proj[1][i + 1]], np.r_[proj[2][i], proj[2][i + 1]])
    c.set_method("dlt", "homography")
    s.known_angle_deg = 90.0
    assert s.gallery(("H", 0)), s.gallery_status
    assert "Known angle (90 deg)" in s.gallery_status and "Second plane (" not in s.gallery_status
    chosen = [v for v in s.verdicts if v["verdict"] == "chosen"]
    true = explorer.decompose_pixel_homography(app.state.result.H, pair.K1, pair.K2)
    truth = min(true.candidates, key=lambda k: np.abs(k.R - R).max())
    assert np.abs(truth.R - R).max() < 1e-6 and [v["index"] for v in chosen] == [truth.index]
    s.known_angle_deg = None
    assert s.gallery(("H", 0)) and not any(v["verdict"] == "chosen" for v in s.verdicts)


def read_back(fmt, path):
    """The file (or folder) of ``fmt`` opened by that format's reader; returns a point count."""
    import pyvista as pv

    if fmt in ("ply", "vtp", "vtk"):
        return pv.read(path).n_points
    if fmt == "json":
        return json.loads(path.read_text())["valid_points"]
    if fmt in ("glb", "gltf"):
        import pygltflib

        g = pygltflib.GLTF2().load(str(path))
        return next(a.count for a in g.accessors if a.count)
    if fmt == "obj":
        return sum(1 for line in path.read_text().splitlines() if line.startswith("v "))
    if fmt == "html":
        block = re.search(r'<script type="application/json" id="explorer-scene">(.*?)</script>', path.read_text(), re.S)
        return len(base64.b64decode(json.loads(block.group(1))["points"])) // 12
    if fmt == "colmap":
        assert "PINHOLE" in (path / "cameras.txt").read_text()
        return sum(1 for line in (path / "points3D.txt").read_text().splitlines() if line and line[0] != "#")
    raise AssertionError(fmt)


@pytest.mark.slow
def test_every_export_button_writes_a_file_its_reader_opens(synthetic, tmp_path):
    panel = synthetic.export_panel
    panel.folder.value = str(tmp_path / "exports")
    assert set(panel.buttons) == set(FORMATS)
    for fmt, button in panel.buttons.items():
        button.click()
        status = synthetic.scene3d.export_status
        m = re.search(r'<code class="ex-export-path">([^<]*)</code>', status)
        assert m, status
        from pathlib import Path

        path = Path(html.unescape(m.group(1)))
        assert path.exists() and path.parent == tmp_path / "exports"
        assert read_back(fmt, path) > 0, fmt
        if fmt != "colmap":
            assert 'class="ex-download"' in status and "data:application/octet-stream;base64," in status


def test_colmap_of_a_projective_reconstruction_is_a_clear_status(corridor, tmp_path):
    corridor.export_panel.folder.value = str(tmp_path)
    corridor.export_panel.buttons["colmap"].click()
    assert "COLMAP needs a metric reconstruction" in corridor.scene3d.export_status
    assert not any(tmp_path.iterdir())
    corridor.export_panel.buttons["ply"].click()
    assert "wrote" in corridor.scene3d.export_status


@pytest.mark.slow
def test_export_before_any_reconstruction_says_so(tmp_path_factory):
    app = make_app("corridor", tmp_path_factory)
    app.export_panel.buttons["json"].click()
    assert "Reconstruct" in app.scene3d.export_status


@pytest.fixture(scope="module")
def noisy(tmp_path_factory):
    """The synthetic corridor with 0.5 px noise and 10 % gross outliers."""
    app = make_app("synthetic_corridor", tmp_path_factory)
    st = app.state
    rng = np.random.default_rng(3)
    x2 = st.x2 + rng.normal(0, 0.5, st.x2.shape)
    bad = rng.random(len(x2)) < 0.1
    x2[bad] += rng.uniform(-40, 40, (bad.sum(), 2))
    app.controller.set_matches(st.x1 + rng.normal(0, 0.5, st.x1.shape), x2)
    return app


@pytest.mark.slow
def test_comparison_gives_table1_rows_and_a_symmetric_table2(noisy):
    methods = ["normalized", "lmeds", "ransac", "opencv_lmeds"]
    c, panel = noisy.comparison, noisy.compare_panel
    panel.methods.value = tuple(methods)
    panel.samples.value = 3000
    panel._run()
    noisy.jobs.wait(120)
    r = c.result
    assert r is not None, c.status
    assert [row.name for row in r.rows] == ["ground truth", *methods]
    assert np.allclose(r.distances, r.distances.T) and np.all(np.diag(r.distances) == 0)
    assert r.distance("lmeds", "ground truth") < r.distance("normalized", "ground truth")
    assert "against the pair's ground truth" in c.status and "3000 samples" in c.status
    assert panel.table1.value.count('class="ex-row"') == len(methods) + 1
    assert panel.table2.value.count('class="ex-row"') == len(methods)
    assert 'data-name="opencv_lmeds"' in panel.table1.value


@pytest.mark.slow
def test_cancel_mid_comparison_gives_a_clear_status(noisy):
    c = noisy.comparison
    before = c.result
    done = threading.Event()
    c.observe(lambda _ch: done.set(), "status")
    assert c.run(["normalized", "eigen", "linear"], n_samples=400_000)
    deadline = time.monotonic() + 30
    while noisy.jobs.done < 3 and time.monotonic() < deadline:  # the methods ran: now in a distance
        time.sleep(0.01)
    noisy.jobs.cancel()
    noisy.jobs.wait(60)
    assert not noisy.jobs.running
    assert "comparison stopped" in c.status and "cancel" in c.status, c.status
    assert c.result is before


@pytest.mark.slow
def test_comparison_refuses_unknown_methods_and_few_matches(tmp_path_factory):
    app = make_app("corridor", tmp_path_factory)
    assert not app.comparison.run(["nope"])
    assert "unknown methods" in app.comparison.status
    app.controller.set_matches(app.state.x1[:5], app.state.x2[:5])
    assert not app.comparison.run(["normalized"])
    assert "at least 8" in app.comparison.status
    assert not app.scene3d.reconstruct()
    assert "at least 8" in app.scene3d.status


@pytest.mark.slow
def test_reconstruction_uses_the_planes_view_growth(tmp_path_factory):
    from explorer.app.scene3d import planes_growth

    app = make_app("synthetic_corridor", tmp_path_factory)
    planes = next(p.planes for p in app.views.children if hasattr(p, "planes"))
    assert planes_growth(app) is None
    assert planes.grow()
    app.jobs.wait(120)
    g = planes_growth(app)
    assert g is not None and len(g.planes) >= 2
    app.scene3d.reconstruct(wait=True)
    r = app.scene3d.recon
    keep = np.asarray(app.state.result.inliers, bool)
    assert r.source["plane_labels"] == np.asarray(g.labels)[keep].tolist()
    assert {p.label for p in r.planes} <= {p.label for p in g.planes}
    assert len(app.scene3d.plane_choices()) == len(g.planes)
    app.controller.move_point(0, 1, 10.0, 10.0)  # the growth no longer fits the matches
    assert planes_growth(app) is None


def test_cancelled_reconstruction_keeps_the_last_one(corridor):
    s = corridor.scene3d
    before = s.recon
    assert s.reconstruct()
    corridor.jobs.cancel()
    corridor.jobs.wait(60)
    assert s.recon is before and "reconstruction failed: cancelled" in s.status, s.status


@pytest.mark.slow
def test_loading_another_pair_forgets_the_reconstruction(tmp_path_factory):
    app = make_app("corridor", tmp_path_factory)
    app.scene3d.reconstruct(wait=True)
    assert app.scene3d.recon is not None and app.view3d_panel.view.value
    assert app.controller.load_pair("unihouse")
    assert app.scene3d.recon is None and app.view3d_panel.view.value == ""
    app.export_panel.buttons["ply"].click()
    assert "nothing to export yet" in app.scene3d.export_status


@pytest.mark.slow
def test_no_empty_image_is_shown_before_anything_is_drawn(tmp_path_factory):
    app = make_app("corridor", tmp_path_factory)
    panel = app.view3d_panel
    assert panel.gallery_image.layout.display == "none" and panel.image.layout.display == "none"


def test_the_3d_iframe_page_tells_vtk_js_to_resize():
    from explorer.app.scene3d import RESIZE_SCRIPT, iframe_html

    out = iframe_html("<html><body><div id='v'></div></body></html>", 300)
    assert "ResizeObserver" in RESIZE_SCRIPT and "dispatchEvent" in RESIZE_SCRIPT
    page = __import__("html").unescape(out.split('srcdoc="', 1)[1].split('" style=', 1)[0])
    assert page.endswith(RESIZE_SCRIPT + "</body></html>")  # inside the body, after the scene
