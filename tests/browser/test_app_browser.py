"""The app in a real browser, driven as a person would: JupyterLab + headless Chromium.

The tests run in file order on one page (see conftest.py): each checks what reached the
notebook's kernel through a second kernel client, and saves a screenshot.
"""

from __future__ import annotations

import statistics

import numpy as np
from jupyter_harness import open_notebook, report_timing, run_all, until

ROOT_JS = "window.jupyterapp.shell.currentWidget.node.querySelector('.ex-root')"


def js(page, body: str, arg=None):
    return page.evaluate(f"(arg) => {{ const root = {ROOT_JS}; {body} }}", arg)


def box(page, side: int) -> dict:
    sel = ".ex-left" if side == 1 else ".ex-right"
    return js(
        page,
        f"""const c = root.querySelector('{sel}'); const r = c.getBoundingClientRect();
        return {{left: r.left, top: r.top, cl: c.clientLeft, ct: c.clientTop, cw: c.clientWidth, ch: c.clientHeight,
                 w: c.width, h: c.height}};""",
    )


def client_xy(b: dict, x: float, y: float) -> tuple[float, float]:
    """Client position of image pixel (x, y) at zoom 1 (origin: centre of the top-left pixel)."""
    return b["left"] + b["cl"] + (x + 0.5) * b["cw"] / b["w"], b["top"] + b["ct"] + (y + 0.5) * b["ch"] / b["h"]


def wait_ack(page) -> None:
    """Wait until Python has answered the last event the canvas sent."""
    last = js(page, "return root.explorerStats.nextId - 1;")
    page.wait_for_function(f"() => Number({ROOT_JS}.dataset.ack) >= {last}")


def hover_to(page, xy) -> None:
    """Move the pointer to the client position ``xy`` and wait until Python answered this
    move's hover report (reports are throttled: sent up to 30 ms later, the last one wins; a
    queued leave may go first), seen as one more hover round trip."""
    count = "root.explorerStats.roundtrip.filter((r) => r.type === 'hover').length"
    before = js(page, f"return {count};")
    page.mouse.move(*xy)
    page.wait_for_function(f"() => {{ const root = {ROOT_JS}; return {count} > {before}; }}")


def click_image(page, side: int, x: float, y: float) -> None:
    page.mouse.click(*client_xy(box(page, side), x, y))
    wait_ack(page)


def drag_image(page, side: int, a, b) -> None:
    bx = box(page, side)
    page.mouse.move(*client_xy(bx, *a))
    page.mouse.down()
    page.mouse.move(*client_xy(bx, *b), steps=8)
    page.mouse.up()
    wait_ack(page)


def empty_spots(points: np.ndarray, size, k: int, *, margin=25, clearance=22.0, region=None) -> list:
    """k pixels of the image far from every point (and from each other)."""
    w, h = size
    x0, y0, x1, y1 = region or (margin, margin, w - margin, h - margin)
    grid = np.stack(np.meshgrid(np.arange(x0, x1, 9.0), np.arange(y0, y1, 9.0)), -1).reshape(-1, 2)
    taken = np.asarray(points, float).reshape(-1, 2)
    out = []
    for g in grid[np.random.default_rng(1).permutation(len(grid))]:
        if len(taken) == 0 or np.min(np.hypot(*(taken - g).T)) > clearance:
            out.append(tuple(g))
            taken = np.vstack([taken, g])
            if len(out) == k:
                return out
    raise AssertionError("no empty spot to click")


def count_is(page, n: int) -> None:
    page.wait_for_selector(f".ex-count[data-matches='{n}']", state="attached")


def click_until(page, k, selector: str, done, *, tries: int = 6, wait: float = 10.0) -> None:
    """Click the widget button ``selector`` until ``done()`` holds in the kernel (a click on a
    view whose comm is not open yet reaches no Python: idempotent actions only); fail with what
    the page and the kernel showed."""
    for _ in range(tries):
        page.locator(selector).last.click()
        try:
            until(done, f"{selector} took effect", timeout=wait)
            return
        except AssertionError:
            continue
    shown = page.evaluate(
        f"() => [...document.querySelectorAll('{selector}, .ex-count')].map(e => e.outerHTML.slice(0, 160))"
    )
    raise AssertionError(
        f"{selector}: no effect after {tries} clicks; kernel status {k.py('app.state.status')!r}, "
        f"{k.py('app.state.n_matches')} matches; page: {shown}"
    )


