"""The match inspector, the layout and the planes playback in a real browser (JupyterLab +
headless Chromium): click a row of the inspector and the selection moves; delete the outliers,
then undo; scroll to the last control and the images are still in the viewport; Grow planes
from the player under the images and the view is at the end, its timeline marked by plane.

The tests run in file order on one page (conftest.py); each checks the kernel through a second
client and saves screenshots (their paths are printed with ``pytest -s``).
"""

from __future__ import annotations

from jupyter_harness import report_timing, until

NODE = "window.jupyterapp.shell.currentWidget.node"


def rect(page, selector: str) -> dict:
    """The client rectangle of the first element matching ``selector`` in the notebook, and the
    visible part of the notebook: the rectangle of its scrolling panel (the app's nearest
    scrolling ancestor) within the window."""
    return page.evaluate(
        f"""(sel) => {{
          const el = {NODE}.querySelector(sel), r = el.getBoundingClientRect();
          let p = {NODE}.querySelector('.ex-app').parentElement;
          while (p && !(/(auto|scroll)/.test(getComputedStyle(p).overflowY) && p.scrollHeight > p.clientHeight))
            p = p.parentElement;
          const v = p ? p.getBoundingClientRect() : {{top: 0, bottom: window.innerHeight}};
          return {{top: r.top, bottom: r.bottom, height: r.height,
                   view_top: Math.max(0, v.top), view_bottom: Math.min(window.innerHeight, v.bottom)}}; }}""",
        selector,
    )


def in_view(page, selector: str, min_height: float = 10) -> bool:
    """The whole element (at least ``min_height`` px tall) is inside the notebook's visible part."""
    r = rect(page, selector)
    return r["height"] >= min_height and r["top"] >= r["view_top"] - 0.5 and r["bottom"] <= r["view_bottom"] + 0.5


def wait_selected(page, index: int) -> None:
    """Wait until the inspector's table shows row ``index`` selected."""
    page.wait_for_function(f"() => {NODE}.querySelector('table.ex-inspector-table').dataset.selected === '{index}'")


TABLE = f"{NODE}.querySelector('table.ex-inspector-table')"


def in_page_ms(page, pick: str, done: str) -> float:
    """ms from a click on the element that the JS expression ``pick`` (of ``table``) returns in
    the inspector's table (dispatched in the page, so no Playwright overhead; chosen when the
    click is made, so never a row of a table drawn before) to the frame where ``done`` (a JS
    expression of ``t``, the table's dataset, and ``el``, the element clicked) holds: the
    message to Python, its answer, and the table drawn again."""
    return page.evaluate(
        f"""async () => {{
          const table = {TABLE}, t = table.dataset;
          const frames = (ok_if, what) => new Promise((ok, fail) => {{
            const t0 = performance.now();
            const check = () => ok_if() ? ok() : performance.now() - t0 > 20000
              ? fail(new Error(what)) : requestAnimationFrame(check);
            check(); }});
          let el = null;
          await frames(() => (el = {pick}), 'nothing to click');
          const t0 = performance.now();
          el.click();
          await frames(() => {done}, 'not drawn in 20 s');
          return performance.now() - t0; }}"""
    )


def element_shot(shots, page, selector: str, name: str):
    shots.n += 1
    path = shots.folder / f"{shots.n:02d}_{name}.png"
    page.locator(selector).first.screenshot(path=str(path))
    print(f"screenshot: {path}", flush=True)
    return path


WIDE = {"width": 1900, "height": 1300}  # a notebook wide enough for the controls beside the images


def test_click_a_row_and_the_selection_moves(app_page, shots):
    page, k = app_page
    page.set_viewport_size(WIDE)  # this module's page only (the fixtures are per module)
    k.run("app.controller.start_empty(with_pair_matches=True); app.controller.flush()")
    page.wait_for_function(f"() => {NODE}.querySelectorAll('tr.ex-inspector-row').length > 10")
    for index in (5, 12):
        row = page.locator(f'tr.ex-inspector-row[data-index="{index}"]').first
        row.scroll_into_view_if_needed()
        row.click()
        until(lambda i=index: k.py("app.state.selection") == ("match", i), f"match {index} selected")
        wait_selected(page, index)
        assert "ex-selected-row" in (row.get_attribute("class") or "")
        page.wait_for_function(f"() => {NODE}.querySelector('.ex-status').textContent.includes('match {index}:')")
    # sort by residual, descending: the first row is the largest residual
    header = page.locator('table.ex-inspector-table th[data-column="residual"]').first
    header.click()
    page.wait_for_function(f"() => {NODE}.querySelector('table.ex-inspector-table').dataset.sortBy === 'residual'")
    header = page.locator('table.ex-inspector-table th[data-column="residual"]').first
    header.click()
    page.wait_for_function(f"() => {NODE}.querySelector('table.ex-inspector-table').dataset.descending === '1'")
    top = int(page.locator("tr.ex-inspector-row").first.get_attribute("data-index"))
    assert top == k.py("int(app.controller.point_residuals()[0].argmax())")
    element_shot(shots, page, ".ex-workspace", "app_inspector")


