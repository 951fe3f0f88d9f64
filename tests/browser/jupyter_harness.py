"""The harness of the browser tests: a real JupyterLab, its kernel, the notebook's page.

JupyterLab runs on a free loopback port with a token, on a temporary copy of the notebooks,
with its config, data, runtime and IPython folders in the test's temporary folder, autosave
off and the news pop-up off, so a test never writes into the repository. Chromium is
/usr/bin/chromium driven by Playwright (never ``playwright install``). Without either the
tests skip with the reason; with ``CI`` set they fail instead.
"""

from __future__ import annotations

import ast
import json
import os
import shutil
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

from explorer.app.launch import lab_environment
from explorer.app.nodelay import EXTENSION

ROOT = Path(__file__).resolve().parents[2]
CHROMIUM = Path(os.environ.get("EXPLORER_CHROMIUM", "/usr/bin/chromium"))
CHROMIUM_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-dev-shm-usage",
]
TOKEN = "explorer-browser-test-token"


def _free_port() -> int:
    from explorer.app.launch import free_port

    return free_port()


class Lab:
    """A running JupyterLab: ``base`` URL, ``root`` folder, ``runtime`` folder, helpers. It
    loads :mod:`explorer.app.nodelay`, as ``explorer lab`` does."""

    def __init__(self, tmp: Path):
        self.tmp = tmp
        self.root = tmp / "notebooks"
        self.root.mkdir()
        shutil.copy(ROOT / "notebooks" / "01_explorer.ipynb", self.root)
        cfg = tmp / "jupyter_config"
        settings = cfg / "lab" / "user-settings" / "@jupyterlab" / "docmanager-extension"
        settings.mkdir(parents=True)
        (settings / "plugin.jupyterlab-settings").write_text(json.dumps({"autosave": False}))
        (cfg / "labconfig").mkdir()
        (cfg / "labconfig" / "page_config.json").write_text(
            json.dumps({"disabledExtensions": {"@jupyterlab/apputils-extension:announcements": True}})
        )
        self.runtime = tmp / "jupyter_runtime"
        self.sessions = tmp / "sessions"
        env = lab_environment(TOKEN)  # the token through the environment, as `explorer lab` passes it
        env.update(
            JUPYTER_CONFIG_DIR=str(cfg),
            JUPYTER_DATA_DIR=str(tmp / "jupyter_data"),
            JUPYTER_RUNTIME_DIR=str(self.runtime),
            JUPYTERLAB_SETTINGS_DIR=str(cfg / "lab" / "user-settings"),
            JUPYTERLAB_WORKSPACES_DIR=str(cfg / "lab" / "workspaces"),
            IPYTHONDIR=str(tmp / "ipython"),
            MPLCONFIGDIR=str(tmp / "mpl"),
            EXPLORER_SESSION_DIR=str(self.sessions),
            PYTHONPATH=str(ROOT) + os.pathsep + env.get("PYTHONPATH", ""),
        )
        self.port = _free_port()
        self.base = f"http://127.0.0.1:{self.port}"
        cmd = [
            sys.executable,
            "-m",
            "jupyterlab",
            "--no-browser",
            "--ServerApp.ip=127.0.0.1",
            f"--ServerApp.port={self.port}",
            "--ServerApp.port_retries=0",
            f"--ServerApp.root_dir={self.root}",
            "--LabApp.expose_app_in_browser=True",
            "--allow-root",
            f"--ServerApp.jpserver_extensions={EXTENSION}=True",
        ]
        self.log = open(tmp / "jupyterlab.log", "wb")  # noqa: SIM115 (closed in stop)
        self.proc = subprocess.Popen(cmd, env=env, stdout=self.log, stderr=subprocess.STDOUT, cwd=self.root)
        deadline = time.monotonic() + 60
        while True:
            try:
                with urllib.request.urlopen(f"{self.base}/api/status?token={TOKEN}", timeout=2) as r:
                    if r.status == 200:
                        break
            except OSError:
                pass
            if self.proc.poll() is not None or time.monotonic() > deadline:
                raise RuntimeError(f"JupyterLab did not start; see {tmp / 'jupyterlab.log'}")
            time.sleep(0.2)

    def api(self, path: str, method: str = "GET"):
        req = urllib.request.Request(f"{self.base}{path}", method=method, headers={"Authorization": f"token {TOKEN}"})
        with urllib.request.urlopen(req, timeout=30) as r:
            body = r.read()
        return json.loads(body) if body else None

    def kernel_id(self) -> str:
        sessions = [s for s in self.api("/api/sessions") if s["path"].endswith("01_explorer.ipynb")]
        assert sessions, "no kernel session for 01_explorer.ipynb"
        return sessions[0]["kernel"]["id"]

    def client(self):
        from jupyter_client import BlockingKernelClient

        kc = BlockingKernelClient(connection_file=str(self.runtime / f"kernel-{self.kernel_id()}.json"))
        kc.load_connection_file()
        kc.start_channels()
        kc.wait_for_ready(timeout=30)
        return kc

    def stop(self):
        self.proc.terminate()
        try:
            self.proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            self.proc.kill()
        self.log.close()