def tolerance(page, side: int) -> float:
    b = box(page, side)
    return 0.75 * b["w"] / b["cw"] + 0.02  # one CSS pixel, in image pixels


def test_click_a_point_in_each_image_adds_a_match(app_page, shots):
    page, k = app_page
    n = k.py("app.state.n_matches")
    size = k.py("app.state.image_sizes[0]")
    pts = np.r_[np.array(k.py("app.state.x1.tolist()")), np.array(k.py("app.state.x2.tolist()"))]
    p, q = empty_spots(pts, size, 2)
    click_image(page, 1, *p)
    pending = k.py("app.state.pending")
    assert (
        pending[0] == 1 and abs(pending[1] - p[0]) < tolerance(page, 1) and abs(pending[2] - p[1]) < tolerance(page, 1)
    )
    shots(page, "pending_point")
    click_image(page, 2, *q)
    count_is(page, n + 1)
    assert k.py("app.state.n_matches") == n + 1 and k.py("app.state.pending") is None
    np.testing.assert_allclose(k.py("app.state.x1[-1].tolist()"), p, atol=tolerance(page, 1))
    np.testing.assert_allclose(k.py("app.state.x2[-1].tolist()"), q, atol=tolerance(page, 2))
    shots(page, "match_added")
    # hovering a marker shows its residual and inlier flag under the image
    x1 = np.array(k.py("app.state.x1.tolist()"))
    d = np.hypot(*(x1[:, None] - x1[None]).transpose(2, 0, 1)) + np.diag(np.full(len(x1), np.inf))
    i = int(d.min(axis=1).argmax())  # the most isolated marker
    res = k.py(f"float(app.controller.point_residuals()[0][{i}])")
    page.mouse.move(*client_xy(box(page, 1), *x1[i]))
    page.wait_for_function(f"() => {ROOT_JS}.querySelector('.ex-coords').textContent.includes('match {i}:')")
    assert f"residual {res:.2f} px" in page.locator(".ex-root .ex-coords").first.inner_text()
    wait_ack(page)


def test_drag_a_segment_in_each_image_then_move_a_point_and_undo(app_page, shots):
    page, k = app_page
    size = k.py("app.state.image_sizes[0]")
    pts = np.r_[np.array(k.py("app.state.x1.tolist()")), np.array(k.py("app.state.x2.tolist()"))]
    a, b, c, d = empty_spots(pts, size, 4, clearance=30)
    drag_image(page, 1, a, b)
    assert k.py("app.state.pending_segment")[0] == 1
    drag_image(page, 2, c, d)
    assert k.py("app.state.n_segments") == 1
    tol = max(tolerance(page, 1), tolerance(page, 2))
    np.testing.assert_allclose(k.py("app.state.s1[0].tolist()"), [*a, *b], atol=tol)
    np.testing.assert_allclose(k.py("app.state.s2[0].tolist()"), [*c, *d], atol=tol)
    page.wait_for_selector(".ex-count[data-segments='1']", state="attached")
    shots(page, "segment_added")
    # drag the last match's marker in image 2 to a new place, then undo with the button
    n = k.py("app.state.n_matches")
    old = k.py("app.state.x2[-1].tolist()")
    new = empty_spots(np.r_[pts, [a, b, c, d]], size, 1, clearance=30)[0]
    drag_image(page, 2, old, new)
    np.testing.assert_allclose(k.py("app.state.x2[-1].tolist()"), new, atol=tolerance(page, 2))
    assert k.py("app.state.n_matches") == n
    shots(page, "point_moved")
    page.click("button.ex-undo")
    page.wait_for_function(f"() => Number({ROOT_JS}.dataset.overlaySeq) > 0")
    until(lambda: np.allclose(k.py("app.state.x2[-1].tolist()"), old, atol=1e-9), "undo did not put the point back")
    np.testing.assert_allclose(k.py("app.state.x2[-1].tolist()"), old, atol=1e-9)


