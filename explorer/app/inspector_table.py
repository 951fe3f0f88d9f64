"""The match inspector's table widget: an anywidget whose ES module is ``inspector_table.js``
beside this file. It shows one page of rows (sorted, filtered and paged in Python by
:class:`explorer.app.inspector.MatchInspector`) and reports clicks on a header (sort) or a
row (select) to the callbacks of :meth:`InspectorTable.on_event` as dicts."""

from __future__ import annotations

from pathlib import Path

import anywidget
import numpy as np
import traitlets

_HERE = Path(__file__).resolve().parent

CSS = """
.ex-inspector-scroll { max-height: 340px; overflow: auto; border: 1px solid #ddd; }
.ex-inspector-table { border-collapse: collapse; font: 12px monospace; width: 100%; }
.ex-inspector-table th { position: sticky; top: 0; background: #eee; cursor: pointer; padding: 2px 6px;
  text-align: right; user-select: none; }
.ex-inspector-table th.ex-sorted { background: #dde6f6; }
.ex-inspector-table td { padding: 1px 6px; text-align: right; }
.ex-inspector-row { cursor: pointer; }
.ex-inspector-row:hover { background: #f0f4ff; }
.ex-inspector-row.ex-outlier-row td:nth-child(3) { color: #d03050; }
.ex-inspector-row.ex-selected-row { background: #ffe9a8; }
"""


def json_rows(rows: np.ndarray) -> list:
    """Rows of floats as JSON lists: the index an int, NaN as None, the rest rounded to 0.01."""
    out = np.round(np.asarray(rows, float), 2).tolist()
    for r in out:
        r[0] = int(r[0])
        r[1:] = [None if v != v else v for v in r[1:]]  # NaN (no estimate) as null
    return out


class InspectorTable(anywidget.AnyWidget):
    """A table (``table.ex-inspector-table``, rows ``tr.ex-inspector-row[data-index]``)."""

    _esm = (_HERE / "inspector_table.js").read_text(encoding="utf-8")
    _css = CSS

    columns = traitlets.List(traitlets.Unicode()).tag(sync=True)
    rows = traitlets.List().tag(sync=True)
    selected = traitlets.Int(-1).tag(sync=True)
    sort_by = traitlets.Unicode("index").tag(sync=True)
    descending = traitlets.Bool(False).tag(sync=True)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._callbacks: list = []
        self.on_msg(self._on_custom_msg)
        self.add_class("ex-inspector-widget")

    def on_event(self, callback) -> None:
        """Call ``callback(event: dict)`` for each click: ``{"type": "row", "index": i}`` or
        ``{"type": "sort", "column": name}``."""
        self._callbacks.append(callback)

    def _on_custom_msg(self, _widget, content, _buffers) -> None:
        if isinstance(content, dict) and content.get("type") in ("row", "sort"):
            for cb in list(self._callbacks):
                cb(content)
