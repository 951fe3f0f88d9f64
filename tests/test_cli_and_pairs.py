import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import explorer
from explorer.app.launch import stop_server
from explorer.cli import main

ROOT = Path(__file__).resolve().parent.parent


def test_bundled_corridor_pair():
    assert "corridor" in explorer.list_pairs()
    p = explorer.load_pair("corridor")
    assert p.image_size == (512, 512) and all(f.is_file() for f in p.images)
    x1, x2 = p.matches(0)
    g1, g2 = p.matches(1)
    assert len(x1) == 93 and len(g1) == 13
    assert np.all((x1 >= 0) & (x1 < 512))


def test_load_pair_errors(tmp_path):
    with pytest.raises(ValueError, match="no pair"):
        explorer.load_pair("nowhere")
    (tmp_path / "manifest.json").write_text("{not json")
    with pytest.raises(ValueError, match="malformed"):
        explorer.load_pair(tmp_path)


def test_cli_estimate_scores_on_hand_annotated_matches(capsys):
    assert main(["estimate", "corridor", "--method", "lmeds"]) == 0
    out = capsys.readouterr().out
    assert "hand-annotated" in out and "epipoles" in out
    line = next(s for s in out.splitlines() if "hand-annotated" in s)
    assert float(line.split()[-2]) < 0.5  # LMedS on the corridor: ~0.2 px on the ground truth


@pytest.mark.slow
def test_cli_all_methods_table(capsys):
    assert main(["estimate", "corridor", "--all"]) == 0
    out = capsys.readouterr().out
    for m in explorer.ALL_METHODS:
        assert m in out


@pytest.mark.slow
def test_console_script_runs():
    out = subprocess.run([sys.executable, "-m", "explorer.cli", "pairs"], capture_output=True, text=True, check=True)
    assert "corridor" in out.stdout


@pytest.mark.slow
def test_cli_uncertainty(capsys):
    assert main(["uncertainty", "corridor", "--method", "nonlinear", "--trials", "20"]) == 0
    out = capsys.readouterr().out
    assert "epipole 1" in out and "Monte Carlo over 20 trials" in out


# ------------------------------------------------------------------ failures: one line, no traceback
def run_cli(argv) -> int:
    """The exit status of ``explorer argv`` run in-process (argparse exits through SystemExit)."""
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


def error_line(capsys) -> str:
    out, err = capsys.readouterr()
    assert "Traceback" not in out + err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("explorer: error: "), err
    return lines[0]


@pytest.fixture
def bad(tmp_path):
    """Pair folders: few (5 matches), none (no matches), empty (an empty matches file), nofmt
    (matches without a format); blocked: a path under a regular file (writing there fails
    with an OSError even as root)."""
    import json
    import shutil

    src = ROOT / "sample_pairs" / "corridor"
    folders = {}
    for name in ("few", "none", "empty", "nofmt"):
        shutil.copytree(src, tmp_path / name)
        folders[name] = tmp_path / name
    rows = (src / "corr_pts.txt").read_text().splitlines()
    (tmp_path / "few" / "corr_pts.txt").write_text("\n".join(rows[:5]) + "\n")
    (tmp_path / "empty" / "corr_pts.txt").write_text("")
    for name, edit in (("none", lambda m: m.pop("matches")), ("nofmt", lambda m: m["matches"].pop("format"))):
        man = json.loads((tmp_path / name / "manifest.json").read_text())
        edit(man)
        (tmp_path / name / "manifest.json").write_text(json.dumps(man))
    (tmp_path / "file.txt").write_text("a file, not a folder\n")
    folders["blocked"] = tmp_path / "file.txt" / "sub"
    return {k: str(v) for k, v in folders.items()}


TEN = [
    (["estimate", "{few}"], 1, "5 tentative matches"),
    (["estimate", "{none}"], 1, "0 tentative matches"),
    (["uncertainty", "{few}", "--trials", "5"], 1, "5 tentative matches"),
    (["uncertainty", "{empty}", "--trials", "5"], 1, "0 tentative matches"),
    (["estimate", "corridor", "--seed", "-1"], 2, "--seed"),
    (["estimate", "{nofmt}"], 1, "matches.format: missing"),
    (["uncertainty", "corridor", "--trials", "0"], 2, "--trials"),
    (["uncertainty", "corridor", "--trials", "1"], 2, "--trials"),
    (["match", "corridor", "--method", "orb", "--max-size", "256", "--out", "{blocked}/m.npz"], 1, "file.txt/sub"),
    (["reconstruct", "corridor", "--no-planes", "--export", "{blocked}/cloud.ply"], 1, "file.txt/sub"),
]