def test_switching_the_estimator_changes_the_displayed_result(app_page, shots):
    page, k = app_page
    body = page.locator(".ex-result-body")
    before = (body.get_attribute("data-method"), body.get_attribute("data-rms"))
    assert before[0] == "usac"  # the default estimator
    for method in ("normalized", "m_estimator", "opencv_8point"):
        page.select_option(".ex-method select", method)
        page.wait_for_selector(f".ex-result-body[data-method='{method}']", state="attached")
        assert k.py("app.state.result.method") == method
    after = page.locator(".ex-result-body").get_attribute("data-rms")
    assert after != before[1]
    assert page.locator(".ex-result svg.ex-histogram").count() == 1
    page.locator(".ex-estimator-panel").scroll_into_view_if_needed()
    shots(page, "estimator_switched")
    # too few matches: the reason is shown, not a traceback
    k.run("app.controller.set_matches(app.state.x1[:5], app.state.x2[:5])")
    page.wait_for_selector(".ex-result-body[data-success='0']", state="attached")
    assert "at least 8" in page.locator(".ex-status").inner_text()
    shots(page, "too_few_matches")
    k.run("app.controller.undo()")
    page.wait_for_selector(".ex-result-body[data-success='1']", state="attached")


def test_add_mode_shift_click_and_focus_in_the_lab(app_page, shots):
    """The canvas's toggles and focus through JupyterLab's widget manager (issue 13; the
    details are in test_canvas_page.py): next to a marker a click selects it, Shift-click
    and the add-mode button add; focus_match centres both images on a match."""
    page, k = app_page
    k.run("import numpy as _np\napp.state.edit(s1=_np.zeros((0, 4)), s2=_np.zeros((0, 4)), selection=None)")
    k.run("app.controller.flush()")
    page.wait_for_selector(".ex-count[data-segments='0']", state="attached")
    page.wait_for_function(f"() => {ROOT_JS}.dataset.nSegments === '0'")  # the page draws none either
    page.locator(".ex-left").first.scroll_into_view_if_needed()  # an earlier test scrolled to the controls
    x1 = np.array(k.py("app.state.x1.tolist()"))
    i = int(np.argmin(np.hypot(*(x1 - [256, 256]).T)))  # a marker near the centre
    p = (x1[i, 0] + 2.0, x1[i, 1] + 1.0)
    click_image(page, 1, *p)
    assert k.py("app.state.selection") == ("match", i)
    page.keyboard.down("Shift")
    click_image(page, 1, *p)
    page.keyboard.up("Shift")
    assert k.py("app.state.pending")[0] == 1
    page.locator(".ex-add-mode").first.click()  # the toggle
    until(lambda: k.py("app.canvas.add_mode"), "the add-mode button did not reach the kernel")
    page.wait_for_function(f"() => {ROOT_JS}.dataset.addMode === '1'")
    n = k.py("app.state.n_matches")
    q = tuple(np.array(k.py(f"app.state.x2[{i}].tolist()")) + [1.5, -1.0])
    click_image(page, 2, *q)
    assert k.py("app.state.n_matches") == n + 1
    page.locator(".ex-add-mode").first.click()
    until(lambda: not k.py("app.canvas.add_mode"), "the add-mode button did not turn off")
    k.run(f"app.canvas_panel.focus_match({i})")
    page.wait_for_function(f"() => {ROOT_JS}.dataset.focus === '1'")
    views = js(page, "return root.explorerView();")
    for v, side in zip(views, (1, 2), strict=True):
        x, y = k.py(f"app.state.x{side}[{i}].tolist()")
        assert v["s"] > 1
        np.testing.assert_allclose([(x + 0.5) * v["s"] + v["ox"], (y + 0.5) * v["s"] + v["oy"]],
                                   [v["w"] / 2, v["h"] / 2], atol=1e-6)  # fmt: skip
    shots(page, "focused_on_a_match")
    for sel in (".ex-left", ".ex-right"):
        page.locator(f".ex-root {sel}").first.dblclick()  # back to fit (selects nothing: a double click)
    wait_ack(page)


