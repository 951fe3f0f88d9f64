"""The floor of a click's round trip: an anywidget echo in a real JupyterLab and Chromium.

    python benchmarks/kernel_echo.py [--rounds N]

JS ``model.send`` -> the kernel's ``on_msg`` -> an answer -> JS, timed in the page
(``performance.now()`` from the send to the answer's arrival), with a tiny answer and with
a ~45 kB one (the bytes a click of the app sends back), as a custom message with a binary
buffer, as a custom message of JSON and as a synced traitlet. Two labs run side by side,
one as JupyterLab ships (Nagle's algorithm on its websockets) and one with
:mod:`explorer.app.nodelay` loaded; their pages are measured alternately, round by round,
so that the ratios mean something on a loaded machine. Measured, never asserted.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests" / "browser"))

from jupyter_harness import CHROMIUM, CHROMIUM_ARGS, TOKEN, Lab  # noqa: E402

ANSWER_BYTES = 45_000  # about what a click of the app sends back (docs/benchmarks/app.md)
ECHO_CELL = '''
import anywidget, traitlets

class Echo(anywidget.AnyWidget):
    _esm = """export default { render({ model, el }) {
        window.echoModel = model; el.className = 'echo-ready'; el.textContent = 'echo'; } };"""
    reply = traitlets.Unicode("").tag(sync=True)

    def __init__(self):
        super().__init__()
        self.on_msg(self._echo)

    def _echo(self, _widget, content, _buffers):
        n, size, mode = content["n"], content["size"], content["mode"]
        if mode == "buffer":
            self.send({"n": n}, [bytes(size)])
        elif mode == "json":
            self.send({"n": n, "pad": "x" * size})
        else:
            self.reply = f"{n}:" + "x" * size

echo = Echo()
echo
'''
ECHO_JS = """
async ({ mode, size, n }) => {
  const m = window.echoModel, t = [];
  for (let i = 0; i < n; i++) {
    const id = `${Date.now()}-${i}`;
    const t0 = performance.now();
    await new Promise((resolve) => {
      const event = mode === "trait" ? "change:reply" : "msg:custom";
      const on = (c) => {
        const got = mode === "trait" ? m.get("reply").split(":")[0] : c.n;
        if (got === id) { m.off(event, on); resolve(); }
      };
      m.on(event, on);
      m.send({ n: id, size, mode });
    });
    t.push(performance.now() - t0);
  }
  return t;
}
"""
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


def ws_round_trips(lab: Lab, kernel: str, comm: str, n: int) -> list[float]:
    """``n`` tiny echoes through the server's kernel websocket from a Python client (tornado,
    the legacy JSON protocol, ``TCP_NODELAY`` on its side): ms."""
    import asyncio

    from jupyter_client.session import Session
    from tornado.websocket import websocket_connect

    async def run():
        session = Session(key=b"")
        url = f"ws://127.0.0.1:{lab.port}/api/kernels/{kernel}/channels?session_id={session.session}&token={TOKEN}"
        ws = await websocket_connect(url)
        ws.stream.set_nodelay(True)
        t = []
        for i in range(n):
            data = {"method": "custom", "content": {"n": f"ws-{i}", "size": 0, "mode": "json"}}
            msg = session.msg("comm_msg", {"comm_id": comm, "data": data})
            msg["channel"] = "shell"
            t0 = time.perf_counter()
            await ws.write_message(json.dumps(msg, default=str))
            while not _answers(json.loads(await ws.read_message()), f"ws-{i}"):
                pass
            t.append((time.perf_counter() - t0) * 1e3)
        ws.close()
        return t

    with ThreadPoolExecutor(1) as pool:  # a thread of its own: Playwright's sync API holds this one's loop
        return pool.submit(asyncio.run, run()).result()


def measure(rounds: int = 3, n: int = 20) -> dict:
    """Round trips (ms) by lab ("plain", "nodelay") and mode ("buffer 0 B", ...), ``rounds``
    alternating rounds of ``n`` echoes each."""
    from playwright.sync_api import sync_playwright

    got: dict = {}
    with tempfile.TemporaryDirectory() as tmp, sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS)
        labs = {}
        try:
            for name, nodelay in (("plain", False), ("nodelay", True)):
                folder = Path(tmp) / name
                folder.mkdir()
                labs[name] = Lab(folder, nodelay)
            pages = {name: echo_page(browser.new_context(), lab) for name, lab in labs.items()}
            kernels = {name: echo_kernel(lab) for name, lab in labs.items()}
            for _ in range(rounds):
                for name, page in pages.items():
                    page.bring_to_front()
                    for mode, size in MODES:
                        t = page.evaluate(ECHO_JS, {"mode": mode, "size": size, "n": n})
                        got.setdefault(name, {}).setdefault(f"{mode} {size} B", []).extend(t)
                    got[name].setdefault("python websocket client, json 0 B", []).extend(
                        ws_round_trips(labs[name], *kernels[name], n)
                    )
                    got[name].setdefault("python ZMQ client (no server), json 0 B", []).extend(
                        zmq_round_trips(labs[name], *kernels[name], n)
                    )
        finally:
            browser.close()
            for lab in labs.values():
                lab.stop()
    return got


def report(got: dict) -> list[str]:
    """One line per lab and mode: median and max (ms) and the count."""
    return [
        f"{name}: {mode}: median {statistics.median(t):.1f} ms, min {min(t):.1f} ms, max {max(t):.1f} ms ({len(t)})"
        for name, modes in got.items()
        for mode, t in modes.items()
    ]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3)
    print("\n".join(report(measure(parser.parse_args().rounds))))
    return 0


if __name__ == "__main__":
    sys.exit(main())
