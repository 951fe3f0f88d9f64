"""canvas.js in headless Chromium without Jupyter (canvas_page.py), on the corridor pair: the
epipolar lines it computes and clips from F equal the Python ones, add mode and Shift-click
add in a dense set, the loupe, focus, segments coloured and numbered by pair (issue 13).
Screenshots (app_loupe.png, app_focus.png, app_segments.png, those of docs/images) go to the
screenshots folder (printed; ``EXPLORER_SCREENSHOTS`` names it)."""

from __future__ import annotations

import numpy as np
import pytest
from corridor_canvas import corridor_canvas
from pixels import drawn_and_redrawn

import explorer
from explorer.app import overlay
from explorer.app.canvas import FOCUS_ZOOM


@pytest.fixture(scope="module")
def setup(playwright_browser, tmp_path_factory):
    with corridor_canvas(playwright_browser, tmp_path_factory) as got:
        yield got


def _python_line(F, side, x, y, size):
    ends, ok = overlay.clip_lines(explorer.epipolar_lines(F, np.array([[x, y]]), from_image=side), size)
    return ends[0] if ok[0] else None


@pytest.mark.parametrize(
    "F",
    [
        None,  # the corridor's estimate
        [[0, 0, 0], [0, 0, -1], [0, 1, 0]],  # a translation along x: horizontal lines y2 = y1
        [[0, 0, 1], [0, 0, 0], [-1, 0, 0]],  # along y: vertical lines x2 = x1
        [[0, -1, 255.5], [1, 0, -255.5], [-255.5, 255.5, 0]],  # through the centre: lines to the corners
    ],
)
def test_lines_clipped_in_js_equal_the_python_computation(setup, F):
    cp, panel = setup
    st = panel.controller.state
    F = st.result.F if F is None else np.asarray(F, float)
    cp.canvas.set_overlay(F=F)  # a known F
    cp.pump()
    size = st.image_sizes[1]
    grid = [(x, y) for x in (-0.5, 0.0, 17.3, 255.5, 400.0, 511.0, 511.5) for y in (-0.5, 3.0, 255.5, 511.5)]
    for side in (1, 2):
        for x, y in grid:
            want = _python_line(F, side, x, y, size)
            got = cp.js("const r = root.explorerEpipolar(arg[0], arg[1], arg[2]); return r && r.length ? r : null;",
                        [side, x, y])  # fmt: skip
            assert (got is None) == (want is None), (side, x, y, got, want)
            if want is not None:
                assert got[0] == 3 - side
                np.testing.assert_allclose(got[1:5], want, atol=0.5)
    panel.refresh()
    cp.pump()


def test_every_line_and_the_hover_line_equal_python(setup):
    cp, panel = setup
    c, st = panel.controller, panel.controller.state
    panel.all_lines.value = True
    cp.pump()
    got = np.asarray(cp.js("return root.explorerLines().all;")).reshape(-1, overlay.LINE_COLS)
    want = overlay.unpack(overlay.build_overlay(c, all_lines=True)["bg_lines"], overlay.LINE_COLS)
    assert len(got) == len(want) > 100
    for side in (1, 2):  # the same lines (orders differ): each one's nearest Python line within 0.5 px
        g, w = got[got[:, 0] == side], want[want[:, 0] == side]
        d = np.abs(g[:, None, 1:5] - w[None, :, 1:5]).max(axis=2)
        assert len(g) == len(w) and d.min(axis=1).max() < 0.5
    x, y = 140.0, 260.0
    cp.page.mouse.move(*cp.client_xy(1, x, y))
    cp.page.wait_for_function("() => root.explorerLines().hover !== null")
    side, hx, hy = cp.js("return root.explorerLines().point;")
    row = cp.js("return root.explorerLines().hover;")
    assert side == 1 and abs(hx - x) < 1 and abs(hy - y) < 1 and row[0] == 2
    np.testing.assert_allclose(row[1:5], _python_line(st.result.F, 1, hx, hy, st.image_sizes[1]), atol=0.5)
    panel.all_lines.value = False
    cp.page.mouse.move(5, 780)
    cp.pump()


def _dense_scene(c):
    """The corridor with a dense grid of matches (6 px apart) in its upper left part."""
    g = np.stack(np.meshgrid(np.arange(40.0, 160.0, 6.0), np.arange(40.0, 160.0, 6.0)), -1).reshape(-1, 2)
    c.set_matches(g, g + 3.0)


