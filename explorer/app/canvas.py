"""The two-image canvas: an anywidget whose ES module is ``canvas.js`` beside this file.

Python -> JS: the images as PNG bytes (synced traits ``left_png``, ``right_png``, ``sizes``)
and the overlays as custom messages of :mod:`explorer.app.overlay_diff`: per layer only the
rows that changed (layouts in :mod:`explorer.app.overlay`), with F, so that the browser draws
the epipolar lines itself (those of every match, of the selection, of the pending point and
of the pointer, without a round trip). The overlay traits below stay the source of truth on
the Python side (tests and tools read them); they are not synced, :meth:`PairCanvas.set_overlay`
sends the message. A view that starts (or misses a message) says ``hello`` and gets a full one.
JS -> Python: events (click, segment, select, move, hover, leave, key) as custom messages,
dispatched to the callbacks of :meth:`PairCanvas.on_event` as dicts. Settings the browser
reads directly are synced traits: ``spec`` (row widths and colours), ``add_mode``, ``loupe``,
``loupe_zoom``, ``focus_target`` (see :meth:`PairCanvas.focus`).
Coordinates are image pixels of the shown images, origin at the centre of the top-left pixel.
"""

from __future__ import annotations

import io
import time
from collections import deque
from pathlib import Path

import anywidget
import numpy as np
import traitlets

from explorer.app import overlay
from explorer.app.overlay_diff import overlay_message

_HERE = Path(__file__).resolve().parent
FOCUS_ZOOM = 4.0  # the zoom focus() sets on a view shown at fit

CSS = """
.ex-root { display: flex; gap: 8px; align-items: flex-start; outline: none; user-select: none; }
.ex-root:focus-visible { outline: 1px dashed #888; }
.ex-view { flex: 1 1 0; min-width: 0; display: flex; flex-direction: column; position: relative; }
.ex-loupe { position: absolute; pointer-events: none; border: 2px solid #ffd21f; border-radius: 4px;
  box-shadow: 0 0 0 1px #000, 0 2px 8px rgba(0,0,0,0.6); background: #202020; display: none; z-index: 5; }
.ex-view canvas { width: 100%; height: auto; max-width: 100%; display: block; background: #202020;
  cursor: crosshair; touch-action: none; image-rendering: auto; }
.ex-coords { font: 11px monospace; color: #666; padding: 2px 0; }
"""


def png_bytes(image: np.ndarray) -> bytes:
    """PNG encoding of an (H, W) or (H, W, 3) uint8 array."""
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(image)).save(buf, format="PNG", compress_level=1)
    return buf.getvalue()


