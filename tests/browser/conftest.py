"""Fixtures of the browser tests: Chromium (Playwright), JupyterLab, the app's page.

Without Playwright or /usr/bin/chromium the tests skip with the reason; with ``CI`` set they
fail instead. The harness itself is in jupyter_harness.py. The fixtures are per module, so
that Playwright's sync API (an event loop of its own) is closed before other tests run.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from jupyter_harness import CHROMIUM, CHROMIUM_ARGS, Kernel, Lab, Shots, open_notebook, run_all


def _missing(reason: str):
    if os.environ.get("CI"):
        pytest.fail(f"browser tests cannot run in CI: {reason}")
    pytest.skip(reason)


@pytest.fixture(scope="module")
def playwright_browser(tmp_path_factory):
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _missing("the playwright Python package is not installed (pip install playwright; no browser download)")
    if not CHROMIUM.is_file():
        _missing(f"no chromium at {CHROMIUM} (apt-get install chromium)")
    profile = tmp_path_factory.mktemp("chromium_profile")
    with sync_playwright() as pw:
        ctx = pw.chromium.launch_persistent_context(
            str(profile),
            executable_path=str(CHROMIUM),
            headless=True,
            args=CHROMIUM_ARGS,
            viewport={"width": 1400, "height": 1500},
        )
        try:
            yield ctx
        finally:
            ctx.close()


@pytest.fixture(scope="module")
def lab(playwright_browser, tmp_path_factory):
    server = Lab(tmp_path_factory.mktemp("lab"))
    yield server
    server.stop()


@pytest.fixture(scope="module")
def shots(tmp_path_factory):
    folder = Path(os.environ.get("EXPLORER_SCREENSHOTS") or tmp_path_factory.mktemp("screenshots"))
    folder.mkdir(parents=True, exist_ok=True)
    print(f"\nbrowser test screenshots: {folder}", flush=True)
    return Shots(folder)


@pytest.fixture(scope="module")
def app_page(playwright_browser, lab, shots):
    page = playwright_browser.pages[0] if playwright_browser.pages else playwright_browser.new_page()
    page.set_default_timeout(30_000)
    page.on("dialog", lambda d: d.accept())  # "leave the page?" on reload
    console = open(lab.tmp / "browser_console.log", "a", encoding="utf-8")  # noqa: SIM115

    def log(m):
        if not console.closed:
            console.write(f"{m.type}: {m.text}\n")

    page.on("console", log)
    print(f"\nbrowser console log: {lab.tmp / 'browser_console.log'}; JupyterLab log: {lab.tmp / 'jupyterlab.log'}")
    open_notebook(page, lab)
    run_all(page)
    shots(page, "app_opened")
    kernel = Kernel(lab)
    yield page, kernel
    kernel.close()
    console.close()


def pytest_collection_modifyitems(config, items):
    """Every browser test is slow (Chromium and JupyterLab start): outside the fast loop."""
    here = Path(__file__).resolve().parent
    for item in items:
        if here in Path(str(item.path)).resolve().parents:
            item.add_marker(pytest.mark.slow)
