"""The first session loss of issue 10, in a real browser: matches made in the app survive
*Load pair ▸ corridor* and two more clicks (the pair's autosave is restored, then extended,
never written over). Skips without Playwright or Chromium, fails with ``CI`` set (conftest.py).
"""

from __future__ import annotations

import json

import numpy as np
from test_app_browser import click_image, count_is, empty_spots


def test_loading_the_pair_again_restores_its_autosave_and_two_clicks_keep_it(app_page, lab, shots):
    page, k = app_page
    n0 = k.py("app.state.n_matches")
    size = k.py("app.state.image_sizes[0]")
    points = np.r_[np.array(k.py("app.state.x1.tolist()")), np.array(k.py("app.state.x2.tolist()"))]
    spots = empty_spots(points, size, 6)
    for i in (0, 2):
        click_image(page, 1, *spots[i])
        click_image(page, 2, *spots[i + 1])
    count_is(page, n0 + 2)
    made = np.array(k.py("app.state.x1.tolist()"))
    shots(page, "session_two_matches_made")

    page.select_option(".ex-pair select", "corridor")  # Load pair > corridor, as the newcomer did
    page.click("button.ex-load")
    page.wait_for_selector(".ex-status:has-text('restored autosave of corridor from')", state="attached")
    assert f"{n0 + 2} matches, 0 segments" in page.locator(".ex-status").inner_text()
    assert k.py("app.state.n_matches") == n0 + 2
    np.testing.assert_allclose(np.array(k.py("app.state.x1.tolist()")), made, atol=1e-9)
    shots(page, "session_restored")

    click_image(page, 1, *spots[4])  # the two clicks that used to wipe the session
    click_image(page, 2, *spots[5])
    count_is(page, n0 + 3)
    np.testing.assert_allclose(np.array(k.py("app.state.x1.tolist()"))[: n0 + 2], made, atol=1e-9)
    k.run("app.controller.flush()")  # the autosave runs 0.25 s after the last edit: now
    saved = json.loads((lab.sessions / "corridor" / "current.json").read_text())
    assert len(saved["matches"]["x1"]) == n0 + 3
    np.testing.assert_allclose(saved["matches"]["x1"][: n0 + 2], made, atol=1e-9)  # corridor: file = shown pixels
    shots(page, "session_kept")