def _roundtrips(page) -> dict:
    """The measured round trips by kind since the last call (then forgotten): "click" (to the
    kernel's overlay drawn), "click-drawn" (to the click drawn at once), "hover" (to the line)..."""
    got = js(page, "const r = root.explorerStats.roundtrip.slice(); root.explorerStats.roundtrip.length = 0; return r;")
    out: dict = {}
    for r in got:
        out.setdefault(r["type"], []).append(r["ms"])
        if "arrived" in r:  # when the kernel's answer reached the page, before the frame drawing it
            out.setdefault(r["type"] + "-arrived", []).append(r["arrived"])
    return out


def _clicks(page, spots, *, rapid: bool = False) -> None:
    """Click the spots (image 1, 2, 1, ...): each answered before the next, or all at once."""
    for i, s in enumerate(spots):
        page.mouse.click(*client_xy(box(page, 1 + i % 2), *s))
        if not rapid:
            wait_ack(page)
    wait_ack(page)


def _hovers(page, n: int) -> None:
    b = box(page, 2)
    for i in range(n):  # the epipolar line of the pointer's point, drawn in the other image
        hover_to(page, client_xy(b, 30 + 22 * i, 100 + 9 * i))


def _stats(ms: list) -> str:
    return f"median {statistics.median(ms):.1f} ms, max {max(ms):.1f} ms ({len(ms)})" if ms else "none"


def test_timings_with_1000_matches(app_page, shots):
    """With 1,000 matches and the lines of every match on, then off, every click (one at a
    time, and rapid) becomes a match the estimate covers and every hover is answered
    (asserted); the times -- click -> Python -> redrawn overlay, hover -> its line, the JS
    redraw -- are reported for benchmarks/app_latency.py, not asserted (issue 14)."""
    page, k = app_page
    k.run(
        "import numpy as _np\n"
        "from explorer.synthetic import random_scene as _scene\n"
        "_s = _scene(1000, rng=_np.random.default_rng(0), image_size=(512, 340), noise=0.5, outlier_fraction=0.1)\n"
        "_x1, _x2 = _s.x1, _s.x2\n"
        "app.controller.set_method('normalized')\n"
        "app.state.edit(s1=_np.zeros((0, 4)), s2=_np.zeros((0, 4)))\n"  # no segment to select instead
        "app.controller.set_matches(_x1, _x2)"
    )
    count_is(page, 1000)
    page.check(".ex-all-lines input")
    page.wait_for_function(f"() => Number({ROOT_JS}.dataset.nLines) >= 1900")
    n_lines = int(js(page, "return Number(root.dataset.nLines);"))
    spots = empty_spots(np.zeros((0, 2)), (512, 512), 60, region=(20, 380, 490, 500), clearance=12)
    _roundtrips(page)
    sent0 = k.py("app.canvas.bytes_sent")
    k.run("app.canvas.handled_ms.clear()")
    _clicks(page, spots[:20])
    estimated = "len(getattr(app.state.result, 'inliers', ())) == app.state.n_matches == {}"

    def until_estimated(n):
        try:
            until(lambda: k.py(estimated.format(n)), f"the last estimate did not cover the {n} matches")
        except AssertionError as exc:
            got = k.py("(app.state.n_matches, app.state.pending, app.state.status)")
            raise AssertionError(f"{exc}: matches, pending, status {got}") from None

    until_estimated(1010)
    sent = (k.py("app.canvas.bytes_sent") - sent0) / 20
    handled = k.py("[ms for t, ms in app.canvas.handled_ms if t == 'click']")  # the kernel's part of a click
    shots(page, "1000_matches_all_lines")
    clicks = _roundtrips(page)
    _clicks(page, spots[20:40], rapid=True)
    until_estimated(1020)
    rapid = _roundtrips(page)
    _hovers(page, 20)
    hovers = _roundtrips(page)
    draws = js(page, "const t = []; for (let i = 0; i < 40; i++) t.push(root.explorerRedraw()); return t;")
    draws2 = js(page, "const t = []; for (let i = 0; i < 40; i++) t.push(root.explorerRedraw(2)); return t;")
    frames = js(page, "return root.explorerStats.frame.slice(-200);")
    page.uncheck(".ex-all-lines input")
    page.wait_for_function(f"() => Number({ROOT_JS}.dataset.nLines) < 10")
    _roundtrips(page)
    _clicks(page, spots[40:60])
    until_estimated(1030)
    clicks_off = _roundtrips(page)
    _hovers(page, 20)
    hovers_off = _roundtrips(page)
    assert k.py("app.state.n_matches") == 1030 and len(clicks["click"]) >= 15 and len(rapid["click"]) >= 15
    report_timing(
        f"1010-1030 matches, lines of every match on ({n_lines} epipolar lines on screen): click -> Python -> "
        f"redrawn overlay {_stats(clicks['click'])} (the answer reached the page after "
        f"{_stats(clicks.get('click-arrived'))}), click -> drawn at once {_stats(clicks.get('click-drawn'))}; "
        f"rapid clicks {_stats(rapid['click'])}, drawn at once {_stats(rapid.get('click-drawn'))}; hover -> its "
        f"epipolar line drawn {_stats(hovers.get('hover'))}, the kernel's answer to it "
        f"{_stats(hovers.get('hover-kernel'))}; "
        f"overlay bytes sent per click (edit + estimate) {sent:.0f}; the kernel's handling of a click (to its "
        f"overlay sent) {_stats(handled)}"
    )
    report_timing(
        f"lines of every match off: click -> Python -> redrawn overlay {_stats(clicks_off['click'])}, drawn at once "
        f"{_stats(clicks_off.get('click-drawn'))}; hover {_stats(hovers_off.get('hover'))}, the kernel's answer "
        f"{_stats(hovers_off.get('hover-kernel'))}"
    )
    report_timing(
        f"JS redraw of every layer of both images ({n_lines} lines + 2020 markers) median "
        f"{statistics.median(draws):.2f} ms, max {max(draws):.2f} ms; of image 2 alone median "
        f"{statistics.median(draws2):.2f} ms, max {max(draws2):.2f} ms; animation frames of the run median "
        f"{statistics.median(frames):.2f} ms, max {max(frames):.2f} ms"
    )


