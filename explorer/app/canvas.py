"""The two-image canvas: an anywidget whose ES module is ``canvas.js`` beside this file.

Python -> JS: the images as PNG bytes and the overlays as packed float32 bytes (layouts in
:mod:`explorer.app.overlay`), sent together by :meth:`PairCanvas.set_overlay` inside
``hold_sync()``. JS -> Python: events (click, segment, select, move, hover, leave, key) as
custom messages, dispatched to the callbacks of :meth:`PairCanvas.on_event` as dicts.
Coordinates are image pixels, origin at the centre of the top-left pixel.
"""

from __future__ import annotations

import io
from pathlib import Path

import anywidget
import numpy as np
import traitlets

_HERE = Path(__file__).resolve().parent

CSS = """
.ex-root { display: flex; gap: 8px; align-items: flex-start; outline: none; user-select: none; }
.ex-root:focus-visible { outline: 1px dashed #888; }
.ex-view { flex: 1 1 0; min-width: 0; display: flex; flex-direction: column; }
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
    markers = traitlets.Bytes(b"").tag(sync=True)
    segs = traitlets.Bytes(b"").tag(sync=True)
    lines = traitlets.Bytes(b"").tag(sync=True)
    bg_lines = traitlets.Bytes(b"").tag(sync=True)
    marks = traitlets.Bytes(b"").tag(sync=True)
    shapes = traitlets.Bytes(b"").tag(sync=True)
    band_lines = traitlets.Bytes(b"").tag(sync=True)
    dots = traitlets.Bytes(b"").tag(sync=True)
    caption = traitlets.Unicode("").tag(sync=True)
    fade_markers = traitlets.Bool(False).tag(sync=True)
    selected = traitlets.Int(-1).tag(sync=True)
    selected_kind = traitlets.Unicode("").tag(sync=True)
    overlay_seq = traitlets.Int(0).tag(sync=True)
    ack = traitlets.Int(0).tag(sync=True)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._callbacks: list = []
        self.last_event_id = 0
        self.on_msg(self._on_custom_msg)
        self.add_class("ex-canvas")

    def set_images(self, image1: np.ndarray, image2: np.ndarray) -> None:
        """Show two uint8 images (grey or RGB)."""
        with self.hold_sync():
            self.sizes = [int(image1.shape[1]), int(image1.shape[0]), int(image2.shape[1]), int(image2.shape[0])]
            self.left_png = png_bytes(image1)
            self.right_png = png_bytes(image2)

    def set_overlay(
        self,
        *,
        markers=b"",
        segs=b"",
        lines=b"",
        bg_lines=b"",
        marks=b"",
        shapes=b"",
        band_lines=b"",
        dots=b"",
        caption="",
        fade_markers=False,
        selected=-1,
        selected_kind="",
    ) -> None:
        """Replace every overlay at once (packed bytes of :mod:`explorer.app.overlay`); only
        those that changed are sent."""
        with self.hold_sync():
            self.markers, self.segs, self.lines, self.bg_lines, self.marks = markers, segs, lines, bg_lines, marks
            self.shapes, self.band_lines, self.dots = shapes, band_lines, dots
            self.caption, self.fade_markers = str(caption), bool(fade_markers)
            self.selected, self.selected_kind = int(selected), str(selected_kind)
            self.ack = self.last_event_id
            self.overlay_seq += 1

    def on_event(self, callback) -> None:
        """Call ``callback(event: dict)`` for every event from the browser."""
        self._callbacks.append(callback)

    def _on_custom_msg(self, _widget, content, _buffers) -> None:
        # (not "_handle_msg": that is Widget's own comm handler, and overriding it drops every message)
        if not isinstance(content, dict) or "type" not in content:
            return
        self.last_event_id = int(content.get("id", self.last_event_id))
        for cb in list(self._callbacks):
            cb(content)