@pytest.mark.parametrize(("argv", "status", "said"), TEN, ids=[" ".join(a) for a, _, _ in TEN])
def test_every_failure_is_one_line_and_an_exit_status(capsys, bad, argv, status, said):
    assert run_cli([a.format(**bad) for a in argv]) == status
    assert said in error_line(capsys)


def test_usage_errors_exit_2_with_one_line(capsys):
    for argv in (["estimate"], ["estimate", "corridor", "--method", "nope"], ["nope"], ["lab", "--port", "x"]):
        assert run_cli(argv) == 2
        error_line(capsys)


def test_a_bad_pair_or_interrupt_is_one_line(capsys, monkeypatch):
    assert run_cli(["estimate", "nowhere"]) == 1
    assert "no pair 'nowhere'" in error_line(capsys)

    def interrupted(_arg):
        raise KeyboardInterrupt

    monkeypatch.setattr("explorer.cli.load_pair", interrupted)
    assert run_cli(["estimate", "corridor"]) == 130
    assert "interrupted" in capsys.readouterr().err


def test_a_failed_estimate_is_one_line_on_stderr(capsys):
    """The grid is planar: F is undetermined, said on stderr with exit status 1."""
    assert run_cli(["estimate", "synthetic_grid", "--method", "lmeds"]) == 1
    assert "planar" in error_line(capsys)


# ------------------------------------------------------------------ the lab's token
def test_lab_command_holds_no_token_and_the_environment_does():
    from explorer.app import launch

    cmd = launch.lab_command(8899, launch.DEFAULT_NOTEBOOK, open_browser=False)
    assert "--ServerApp.ip=127.0.0.1" in cmd and "--no-browser" in cmd
    assert not any("token" in a.lower() for a in cmd)
    env = launch.lab_environment("s3cret", {"PATH": "/bin", "JUPYTER_TOKEN_FILE": "/tmp/t"})
    assert env == {"PATH": "/bin", "JUPYTER_TOKEN": "s3cret"}


def _get(url: str, token: str | None = None) -> int:
    import urllib.error
    import urllib.request

    headers = {"Authorization": f"token {token}"} if token else {}
    try:
        with urllib.request.urlopen(urllib.request.Request(url, headers=headers), timeout=5) as r:
            return r.status
    except urllib.error.HTTPError as exc:
        return exc.code


def _wait_until_up(base: str, token: str, proc, deadline_s: float = 120.0) -> None:
    import time
    import urllib.error

    end = time.monotonic() + deadline_s
    while time.monotonic() < end and proc.poll() is None:
        try:
            if _get(f"{base}/api/status", token) == 200:
                return
        except (urllib.error.URLError, OSError):
            pass
        time.sleep(0.25)
    raise AssertionError(f"JupyterLab did not answer within {deadline_s} s (exit status {proc.poll()})")


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc/self/cmdline").exists(), reason="needs /proc")
def test_the_running_lab_has_no_token_on_its_command_line_and_demands_it(tmp_path, monkeypatch):
    from explorer.app.launch import lab

    monkeypatch.chdir(tmp_path)  # the lab's workspace: ./explorer-workspace
    for key in ("EXPLORER_SESSION_DIR", "JUPYTER_DATA_DIR", "JUPYTER_RUNTIME_DIR", "IPYTHONDIR"):
        monkeypatch.setenv(key, str(tmp_path / key.lower()))
    proc, url = lab(open_browser=False, wait=False)
    try:
        token = url.split("token=")[1]
        base = url.split("/lab/")[0]
        _wait_until_up(base, token, proc)  # first: right after the fork, before exec, cmdline is empty
        cmdline = Path(f"/proc/{proc.pid}/cmdline").read_bytes()
        assert token.encode() not in cmdline and b"jupyterlab" in cmdline
        ws = (tmp_path / "explorer-workspace").resolve()  # served: the user's workspace, not notebooks/
        assert f"--ServerApp.root_dir={ws}".encode() in cmdline
        app_cell = json.loads((ws / "explorer_app.ipynb").read_text())["cells"][1]
        assert any("application/vnd.jupyter.widget-view+json" in o.get("data", {}) for o in app_cell["outputs"])
        assert _get(f"{base}/api/status") == 403
        assert _get(f"{base}/api/status", "not-the-token") == 403
        assert _get(f"{base}/api/status", token) == 200
    finally:
        stop_server(proc, timeout=30)
