"""The canvas's overlay messages: a layer's changed rows, not the whole layer.

A layer is packed float32 rows (:mod:`explorer.app.overlay`, ``COLUMNS`` gives each layer's
row width). An edit changes one run of rows (a match added at the end, one moved, one
deleted), so a message carries per changed layer one *splice*: ``new = old[:start] +
inserted + old[start + deleted:]`` (in rows), found as the longest common prefix and suffix
of the old and new rows (:func:`splice`). Rows are compared by their bits, so a NaN row
equals itself.

A message (:func:`overlay_message`) is a dict ``{"type": "overlay", "seq": n, "base": b,
"ack": id, "layers": {name: [start, deleted, buffer index]}, "values": {name: value}}`` with
the inserted rows as binary buffers; ``base`` is the ``seq`` of the message it applies to, or
-1 for a full message (every layer from an empty one, every value). ``values`` holds the
non-layer entries that changed (F, the caption, the selection, ...). :func:`apply_message`
applies one to a view's dict, as canvas.js does (``applyMessage``); a view whose ``seq`` is
not the message's ``base`` asks for a full message instead.
"""

from __future__ import annotations

import numpy as np

FULL = -1  # the base of a full message


def _rows(data: bytes, cols: int) -> np.ndarray:
    raw = np.frombuffer(bytes(data), dtype="<u4")
    if raw.size % cols:
        raise ValueError(f"data: {raw.size} floats are not rows of {cols}")
    return raw.reshape(-1, cols)


def _first_difference(a: np.ndarray, b: np.ndarray) -> int:
    """Index of the first row where (K, cols) a and b differ; K when none does."""
    neq = np.any(a != b, axis=1)
    return int(np.argmax(neq)) if neq.any() else len(a)


def splice(old: bytes, new: bytes, cols: int) -> tuple[int, int, bytes]:
    """(start, deleted, inserted) with ``new = old[:start] + inserted + old[start + deleted:]``,
    ``start`` and ``deleted`` in rows of ``cols`` float32, ``inserted`` the rows' bytes."""
    a, b = _rows(old, cols), _rows(new, cols)
    m = min(len(a), len(b))
    start = _first_difference(a[:m], b[:m])
    k = m - start  # the common suffix may not overlap the common prefix
    tail = _first_difference(a[len(a) - k :][::-1], b[len(b) - k :][::-1]) if k else 0
    return start, len(a) - start - tail, b[start : len(b) - tail].tobytes()


def apply_splice(old: bytes, start: int, deleted: int, inserted: bytes, cols: int) -> bytes:
    """The layer that :func:`splice` of ``old`` describes; ValueError on a splice that does not fit."""
    width = 4 * cols
    n = len(old) // width
    if not (0 <= start <= n and 0 <= deleted <= n - start):
        raise ValueError(f"start, deleted: rows {start}..{start + deleted} outside a layer of {n} rows")
    if len(inserted) % width:
        raise ValueError(f"inserted: {len(inserted)} bytes are not rows of {cols} float32")
    old = bytes(old)
    return old[: start * width] + bytes(inserted) + old[(start + deleted) * width :]


def overlay_message(sent: dict | None, new: dict, columns: dict, *, seq: int, ack: int) -> tuple[dict, list]:
    """(content, buffers) of the message taking a view from ``sent`` (layers and values of the
    last message; None: a full message) to ``new``; layers are the keys of ``columns``."""
    layers, buffers = {}, []
    for name, cols in columns.items():
        data = bytes(new[name])
        if sent is None:
            start, deleted, inserted = 0, 0, data
        elif bytes(sent[name]) == data:
            continue
        else:
            start, deleted, inserted = splice(sent[name], data, cols)
        layers[name] = [start, deleted, len(buffers)]
        buffers.append(inserted)
    values = {k: v for k, v in new.items() if k not in columns and (sent is None or sent.get(k) != v)}
    content = {"type": "overlay", "seq": int(seq), "base": FULL if sent is None else int(seq) - 1, "ack": int(ack)}
    return {**content, "layers": layers, "values": values}, buffers


def apply_message(view: dict, content: dict, buffers: list, columns: dict) -> dict:
    """The view after ``content`` (its layers, values and ``seq``); ValueError when the
    message is a diff on another base than the view's ``seq``."""
    full = content["base"] == FULL
    if not full and view.get("seq") != content["base"]:
        raise ValueError(f"content: a diff on message {content['base']}, the view is at {view.get('seq')}")
    out = {name: b"" for name in columns} if full else dict(view)
    for name, (start, deleted, k) in content["layers"].items():
        out[name] = apply_splice(out[name], start, deleted, buffers[k], columns[name])
    out.update(content["values"])
    out["seq"] = content["seq"]
    return out
