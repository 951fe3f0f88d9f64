"""The drop zone of the app: drop two image files on it to open them as an own pair.

An anywidget whose ES module is ``drop.js`` beside this file. The browser sends the two
files' bytes in chunks (protocol in drop.js); once both are complete they go to
:meth:`explorer.app.controller.Controller.load_upload`, which keeps them in the session store
(content-addressed, named after the files: :func:`explorer.app.pair_source.upload_pair`) and
loads the pair, its autosave restored. A drop of another number of files, a file larger than
:data:`~explorer.app.pair_source.MAX_IMAGE_BYTES` or bytes that are not an image is said in
the zone and on the status line, never raised. CSS: ``.ex-drop`` (``data-pair``: the loaded
pair's name; ``data-busy``), ``.ex-drop-over`` while files are dragged over it.
"""

from __future__ import annotations

from pathlib import Path

import anywidget
import traitlets

from explorer.app.pair_source import MAX_IMAGE_BYTES

_HERE = Path(__file__).resolve().parent
INVITE = "Drop two images here to open them as your own pair"
CSS = """
.ex-drop { border: 2px dashed #9aa; border-radius: 6px; padding: 10px 12px; margin: 4px 0; color: #556;
  font: 13px sans-serif; text-align: center; background: #f7f9fa; }
.ex-drop.ex-drop-over { border-color: #2a7ae2; background: #e8f1fc; color: #1b4f91; }
.ex-drop[data-busy="1"] { opacity: 0.6; }
"""


class DropRefused(Exception):
    """A drop that cannot be a pair (said in the zone and on the status line)."""


class _Transfer:
    """The bytes of one drop as they arrive: ``names``, ``sizes`` and a buffer per file."""

    def __init__(self, drop_id, names, sizes):
        self.id, self.names, self.sizes = drop_id, names, sizes
        self.data = [bytearray(), bytearray()]

    def add(self, k: int, offset: int, chunk: bytes) -> None:
        if k not in (0, 1) or offset != len(self.data[k]) or offset + len(chunk) > self.sizes[k]:
            raise DropRefused(f"drop: bytes of {self.names[k] if k in (0, 1) else 'a file'} out of order")
        self.data[k] += chunk

    def files(self) -> list[tuple[str, bytes]]:
        if [len(d) for d in self.data] != self.sizes:
            raise DropRefused("drop: a file arrived incomplete; drop the two images again")
        return [(n, bytes(d)) for n, d in zip(self.names, self.data)]


def _check(names, sizes) -> str | None:
    """Why a drop of files ``names`` of ``sizes`` bytes cannot be a pair, None when it can."""
    if len(names) != 2:
        return f"drop two images at once (got {len(names)} files)"
    for n, s in zip(names, sizes):
        if s > MAX_IMAGE_BYTES:
            return f"drop: {n} has {s} bytes, more than {MAX_IMAGE_BYTES}"
    return None


class DropZone(anywidget.AnyWidget):
    """A drop target for two image files that opens them in ``controller`` (see the module
    docstring)."""

    _esm = (_HERE / "drop.js").read_text(encoding="utf-8")
    _css = CSS

    pair_name = traitlets.Unicode("").tag(sync=True)
    message = traitlets.Unicode(INVITE).tag(sync=True)
    busy = traitlets.Bool(False).tag(sync=True)

    def __init__(self, controller, **kwargs):
        super().__init__(**kwargs)
        self.controller = controller
        self._transfer: _Transfer | None = None
        controller.state.observe(self._show_pair, "pair_name")
        self._show_pair()
        self.on_msg(self._on_custom_msg)

    def _show_pair(self, _change=None):
        self.pair_name = self.controller.state.pair_name

    def _say(self, text: str) -> None:
        self.message = text
        self.controller.state.status = text

    def _on_custom_msg(self, _widget, content, buffers) -> None:
        """Handle one message of drop.js; what goes wrong is said, never raised."""
        try:
            self._handle(content, buffers)
        except DropRefused as exc:
            self._transfer, self.busy = None, False
            self._say(str(exc))
        except (ValueError, TypeError, KeyError, IndexError, AttributeError) as exc:
            self._transfer, self.busy = None, False
            self._say(f"drop: a malformed message ({type(exc).__name__}: {exc})")

    def _handle(self, content, buffers) -> None:
        kind = content.get("type")
        if kind == "begin":
            names = [Path(str(n)).name for n in content["names"]]
            sizes = [int(s) for s in content["sizes"]]
            why = _check(names, sizes)
            self._transfer = None if why else _Transfer(content["id"], names, sizes)
            if why:
                self._say(why)
            else:
                self.busy, self.message = True, f"receiving {names[0]} and {names[1]} ..."
        elif self._transfer is not None and content.get("id") == self._transfer.id:
            if kind == "chunk":
                self._transfer.add(int(content["file"]), int(content["offset"]), bytes(buffers[0]))
            elif kind == "end":
                self._finish()

    def _finish(self) -> None:
        transfer, self._transfer = self._transfer, None
        try:
            loaded = self.controller.load_upload(transfer.files())
        finally:
            self.busy = False
        self.message = (
            f"opened {self.controller.state.pair_name}; {INVITE.lower()}" if loaded else (self.controller.state.status)
        )
