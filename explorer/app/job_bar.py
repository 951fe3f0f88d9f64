"""The progress bar and Cancel button of the app's long jobs (a thin view of a JobRunner)."""

from __future__ import annotations

import ipywidgets as w

from explorer.app.jobs import JobRunner


class JobBar(w.HBox):
    """Shows a :class:`~explorer.app.jobs.JobRunner`: the job's name, a progress bar (an
    indeterminate one until the job reports a total) and a Cancel button; CSS class
    ``ex-job`` and, while a job runs, ``ex-job-running``."""

    def __init__(self, runner: JobRunner):
        self.runner = runner
        self.bar = w.IntProgress(value=0, min=0, max=1, layout=w.Layout(width="260px"))
        self.label = w.HTML("")
        self.cancel_button = w.Button(description="Cancel", layout=w.Layout(width="80px"))
        self.cancel_button.add_class("ex-job-cancel")
        self.cancel_button.on_click(lambda _b: runner.cancel())
        super().__init__([self.label, self.bar, self.cancel_button])
        self.add_class("ex-job")
        runner.observe(self._show, ["done", "total", "running", "message"])
        self._show()

    def _show(self, _change=None) -> None:
        r = self.runner
        self.bar.max = max(r.total, 1)
        self.bar.value = min(r.done, self.bar.max) if r.total else 0
        self.bar.bar_style = "info" if r.running else ""
        self.cancel_button.disabled = not r.running
        self.label.value = f"<span class='ex-job-message'>{r.message}</span>"
        (self.add_class if r.running else self.remove_class)("ex-job-running")
