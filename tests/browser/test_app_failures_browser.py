"""Issue 13, "Every failure shown", in a real browser: a matcher that breaks at run time (as
the OpenCV without AKAZE did) shows its message in the status line and its traceback in the
error log, which opens on a click; the estimator panel says over which matches its RMS is.
Skips without Playwright or Chromium, fails with ``CI`` set (conftest.py)."""

from __future__ import annotations

from jupyter_harness import until


def test_a_failing_matcher_shows_its_message_and_the_log_opens(app_page, shots):
    page, k = app_page
    assert page.locator(".ex-error-log").is_hidden()  # no error yet: no log
    assert "over all" in page.locator(".ex-result").inner_text()  # the RMS says its set
    n = k.py("app.state.n_matches")
    # the detector breaks the way a library does (the probe that listed it ran before)
    k.run(
        "import explorer.matching.points_opencv as _po\n"
        "def _broken(*a, **kw):\n"
        "    raise AttributeError(\"module 'cv2' has no attribute 'xfeatures2d'\")\n"
        "_po._detector = _broken"
    )
    page.select_option(".ex-matcher select", "orb")
    until(lambda: k.py("app.match_panel.matcher.value") == "orb", "the matcher chosen in the kernel")
    page.locator("button.ex-match-points").click()
    status = page.locator(".ex-status-error")
    status.wait_for(state="visible")
    text = status.inner_text()
    assert "matching (orb) failed: AttributeError" in text and "xfeatures2d" in text
    assert k.py("app.state.n_matches") == n  # nothing changed
    log = page.locator(".ex-error-log details.ex-log")
    log.wait_for(state="visible")
    assert "error log: 1 error" in log.locator("summary").inner_text()
    assert page.locator(".ex-traceback").first.is_hidden()  # collapsed until asked
    log.locator("summary").click()
    trace = page.locator(".ex-traceback").first
    trace.wait_for(state="visible")
    assert "Traceback (most recent call last)" in trace.inner_text() and "_broken" in trace.inner_text()
    page.locator(".ex-status-line").scroll_into_view_if_needed()
    shots(page, "app_failure_page")
    page.locator(".ex-status-line").screenshot(path=str(shots.folder / "app_failure.png"))
    k.run("import importlib; importlib.reload(_po)")  # the module's own detector again