class PairCanvas(anywidget.AnyWidget):
    """Two images side by side (canvases ``.ex-left``, ``.ex-right`` in ``.ex-root``)."""

    _esm = (_HERE / "canvas.js").read_text(encoding="utf-8")
    _css = CSS

    left_png = traitlets.Bytes(b"").tag(sync=True)
    right_png = traitlets.Bytes(b"").tag(sync=True)
    sizes = traitlets.List(traitlets.Int(), default_value=[0, 0, 0, 0]).tag(sync=True)
    spec = traitlets.Dict({**overlay.canvas_spec(), "focus_zoom": FOCUS_ZOOM}).tag(sync=True)
    add_mode = traitlets.Bool(False).tag(sync=True)  # a click always adds a point, never selects
    loupe = traitlets.Bool(False).tag(sync=True)  # the magnifier around the pointer
    loupe_zoom = traitlets.Float(4.0).tag(sync=True)
    focus_target = traitlets.List([]).tag(sync=True)  # [n, x1, y1, x2, y2, zoom]: see focus()
    # the overlays (not synced: set_overlay sends what changed)
    markers = traitlets.Bytes(b"")
    segs = traitlets.Bytes(b"")
    lines = traitlets.Bytes(b"")
    bg_lines = traitlets.Bytes(b"")
    marks = traitlets.Bytes(b"")
    shapes = traitlets.Bytes(b"")
    band_lines = traitlets.Bytes(b"")
    dots = traitlets.Bytes(b"")
    epi = traitlets.Bytes(b"")
    F = traitlets.Any(None)  # 9 floats (row-major F, x2^T F x1 = 0) or None: the canvas draws no epipolar line
    all_lines = traitlets.Bool(False)  # with F: the epipolar lines of every match
    caption = traitlets.Unicode("")
    fade_markers = traitlets.Bool(False)
    selected = traitlets.Int(-1)
    selected_kind = traitlets.Unicode("")
    overlay_seq = traitlets.Int(0)
    ack = traitlets.Int(0)

    VALUES = ("F", "all_lines", "caption", "fade_markers", "selected", "selected_kind")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._callbacks: list = []
        self._sent: dict | None = None  # what the views have (None: nothing yet)
        self.last_event_id = 0
        self.bytes_sent = 0  # overlay bytes sent so far (benchmarks)
        self.handled_ms: deque = deque(maxlen=500)  # (type, ms) of the kernel's handling of each event
        self.on_msg(self._on_custom_msg)
        self.add_class("ex-canvas")

    def set_images(self, image1: np.ndarray, image2: np.ndarray) -> None:
        """Show two uint8 images (grey or RGB)."""
        with self.hold_sync():
            self.sizes = [int(image1.shape[1]), int(image1.shape[0]), int(image2.shape[1]), int(image2.shape[0])]
            self.left_png = png_bytes(image1)
            self.right_png = png_bytes(image2)

    def set_overlay(self, **layers) -> None:
        """Replace the overlays (packed bytes of :mod:`explorer.app.overlay`, keys of
        ``overlay.COLUMNS``, and :data:`VALUES`; those not given are emptied) and send the
        browser what changed; ValueError on an unknown key."""
        bad = set(layers) - set(overlay.COLUMNS) - set(self.VALUES)
        if bad:
            raise ValueError(f"layers: unknown {sorted(bad)}")
        F = layers.get("F")
        if F is not None and (np.size(F) != 9 or not np.all(np.isfinite(F))):
            raise ValueError("F: 9 finite numbers (row-major 3 x 3) or None")
        for name in overlay.COLUMNS:
            setattr(self, name, bytes(layers.get(name, b"")))
        self.F = None if F is None else [float(v) for v in np.ravel(F)]
        self.all_lines = bool(layers.get("all_lines", False))
        self.caption, self.fade_markers = str(layers.get("caption", "")), bool(layers.get("fade_markers", False))
        self.selected, self.selected_kind = int(layers.get("selected", -1)), str(layers.get("selected_kind", ""))
        self.ack = self.last_event_id
        self._send_overlay(full=False)

    def overlay_state(self) -> dict:
        """The layers and values the views draw (what the next message is computed against)."""
        return {**{n: getattr(self, n) for n in overlay.COLUMNS}, **{k: getattr(self, k) for k in self.VALUES}}

    def _send_overlay(self, *, full: bool) -> None:
        self.overlay_seq += 1
        new = self.overlay_state()
        content, buffers = overlay_message(
            None if full else self._sent, new, overlay.COLUMNS, seq=self.overlay_seq, ack=self.ack
        )
        self._sent = new
        self.bytes_sent += sum(len(b) for b in buffers)
        self.send(content, buffers)

    def focus(self, x1: float, y1: float, x2: float, y2: float, *, zoom: float | None = None) -> None:
        """Centre image 1 on (x1, y1) and image 2 on (x2, y2), pixels of the shown images (the
        frame of ``state.x1`` and ``state.x2``); a view keeps its zoom, or is zoomed to
        ``zoom`` (default :data:`FOCUS_ZOOM`) when shown at fit. ValueError on a non-finite value."""
        xy = [float(v) for v in (x1, y1, x2, y2)]
        if not np.all(np.isfinite(xy)):
            raise ValueError(f"x1, y1, x2, y2: finite pixels expected, got {xy}")
        if zoom is not None and not (np.isfinite(zoom) and zoom >= 1):
            raise ValueError(f"zoom: a finite zoom >= 1 expected, got {zoom}")
        n = int(self.focus_target[0]) + 1 if self.focus_target else 1
        self.focus_target = [n, *xy, 0.0 if zoom is None else float(zoom)]

    def on_event(self, callback) -> None:
        """Call ``callback(event: dict)`` for every event from the browser."""
        self._callbacks.append(callback)

    def _on_custom_msg(self, _widget, content, _buffers) -> None:
        # (not "_handle_msg": that is Widget's own comm handler, and overriding it drops every message)
        if not isinstance(content, dict) or "type" not in content:
            return
        self.last_event_id = int(content.get("id", self.last_event_id))
        if content["type"] == "hello":  # a view that starts, or lost track: everything again
            self.ack = self.last_event_id
            self._send_overlay(full=True)
            return
        t0 = time.perf_counter()
        for cb in list(self._callbacks):
            cb(content)
        self.handled_ms.append((str(content["type"]), (time.perf_counter() - t0) * 1e3))
