"""The planes view and the epipolar bands in a real browser (JupyterLab + headless Chromium):
open the Planes tab, grow planes, step through the history, see the planes' colours on the
canvas, hover a point and see its band; measure the JS redraw of a busy planes overlay.

The tests run in file order on one page (conftest.py); each checks the kernel through a
second client and saves screenshots (their paths are printed with ``pytest -s``).
"""

from __future__ import annotations

import statistics

from jupyter_harness import report_timing, until
from test_app_browser import ROOT_JS, box, client_xy, hover_to, js, wait_ack

PANEL = "next(p for p in app.views.children if type(p).__name__ == 'PlanesPanel')"


def shot(shots, page, name: str):
    """A screenshot of the canvas above one of the Planes tab, in one PNG (path printed)."""
    import io

    from PIL import Image

    shots.n += 1
    path = shots.folder / f"{shots.n:02d}_{name}.png"
    parts = []
    for sel in (".ex-root", ".ex-planes-panel"):
        loc = page.locator(sel).first
        loc.scroll_into_view_if_needed()
        parts.append(Image.open(io.BytesIO(loc.screenshot())).convert("RGB"))
    out = Image.new("RGB", (max(p.width for p in parts), sum(p.height for p in parts) + 6), "white")
    out.paste(parts[0], (0, 0))
    out.paste(parts[1], (0, parts[0].height + 6))
    out.save(path)
    print(f"screenshot: {path}", flush=True)
    return path


def pixel(page, side: int, x: float, y: float) -> list:
    """The RGB of image pixel (x, y) of a canvas (zoom 1)."""
    sel = ".ex-left" if side == 1 else ".ex-right"
    return js(
        page,
        f"""const c = root.querySelector('{sel}');
        return Array.from(c.getContext('2d').getImageData(Math.round(arg[0] + 0.5), Math.round(arg[1] + 0.5), 1, 1)
          .data.slice(0, 3));""",
        [x, y],
    )


def event_index(page) -> int:
    return int(page.locator(".ex-event-text").first.get_attribute("data-k"))


def test_grow_planes_and_step_through_the_history(app_page, shots):
    page, k = app_page
    k.run(f"panel = {PANEL}")
    page.locator(".ex-views .lm-TabBar-tab", has_text="Planes").first.click()
    page.locator(".ex-grow").first.click()
    page.wait_for_function("() => Number(document.querySelector('.ex-event-text').dataset.n) > 0", timeout=60_000)
    n = k.py("panel.planes.n_events")
    assert n > 0 and k.py("len(panel.planes.growth.planes)") >= 1
    # after Grow the view shows the result: the end of the history
    page.wait_for_function(f"() => document.querySelector('.ex-event-text').dataset.k === '{n}'")
    assert k.py("panel.planes.k") == n
    shot(shots, page, "planes_grown")
    page.locator(".ex-start").first.click()
    page.wait_for_function("() => document.querySelector('.ex-event-text').dataset.k === '0'")
    for i in range(1, 4):  # one event per click
        page.locator(".ex-step").first.click()
        page.wait_for_function(f"() => document.querySelector('.ex-event-text').dataset.k === '{i}'")
        assert k.py("panel.planes.k") == i
        page.wait_for_function(f"() => {ROOT_JS}.dataset.caption.startsWith('event {i} of')")
        shot(shots, page, f"planes_step_{i}")
    # by pass: the hypothesis, its support, rejected candidates, predictions in their gates
    page.locator(".ex-step-by select").first.select_option("pass")
    k_before = event_index(page)
    page.locator(".ex-step").first.click()
    page.wait_for_function(f"() => Number(document.querySelector('.ex-event-text').dataset.k) > {k_before}")
    kk = k.py("panel.planes.k")
    assert kk > k_before and k.py(f"panel.planes.growth.events[{kk - 1}].kind") == "pass"
    page.wait_for_function(f"() => Number({ROOT_JS}.dataset.nShapes) > 0 && Number({ROOT_JS}.dataset.nDots) > 0")
    shot(shots, page, "planes_pass_gates")
    # the end: every plane's matches in its colour, on the canvas itself
    page.locator(".ex-end").first.click()
    page.wait_for_function(f"() => document.querySelector('.ex-event-text').dataset.k === '{n}'")
    page.wait_for_function(f"() => {ROOT_JS}.dataset.caption.startsWith('event {n} of')")
    members = k.py("[(int(p.label), app.state.x1[int(p.members[0])].tolist()) for p in panel.planes.growth.planes]")
    rgb = k.py("[tuple(int(255 * c) for c in row) for row in __import__('explorer.app.overlay').app.overlay.PLANE_RGB]")
    for label, (x, y) in members:
        got = pixel(page, 1, x, y)
        want = rgb[(label - 1) % len(rgb)]
        assert max(abs(a - b) for a, b in zip(got, want, strict=True)) <= 40, (label, got, want)
    assert "data-planes" in page.locator(".ex-planes-list").first.inner_html()
    shot(shots, page, "planes_end")


