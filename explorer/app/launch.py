"""``lab()``: start JupyterLab on 127.0.0.1 (token on) with the app's notebook open.

The token never appears on the server's command line (``/proc/<pid>/cmdline`` is readable by
every user of the machine): it is passed in the server's environment as ``JUPYTER_TOKEN``,
which jupyter_server's ``IdentityProvider`` reads, and the environment of a process is
readable only by its owner.
"""

from __future__ import annotations

import os
import secrets
import socket
import subprocess
import sys
from pathlib import Path

NOTEBOOK_DIR = Path(__file__).resolve().parent.parent.parent / "notebooks"
DEFAULT_NOTEBOOK = NOTEBOOK_DIR / "01_explorer.ipynb"


def free_port() -> int:
    """A free TCP port on the loopback interface."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def lab_command(port: int, notebook: Path, *, open_browser: bool = True) -> list[str]:
    """The ``jupyter lab`` command line that serves ``notebook``'s folder and opens it; it
    holds no token (run it with :func:`lab_environment`)."""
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


def lab(port: int | None = None, notebook=None, open_browser: bool = True, *, wait: bool = True):
    """Start JupyterLab on 127.0.0.1:``port`` (a free one when None) with a random token and
    open ``notebook`` (default: notebooks/01_explorer.ipynb). Prints the URL. With ``wait``
    (the default) it runs until JupyterLab stops (Ctrl-C) and returns its exit status;
    otherwise it returns ``(process, url)``."""
    notebook = Path(notebook) if notebook is not None else DEFAULT_NOTEBOOK
    if not notebook.is_file():
        raise ValueError(f"notebook: no such notebook {notebook}")
    port = free_port() if port is None else int(port)
    token = secrets.token_hex(24)
    url = f"http://127.0.0.1:{port}/lab/tree/{notebook.name}?token={token}"
    proc = subprocess.Popen(lab_command(port, notebook, open_browser=open_browser), env=lab_environment(token))
    print(f"explorer lab: {url}", flush=True)
    if not wait:
        return proc, url
    try:
        return proc.wait()
    except KeyboardInterrupt:
        proc.terminate()
        return proc.wait()
