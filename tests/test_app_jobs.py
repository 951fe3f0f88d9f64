"""Long jobs of the app run in a worker with progress and cancel (no browser)."""

import threading

from explorer.app.job_bar import JobBar
from explorer.app.jobs import JobRunner
from explorer.failure import EstimationFailure
from explorer.progress import Control


def _work(steps, gate=None):
    def work(progress, cancel):
        control = Control(progress, cancel, total=steps)
        for i in range(steps):
            if gate is not None and i == 1:
                gate.wait(5)
            control.step(i + 1)  # raises Cancelled once cancel is set
        return "finished"

    return work


def test_a_job_reports_progress_and_its_result():
    runner, out = JobRunner(), []
    bar = JobBar(runner)
    assert runner.start("count", _work(20), out.append)
    runner.wait(5)
    assert out == ["finished"] and not runner.running and "done" in runner.message
    assert (bar.bar.value, bar.bar.max) == (20, 20) and bar.cancel_button.disabled


def test_cancel_stops_a_job_and_says_so():
    runner, out, gate = JobRunner(), [], threading.Event()
    assert runner.start("long", _work(1000, gate), out.append)
    assert not runner.start("other", _work(2), out.append)  # one job at a time
    assert "still running" in runner.message
    runner.cancel()
    gate.set()
    runner.wait(5)
    assert len(out) == 1 and isinstance(out[0], EstimationFailure) and "cancelled" in out[0].reason
    assert not runner.running and "cancel" in runner.message


def test_an_error_in_a_job_becomes_a_failure_not_a_lost_thread(capsys):
    runner, out = JobRunner(), []

    def broken(progress, cancel):
        raise ZeroDivisionError("boom")

    runner.start("broken", broken, out.append)
    runner.wait(5)
    assert not out[0] and "ZeroDivisionError: boom" in out[0].reason and "failed" in runner.message
