"""The app's 3D, export and comparison views in a real browser (JupyterLab + headless
Chromium): reconstruct and see the vtk.js scene render and turn under a mouse drag, export a
file, compare estimators. Runs in file order on one page (see conftest.py); each step saves
a screenshot (the folder is printed)."""

from __future__ import annotations

import io
import time

import numpy as np
from jupyter_harness import until

NODE = "window.jupyterapp.shell.currentWidget.node"


def open_tab(page, title: str) -> None:
    tab = page.locator(".ex-views .lm-TabBar-tab", has_text=title).first
    tab.click()
    page.wait_for_function(
        f"""() => [...{NODE}.querySelectorAll('.ex-views .lm-TabBar-tab.lm-mod-current')]
              .some(t => t.textContent.trim() === {title!r})"""
    )


def colours(png: bytes) -> int:
    from PIL import Image

    a = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).reshape(-1, 3)
    return len(np.unique(a, axis=0))


def changed(a: bytes, b: bytes) -> float:
    """The fraction of pixels that differ between two screenshots of the same size."""
    from PIL import Image

    x = np.asarray(Image.open(io.BytesIO(a)).convert("RGB"), int)
    y = np.asarray(Image.open(io.BytesIO(b)).convert("RGB"), int)
    return float(np.mean(np.abs(x - y).sum(axis=2) > 30)) if x.shape == y.shape else 1.0


def test_reconstruct_shows_a_vtk_scene_that_turns_under_a_drag(app_page, shots):
    page, kernel = app_page
    open_tab(page, "3D")
    t0 = time.perf_counter()
    page.locator(".ex-reconstruct").click()
    page.wait_for_selector("iframe.ex-3d-iframe", timeout=60_000)
    shown = time.perf_counter() - t0
    frame = page.frame_locator("iframe.ex-3d-iframe")
    frame.locator("canvas").first.wait_for(state="visible", timeout=30_000)
    iframe = page.locator("iframe.ex-3d-iframe")
    iframe.scroll_into_view_if_needed()
    deadline, before = time.monotonic() + 30, b""
    while time.monotonic() < deadline:  # vtk.js draws after its scene loads
        before = iframe.screenshot()
        if colours(before) > 40:
            break
        time.sleep(0.3)
    rendered = time.perf_counter() - t0
    path = shots(page, "3d_reconstructed")
    print(f"\nreconstruct click -> iframe {shown:.2f} s, -> rendered scene {rendered:.2f} s; screenshot {path}")
    assert colours(before) > 40, "the vtk.js canvas stayed blank"
    assert kernel.py("app.scene3d.recon.cameras.kind") == "projective"
    assert "only a projective reconstruction" in page.locator(".ex-3d-status").inner_text()
    b = iframe.bounding_box()
    cx, cy = b["x"] + b["width"] / 2, b["y"] + b["height"] / 2
    page.mouse.move(cx, cy)
    page.mouse.down()
    page.mouse.move(cx + 160, cy + 60, steps=12)
    page.mouse.up()

    def turned():  # vtk.js redraws on its own schedule: the screenshot that shows it
        png = iframe.screenshot()
        return png if changed(before, png) > 0.01 else None

    after = until(turned, "a drag did not turn the scene")
    shots(page, "3d_after_drag")
    assert changed(before, after) > 0.01


def test_static_image_fallback(app_page, shots):
    page, _kernel = app_page
    page.locator(".ex-3d-display button", has_text="static image").click()
    img = page.locator(".ex-3d-image")
    page.wait_for_function(
        f"() => {{ const i = {NODE}.querySelector('.ex-3d-image'); return i && i.naturalWidth > 0 }}"
    )
    assert colours(img.screenshot()) > 40
    shots(page, "3d_static_image")
    page.locator(".ex-3d-display button", has_text="interactive").click()
    page.wait_for_selector("iframe.ex-3d-iframe")


def test_export_button_writes_the_file(app_page, shots):
    page, kernel = app_page
    open_tab(page, "Export")
    page.locator(".ex-export-ply").click()
    code = page.locator(".ex-export-path")
    code.wait_for(timeout=30_000)
    path = code.inner_text()
    shots(page, "export_ply")
    assert path.endswith("corridor_reconstruction.ply")
    assert kernel.py(f"__import__('pathlib').Path({path!r}).stat().st_size") > 100
    assert page.locator(".ex-export-status a.ex-download").count() == 1


def test_comparison_table_rows_appear(app_page, shots):
    page, kernel = app_page
    open_tab(page, "Compare")
    page.locator(".ex-compare-samples input").fill("2000")
    page.locator(".ex-compare-samples input").press("Enter")
    page.wait_for_function("() => true")
    n = len(kernel.py("app.comparison.methods"))
    t0 = time.perf_counter()
    page.locator(".ex-compare-run").click()
    page.wait_for_function(f"() => {NODE}.querySelectorAll('table.ex-table1 tr.ex-row').length === {n}", timeout=60_000)
    took = time.perf_counter() - t0
    shots(page, "compare_tables")
    print(f"\ncomparison of {n} methods shown in {took:.2f} s")
    assert page.locator("table.ex-table2 tr.ex-row").count() == n - 1
    assert kernel.py("app.comparison.n_samples") == 2000
    assert "Laveau's distance with 2000 samples" in page.locator(".ex-compare-status").inner_text()
