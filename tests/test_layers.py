"""The core imports only numpy and scipy (and the standard library)."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

CORE = [
    "explorer/geometry",
    "explorer/robust",
    "explorer/synthetic",
    "explorer/planar",
    "explorer/kalman",
    "explorer/reconstruction",
    "explorer/failure.py",
    "explorer/_validate.py",
    "explorer/progress.py",
]
ALLOWED = {"numpy", "scipy", "explorer", "__future__"}
ROOT = Path(__file__).resolve().parent.parent


def _modules(path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from (a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            yield node.module.split(".")[0]


def test_core_sources_import_only_numpy_and_scipy():
    stdlib = set(sys.stdlib_module_names)
    bad = []
    for entry in CORE:
        p = ROOT / entry
        for f in [p] if p.is_file() else sorted(p.rglob("*.py")):
            for mod in _modules(f):
                if mod not in ALLOWED and mod not in stdlib:
                    bad.append(f"{f.relative_to(ROOT)}: {mod}")
    assert not bad, bad


@pytest.mark.slow
def test_importing_the_core_loads_no_heavy_module():
    code = (
        "import sys, explorer.geometry.fundamental.estimate, explorer.geometry.fundamental.uncertainty, "
        "explorer.geometry.fundamental.compare, explorer.synthetic\n"
        "heavy = {'cv2', 'torch', 'kornia', 'pyvista', 'ipywidgets', 'anywidget', 'matplotlib', 'tqdm'}\n"
        "print(sorted(heavy & set(sys.modules)))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == "[]"