def test_session_save_reload_and_open(app_page, lab, shots, tmp_path_factory):
    page, k = app_page
    path = tmp_path_factory.mktemp("session") / "mine.json"
    k.run("app.controller.load_pair('corridor'); app.controller.start_empty(with_pair_matches=True)")
    k.run("app.controller.flush()")
    n_pair = k.py("app.state.n_matches")
    # the page draws the pair's markers before the clicks: a click next to a marker it still
    # draws from before selects that marker instead of adding a point
    page.wait_for_function(f"() => {ROOT_JS}.dataset.nMatches === '{n_pair}' && {ROOT_JS}.dataset.ready === '1'")
    click_spots = empty_spots(
        np.r_[np.array(k.py("app.state.x1.tolist()")), np.array(k.py("app.state.x2.tolist()"))],
        k.py("app.state.image_sizes[0]"),
        2,
    )
    click_image(page, 1, *click_spots[0])
    click_image(page, 2, *click_spots[1])
    n = n_pair + 1
    count_is(page, n)
    assert k.py("app.state.n_matches") == n
    last = k.py("app.state.x1[-1].tolist()")
    page.fill(".ex-session-path input", str(path))
    page.click("button.ex-save")
    page.wait_for_selector(".ex-status:has-text('session saved')", state="attached")
    assert path.is_file()
    shots(page, "session_saved")
    lab.api(f"/api/kernels/{lab.kernel_id()}/restart", method="POST")  # a new Python: nothing in memory
    page.reload()
    open_notebook(page, lab)
    run_all(page)
    assert k.py("app.state.n_matches") == n  # a fresh app restores the pair's autosave
    count_is(page, n)  # ... and the page shows the new kernel's app, not a view left from the old one
    shots(page, "reloaded")
    # start again from the pair's own matches, then Open
    click_until(page, k, "button.ex-start-pair", lambda: k.py("app.state.n_matches") == n_pair)
    count_is(page, n_pair)
    page.fill(".ex-session-path input", str(path))
    page.click("button.ex-open")
    count_is(page, n)
    assert k.py("app.state.n_matches") == n
    np.testing.assert_allclose(k.py("app.state.x1[-1].tolist()"), last, atol=1e-9)
    shots(page, "session_opened")
