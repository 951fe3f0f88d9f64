"""explorer.app.nodelay: TCP_NODELAY on the kernels' websockets (issue 13, the click's round
trip). Real servers -- ``explorer lab``'s JupyterLab command, a plain ``jupyter server`` that
finds the package's jupyter_server_config.d file, ``explorer app``'s Voilà command -- with a
websocket open to a kernel: the server's end of that socket has TCP_NODELAY set (read from the
server process through pidfd_getfd). Without the extension it is 0: Nagle's algorithm held
each frame after the first of an answer until the browser's delayed ACK (docs/benchmarks/app.md)."""

from __future__ import annotations

import asyncio
import json
import os
import re
import socket
import subprocess
import sys
import urllib.request
from pathlib import Path

import pytest
from process_sockets import SUPPORTED, connected_sockets

from explorer.app import launch
from explorer.app.kernel_run import api, start_session
from explorer.app.nodelay import EXTENSION, NoDelayZMQChannelsWebsocketConnection, nodelay_connection

ROOT = Path(__file__).resolve().parent.parent
TOKEN = "explorer-nodelay-test-token"
linux_only = pytest.mark.skipif(not SUPPORTED, reason="pidfd_getfd is Linux's")


def server_nodelay(pid: int, port: int, peer: int) -> int:
    """TCP_NODELAY of the socket of process ``pid`` bound to ``port`` and connected to ``peer``."""
    with connected_sockets(pid, port) as got:
        assert peer in got, f"no socket of process {pid} on port {port} connected to {peer}"
        return got[peer].getsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY)


def websocket_nodelay(proc, port: int, kernel: str) -> int:
    """Open a websocket to ``kernel``'s channels on the server ``proc`` (127.0.0.1:``port``),
    wait for the kernel's answer to ``kernel_info``, and read TCP_NODELAY of the server's end."""
    from jupyter_client.session import Session
    from tornado.websocket import websocket_connect

    async def run():
        session = Session(key=b"unchecked")  # the server signs what it forwards
        url = f"ws://127.0.0.1:{port}/api/kernels/{kernel}/channels?session_id={session.session}&token={TOKEN}"
        ws = await asyncio.wait_for(websocket_connect(url), 60)
        try:
            msg = session.msg("kernel_info_request")
            await ws.write_message(json.dumps({**msg, "channel": "shell"}, default=str))
            while True:  # the server's connection is set up (connect() ran) once the kernel answers
                got = await asyncio.wait_for(ws.read_message(), 60)
                assert got is not None, "the server closed the websocket"
                if json.loads(got)["msg_type"] == "kernel_info_reply":
                    break
            return server_nodelay(proc.pid, port, ws.stream.socket.getsockname()[1])
        finally:
            ws.close()

    return asyncio.run(run())


def server_env(tmp_path: Path, **more) -> dict:
    """The environment of a server whose Jupyter and IPython folders are in ``tmp_path``."""
    env = launch.lab_environment(TOKEN)
    folders = {"CONFIG": "cfg", "DATA": "data", "RUNTIME": "rt"}
    env.update({f"JUPYTER_{key}_DIR": str(tmp_path / sub) for key, sub in folders.items()})
    env.update(IPYTHONDIR=str(tmp_path / "ipy"), **more)
    env["PYTHONPATH"] = f"{ROOT}{os.pathsep}{env.get('PYTHONPATH', '')}"
    return env


def notebook(tmp_path: Path) -> Path:
    """A one-cell notebook in ``tmp_path``."""
    cell = {"cell_type": "code", "metadata": {}, "source": "1 + 1", "outputs": [], "execution_count": None}
    nb = {"cells": [cell], "metadata": {"kernelspec": {"name": "python3", "display_name": "Python 3"}}}
    path = tmp_path / "one.ipynb"
    path.write_text(json.dumps({**nb, "nbformat": 4, "nbformat_minor": 5}))
    return path


