"""Where a click's round trip goes: its legs, by the wall clock the page and the kernel share.

    python benchmarks/click_legs.py [--clicks N] [--pause S]

One JupyterLab (with :mod:`explorer.app.nodelay`), one Chromium, the app of 01_explorer.ipynb
with 1,000 matches and the epipolar lines of every match on (as the timing test of
tests/browser/test_app_browser.py). The page's websocket is watched from the inside (every
frame in and out, decoded: its Jupyter message type and parent), so is the kernel's session
(every message it sends: when, what, which widget) and its iopub thread (when a message
really leaves), and the canvas says when it applied and drew each overlay
(``root.explorerStats.log``). Clicks go to image 1, 2, 1, ... (one on image 1 is a pending
point, the next one completes a match, whose re-estimate follows), each answered before the
next (and ``--pause`` seconds more: 0, as the timing test clicks). Per click, the legs of its
first answer:

- page -> kernel: the click's frame leaves the page's websocket -> the kernel says busy;
- the kernel: busy -> the click's overlay handed to the session;
- kernel -> page: the overlay handed to the session -> its frame at the page's websocket (of
  which in the kernel: until its iopub thread sends it);
- JupyterLab: the frame at the websocket -> the canvas's message handler;
- the canvas: the handler -> the message applied (and its lines derived) -> the overlay drawn.

And the kernel's re-estimate after an edit (the deferred call: the estimate, the result's
widgets and the estimate's overlay). Measured, never asserted; a shared machine's benchmark.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path[:0] = [str(ROOT / "tests" / "browser"), str(ROOT / "tests"), str(ROOT / "benchmarks")]

from jupyter_harness import CHROMIUM, CHROMIUM_ARGS, Lab  # noqa: E402

# the page's websocket frames, decoded (JupyterLab's v1 kernel protocol, or JSON text)
WS_SPY = r"""
(() => {
  const log = [];
  window.explorerWsLog = log;
  const wall = () => performance.timeOrigin + performance.now();
  const dec = new TextDecoder();
  function decode(data) {
    try {
      if (typeof data === "string") {
        const m = JSON.parse(data);
        return { type: m.header.msg_type, id: m.header.msg_id, parent: (m.parent_header || {}).msg_id,
                 bytes: data.length };
      }
      const u8 = new Uint8Array(data instanceof ArrayBuffer ? data : data.buffer);
      const dv = new DataView(u8.buffer, u8.byteOffset, u8.byteLength);
      const n = Number(dv.getBigUint64(0, true));
      const off = [];
      for (let i = 0; i < n; i++) off.push(Number(dv.getBigUint64(8 * (i + 1), true)));
      const part = (i) => dec.decode(u8.subarray(off[i], i + 1 < n ? off[i + 1] : u8.length));
      const header = JSON.parse(part(1)), parent = JSON.parse(part(2) || "{}");
      let method = "";
      if (header.msg_type === "comm_msg") {
        const c = part(4), m = c.match(/"method":\s*"(\w+)"/), t = c.match(/"type":\s*"(\w+)"/);
        method = (m ? m[1] : "") + (t ? ":" + t[1] : "");
      }
      return { type: header.msg_type, id: header.msg_id, parent: parent.msg_id, method, bytes: u8.length };
    } catch (e) {
      return { type: "?", bytes: data.byteLength || data.length || 0 };
    }
  }
  const Native = window.WebSocket;
  class Spy extends Native {
    constructor(...args) {
      super(...args);
      this.addEventListener("message", (e) => log.push({ dir: "in", t: wall(), ...decode(e.data) }));
    }
    send(data) {
      log.push({ dir: "out", t: wall(), ...decode(data) });
      return super.send(data);
    }
  }
  window.WebSocket = Spy;
})();
"""

# in the kernel: every message its session sends (when, what, which widget), when its iopub
# thread really sends it, and how long each deferred re-estimate takes
KERNEL_SPY = r"""
import json as _json, time as _t
from ipywidgets.widgets.widget import _instances as _widgets
_klog, _kout, _est_ms = [], {}, []
_ks = get_ipython().kernel.session
_ks_send = _ks.send
def _spy_send(stream, msg_or_type, content=None, parent=None, ident=None, buffers=None, *a, **kw):
    t = _t.time() * 1e3
    msg = _ks_send(stream, msg_or_type, content, parent, ident, buffers, *a, **kw)
    if isinstance(msg, dict):
        c, h = msg.get("content") or {}, msg["header"]
        w, data = _widgets.get(c.get("comm_id")), c.get("data") or {}
        _klog.append({"id": h["msg_id"], "t": t, "type": h["msg_type"],
                      "parent": (msg.get("parent_header") or {}).get("msg_id"),
                      "state": c.get("execution_state", ""), "widget": type(w).__name__ if w is not None else "",
                      "method": data.get("method", ""), "buffers": sum(len(b) for b in (buffers or []))})
    return msg
_ks.send = _spy_send
_iot = get_ipython().kernel.iopub_thread
_iot_send = _iot._really_send
def _spy_really_send(msg, *a, **kw):
    try:
        i = [k for k, f in enumerate(msg) if bytes(f) == b"<IDS|MSG>"][0]
        _kout[_json.loads(bytes(msg[i + 2]))["msg_id"]] = _t.time() * 1e3
    except (IndexError, ValueError, TypeError, KeyError):
        pass
    return _iot_send(msg, *a, **kw)
_iot._really_send = _spy_really_send
_after_edit = app.controller.estimation.after_edit
def _timed_after_edit():
    t0, before = _t.perf_counter(), app.state.result
    try:
        return _after_edit()
    finally:
        if app.state.result is not before:  # a fit, not a call that found nothing changed
            _est_ms.append((_t.perf_counter() - t0) * 1e3)