def test_hover_draws_the_uncertainty_band(app_page, shots):
    page, k = app_page
    assert k.py("bool(app.state.result) and hasattr(app.state.result, 'F')")
    page.locator(".ex-root .ex-left").first.scroll_into_view_if_needed()
    b = box(page, 1)
    w, h = k.py("app.state.image_sizes[0]")
    page.mouse.move(*client_xy(b, w * 0.37, h * 0.41))
    page.wait_for_function(f"() => Number({ROOT_JS}.dataset.nBandLines) > 0")
    assert k.py("panel.bands.drawn") >= 1
    shot(shots, page, "band_on_hover")
    page.locator(".ex-bands input").first.uncheck()
    page.wait_for_function(f"() => Number({ROOT_JS}.dataset.nBandLines) === 0")
    assert not k.py("panel.bands.enabled")
    page.mouse.move(*client_xy(box(page, 1), w * 0.37, h * 0.41))  # back over the image: a line, no band
    page.wait_for_function(f"() => Number({ROOT_JS}.dataset.nLines) > 0")
    wait_ack(page)
    assert js(page, "return Number(root.dataset.nBandLines);") == 0 and k.py("panel.bands.drawn") == 0
    page.locator(".ex-bands input").first.check()
    # hover and leave reports are throttled (30 ms, the last one wins): a band seen at once may come
    # from re-checking the box, before the leave of that click and this hover reached Python; so
    # wait for the answer to this hover's own report
    hover_to(page, client_xy(box(page, 1), w * 0.6, h * 0.5))
    page.wait_for_function(f"() => Number({ROOT_JS}.dataset.nBandLines) > 0")
    # the page's band may be the re-checked box's overlay; the kernel's count follows this hover's answer
    until(lambda: k.py("panel.bands.drawn") >= 1, "the kernel drew the hovered point's band", timeout=20)
    assert k.py("panel.bands.enabled") and k.py("panel.bands.drawn") >= 1


def test_draw_time_of_a_busy_planes_overlay(app_page, shots):
    """A busy planes overlay (1,000 matches coloured by plane, a hypothesis, 50 gates) reaches
    the page whole (every dot and segment the kernel packed, counted by the canvas) and
    redraws; its redraw times are reported for benchmarks/app_latency.py, not asserted."""
    page, k = app_page
    k.run(
        """
import numpy as np
from explorer.app import overlay as ov
from explorer.planar.growth_view import gate_polygons
_r = np.random.default_rng(0)
_w, _h = app.state.image_sizes[0]
_x1 = _r.uniform(0, [_w - 1, _h - 1], (1000, 2)); _x2 = _x1 + _r.normal(0, 3, _x1.shape)
_lab = np.sort(_r.integers(1, 6, 1000))
_c = ov.plane_rgb(_lab)
_dots = [ov.dot_rows(s, x, ov.DISC, _c) for s, x in ((1, _x1), (2, _x2))]
for s, x in ((1, _x1), (2, _x2)):
    _dots += [ov.dot_rows(s, x[:120], ov.RING, (1, 0.5, 0)), ov.dot_rows(s, x[120:160], ov.XCROSS, (1, 0.1, 0.2)),
              ov.dot_rows(s, x[:4], ov.STAR, (1, 0.9, 0))]
_dots.append(ov.dot_rows(2, _x2[:50], ov.SQUARE, (0, 1, 1)))
_gates = gate_polygons(np.eye(3), _x1[:50], 2.0, 9.21)
_shapes = np.vstack([ov.polyline_rows(2, _gates, (1, 0.6, 0.1)),
                     ov.polyline_rows(2, list(np.stack([_x1[:50], _x2[:50]], 1)), (0, 1, 1), ov.DASHED)])
_o = ov.build_overlay(app.controller)
_o.update(markers=ov.pack(np.c_[_x1, _x2, np.ones(1000), np.ones(1000)], ov.MARKER_COLS),
          dots=ov.pack(np.vstack(_dots), ov.DOT_COLS), shapes=ov.pack(_shapes, ov.SHAPE_COLS),
          caption="draw-time test: 1000 matches by plane, a hypothesis, 50 gates", fade_markers=True)
app.canvas.set_overlay(**_o)
"""
    )
    page.wait_for_function(f"() => Number({ROOT_JS}.dataset.nDots) >= 2000")
    n_dots, n_shapes = js(page, "return [Number(root.dataset.nDots), Number(root.dataset.nShapes)];")
    assert (n_dots, n_shapes) == (k.py("sum(len(d) for d in _dots)"), k.py("len(_shapes)"))
    both = js(page, "const t = []; for (let i = 0; i < 40; i++) t.push(root.explorerRedraw()); return t;")
    right = js(page, "const t = []; for (let i = 0; i < 40; i++) t.push(root.explorerRedraw(2)); return t;")
    assert all(0 < t < 10_000 for t in both + right)  # every redraw ran (and read a pixel back)
    report_timing(
        f"planes overlay: 1000 matches coloured by plane ({n_dots} dots: discs, rings, crosses, stars, "
        f"squares) + a hypothesis + 50 gates ({n_shapes} segments): JS redraw of both images median "
        f"{statistics.median(both):.2f} ms, max {max(both):.2f} ms; of image 2 alone median "
        f"{statistics.median(right):.2f} ms, max {max(right):.2f} ms"
    )
    shot(shots, page, "planes_draw_time_overlay")
    k.run("app.canvas_panel.refresh()")
