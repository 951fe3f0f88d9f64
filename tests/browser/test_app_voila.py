"""The app served by Voilà (no JupyterLab): 01_explorer.ipynb as a page, in headless Chromium.

Voilà runs the notebook on a free loopback port from a temporary copy, with its Jupyter and
session folders in the test's temporary folder. Voilà has no kernel REST API for a second
client, so what reached Python is read back from the DOM (the edit panel's match count, the
canvas root's acknowledged event, the 3D view's status) and what was drawn from screenshots
(the vtk.js scene of a reconstruction). Without voila (or Playwright / chromium, see conftest.py)
the test skips with the reason; with ``CI`` set it fails instead.
"""

from __future__ import annotations

import os
import shutil
import socket
import subprocess
import sys
import time

import pytest
from jupyter_harness import ROOT
from test_app_browser import client_xy, empty_spots
from test_app_views_browser import colours

import explorer

ROOT_JS = "document.querySelector('.ex-root')"
# unused in Voilà: the Lab preview button, the server proxy (its requests are refused there)
DENIED = ("@voila-dashboards/jupyterlab-preview", "@jupyterhub/jupyter-server-proxy", "trame-jupyter-extension")
HARMLESS = ("ERR_NAME_NOT_RESOLVED",)  # Voilà asks a CDN for fontawesome; there is no network here


@pytest.fixture(scope="module")
def voila(playwright_browser, tmp_path_factory):
    """The base URL of a running Voilà serving a copy of 01_explorer.ipynb."""
    from explorer.app.launch import free_port, stop_server

    tmp = tmp_path_factory.mktemp("voila")
    shutil.copy(ROOT / "notebooks" / "01_explorer.ipynb", tmp)
    env = dict(os.environ)
    env.update(
        JUPYTER_CONFIG_DIR=str(tmp / "jupyter_config"),
        JUPYTER_DATA_DIR=str(tmp / "jupyter_data"),
        JUPYTER_RUNTIME_DIR=str(tmp / "jupyter_runtime"),
        IPYTHONDIR=str(tmp / "ipython"),
        MPLCONFIGDIR=str(tmp / "mpl"),
        EXPLORER_SESSION_DIR=str(tmp / "sessions"),
        PYTHONPATH=str(ROOT) + os.pathsep + env.get("PYTHONPATH", ""),
    )
    port = free_port()
    cmd = [sys.executable, "-m", "voila", "--no-browser", f"--port={port}", "--Voila.ip=127.0.0.1"]
    cmd += [f"--VoilaConfiguration.extension_denylist={name}" for name in DENIED]
    log = open(tmp / "voila.log", "wb")  # noqa: SIM115 (closed below)
    proc = subprocess.Popen([*cmd, "01_explorer.ipynb"], env=env, stdout=log, stderr=subprocess.STDOUT, cwd=tmp)
    deadline = time.monotonic() + 30
    while True:  # the port opens when Voilà serves (a GET of the page would start a kernel)
        try:
            socket.create_connection(("127.0.0.1", port), timeout=1).close()
            break
        except OSError:
            if proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"Voilà did not start; see {tmp / 'voila.log'}") from None
            time.sleep(0.1)
    print(f"\nVoilà log: {tmp / 'voila.log'}")
    yield f"http://127.0.0.1:{port}"
    stop_server(proc)
    log.close()


def canvas_box(page, side: int) -> dict:
    sel = ".ex-left" if side == 1 else ".ex-right"
    return page.evaluate(
        f"""() => {{ const c = {ROOT_JS}.querySelector('{sel}'); const r = c.getBoundingClientRect();
        return {{left: r.left, top: r.top, cl: c.clientLeft, ct: c.clientTop, cw: c.clientWidth, ch: c.clientHeight,
                 w: c.width, h: c.height}}; }}"""
    )


def test_voila_serves_the_app_a_clicked_match_reaches_python_and_3d_renders(voila, playwright_browser, shots):
    page = playwright_browser.new_page()
    page.set_default_timeout(30_000)
    errors = []
    page.on("console", lambda m: m.type == "error" and not any(h in m.text for h in HARMLESS) and errors.append(m.text))
    t0 = time.perf_counter()
    page.goto(voila + "/")
    page.wait_for_function(f"() => {{ const r = {ROOT_JS}; return r && r.dataset.ready === '1'; }}", timeout=60_000)
    ready = time.perf_counter() - t0
    pair = explorer.load_pair("corridor")
    n = len(pair.x1)
    page.wait_for_selector(f".ex-count[data-matches='{n}']", state="attached")
    shots(page, "voila_opened")
    b1, b2 = canvas_box(page, 1), canvas_box(page, 2)
    assert (b1["w"], b1["h"]) == tuple(pair.image_sizes[0])  # the canvas shows the pair at its size
    p1 = empty_spots(pair.x1, (b1["w"], b1["h"]), 1)[0]
    p2 = empty_spots(pair.x2, (b2["w"], b2["h"]), 1)[0]
    t1 = time.perf_counter()
    page.mouse.click(*client_xy(b1, *p1))
    page.mouse.click(*client_xy(b2, *p2))
    page.wait_for_selector(f".ex-count[data-matches='{n + 1}']", state="attached")  # the edit panel, from Python
    clicked = time.perf_counter() - t1
    last = page.evaluate(f"() => {ROOT_JS}.explorerStats.nextId - 1")
    page.wait_for_function(f"() => Number({ROOT_JS}.dataset.ack) >= {last}")  # Python answered both clicks
    path = shots(page, "voila_match_added")
    print(f"\nVoilà: page -> app ready {ready:.2f} s, two clicks -> match count {clicked:.2f} s; screenshot {path}")
    assert f"{n + 1} matches" in page.locator(".ex-count").inner_text()
    assert not errors, errors
    # the 3D view: a reconstruction drawn by vtk.js in its iframe
    page.locator(".ex-views .lm-TabBar-tab", has_text="3D").first.click()
    t2 = time.perf_counter()
    page.locator(".ex-reconstruct").click()
    iframe = page.locator("iframe.ex-3d-iframe")
    iframe.wait_for(timeout=60_000)
    page.frame_locator("iframe.ex-3d-iframe").locator("canvas").first.wait_for(state="visible")
    iframe.scroll_into_view_if_needed()
    deadline = time.monotonic() + 20
    png = iframe.screenshot()
    while colours(png) <= 40 and time.monotonic() < deadline:  # vtk.js draws after its scene loads
        time.sleep(0.3)
        png = iframe.screenshot()
    path = shots(page, "voila_3d")
    print(f"Voilà: reconstruct click -> vtk.js scene drawn {time.perf_counter() - t2:.2f} s; screenshot {path}")
    assert colours(png) > 40, "the vtk.js canvas stayed blank"
    assert "projective reconstruction" in page.locator(".ex-3d-status").inner_text()
    assert not errors, errors
    page.close()
