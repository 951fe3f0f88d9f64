"""The corridor pair's canvas panel in a page of its own (canvas_page.py, no Jupyter): what the
canvas tests share."""

from __future__ import annotations

import contextlib
import os

from canvas_page import CanvasPage

from explorer.app.controller import Controller
from explorer.app.panels import CanvasPanel


@contextlib.contextmanager
def corridor_canvas(browser, tmp_path_factory, *, layers=()):
    """(CanvasPage, CanvasPanel) of a controller on the corridor pair (normalized 8-point, no
    autosave) in a new page of ``browser``, 1300 x 800; ``layers``: callables
    ``layer(controller, panel)`` that attach more (the bands), before the page opens."""
    os.environ.setdefault("EXPLORER_SESSION_DIR", str(tmp_path_factory.mktemp("sessions")))
    c = Controller(autosave=False)
    c.load_pair("corridor")
    c.set_method("normalized")
    panel = CanvasPanel(c)
    for layer in layers:
        layer(c, panel)
    page = browser.new_page()
    page.set_viewport_size({"width": 1300, "height": 800})
    try:
        yield CanvasPage(page, panel.canvas), panel
    finally:
        page.close()
