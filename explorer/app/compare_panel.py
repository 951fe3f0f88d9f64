"""The comparison view of the app: a thin ipywidgets view of
:class:`explorer.app.compare.MethodComparison` -- the methods to run, Laveau's sample count,
Compare (a job: progress and Cancel in the job bar), and the review's Table 1 and Table 2.
CSS classes: ``ex-compare-panel``, ``ex-compare-methods``, ``ex-compare-samples``,
``ex-compare-run``, ``ex-compare-status``, ``ex-table1``, ``ex-table2`` (rows ``tr.ex-row``
with ``data-name``).
"""

from __future__ import annotations

import html

import ipywidgets as w

from explorer.app.compare import comparable_methods
from explorer.app.panels import button, observe, with_class

TABLE_STYLE = "border-collapse:collapse;font-size:12px;font-family:monospace"


def markdown_table_html(md: str, cls: str) -> str:
    """A Markdown table (as :func:`explorer.comparison.table1_markdown` writes) as an HTML
    table; each body row ``tr.ex-row`` carries its first cell as ``data-name``."""
    lines = [ln.strip() for ln in md.strip().splitlines() if ln.strip()]
    if len(lines) < 2:
        return ""

    def cells(line):
        return [c.strip() for c in line.strip("|").split("|")]

    head = "".join(
        f'<th style="padding:2px 8px;border-bottom:1px solid #999">{html.escape(c)}</th>' for c in cells(lines[0])
    )
    body = []
    for line in lines[2:]:
        cs = cells(line)
        tds = "".join(
            f'<td style="padding:1px 8px;text-align:{"left" if k == 0 else "right"}">{html.escape(c)}</td>'
            for k, c in enumerate(cs)
        )
        body.append(f'<tr class="ex-row" data-name="{html.escape(cs[0])}">{tds}</tr>')
    return f'<table class="{cls}" style="{TABLE_STYLE}"><tr>{head}</tr>{"".join(body)}</table>'


class ComparePanel(w.VBox):
    """The comparison view of a :class:`~explorer.app.compare.MethodComparison`."""

    def __init__(self, comparison):
        self.comparison = comparison
        self.methods = with_class(
            w.SelectMultiple(
                options=comparable_methods(),
                value=tuple(comparison.methods),
                rows=10,
                description="methods",
                layout=w.Layout(width="320px"),
            ),
            "ex-compare-methods",
        )
        self.samples = with_class(
            w.BoundedIntText(value=comparison.n_samples, min=1, max=10_000_000, description="Laveau N"),
            "ex-compare-samples",
        )
        w.link((self.samples, "value"), (comparison, "n_samples"))
        state = comparison.controller.state
        run = button("Compare", "ex-compare-run", self._run, "run the chosen methods on the current matches", state)
        run.layout.width, run.button_style = "130px", "primary"
        self.status = with_class(w.HTML(), "ex-compare-status")
        self.table1 = with_class(w.HTML(), "ex-table1-box")
        self.table2 = with_class(w.HTML(), "ex-table2-box")
        super().__init__(
            [
                w.HBox([self.methods, w.VBox([self.samples, run])]),
                self.status,
                w.HTML(
                    "<b>Table 1</b>: each method's F (ΔF against the ground truth when the pair has one); its RMS is"
                    " over all the matches, outliers included (the estimator panel gives it after the RMS over the"
                    " method's inliers)"
                ),
                self.table1,
                w.HTML("<b>Table 2</b>: Laveau's distances between the methods' F, pixels"),
                self.table2,
            ]
        )
        with_class(self, "ex-compare-panel")
        observe(comparison, self._show, ["status", "table1", "table2"], "the comparison view", state)
        self._show()

    def _run(self):
        self.comparison.run(list(self.methods.value))

    def _show(self, _change=None):
        c = self.comparison
        self.status.value = f'<div class="ex-compare-status-text">{html.escape(c.status)}</div>'
        self.table1.value = markdown_table_html(c.table1, "ex-table1") if c.table1 else ""
        self.table2.value = markdown_table_html(c.table2, "ex-table2") if c.table2 else ""
