"""What an installed (not editable) explorer carries, and its scripts' syntax (issue 14: the
WebGL viewer of the .html export is a .js file of its own, checked like the app's canvas)."""

from __future__ import annotations

import importlib.util
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def tracked(pattern: str) -> list[str]:
    out = subprocess.run(["git", "ls-files", pattern], cwd=ROOT, capture_output=True, text=True, check=True)
    return out.stdout.split()


@pytest.mark.slow
def test_the_wheel_carries_every_file_of_the_package(tmp_path):
    if not (ROOT / ".git").exists():
        pytest.skip("not a git checkout: the tracked files are unknown")
    # the build backend of the environment when it has one (torch brings setuptools), else pip's isolated build
    isolation = [] if importlib.util.find_spec("setuptools") is None else ["--no-build-isolation"]
    cmd = [sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps", *isolation, "-q", "-w", str(tmp_path)]
    subprocess.run(cmd, check=True, capture_output=True)
    (wheel,) = tmp_path.glob("explorer-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    missing = [f for f in tracked("explorer") if f not in names]
    assert not missing, f"files of the package not in the wheel: {missing}"


@pytest.mark.parametrize("script", sorted(p.relative_to(ROOT).as_posix() for p in (ROOT / "explorer").rglob("*.js")))
def test_every_script_parses(script):
    node = shutil.which("node")
    if node is None:
        pytest.skip("no node on PATH: the scripts' syntax is checked where node is installed")
    text = (ROOT / script).read_text(encoding="utf-8")
    module = "export default" in text  # the anywidget modules; the export's viewer is a classic script
    args = [node, "--input-type=module", "--check"] if module else [node, "--check", str(ROOT / script)]
    res = subprocess.run(args, input=text if module else None, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