def served(cmd: list, env: dict, tmp_path: Path, port: int, kernel_of) -> int:
    """TCP_NODELAY of a kernel websocket of the server ``cmd`` (``kernel_of(base)``: a kernel id
    it serves); the server is stopped after."""
    log = open(tmp_path / "server.log", "wb")  # noqa: SIM115 (closed below)
    proc = subprocess.Popen(cmd, env=env, cwd=tmp_path, stdout=log, stderr=subprocess.STDOUT)
    try:
        launch.wait_for_port(port, proc)
        return websocket_nodelay(proc, port, kernel_of(f"http://127.0.0.1:{port}"))
    finally:
        launch.stop_server(proc)
        log.close()


@pytest.mark.slow
@linux_only
def test_explorer_lab_turns_nagle_off_on_the_kernel_websockets(tmp_path):
    port = launch.free_port()
    cmd = launch.lab_command(port, notebook(tmp_path), open_browser=False)
    got = served(cmd, server_env(tmp_path), tmp_path, port, lambda base: start_session(base, TOKEN, "one.ipynb"))
    assert got == 1, (tmp_path / "server.log").read_text()[-3000:]


@pytest.mark.slow
@linux_only
def test_the_packages_server_config_turns_nagle_off_for_a_plain_jupyter_server(tmp_path):
    """``jupyter server`` as it is, with the package's ``jupyter-config`` folder on its config
    path (where an install puts ``jupyter_server_config.d/explorer.json``)."""
    port = launch.free_port()
    cmd = [sys.executable, "-m", "jupyter_server", "--no-browser", "--ServerApp.ip=127.0.0.1", f"--port={port}"]
    cmd += ["--ServerApp.port_retries=0", f"--ServerApp.root_dir={tmp_path}", "--allow-root"]
    env = server_env(tmp_path, JUPYTER_CONFIG_PATH=str(ROOT / "jupyter-config"))
    got = served(cmd, env, tmp_path, port, lambda base: api(base, TOKEN, "/api/kernels", {"name": "python3"})["id"])
    assert got == 1, (tmp_path / "server.log").read_text()[-3000:]


@pytest.mark.slow
@linux_only
def test_explorer_app_turns_nagle_off_on_voilas_kernel_websockets(tmp_path):
    port = launch.free_port()

    def kernel_of(base):  # Voilà starts the notebook's kernel when it serves the page
        with urllib.request.urlopen(f"{base}/?token={TOKEN}", timeout=120) as r:
            return re.search(r'"kernelId": "([0-9a-f-]{36})"', r.read().decode()).group(1)

    got = served(launch.voila_command(port, notebook(tmp_path)), server_env(tmp_path), tmp_path, port, kernel_of)
    assert got == 1, (tmp_path / "server.log").read_text()[-3000:]


class _Handler:
    def __init__(self, calls):
        self.calls = calls

    def set_nodelay(self, value):
        self.calls.append(("nodelay", value))


@pytest.mark.parametrize("asynchronous", [False, True])
def test_the_connection_sets_nodelay_before_it_connects(asynchronous):
    calls: list = []

    class Connection:
        def __init__(self):
            self.websocket_handler = _Handler(calls)

        def connect(self):
            calls.append(("connect", None))

    class AsyncConnection(Connection):
        async def connect(self):
            calls.append(("connect", None))
            return "connected"

    cls = nodelay_connection(AsyncConnection if asynchronous else Connection)
    got = asyncio.run(cls().connect())
    assert calls == [("nodelay", True), ("connect", None)]
    assert got == ("connected" if asynchronous else None)
    assert nodelay_connection(cls) is cls  # wrapped once, however often it is asked


def test_the_extension_and_its_config_file_name_the_same_module():
    config = json.loads((ROOT / "jupyter-config/jupyter_server_config.d/explorer.json").read_text())
    assert config == {"ServerApp": {"jpserver_extensions": {EXTENSION: True}}}
    module = __import__(EXTENSION, fromlist=["_jupyter_server_extension_points"])
    assert module._jupyter_server_extension_points() == [{"module": EXTENSION}]
    assert f"--ServerApp.jpserver_extensions={EXTENSION}=True" in launch.lab_command(1, launch.DEFAULT_NOTEBOOK)
    name = NoDelayZMQChannelsWebsocketConnection.__name__
    assert f"--Voila.kernel_websocket_connection_class={EXTENSION}.{name}" in launch.voila_command(1, Path("x"))
