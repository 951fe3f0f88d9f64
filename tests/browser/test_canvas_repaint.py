"""canvas.js repaints only what an answer changed, to the pixel (issue 13, latency with
everything on): with the lines of every match on and the app's epipolar bands (the hovered and
the selected points', :mod:`explorer.app.bands`), a match appended rasters its two lines over
the cached ones, and a change of the bands or of a few markers repaints the marks layer inside
the tiles it touched (the bands copied from their own whole paint, the sprites there stamped
again). After every edit the pixels of both images equal a full redraw of every layer, and the
paint counters (``root.explorerPaints()``) say which path drew them. canvas.js alone in a page
(canvas_page.py), no Jupyter."""

from __future__ import annotations

import numpy as np
import pytest
from corridor_canvas import corridor_canvas
from pixels import drawn_and_redrawn, frames

from explorer.app.bands import Bands
from explorer.synthetic import random_scene


@pytest.fixture(scope="module")
def setup(playwright_browser, tmp_path_factory):
    bands = []
    attach = lambda c, panel: bands.append(Bands(c, on_change=panel.refresh))  # noqa: E731
    with corridor_canvas(playwright_browser, tmp_path_factory, layers=[attach]) as (cp, panel):
        c = panel.controller
        s = random_scene(300, rng=np.random.default_rng(3), image_size=tuple(c.state.image_sizes[0]), noise=0.5)
        c.set_matches(s.x1, s.x2)  # a general scene: F is estimated, every match has its line
        panel.all_lines.value = True
        cp.page.mouse.move(5, 780)  # the page's pointer off the images: no hover line of its own
        cp.pump()
        yield cp, panel, bands[0]


def _painted(cp, edit) -> list[dict]:
    """Run ``edit()``, let the page draw it; per view the paints it took (layer and how ->
    count), after checking that its pixels equal a full redraw."""
    before = cp.js("return root.explorerPaints();")
    edit()
    cp.pump()
    frames(cp.page)
    after = cp.js("return root.explorerPaints();")
    drawn, full = drawn_and_redrawn(cp.page)
    assert drawn == full, "the canvases as repainted differ from a full redraw"
    return [{k: n - b.get(k, 0) for k, n in a.items() if n != b.get(k, 0)} for b, a in zip(before, after)]


def test_an_appended_match_rasters_only_its_own_lines(setup):
    cp, panel, _ = setup
    c = panel.controller
    every = "return root.explorerLines().all.length / 8;"  # the lines of every match (rows of 8)
    n_lines = cp.js(every)
    c.auto_estimate = False  # the edit's answer alone, as it reaches the page before the estimate
    try:
        got = _painted(cp, lambda: c.add_match((250.0, 250.0), (258.0, 251.0)))
    finally:
        c.auto_estimate = True
    assert cp.js(every) == n_lines + 2 > 500
    for view in got:
        assert view.get("lines added") == 1 and "lines whole" not in view, got
        assert view.get("marks part") == 1 and "marks whole" not in view, got
    got = _painted(cp, lambda: (c.estimate(), panel.refresh()))  # a new F: every line moves
    assert all(view.get("lines whole") == 1 for view in got), got


def test_bands_and_markers_are_repainted_in_part_to_the_pixel(setup):
    """Edits from a seeded generator: hovers and selections (their bands), clicks making a
    match, moves, deletions, undo; each drawn as a full redraw draws it, the bands and markers
    repainted in part."""
    cp, panel, bands = setup
    c, st = panel.controller, panel.controller.state
    rng = np.random.default_rng(11)
    w, h = st.image_sizes[0]
    spot = lambda: (float(rng.uniform(20, w - 20)), float(rng.uniform(20, h - 20)))  # noqa: E731
    edits = {
        "hover": lambda: c.hover(int(rng.integers(1, 3)), *spot()),
        "leave": lambda: c.hover(None),
        "select": lambda: c.select("match", int(rng.integers(st.n_matches))),
        "deselect": lambda: c.select(None),
        "match": lambda: (c.click(1, *spot()), c.click(2, *spot())),
        "move": lambda: c.move_point(int(rng.integers(st.n_matches)), 2, *spot()),
        "delete": lambda: c.delete_match(int(rng.integers(st.n_matches))),
        "undo": c.undo,
    }
    names = list(edits)
    part = 0
    for step in range(24):
        name = names[step % len(names)] if step < len(names) else names[int(rng.integers(len(names)))]
        got = _painted(cp, edits[name])
        if name in ("hover", "leave", "select", "deselect"):  # the bands and a ring change, not the lines
            assert all("lines whole" not in view and "lines added" not in view for view in got), (name, got)
            assert all("marks whole" not in view for view in got), (name, got)
        part += sum(view.get("marks part", 0) for view in got)
    assert bands.drawn >= 0 and part >= 16
    c.hover(None)
    c.select(None)
    cp.pump()
