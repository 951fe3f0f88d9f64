"""Run a notebook's cell in a kernel the server starts for it, before the browser opens it.

``explorer lab`` starts JupyterLab, asks it for the kernel session of ``explorer_app.ipynb``
(``POST /api/sessions``), runs the app cell in that kernel (a client on the kernel's
connection file, in the server's runtime folder) and writes the cell's outputs into the
notebook. JupyterLab then opens the notebook on the session's running kernel and its widget
manager restores the live widgets from that kernel, so the page shows the app at once, with
no cell to run.
"""

from __future__ import annotations

import json
import queue
import time
import urllib.request
from pathlib import Path

#: Seconds the app cell may take (imports and the first estimate of a loaded machine).
CELL_TIMEOUT = 600.0


def api(base: str, token: str, path: str, body: dict | None = None, timeout: float = 60.0):
    """The JSON answer of the server's REST API (POST when ``body`` is given)."""
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(
        f"{base}{path}",
        data=data,
        method="GET" if body is None else "POST",
        headers={"Authorization": f"token {token}", "Content-Type": "application/json"},
    )
    with urllib.request.urlopen(req, timeout=timeout) as r:
        text = r.read()
    return json.loads(text) if text else None


def wait_for(ready, proc, timeout: float, what: str) -> None:
    """Call ``ready()`` until it raises no ``OSError``; ``OSError`` when the server ``proc``
    exits first or ``timeout`` seconds pass (``what`` did not happen)."""
    end = time.monotonic() + timeout
    while True:
        try:
            ready()
            return
        except OSError:
            if proc.poll() is not None:
                raise OSError(f"the server exited with status {proc.returncode}") from None
            if time.monotonic() > end:
                raise OSError(f"{what} within {timeout:g} s") from None
            time.sleep(0.1)


def wait_until_up(base: str, token: str, proc, timeout: float = 120.0) -> None:
    """Wait for the server's ``GET /api/status`` to answer (see :func:`wait_for`)."""
    wait_for(lambda: api(base, token, "/api/status", timeout=2), proc, timeout, "the server did not answer")


def start_session(base: str, token: str, notebook: str, kernel: str = "python3") -> str:
    """Start (or find) the kernel session of ``notebook`` (a path relative to the server's
    root); its kernel id."""
    body = {"path": notebook, "name": Path(notebook).name, "type": "notebook", "kernel": {"name": kernel}}
    return api(base, token, "/api/sessions", body)["kernel"]["id"]


def ready(kc, timeout: float = 120.0) -> None:
    """Wait until the kernel of client ``kc`` answers ``kernel_info`` on its shell channel and
    its iopub channel delivers (the status messages of that request). Unlike
    ``wait_for_ready``, a heartbeat missed on a loaded machine is no death."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        kc.kernel_info()
        try:
            if kc.get_shell_msg(timeout=2)["msg_type"] != "kernel_info_reply":
                continue
            kc.get_iopub_msg(timeout=1)
            return
        except queue.Empty:
            continue
    raise TimeoutError(f"the kernel did not answer within {timeout:g} s")


def run_cell(connection_file: Path, source: str, timeout: float = CELL_TIMEOUT) -> tuple[list, int | None]:
    """Run ``source`` in the kernel of ``connection_file`` as a notebook cell would (history
    on); its outputs as nbformat output nodes and its execution count."""
    from jupyter_client import BlockingKernelClient
    from nbformat.v4 import output_from_msg

    kc = BlockingKernelClient(connection_file=str(connection_file))
    kc.load_connection_file()
    kc.start_channels()
    try:
        ready(kc)
        msg_id = kc.execute(source, store_history=True)
        outputs, count, end = [], None, time.monotonic() + timeout
        while True:
            try:
                msg = kc.get_iopub_msg(timeout=max(1.0, end - time.monotonic()))
            except queue.Empty:
                raise TimeoutError(f"the app cell did not finish within {timeout:g} s") from None
            if msg["parent_header"].get("msg_id") != msg_id:
                continue
            kind, content = msg["msg_type"], msg["content"]
            if kind == "execute_input":
                count = content.get("execution_count")
            elif kind in ("stream", "display_data", "execute_result", "error"):
                outputs.append(output_from_msg(msg))
            elif kind == "status" and content["execution_state"] == "idle":
                return outputs, count
    finally:
        kc.stop_channels()


def error_of(outputs) -> str | None:
    """The ``ename: evalue`` of the first error among ``outputs``, None when there is none."""
    for out in outputs:
        if out.get("output_type") == "error":
            return f"{out.get('ename')}: {out.get('evalue')}"
    return None
