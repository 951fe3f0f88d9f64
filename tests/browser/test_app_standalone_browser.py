"""Own pairs and the standalone window in headless Chromium (issue 13).

``explorer app left.png right.png`` (:func:`explorer.app.launch.app`): the Voilà page shows the
app on those two images with no notebook and no code, and two images dropped on its drop zone
(a DataTransfer of File objects, as a user's drag from the desktop gives) open as an own pair
listed by name in the pair picker. ``explorer lab left.png right.png``
(:func:`explorer.app.launch.lab`): JupyterLab opens on the user's workspace with the app
already shown, no cell run from the page. Both servers run with their Jupyter and session
folders in the test's temporary folder; without voila (or Playwright / chromium, see
conftest.py) the tests skip with the reason; with ``CI`` set they fail instead.
"""

from __future__ import annotations

import base64
import os
import shutil

import pytest
from jupyter_harness import ROOT
from PIL import Image

ROOT_JS = "document.querySelector('.ex-root')"
HARMLESS = ("ERR_NAME_NOT_RESOLVED",)  # Voilà asks a CDN for fontawesome; there is no network here
CORRIDOR = ROOT / "sample_pairs" / "corridor"


@pytest.fixture(scope="module")
def user(tmp_path_factory):
    """A user's folder with two images, and the environment of the servers started from it."""
    tmp = tmp_path_factory.mktemp("user")
    shutil.copy(CORRIDOR / "corrA.png", tmp / "left.png")
    shutil.copy(CORRIDOR / "corrB.png", tmp / "right.png")
    mp = pytest.MonkeyPatch()
    for key, sub in (("JUPYTER_CONFIG_DIR", "cfg"), ("JUPYTER_DATA_DIR", "data"), ("JUPYTER_RUNTIME_DIR", "rt")):
        mp.setenv(key, str(tmp / sub))
    mp.setenv("IPYTHONDIR", str(tmp / "ipython"))
    mp.setenv("MPLCONFIGDIR", str(tmp / "mpl"))
    mp.setenv("EXPLORER_SESSION_DIR", str(tmp / "sessions"))
    mp.setenv("PYTHONPATH", str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    mp.chdir(tmp)
    yield tmp
    mp.undo()


@pytest.fixture(scope="module")
def window(user, playwright_browser):
    """``explorer app left.png right.png`` running: its URL (with the token)."""
    from explorer.app.launch import app, stop_server

    proc, url = app((str(user / "left.png"), str(user / "right.png")), open_browser=False, wait=False)
    yield url
    stop_server(proc)


DROP_JS = """async ([names, blobs]) => {
  const dt = new DataTransfer();
  names.forEach((n, i) => {
    const bin = atob(blobs[i]);
    const u = new Uint8Array(bin.length);
    for (let j = 0; j < bin.length; j++) u[j] = bin.charCodeAt(j);
    dt.items.add(new File([u], n, { type: "image/png" }));
  });
  const zone = document.querySelector(".ex-drop");
  for (const type of ["dragenter", "dragover", "drop"]) {
    zone.dispatchEvent(new DragEvent(type, { bubbles: true, cancelable: true, dataTransfer: dt }));
  }
}"""


def wait_for_app(page, pair_name: str) -> None:
    page.wait_for_function(f"() => {{ const r = {ROOT_JS}; return r && r.dataset.ready === '1'; }}", timeout=120_000)
    page.wait_for_selector(f".ex-drop[data-pair='{pair_name}']", state="attached", timeout=60_000)


def canvas_sizes(page) -> list:
    one = f"s => {{ const c = {ROOT_JS}.querySelector(s); return [c.width, c.height]; }}"
    return page.evaluate(f"() => ['.ex-left', '.ex-right'].map({one})")


def test_the_window_shows_the_app_on_the_two_images_and_a_drop_opens_an_own_pair(window, playwright_browser, shots):
    page = playwright_browser.new_page()
    page.set_default_timeout(60_000)
    errors = []
    page.on("console", lambda m: m.type == "error" and not any(h in m.text for h in HARMLESS) and errors.append(m.text))
    page.goto(window)
    wait_for_app(page, "left.png + right.png")
    assert canvas_sizes(page) == [[512, 512], [512, 512]]
    text = page.locator("body").inner_text()
    assert "from explorer.app import" not in text and "ExplorerApp(" not in text  # no code on the page
    assert page.locator(".jp-InputArea-editor:visible, .jp-InputPrompt:visible").count() == 0
    files = [ROOT / "sample_pairs" / "fountain" / f"fountain{k}.png" for k in (1, 2)]
    blobs = [f.read_bytes() for f in files]
    assert min(map(len, blobs)) > 2**20  # sent in more than one chunk of drop.js
    sizes = [list(Image.open(f).size) for f in files]
    page.evaluate(DROP_JS, [["mine_1.png", "mine_2.png"], [base64.b64encode(b).decode() for b in blobs]])
    wait_for_app(page, "mine_1.png + mine_2.png")
    w, h = sizes[0]
    page.wait_for_function(
        f"() => {{ const c = {ROOT_JS}.querySelector('.ex-left'); return c.width === {w} && c.height === {h}; }}"
    )
    assert canvas_sizes(page) == sizes
    picker = page.locator(".ex-pair select")
    texts = [t.replace("\xa0", " ") for t in picker.locator("option").all_inner_texts()]
    assert [t for t in texts if t.endswith("(own)")] == ["left.png + right.png (own)", "mine_1.png + mine_2.png (own)"]
    chosen = picker.evaluate("s => s.options[s.selectedIndex].text").replace("\xa0", " ")
    assert chosen == "mine_1.png + mine_2.png (own)"
    page.locator(".ex-drop[data-busy='0']", has_text="opened mine_1.png + mine_2.png").wait_for()
    path = shots(page, "app_standalone")
    print(f"\nexplorer app: screenshot {path}")
    assert not errors, errors
    page.close()


def test_explorer_lab_opens_the_workspace_with_the_app_already_shown(user, playwright_browser, shots):
    from explorer.app.launch import lab, stop_server
    from explorer.app.workspace import NOTEBOOK_DIR

    proc, url = lab(pair=(str(user / "left.png"), str(user / "right.png")), open_browser=False, wait=False)
    try:
        page = playwright_browser.new_page()
        page.set_default_timeout(60_000)
        page.goto(url)
        wait_for_app(page, "left.png + right.png")  # no cell was run from the page
        assert canvas_sizes(page) == [[512, 512], [512, 512]]
        prompt = page.locator(".jp-CodeCell .jp-InputPrompt").first.inner_text()
        assert prompt.strip() == "[1]:"  # the kernel's own run of the app cell
        ws = user / "explorer-workspace"
        expected = sorted([p.name for p in NOTEBOOK_DIR.glob("*.ipynb")] + ["explorer_app.ipynb"])
        assert set(expected) <= {p.name for p in ws.glob("*.ipynb")}  # (and the window's, of the test above)
        listed = page.locator(".jp-DirListing-itemText").all_inner_texts()
        assert "explorer_app.ipynb" in listed and "01_explorer.ipynb" in listed  # the workspace, served
        shots(page, "lab_on_own_pair")
        page.close()
    finally:
        stop_server(proc)
