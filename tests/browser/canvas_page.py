"""canvas.js alone in a page of headless Chromium, wired to a Python PairCanvas: no Jupyter.

The page gets the ES module's code with a stand-in for anywidget's model (``get``, ``set``,
``on``, ``off``, ``send``): the synced traits of the Python canvas are copied in, the custom
messages it sends are delivered to ``msg:custom`` handlers (buffers as ArrayBuffers), and the
messages the page sends are handed to the canvas's own handler by :meth:`CanvasPage.pump`.
So the same code as in JupyterLab draws, from the same messages, in a second instead of a lab.
"""

from __future__ import annotations

import base64
import time

from explorer.app.canvas import PairCanvas

MODEL_JS = """
window.__sent = [];
window.__model = (() => {
  const values = {}, handlers = {};
  const fire = (ev, ...args) => (handlers[ev] || []).forEach((cb) => cb(...args));
  return {
    get: (k) => values[k],
    set: (k, v) => { values[k] = v; fire(`change:${k}`); },
    on: (ev, cb) => { (handlers[ev] = handlers[ev] || []).push(cb); },
    off: (ev, cb) => { handlers[ev] = (handlers[ev] || []).filter((h) => h !== cb); },
    send: (msg) => window.__sent.push(msg),
    deliver: (content, buffers) => fire("msg:custom", content, buffers),
    init: (obj) => Object.assign(values, obj),
  };
})();
"""

SYNCED = ("spec", "sizes", "add_mode", "loupe", "loupe_zoom", "focus_target")


def _b64(data: bytes) -> str:
    return base64.b64encode(bytes(data)).decode("ascii")


class CanvasPage:
    """A page showing ``canvas`` (a :class:`PairCanvas`); ``root`` is its ``.ex-root``."""

    def __init__(self, page, canvas: PairCanvas):
        from explorer.app import canvas as canvas_module

        self.page, self.canvas = page, canvas
        css = f"<style>{canvas_module.CSS}</style>"
        page.set_content(f"<html><head>{css}</head><body><div id='host'></div></body></html>")
        page.add_script_tag(content=MODEL_JS)
        code = PairCanvas._esm.replace("export default { render };", "window.__render = render;")
        page.add_script_tag(content=code)
        canvas.send = self._deliver  # the canvas's messages go to this page
        page.evaluate("(v) => window.__model.init(v)", {k: getattr(canvas, k) for k in SYNCED})
        page.evaluate(
            "([l, r]) => { const dec = (s) => Uint8Array.from(atob(s), (c) => c.charCodeAt(0));"
            " window.__model.init({left_png: new DataView(dec(l).buffer), right_png: new DataView(dec(r).buffer)}); }",
            [_b64(canvas.left_png), _b64(canvas.right_png)],
        )
        page.evaluate(
            "() => { window.__render({ model: window.__model, el: document.getElementById('host') });"
            " window.root = document.querySelector('.ex-root'); }"
        )
        for name in SYNCED:  # later changes of a synced trait reach the page
            canvas.observe(lambda ch: self.set(ch.name, ch.new), name)
        self.pump()
        self.page.wait_for_function("() => window.root.dataset.ready === '1'")

    def set(self, name: str, value) -> None:
        self.page.evaluate("([k, v]) => window.__model.set(k, v)", [name, value])

    def _deliver(self, content, buffers=None) -> None:
        self.page.evaluate(
            "([c, bs]) => window.__model.deliver(c,"
            " bs.map((s) => Uint8Array.from(atob(s), (x) => x.charCodeAt(0)).buffer))",
            [content, [_b64(b) for b in buffers or []]],
        )

    def pump(self, timeout: float = 5.0) -> list:
        """Hand the page's messages to the canvas until it has sent none for a moment; the events."""
        out, deadline, quiet = [], time.monotonic() + timeout, 0
        while time.monotonic() < deadline and quiet < 3:
            sent = self.page.evaluate("() => window.__sent.splice(0)")
            quiet = 0 if sent else quiet + 1
            for msg in sent:
                out.append(msg)
                self.canvas._on_custom_msg(self.canvas, msg, [])
            time.sleep(0.02)
        return out

    def js(self, body: str, arg=None):
        return self.page.evaluate(f"(arg) => {{ const root = window.root; {body} }}", arg)

    def client_xy(self, side: int, x: float, y: float) -> tuple[float, float]:
        """Client position of image pixel (x, y) of image ``side`` under the current zoom and pan."""
        return tuple(
            self.js(
                """const [side, x, y] = arg, v = root.explorerView()[side - 1];
                const c = root.querySelector(side === 1 ? '.ex-left' : '.ex-right'), r = c.getBoundingClientRect();
                const k = c.clientWidth / c.width;
                return [r.left + c.clientLeft + ((x + 0.5) * v.s + v.ox) * k,
                        r.top + c.clientTop + ((y + 0.5) * v.s + v.oy) * k];""",
                [side, x, y],
            )
        )
