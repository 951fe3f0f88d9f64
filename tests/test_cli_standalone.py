"""``explorer lab`` and ``explorer app`` on own pairs (issue 13), in tests/test_cli_and_pairs.py's
style: the pair words reach the launcher, every mistake is one line with exit status 1 (2 for
usage) before any server starts, and a real ``explorer app IMG1 IMG2 --no-browser --port N``
serves the app on 127.0.0.1 with its token demanded and off every command line."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest
from test_cli_and_pairs import error_line, run_cli

from explorer.app.launch import stop_server

ROOT = Path(__file__).resolve().parent.parent
CORRIDOR = ROOT / "sample_pairs" / "corridor"


@pytest.fixture
def launched(monkeypatch):
    """The calls ``explorer lab`` / ``explorer app`` make to the launcher, none started."""
    import explorer.app.launch as launch

    calls = []
    monkeypatch.setattr(launch, "lab", lambda port=None, **kw: calls.append(("lab", port, kw)) or 0)
    monkeypatch.setattr(
        launch, "app", lambda pair, port=None, **kw: calls.append(("app", port, {"pair": pair, **kw})) or 0
    )
    return calls


@pytest.fixture
def images(tmp_path) -> dict:
    """Folders: two (two images), three (three), one (one image), text (a .png that is text)."""
    for name, n in (("two", 2), ("three", 3), ("one", 1)):
        (tmp_path / name).mkdir()
        for k in range(n):
            shutil.copy(CORRIDOR / ("corrA.png", "corrB.png")[k % 2], tmp_path / name / f"im{k}.png")
    (tmp_path / "text.png").write_text("not an image\n")
    return {k: str(tmp_path / k) for k in ("two", "three", "one")} | {"text": str(tmp_path / "text.png")}


@pytest.mark.slow
def test_lab_and_app_open_a_pair_two_images_or_a_folder(launched, images):
    a, b = str(CORRIDOR / "corrA.png"), str(CORRIDOR / "corrB.png")
    assert run_cli(["lab", a, b, "--no-browser", "--port", "8899"]) == 0
    assert launched[-1] == ("lab", 8899, {"pair": (a, b), "open_browser": False, "workspace": None})
    assert run_cli(["lab", images["two"], "--workspace", "/tmp/ws"]) == 0
    two = tuple(str(Path(images["two"], f"im{k}.png").resolve()) for k in (0, 1))
    assert launched[-1] == ("lab", None, {"pair": two, "open_browser": True, "workspace": "/tmp/ws"})
    assert run_cli(["lab"]) == 0 and launched[-1][2]["pair"] == "corridor"
    assert run_cli(["app", "unihouse", "--no-browser"]) == 0
    assert launched[-1] == ("app", None, {"pair": "unihouse", "open_browser": False, "workspace": None})
    assert run_cli(["app", str(CORRIDOR), "--port", "9000"]) == 0
    assert launched[-1] == ("app", 9000, {"pair": str(CORRIDOR.resolve()), "open_browser": True, "workspace": None})


MISTAKES = [
    (["{two}/im0.png", "{two}/gone.png"], 1, "image2: no such image file"),
    (["{three}"], 1, "3 images"),
    (["{one}"], 1, "1 images"),
    (["{one}/im0.png"], 1, "is one image"),
    (["{text}", "{two}/im0.png"], 1, "text.png"),
    (["{two}/im0.png", "{two}/im1.png", "{one}/im0.png"], 1, "got 3 arguments"),
    (["nowhere"], 1, "no pair 'nowhere'"),
    (["--port", "0"], 2, "--port"),
    (["--workspace", str(ROOT / "notebooks")], 1, "inside the installed package"),
]


@pytest.mark.parametrize("command", ["lab", "app"])
@pytest.mark.parametrize(("argv", "status", "said"), MISTAKES, ids=[" ".join(a) for a, _, _ in MISTAKES])
def test_a_pair_that_cannot_open_is_one_line_and_no_server(launched, images, command, argv, status, said, capsys):
    assert run_cli([command, *(a.format(**images) for a in argv)]) == status
    assert said in error_line(capsys)
    assert launched == []


def _get(url: str, token: str | None = None) -> tuple[int, str]:
    """(status, body) of a GET that follows no redirect."""

    class _NoRedirect(urllib.request.HTTPRedirectHandler):
        def redirect_request(self, *args, **kwargs):
            return None

    headers = {"Authorization": f"token {token}"} if token else {}
    try:
        with urllib.request.build_opener(_NoRedirect).open(
            urllib.request.Request(url, headers=headers), timeout=300
        ) as r:
            return r.status, r.read().decode("utf-8", "replace")
    except urllib.error.HTTPError as exc:
        return exc.code, exc.headers.get("Location") or ""


def _children(pid: int) -> list[int]:
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            if int(stat.read_text().rsplit(")", 1)[1].split()[1]) == pid:
                out.append(int(stat.parent.name))
        except (OSError, ValueError, IndexError):
            pass
    return out


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/cmdline").exists(), reason="needs /proc")
def test_explorer_app_serves_the_app_on_two_images_with_its_token_demanded(tmp_path):
    from explorer.app.launch import free_port

    for name in ("left.png", "right.png"):
        shutil.copy(CORRIDOR / ("corrA.png" if name == "left.png" else "corrB.png"), tmp_path / name)
    env = dict(os.environ)
    for key, sub in (("JUPYTER_CONFIG_DIR", "cfg"), ("JUPYTER_DATA_DIR", "data"), ("JUPYTER_RUNTIME_DIR", "rt")):
        env[key] = str(tmp_path / sub)
    env.update(IPYTHONDIR=str(tmp_path / "ipy"), MPLCONFIGDIR=str(tmp_path / "mpl"))
    env.update(
        EXPLORER_SESSION_DIR=str(tmp_path / "sessions"), PYTHONPATH=f"{ROOT}{os.pathsep}{env.get('PYTHONPATH', '')}"
    )
    env.pop("JUPYTER_TOKEN", None)
    port = free_port()
    cmd = [sys.executable, "-m", "explorer.cli", "app", "left.png", "right.png", "--no-browser", "--port", str(port)]
    log = open(tmp_path / "server.log", "wb")  # noqa: SIM115 (closed below)
    proc = subprocess.Popen(cmd, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=log, text=True)
    voila = []
    try:
        line = proc.stdout.readline()  # the first line is the URL (the server's log goes to stderr)
        m = re.fullmatch(rf"explorer app: (http://127\.0\.0\.1:{port}/\?token=([0-9a-f]{{48}}))\n", line)
        assert m, line + (tmp_path / "server.log").read_text()
        url, token = m.groups()
        base = f"http://127.0.0.1:{port}"
        for pid in [proc.pid, *_children(proc.pid)]:
            assert token.encode() not in Path(f"/proc/{pid}/cmdline").read_bytes()
        voila = [pid for pid in _children(proc.pid) if b"voila" in Path(f"/proc/{pid}/cmdline").read_bytes()]
        assert voila
        assert _get(f"{base}/") == (302, "/login?next=%2F")  # no token: the login page, not the app
        assert _get(f"{base}/?token=not-the-token")[0] == 302
        status, page = _get(url)
        assert status == 200 and "application/vnd.jupyter.widget-view+json" in page
        assert "from explorer.app import" not in page  # no code on the page
        kernel = re.search(r'"kernelId": "([0-9a-f-]{36})"', page).group(1)
        assert _get(f"{base}/api/kernels/{kernel}")[0] == 403
        assert _get(f"{base}/api/kernels/{kernel}", "not-the-token")[0] == 403
        assert _get(f"{base}/api/kernels/{kernel}", token)[0] == 200
        notebook = (tmp_path / "explorer-workspace" / "explorer_window.ipynb").read_text()
        assert str(tmp_path / "left.png") in notebook and str(tmp_path / "right.png") in notebook
    finally:
        stop_server(proc, timeout=30)
        log.close()
    deadline = time.monotonic() + 15
    while any(Path(f"/proc/{pid}").exists() for pid in voila) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(Path(f"/proc/{pid}").exists() for pid in voila), "Voilà outlived explorer app"