app.controller.estimation.after_edit = _timed_after_edit
"""

CANVAS_LOG = """() => { const r = window.jupyterapp.shell.currentWidget.node.querySelector('.ex-root');
  const o = performance.timeOrigin;
  return r.explorerStats.log.map((e) => ({ ...e, t: e.t + o, applied: e.applied + o,
    drawn: e.drawn === undefined ? null : e.drawn + o })); }"""

LEGS = (
    "page -> kernel",
    "the kernel (busy -> the overlay sent)",
    "kernel -> page (the overlay sent -> at the page's websocket)",
    "... of which in the kernel (until its iopub thread sends)",
    "JupyterLab (the websocket -> the canvas's handler)",
    "the canvas: the message applied, its lines derived",
    "the canvas: applied -> drawn",
    "total (the click's frame out -> drawn)",
)


def clicks_with_legs(page, k, spots, pause: float = 0.0) -> tuple[list[dict], list[float]]:
    """Click ``spots`` (image 1, 2, 1, ...), each answered before the next (then ``pause`` s);
    the legs of each click (:func:`legs`) and the kernel's re-estimates (ms)."""
    from test_app_browser import box, client_xy, js, wait_ack

    js(page, "root.explorerStats.log = [];")
    page.evaluate("() => { window.explorerWsLog.length = 0; }")
    k.run("_klog.clear(); _kout.clear(); _est_ms.clear()")
    for i, s in enumerate(spots):
        page.mouse.click(*client_xy(box(page, 1 + i % 2), *s))
        wait_ack(page)
        time.sleep(pause)
    time.sleep(0.3)  # the last estimate
    ws, canvas = page.evaluate("() => window.explorerWsLog.slice()"), page.evaluate(CANVAS_LOG)
    klog, kout = k.py("_klog"), k.py("_kout")
    for e in klog:
        e["out"] = kout.get(e["id"], e["t"])
    clicks = [m for m in ws if m["dir"] == "out" and m["type"] == "comm_msg" and m.get("method") == "custom:click"]
    rows = [legs(c, ws, klog, canvas) for c in clicks]
    return [r for r in rows if r], k.py("_est_ms")


def legs(click: dict, ws: list, klog: list, canvas: list) -> dict | None:
    """The legs (ms, :data:`LEGS`) of the first overlay answering ``click`` (a frame of the
    websocket log), or None when a part of its trip is missing from the logs."""
    mine = [e for e in klog if e["parent"] == click["id"]]
    busy = next((e for e in mine if e["state"] == "busy"), None)
    sent = next((e for e in mine if e["widget"] == "PairCanvas" and e["method"] == "custom"), None)
    frame = next((m for m in ws if m["dir"] == "in" and m.get("parent") == click["id"]
                  and m.get("method") == "custom:overlay"), None)  # fmt: skip
    got = frame and next((c for c in canvas if c["t"] >= frame["t"] - 0.5), None)
    if busy is None or sent is None or not got or got["drawn"] is None:
        return None
    values = (
        busy["t"] - click["t"],
        sent["t"] - busy["t"],
        frame["t"] - sent["t"],
        sent["out"] - sent["t"],
        got["t"] - frame["t"],
        got["applied"] - got["t"],
        got["drawn"] - got["applied"],
        got["drawn"] - click["t"],
    )
    return {**dict(zip(LEGS, values)), "bytes": sum(e["buffers"] for e in mine if e["widget"] == "PairCanvas")}


def _stat(v: list) -> str:
    return f"median {statistics.median(v):.1f}, min {min(v):.1f}, max {max(v):.1f} ms ({len(v)})"


def report(rows: list[dict], estimates: list[float]) -> list[str]:
    """One line per leg over every click, the legs' medians per kind of click, the re-estimate."""
    out = [f"{leg}: {_stat([r[leg] for r in rows])}" for leg in LEGS]
    for side, what in ((1, "on image 1 (a pending point)"), (2, "on image 2 (a match, re-estimated after)")):
        sub = rows[side - 1 :: 2]
        if sub:
            out.append(
                f"clicks {what}, medians: "
                + "; ".join(f"{leg} {statistics.median([r[leg] for r in sub]):.1f}" for leg in LEGS)
                + f" ms; overlay bytes of the click and its estimate {statistics.median([r['bytes'] for r in sub]):.0f}"
            )
    if estimates:
        out.append(f"the kernel's re-estimate after a match (estimate, result widgets, overlay): {_stat(estimates)}")
    return out


def measure(clicks: int = 20, pause: float = 0.0) -> list[str]:
    """The report of ``clicks`` clicks in a lab of its own."""
    from kernel_echo import app_page
    from playwright.sync_api import sync_playwright
    from test_app_browser import empty_spots

    spots = empty_spots(np.zeros((0, 2)), (512, 512), clicks, region=(20, 380, 490, 500), clearance=12)
    with tempfile.TemporaryDirectory() as tmp, sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS)
        lab = Lab(Path(tmp))
        try:
            context = browser.new_context(viewport={"width": 1400, "height": 1500})
            context.add_init_script(WS_SPY)
            page, k = app_page(context, lab)
            k.run(KERNEL_SPY)
            got = clicks_with_legs(page, k, spots, pause)
            k.close()
        finally:
            browser.close()
            lab.stop()
    return report(*got)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--clicks", type=int, default=20)
    parser.add_argument("--pause", type=float, default=0.0)
    args = parser.parse_args()
    print("\n".join(measure(args.clicks, args.pause)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
