"""``lab()``: JupyterLab on 127.0.0.1 (token on) with the app shown in a notebook of the user's
workspace; ``app()``: the app alone in a browser window through Voilà (the same binding and
token).

The token never appears on the server's command line (``/proc/<pid>/cmdline`` is readable by
every user of the machine): it is passed in the server's environment as ``JUPYTER_TOKEN``,
which jupyter_server's ``IdentityProvider`` reads, and the environment of a process is
readable only by its owner.
"""

from __future__ import annotations

import html
import os
import secrets
import signal
import socket
import subprocess
import sys
import tempfile
import webbrowser
from pathlib import Path

NOTEBOOK_DIR = Path(__file__).resolve().parent.parent.parent / "notebooks"
#: The package's app notebook: the template of the user's copies (never served itself).
DEFAULT_NOTEBOOK = NOTEBOOK_DIR / "01_explorer.ipynb"


def free_port() -> int:
    """A free TCP port on the loopback interface."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def lab_command(port: int, notebook: Path, *, open_browser: bool = True) -> list[str]:
    """The ``jupyter lab`` command line that serves ``notebook``'s folder and opens it, with
    :mod:`explorer.app.nodelay` loaded; it holds no token (run it with :func:`lab_environment`)."""
    from explorer.app.nodelay import EXTENSION

    notebook = Path(notebook).resolve()
    cmd = [
        sys.executable,
        "-m",
        "jupyterlab",
        "--ServerApp.ip=127.0.0.1",
        f"--ServerApp.port={port}",
        "--ServerApp.port_retries=0",
        f"--ServerApp.root_dir={notebook.parent}",
        f"--LabApp.default_url=/lab/tree/{notebook.name}",
        f"--ServerApp.jpserver_extensions={EXTENSION}=True",
    ]
    if not open_browser:
        cmd.append("--no-browser")
    if hasattr(os, "geteuid") and os.geteuid() == 0:
        cmd.append("--allow-root")  # as root, jupyter lab exits at once without it
    return cmd


def lab_environment(token: str, base: dict | None = None) -> dict:
    """The environment of the server: ``base`` (default ``os.environ``) with
    ``JUPYTER_TOKEN=token`` (and no ``JUPYTER_TOKEN_FILE``, which would compete with it)."""
    env = dict(os.environ if base is None else base)
    env.pop("JUPYTER_TOKEN_FILE", None)
    env["JUPYTER_TOKEN"] = token
    return env


def wait_for_port(port: int, proc, timeout: float = 120.0) -> None:
    """Wait until ``127.0.0.1:port`` accepts a connection (see
    :func:`explorer.app.kernel_run.wait_for`)."""
    from explorer.app.kernel_run import wait_for

    def ready():
        socket.create_connection(("127.0.0.1", port), timeout=1).close()

    wait_for(ready, proc, timeout, f"the server did not open port {port}")


def open_in_browser(url: str) -> Path:
    """Open ``url`` in the user's browser through a redirect page readable only by the user
    (the token stays off the browser's command line, as jupyter_server does); the page's path."""
    from jupyter_core.paths import jupyter_runtime_dir

    folder = Path(jupyter_runtime_dir())
    folder.mkdir(parents=True, exist_ok=True)
    fd, path = tempfile.mkstemp(prefix="explorer-open-", suffix=".html", dir=folder)  # mode 0600
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        target = html.escape(url, quote=True)
        f.write(f'<!DOCTYPE html><meta http-equiv="refresh" content="0;url={target}"><a href="{target}">explorer</a>')
    webbrowser.open(Path(path).as_uri())
    return Path(path)


class _Terminated(Exception):
    """SIGTERM reached the launcher while it waited for its server."""


def _terminated(_signum, _frame):
    raise _Terminated


def _wait(proc) -> int:
    """Wait for the server to stop (Ctrl-C or SIGTERM stops it too); its exit status."""
    try:
        previous = signal.signal(signal.SIGTERM, _terminated)
    except ValueError:  # not the main thread: signals stay as they are
        previous = None
    try:
        return proc.wait()
    except (KeyboardInterrupt, _Terminated):
        stop_server(proc)
        return proc.returncode
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def stop_server(proc, timeout: float = 15.0) -> None:
    """Terminate a server process (``explorer lab`` / ``explorer app``), killing it when it
    does not stop within ``timeout`` seconds."""
    proc.terminate()
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def _started(proc, url: str, what: str, open_browser: bool, wait: bool):
    print(f"{what}: {url}", flush=True)
    if open_browser:
        open_in_browser(url)
    return _wait(proc) if wait else (proc, url)


def _run_app_cell(base: str, token: str, notebook: Path, spec) -> None:
    """Run the app cell of ``notebook`` in the kernel session the server starts for it and
    write its outputs into the notebook (signed: trusted, so its widget is shown live)."""
    from jupyter_core.paths import jupyter_runtime_dir

    from explorer.app.kernel_run import error_of, run_cell, start_session
    from explorer.app.workspace import app_notebook, app_source, write_notebook

    kernel = start_session(base, token, notebook.name)
    outputs, count = run_cell(Path(jupyter_runtime_dir()) / f"kernel-{kernel}.json", app_source(spec))
    write_notebook(notebook, app_notebook(spec, outputs, count), sign=True)
    failed = error_of(outputs)
    if failed:
        print(f"explorer lab: the app cell failed ({failed}); the notebook shows why", file=sys.stderr, flush=True)


def _lab_on_workspace(port: int, spec, workspace, open_browser: bool, wait: bool):
    """``explorer lab`` in the user's workspace with the app cell run (see :func:`lab`)."""
    from explorer.app.kernel_run import wait_until_up
    from explorer.app.workspace import APP_NOTEBOOK, app_notebook, copy_notebooks, workspace_folder, write_notebook

    ws = workspace_folder(workspace)
    copy_notebooks(ws)
    notebook = write_notebook(ws / APP_NOTEBOOK, app_notebook(spec))
    token = secrets.token_hex(24)
    base = f"http://127.0.0.1:{port}"
    proc = subprocess.Popen(lab_command(port, notebook, open_browser=False), env=lab_environment(token), cwd=ws)
    try:
        print(f"explorer lab: workspace {ws}; starting the app on {spec!r} ...", flush=True)
        wait_until_up(base, token, proc)
        _run_app_cell(base, token, notebook, spec)
    except BaseException:
        stop_server(proc)
        raise
    return _started(proc, f"{base}/lab/tree/{notebook.name}?token={token}", "explorer lab", open_browser, wait)


def lab(
    port: int | None = None, notebook=None, open_browser: bool = True, *, wait: bool = True, pair=None, workspace=None
):
    """Start JupyterLab on 127.0.0.1:``port`` (a free one when None) with a random token.

    Without ``notebook``: in the user's ``workspace`` (default
    :func:`explorer.app.workspace.default_workspace`), which gets copies of the notebooks and
    ``explorer_app.ipynb``, whose app cell on ``pair`` (default "corridor"; a name, a folder
    or two image paths) is run in the notebook's kernel before the page opens, so the page
    shows the app. With ``notebook``: that notebook's folder is served and the notebook
    opened, nothing run. Prints the URL. With ``wait`` (the default) it runs until JupyterLab
    stops (Ctrl-C) and returns its exit status; otherwise it returns ``(process, url)``."""
    port = free_port() if port is None else int(port)
    if notebook is None:
        return _lab_on_workspace(port, pair or "corridor", workspace, open_browser, wait)
    notebook = Path(notebook)
    if not notebook.is_file():
        raise ValueError(f"notebook: no such notebook {notebook}")
    token = secrets.token_hex(24)
    url = f"http://127.0.0.1:{port}/lab/tree/{notebook.name}?token={token}"
    proc = subprocess.Popen(lab_command(port, notebook, open_browser=False), env=lab_environment(token))
    return _started(proc, url, "explorer lab", open_browser, wait)


# ------------------------------------------------------------------ the standalone window (Voilà)
#: Lab extensions Voilà would load for nothing (its requests to them are refused there).
VOILA_DENIED = ("@voila-dashboards/jupyterlab-preview", "@jupyterhub/jupyter-server-proxy", "trame-jupyter-extension")
WINDOW_NOTEBOOK = "explorer_window.ipynb"


def voila_command(port: int, notebook: Path) -> list[str]:
    """The ``voila`` command line serving ``notebook`` alone on 127.0.0.1:``port``, token on
    (``Voila.auto_token``: the identity provider reads ``JUPYTER_TOKEN`` from the environment,
    :func:`lab_environment`), ``TCP_NODELAY`` on its kernel websockets (:mod:`explorer.app.nodelay`;
    Voilà loads no server extension); it holds no token and opens no browser."""
    from explorer.app.nodelay import VOILA_CONNECTION

    cmd = [sys.executable, "-m", "voila", "--no-browser", f"--port={port}", "--Voila.port_retries=0"]
    cmd += ["--Voila.ip=127.0.0.1", "--Voila.auto_token=True"]
    cmd.append(f"--Voila.kernel_websocket_connection_class={VOILA_CONNECTION}")
    cmd += [f"--VoilaConfiguration.extension_denylist={name}" for name in VOILA_DENIED]
    return [*cmd, str(Path(notebook).resolve())]


def app(pair="corridor", port: int | None = None, open_browser: bool = True, *, wait: bool = True, workspace=None):
    """The app alone in a browser window: Voilà on 127.0.0.1:``port`` (a free one when None)
    serving ``explorer_window.ipynb`` of the user's ``workspace``, whose one cell opens the
    app on ``pair``; no notebook, no code on the page. A random token, through the
    environment. Prints the URL; ``wait`` as for :func:`lab`."""
    from explorer.app.workspace import app_notebook, workspace_folder, write_notebook

    ws = workspace_folder(workspace)
    notebook = write_notebook(ws / WINDOW_NOTEBOOK, app_notebook(pair, intro=False))
    port = free_port() if port is None else int(port)
    token = secrets.token_hex(24)
    proc = subprocess.Popen(voila_command(port, notebook), env=lab_environment(token), cwd=ws)
    try:
        wait_for_port(port, proc)
    except BaseException:
        stop_server(proc)
        raise
    return _started(proc, f"http://127.0.0.1:{port}/?token={token}", "explorer app", open_browser, wait)
