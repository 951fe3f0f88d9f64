"""The floor of a click's round trip, with and without Nagle's algorithm, in one lab.

    python benchmarks/kernel_echo.py [--rounds N]

An anywidget echo: JS ``model.send`` -> the kernel's ``on_msg`` -> an answer -> JS, timed in
the page (from the send to the answer's arrival, and its two legs by the wall clock the page
and the kernel share), with a tiny answer and with a ~45 kB one (the bytes a click of the app
sends back), as a custom message with a binary buffer, as a custom message of JSON and as a
synced traitlet; then the app's click (1,000 matches, the lines of every match on: click ->
the kernel's overlay drawn, and its arrival), as tests/browser/test_app_browser.py times it.
One JupyterLab (with :mod:`explorer.app.nodelay`), one Chromium, an echo page and an app
page; between rounds TCP_NODELAY of the lab's sockets is switched off (Nagle on, as
JupyterLab ships) and on again (tests/process_sockets.py), so that both arms share the
machine's load, the kernels and the pages. And the kernel alone (a ZMQ client, no server).
Measured, never asserted.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT / "tests" / "browser"), str(ROOT / "tests")]

from jupyter_harness import CHROMIUM, CHROMIUM_ARGS, TOKEN, Lab  # noqa: E402

ANSWER_BYTES = 45_000  # about what a click of the app sends back (docs/benchmarks/app.md)
ECHO_CELL = '''
import time, anywidget, traitlets

class Echo(anywidget.AnyWidget):
    _esm = """export default { render({ model, el }) {
        window.echoModel = model; el.className = 'echo-ready'; el.textContent = 'echo'; } };"""
    reply = traitlets.Unicode("").tag(sync=True)

    def __init__(self):
        super().__init__()
        self.on_msg(self._echo)

    def _echo(self, _widget, content, _buffers):
        n, size, mode, t = content["n"], content["size"], content["mode"], time.time() * 1e3
        if mode == "buffer":
            self.send({"n": n, "t": t}, [bytes(size)])
        elif mode == "json":
            self.send({"n": n, "t": t, "pad": "x" * size})
        else:
            self.reply = f"{n}:{t}:" + "x" * size

echo = Echo()
echo
'''
ECHO_JS = """
async ({ mode, size, n }) => {
  // per echo: the round trip, and its legs by the wall clock the page and the kernel share
  const m = window.echoModel, out = [], wall = () => performance.timeOrigin + performance.now();
  for (let i = 0; i < n; i++) {
    const id = `${Date.now()}-${i}`;
    const t0 = wall();
    const kernel = await new Promise((resolve) => {
      const event = mode === "trait" ? "change:reply" : "msg:custom";
      const on = (c) => {
        const got = mode === "trait" ? m.get("reply").split(":") : [c.n, c.t];
        if (got[0] === id) { m.off(event, on); resolve(Number(got[1])); }
      };
      m.on(event, on);
      m.send({ n: id, size, mode });
    });
    const t1 = wall();
    out.push({ ms: t1 - t0, up: kernel - t0, down: t1 - kernel });
  }
  return out;
}
"""
LEGS = {"up": "page -> kernel", "down": "kernel -> page"}
MODES = [("buffer", 0), ("buffer", ANSWER_BYTES), ("json", ANSWER_BYTES), ("trait", 0), ("trait", ANSWER_BYTES)]


def echo_page(context, lab: Lab):
    """A page of ``context`` showing the echo notebook of ``lab``, its widget ready."""
    nb = {
        "cells": [{"cell_type": "code", "metadata": {}, "source": ECHO_CELL, "outputs": [], "execution_count": None}],
        "metadata": {"kernelspec": {"name": "python3", "display_name": "Python 3", "language": "python"}},
        "nbformat": 4,
        "nbformat_minor": 5,
    }
    (lab.root / "echo.ipynb").write_text(json.dumps(nb))
    page = context.new_page()
    page.goto(f"{lab.base}/lab/tree/echo.ipynb?reset&token={TOKEN}")
    page.wait_for_function(
        """() => { const w = window.jupyterapp && window.jupyterapp.shell.currentWidget;
          const k = w && w.sessionContext && w.sessionContext.session && w.sessionContext.session.kernel;
          return k && k.connectionStatus === 'connected' && k.status === 'idle'; }""",
        timeout=60_000,
    )
    page.evaluate("() => window.jupyterapp.commands.execute('notebook:run-all-cells')")
    page.wait_for_selector(".echo-ready", timeout=60_000)
    page.evaluate(ECHO_JS, {"mode": "buffer", "size": 0, "n": 5})  # warm-up
    return page


def echo_kernel(lab: Lab) -> tuple[str, str]:
    """The kernel id of the echo notebook's session in ``lab`` and its widget's comm id."""
    from jupyter_client import BlockingKernelClient

    kernel = next(s["kernel"]["id"] for s in lab.api("/api/sessions") if s["path"].endswith("echo.ipynb"))
    kc = BlockingKernelClient(connection_file=str(lab.runtime / f"kernel-{kernel}.json"))
    kc.load_connection_file()
    kc.start_channels()
    try:
        kc.wait_for_ready(timeout=30)
        reply = kc.execute_interactive("", user_expressions={"c": "echo.comm.comm_id"}, timeout=30, silent=True)
    finally:
        kc.stop_channels()
    return kernel, json.loads(reply["content"]["user_expressions"]["c"]["data"]["text/plain"].replace("'", '"'))


def zmq_round_trips(lab: Lab, kernel: str, comm: str, n: int) -> list[float]:
    """``n`` tiny echoes straight to the kernel over ZMQ (a client of its own, no server): ms."""
    from jupyter_client import BlockingKernelClient

    kc = BlockingKernelClient(connection_file=str(lab.runtime / f"kernel-{kernel}.json"))
    kc.load_connection_file()
    kc.start_channels()
    t = []
    try:
        kc.wait_for_ready(timeout=30)
        for i in range(n):
            data = {"method": "custom", "content": {"n": f"zmq-{i}", "size": 0, "mode": "json"}}
            t0 = time.perf_counter()
            kc.shell_channel.send(kc.session.msg("comm_msg", {"comm_id": comm, "data": data}))
            while not _answers(kc.get_iopub_msg(timeout=30), f"zmq-{i}"):
                pass
            t.append((time.perf_counter() - t0) * 1e3)
    finally:
        kc.stop_channels()
    return t


def _answers(msg: dict, n: str) -> bool:
    return msg["msg_type"] == "comm_msg" and msg["content"]["data"].get("content", {}).get("n") == n


def app_page(context, lab: Lab):
    """A page of ``context`` showing the app of ``lab``'s 01_explorer.ipynb with 1,000 matches
    and the epipolar lines of every match on (as the click timing test of test_app_browser),
    and the second kernel client."""
    from jupyter_harness import Kernel, open_notebook, run_all
    from test_app_browser import ROOT_JS, count_is

    page = context.new_page()
    page.set_default_timeout(60_000)
    open_notebook(page, lab)
    run_all(page)
    k = Kernel(lab)
    k.run(
        "import numpy as _np\n"
        "from explorer.synthetic import random_scene as _scene\n"
        "_s = _scene(1000, rng=_np.random.default_rng(0), image_size=(512, 340), noise=0.5, outlier_fraction=0.1)\n"
        "app.controller.set_method('normalized')\n"
        "app.state.edit(s1=_np.zeros((0, 4)), s2=_np.zeros((0, 4)))\n"
        "app.controller.set_matches(_s.x1, _s.x2)"
    )
    count_is(page, 1000)
    page.check(".ex-all-lines input")
    page.wait_for_function(f"() => Number({ROOT_JS}.dataset.nLines) >= 1900")
    return page, k


def app_clicks(page, k, spots) -> dict:
    """Click the ``spots`` (image 1, 2, 1, ...), each answered before the next: the round trips
    "click" (to the kernel's overlay drawn) and "click-arrived" (to its arrival), ms."""
    from jupyter_harness import until
    from test_app_browser import _clicks, _roundtrips

    _roundtrips(page)
    n = k.py("app.state.n_matches") + len(spots) // 2
    _clicks(page, spots)
    got = _roundtrips(page)
    done = f"len(getattr(app.state.result, 'inliers', ())) == app.state.n_matches == {n}"
    until(lambda: k.py(done), "the estimate did not follow the clicks", timeout=60)
    return {"click": got.get("click", []), "click-arrived": got.get("click-arrived", [])}


ARMS = {False: "Nagle on (as JupyterLab ships)", True: "TCP_NODELAY (explorer.app.nodelay)"}


def measure(rounds: int = 3, n: int = 20, clicks: int = 10) -> dict:
    """Round trips (ms) by arm (:data:`ARMS`) and what (the echo's modes, the app's clicks):
    one lab, an echo page and an app page; TCP_NODELAY of the lab's sockets switched off and
    on again between rounds (``rounds`` of each; ``n`` echoes per mode and ``clicks`` app
    clicks per round)."""
    from playwright.sync_api import sync_playwright
    from process_sockets import set_nodelay
    from test_app_browser import empty_spots

    spots = empty_spots(np.zeros((0, 2)), (512, 512), 2 * rounds * clicks, region=(20, 380, 490, 500), clearance=12)
    got: dict = {}
    with tempfile.TemporaryDirectory() as tmp, sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS)
        lab = Lab(Path(tmp))
        try:
            echo = echo_page(browser.new_context(), lab)
            kernel = echo_kernel(lab)
            app, k = app_page(browser.new_context(viewport={"width": 1400, "height": 1500}), lab)
            for _ in range(rounds):
                for nodelay, arm in ARMS.items():
                    set_nodelay(lab.proc.pid, lab.port, nodelay)
                    out = got.setdefault(arm, {})
                    echo.bring_to_front()
                    for mode, size in MODES:
                        legs = echo.evaluate(ECHO_JS, {"mode": mode, "size": size, "n": n})
                        for leg in ("ms", "up", "down"):
                            key = f"echo {mode} {size} B" + ("" if leg == "ms" else f", {LEGS[leg]}")
                            out.setdefault(key, []).extend(e[leg] for e in legs)
                    app.bring_to_front()
                    for what, t in app_clicks(app, k, [spots.pop() for _ in range(clicks)]).items():
                        out.setdefault(f"app {what} (1,000 matches, lines on)", []).extend(t)
                alone = got.setdefault("the kernel alone", {}).setdefault("python ZMQ client, no server, json 0 B", [])
                alone.extend(zmq_round_trips(lab, *kernel, n))
            k.close()
        finally:
            browser.close()
            lab.stop()
    return got


def report(got: dict) -> list[str]:
    """One line per arm and what: median, min and max (ms) and the count."""
    return [
        f"{arm}: {what}: median {statistics.median(t):.1f} ms, min {min(t):.1f} ms, max {max(t):.1f} ms ({len(t)})"
        for arm, whats in got.items()
        for what, t in whats.items()
        if t
    ]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    print("\n".join(report(measure(parser.parse_args().rounds))))
    return 0


if __name__ == "__main__":
    sys.exit(main())