class Kernel:
    """The notebook's kernel through a second client: ``py(expr)`` is the value of ``expr``."""

    def __init__(self, lab: Lab):
        self.lab = lab
        self.kc = lab.client()

    def _execute(self, code: str, **kwargs) -> dict:
        """The execute reply (shell channel only: iopub output can be lost just after a restart)."""
        msg_id = self.kc.execute(code, store_history=False, **kwargs)
        while True:
            reply = self.kc.get_shell_msg(timeout=60)
            if reply["parent_header"].get("msg_id") == msg_id:
                return reply["content"]

    def py(self, expr: str):
        """The value of ``expr`` (a Python literal) in the notebook's kernel."""
        v = self._execute("", user_expressions={"v": f"repr({expr})"})["user_expressions"]["v"]
        assert v["status"] == "ok", "\n".join(v.get("traceback", [])) or v
        return ast.literal_eval(ast.literal_eval(v["data"]["text/plain"]))

    def run(self, code: str):
        """Run ``code`` in the notebook's kernel; fail with its traceback."""
        c = self._execute(code)
        assert c["status"] == "ok", "\n".join(c.get("traceback", [])) or c

    def close(self):
        self.kc.stop_channels()


class Shots:
    """Numbered screenshots of each step in one folder (its path is printed)."""

    def __init__(self, folder: Path):
        self.folder = folder
        self.n = 0

    def __call__(self, page, name: str) -> Path:
        self.n += 1
        p = self.folder / f"{self.n:02d}_{name}.png"
        page.screenshot(path=str(p))
        return p


def open_notebook(page, lab: Lab, *, reset: bool = True) -> None:
    """Open 01_explorer in JupyterLab and wait for its kernel to be idle."""
    page.goto(f"{lab.base}/lab/tree/01_explorer.ipynb?{'reset&' if reset else ''}token={TOKEN}")
    page.wait_for_function(
        """() => {
          const w = window.jupyterapp && window.jupyterapp.shell.currentWidget;
          const k = w && w.sessionContext && w.sessionContext.session && w.sessionContext.session.kernel;
          return k && k.connectionStatus === 'connected' && k.status === 'idle';
        }""",
        timeout=60_000,
    )


def run_all(page) -> None:
    """Run every cell; fail fast on an error output; wait for the app's images."""
    page.evaluate("() => window.jupyterapp.commands.execute('notebook:run-all-cells')")
    page.wait_for_function(
        """() => {
          const node = window.jupyterapp.shell.currentWidget.node;
          const err = node.querySelector(
            '[data-mime-type="application/vnd.jupyter.stderr"], [data-mime-type="application/vnd.jupyter.error"]');
          if (err) throw new Error('cell output error: ' + err.textContent.slice(0, 2000));
          const prompts = [...node.querySelectorAll('.jp-CodeCell .jp-InputPrompt')];
          const done = prompts.length && prompts.every(p => /\\[\\d+\\]/.test(p.textContent));
          const root = node.querySelector('.ex-root');
          return done && root && root.dataset.ready === '1';
        }""",
        timeout=60_000,
    )


def until(condition, what: str, timeout: float = 30.0):
    """Poll ``condition()`` until it returns something true (returned) or ``timeout`` seconds
    pass (an AssertionError saying ``what``): a wait on a state, never a fixed delay."""
    deadline = time.monotonic() + timeout
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"{what} (after {timeout:g} s)")
        time.sleep(0.05)


def report_timing(line: str) -> None:
    """Print a measured timing (never asserted) and, when ``EXPLORER_TIMINGS`` names a file,
    append it there (benchmarks/app_latency.py collects them into docs/benchmarks/app.md)."""
    import os

    print(f"\n[timing] {line}", flush=True)
    out = os.environ.get("EXPLORER_TIMINGS")
    if out:
        with open(out, "a", encoding="utf-8") as f:
            f.write(line + "\n")