def test_add_mode_and_shift_click_add_in_a_dense_set(setup):
    cp, panel = setup
    c, st = panel.controller, panel.controller.state
    _dense_scene(c)
    cp.pump()
    n = st.n_matches
    p = (st.x1[50, 0] + 2.0, st.x1[50, 1] + 1.0)  # 2.2 px from a marker: a plain click selects it
    cp.page.mouse.click(*cp.client_xy(1, *p))
    cp.pump()
    assert st.selection == ("match", 50) and st.pending is None
    cp.page.keyboard.down("Shift")  # Shift-click always adds
    cp.page.mouse.click(*cp.client_xy(1, *p))
    cp.page.keyboard.up("Shift")
    cp.pump()
    assert st.pending is not None and st.pending[0] == 1
    np.testing.assert_allclose(st.pending[1:], p, atol=0.8)
    panel.add_mode.value = True  # the toggle: every click adds
    q = (st.x2[60, 0] + 1.5, st.x2[60, 1] - 1.0)
    cp.page.mouse.click(*cp.client_xy(2, *q))
    cp.pump()
    assert st.n_matches == n + 1 and st.selection == ("match", n)
    np.testing.assert_allclose(st.x1[-1], p, atol=0.8)
    np.testing.assert_allclose(st.x2[-1], q, atol=0.8)
    assert cp.js("return root.dataset.addMode;") == "1"
    panel.add_mode.value = False


def test_a_click_is_drawn_at_once_then_the_kernel_answers(setup):
    cp, panel = setup
    st = panel.controller.state
    panel.controller.cancel()
    cp.pump()
    x, y = 300.0, 420.0
    cp.page.mouse.click(*cp.client_xy(1, x, y))  # not pumped yet: the kernel has not seen it
    cp.page.wait_for_function("() => root.explorerPreviews().length === 1")
    side, px, py = cp.js("return root.explorerPreviews()[0];")
    assert side == 1 and abs(px - x) < 1 and abs(py - y) < 1 and st.pending is None
    ring = cp.js(  # the ring is drawn, 6 CSS px around the point
        """const c = root.querySelector('.ex-left'), v = root.explorerView()[0], k = c.width / c.clientWidth;
        const d = c.getContext('2d').getImageData(Math.floor((arg[0] + 0.5) * v.s + v.ox + 6 * k),
          Math.floor((arg[1] + 0.5) * v.s + v.oy), 1, 1).data; return [d[0], d[1], d[2]];""",
        [px, py],
    )
    assert ring[0] > 180 and ring[1] > 180 and ring[2] < 120, ring  # yellow
    cp.pump()
    assert st.pending is not None and cp.js("return root.explorerPreviews().length;") == 0
    panel.controller.cancel()
    cp.pump()


def test_the_loupe_magnifies_around_the_pointer(setup, shots):
    cp, panel = setup
    panel.loupe.value = True
    st = panel.controller.state
    x, y = st.x1[50]
    cp.page.mouse.move(*cp.client_xy(1, x + 0.2, y + 0.2))
    cp.page.wait_for_function("() => root.dataset.loupe === '1'")
    shown = cp.js(
        """const l = root.querySelectorAll('.ex-loupe');
        const px = l[0].getContext('2d').getImageData(0, 0, l[0].width, l[0].height).data;
        let distinct = new Set(); for (let i = 0; i < px.length; i += 4 * 37) distinct.add(px[i] + ',' + px[i + 1]);
        return [getComputedStyle(l[0]).display, getComputedStyle(l[1]).display, distinct.size];"""
    )
    assert shown[0] == "block" and shown[1] == "none" and shown[2] > 5  # over image 1 only, not blank
    # magnified: its centre shows the marker under the pointer (a cross's colour, not the image's grey)
    centre = cp.js(
        "const l = root.querySelector('.ex-loupe'); const m = l.width / 2;"
        " return Array.from(l.getContext('2d').getImageData(m + 2, m, 1, 1).data.slice(0, 3));"
    )
    assert max(centre) - min(centre) > 60, centre
    cp.page.locator(".ex-root").screenshot(path=str(shots.folder / "app_loupe.png"))
    cp.page.mouse.move(5, 780)  # off the image: hidden
    cp.page.wait_for_function("() => root.dataset.loupe === ''")
    panel.loupe.value = False