def test_delete_outliers_then_undo(app_page, shots):
    page, k = app_page
    n = k.py("app.state.n_matches")
    inliers = k.py("int(app.controller.point_residuals()[1].sum())")
    assert inliers < n
    page.locator("button.ex-delete-outliers").first.click()
    page.wait_for_function(f"() => {NODE}.querySelector('.ex-count').dataset.matches === '{inliers}'")
    assert k.py("app.state.n_matches") == inliers
    page.locator("button.ex-undo").first.click()
    page.wait_for_function(f"() => {NODE}.querySelector('.ex-count').dataset.matches === '{n}'")
    assert k.py("app.state.n_matches") == n


def test_the_images_stay_in_view_while_the_controls_scroll(app_page, shots):
    page, k = app_page
    page.locator(".ex-root").first.scroll_into_view_if_needed()
    beside = page.evaluate(
        f"""() => {{ const a = {NODE}.querySelector('.ex-images').getBoundingClientRect(),
                     b = {NODE}.querySelector('.ex-controls').getBoundingClientRect();
                     return [a.right, b.left, a.width]; }}"""
    )
    assert beside[0] <= beside[1] + 1 and beside[2] >= 720, beside  # the controls beside the images
    for sel in ("button.ex-delete-above", ".ex-match-panel .ex-matcher", "button.ex-undo", ".ex-page-next"):
        page.locator(sel).first.scroll_into_view_if_needed()
        assert in_view(page, sel), sel
        for canvas in (".ex-root .ex-left", ".ex-root .ex-right", ".ex-player"):
            assert in_view(page, canvas, 100), (sel, canvas, rect(page, canvas))
    page.locator("button.ex-delete-above").first.scroll_into_view_if_needed()
    scrolled = page.evaluate(f"() => {NODE}.querySelector('.ex-controls').scrollTop")
    assert scrolled > 0  # the controls' own column scrolled, not the page
    shots.n += 1
    path = shots.folder / f"{shots.n:02d}_app_layout.png"
    page.screenshot(path=str(path))
    print(f"screenshot: {path}", flush=True)


def test_grow_beside_the_images_shows_the_end_and_plays_by_plane(app_page, shots):
    page, k = app_page
    k.run("panel = app.planes_panel")
    page.locator(".ex-player button.ex-grow").first.click()
    page.wait_for_function(f"() => Number({NODE}.querySelector('.ex-event-text').dataset.n) > 0", timeout=60_000)
    n = k.py("panel.planes.n_events")
    page.wait_for_function(f"() => {NODE}.querySelector('.ex-event-text').dataset.k === '{n}'")
    assert k.py("panel.planes.k") == n
    marks = k.py("[m['start'] for m in panel.planes.plane_marks()]")
    assert marks and int(page.locator(".ex-timeline").first.get_attribute("data-marks")) == len(marks)
    assert page.locator(".ex-timeline .ex-mark").count() == len(marks)
    for sel, tall in ((".ex-root .ex-left", 100), (".ex-player .ex-timeline", 10)):
        assert in_view(page, sel, tall), sel
    page.locator("button.ex-prev-plane").first.click()
    page.wait_for_function(f"() => {NODE}.querySelector('.ex-timeline').dataset.k === '{marks[-1]}'")
    assert k.py("panel.planes.k") == marks[-1]
    page.locator("button.ex-start").first.click()
    page.locator("button.ex-next-plane").first.click()
    page.wait_for_function(f"() => {NODE}.querySelector('.ex-timeline').dataset.k === '{marks[0]}'")
    element_shot(shots, page, ".ex-workspace", "planes_player")


def test_inspector_redraw_with_many_matches(app_page, shots):
    """With 2,000 matches (pages of 100 rows) a click on a row selects that row and a click on
    the residual header sorts, each drawn again (in_page_ms fails otherwise); the times are
    reported for benchmarks/app_latency.py, not asserted."""
    page, k = app_page
    k.run(
        "import numpy as np; _r = np.random.default_rng(0); _w, _h = app.state.image_sizes[0]\n"
        "_x = _r.uniform(0, [_w - 1, _h - 1], (2000, 2))\n"
        "app.controller.set_matches(_x, _x + _r.normal(0, 2, _x.shape)); app.controller.flush()"
    )
    page.wait_for_function(f"() => {NODE}.querySelector('.ex-count').dataset.matches === '2000'")
    clicks, sorts = [], []
    for i in range(8):
        row = f"table.querySelectorAll('tr.ex-inspector-row')[{2 + i}]"
        clicks.append(in_page_ms(page, row, "t.selected === el.dataset.index"))
    for _ in range(4):
        before = page.evaluate(f"() => {{ const t = {TABLE}.dataset; return t.sortBy + t.descending; }}")
        th = "table.querySelector('th[data-column=residual]')"
        sorts.append(in_page_ms(page, th, f"t.sortBy + t.descending !== '{before}'"))
    clicks.sort()
    sorts.sort()
    report_timing(
        f"inspector, 2000 matches (pages of 100 rows), in the page: row click -> selected row drawn median "
        f"{clicks[len(clicks) // 2]:.0f} ms, max {clicks[-1]:.0f} ms; sort by residual -> table drawn median "
        f"{sorts[len(sorts) // 2]:.0f} ms, max {sorts[-1]:.0f} ms"
    )
    k.run("app.controller.start_empty(with_pair_matches=True); app.controller.flush()")