def test_focus_centres_both_images_and_keeps_a_zoom(setup, shots):
    cp, panel = setup
    st = panel.controller.state
    panel.focus_match(10)
    cp.pump()
    cp.page.wait_for_function("() => root.dataset.focus !== undefined")
    for v, p in zip(cp.js("return root.explorerView();"), (st.x1[10], st.x2[10]), strict=True):
        assert v["s"] == FOCUS_ZOOM
        np.testing.assert_allclose([(p[0] + 0.5) * v["s"] + v["ox"], (p[1] + 0.5) * v["s"] + v["oy"]],
                                   [v["w"] / 2, v["h"] / 2], atol=1e-6)  # fmt: skip
    b = cp.page.locator(".ex-left").bounding_box()
    cp.page.mouse.move(b["x"] + b["width"] / 2, b["y"] + b["height"] / 2)
    cp.page.mouse.wheel(0, 200)  # zoom out a little: the next focus keeps this zoom
    cp.page.wait_for_function(f"() => root.explorerView()[0].s < {FOCUS_ZOOM}")
    s = cp.js("return root.explorerView()[0].s;")
    panel.focus(*st.x1[20], *st.x2[20])
    cp.page.wait_for_function(f"() => Math.abs(root.explorerView()[0].s - {s}) < 1e-9 && root.dataset.focus === '2'")
    v = cp.js("return root.explorerView()[0];")
    np.testing.assert_allclose((st.x1[20][0] + 0.5) * v["s"] + v["ox"], v["w"] / 2, atol=1e-6)
    assert st.selection == ("match", 10)  # selected: drawn highlighted
    cp.page.locator(".ex-root").screenshot(path=str(shots.folder / "app_focus.png"))
    for side in (1, 2):
        cp.page.dblclick(".ex-left" if side == 1 else ".ex-right")


def test_segments_are_coloured_and_numbered_by_pair(setup, shots):
    cp, panel = setup
    c = panel.controller
    c.add_segment((300, 100, 450, 120), (310, 105, 460, 130))
    c.add_segment((300, 300, 320, 450), (305, 310, 330, 460))
    cp.pump()
    pal = (np.asarray(overlay.PLANE_RGB) * 255).astype(int)
    for side, segs in ((1, c.state.s1), (2, c.state.s2)):
        for k, (xa, ya, xb, yb) in enumerate(segs):
            x, y = xa + 0.3 * (xb - xa), ya + 0.3 * (yb - ya)
            got = cp.js(
                "const c = root.querySelector(arg[0]); const v = root.explorerView()[arg[3] - 1];"
                " return Array.from(c.getContext('2d').getImageData(Math.floor((arg[1] + 0.5) * v.s + v.ox),"
                " Math.floor((arg[2] + 0.5) * v.s + v.oy), 1, 1).data.slice(0, 3));",
                [".ex-left" if side == 1 else ".ex-right", x, y, side],
            )
            assert np.abs(np.asarray(got) - pal[k]).max() <= 40, (side, k, got, pal[k])
    cp.page.locator(".ex-root").screenshot(path=str(shots.folder / "app_segments.png"))


def test_the_partial_repaint_of_an_answer_equals_a_full_redraw(setup):
    """canvas.js repaints only what an answer changed (the sprites whose rows changed, the lines
    over a cached image: docs/app.md); after each edit the pixels of both images equal those
    of a full redraw of every layer (``root.explorerRedraw()``), lines of every match on."""
    cp, panel = setup
    c = panel.controller
    from explorer.synthetic import random_scene

    s = random_scene(300, rng=np.random.default_rng(7), image_size=tuple(c.state.image_sizes[0]), noise=0.5)
    c.set_matches(s.x1, s.x2)  # a general scene: F is estimated, so every match has its line
    panel.all_lines.value = True
    cp.page.mouse.move(5, 780)  # no hover line
    edits = [
        lambda: c.add_match((250.0, 250.0), (258.0, 251.0)),
        lambda: c.move_point(3, 2, 100.0, 120.0),
        lambda: c.delete_match(10),
        lambda: c.select("match", 4),
        lambda: c.undo(),
        lambda: c.select(None),
        lambda: c.add_match((40.0, 400.0), (47.0, 402.0)),
    ]
    compared = 0
    for edit in edits:
        edit()
        cp.pump()
        after, full = drawn_and_redrawn(cp.page)
        assert after == full, f"after {compared} edits the repainted canvases differ from a full redraw"
        compared += 1
    assert compared == len(edits) and int(cp.js("return Number(root.dataset.nLines);")) > 500
    panel.all_lines.value = False
    c.set_matches(np.zeros((0, 2)), np.zeros((0, 2)))
    c.undo()
    c.undo()
    cp.pump()
