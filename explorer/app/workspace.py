"""The user's workspace of ``explorer lab`` and ``explorer app``: a folder of the user's own
(never the package's ``notebooks/``) that holds copies of the notebooks, the generated
``explorer_app.ipynb`` whose cell opens the app on the chosen pair, and ``exports/``.

Which folder (:func:`default_workspace`): ``explorer-workspace/`` in the current directory
when that directory is writable and not inside the installed package, else ``~/explorer``.
Copies of the notebooks are made once (a notebook the user edited is never overwritten);
``explorer_app.ipynb`` is written anew at every start.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import explorer

PACKAGE_DIR = Path(explorer.__file__).resolve().parent
NOTEBOOK_DIR = PACKAGE_DIR.parent / "notebooks"
APP_NOTEBOOK = "explorer_app.ipynb"
WORKSPACE_NAME = "explorer-workspace"
HOME_WORKSPACE = Path("~/explorer")


def inside_package(path) -> bool:
    """Whether ``path`` lies in the installed package or its bundled notebooks."""
    p = Path(path).resolve()
    return any(p == d or d in p.parents for d in (PACKAGE_DIR, NOTEBOOK_DIR.resolve()))


def default_workspace(cwd=None) -> Path:
    """``<cwd>/explorer-workspace`` when ``cwd`` (default: the current directory) is a
    writable folder outside the package, else ``~/explorer``."""
    cwd = Path.cwd() if cwd is None else Path(cwd)
    if cwd.is_dir() and os.access(cwd, os.W_OK | os.X_OK) and not inside_package(cwd):
        return cwd / WORKSPACE_NAME
    return HOME_WORKSPACE.expanduser()


def check_workspace(workspace) -> Path:
    """``workspace`` (``~`` expanded); ``ValueError`` naming it when it lies inside the
    installed package."""
    ws = Path(workspace).expanduser()
    if inside_package(ws):
        raise ValueError(f"workspace: {ws} is inside the installed package; choose a folder of your own")
    return ws


def workspace_folder(workspace=None) -> Path:
    """``workspace`` (``~`` expanded), or :func:`default_workspace` when None; made if missing.
    ``ValueError`` naming ``workspace`` when it lies inside the installed package."""
    ws = check_workspace(workspace) if workspace is not None else default_workspace()
    ws.mkdir(parents=True, exist_ok=True)
    return ws


def copy_notebooks(workspace: Path) -> list[Path]:
    """Copy the package's notebooks into ``workspace`` (made if missing); a notebook already
    there is left as it is. The copies made."""
    workspace.mkdir(parents=True, exist_ok=True)
    made = []
    for nb in sorted(NOTEBOOK_DIR.glob("*.ipynb")):
        target = workspace / nb.name
        if not target.exists():
            shutil.copyfile(nb, target)
            made.append(target)
    return made


def app_source(spec) -> str:
    """The source of the app cell for ``spec`` (a pair name, a folder or two image paths)."""
    arg = repr(tuple(str(p) for p in spec)) if isinstance(spec, (list, tuple)) else repr(str(spec))
    return f"from explorer.app import ExplorerApp\n\napp = ExplorerApp({arg})\napp"


INTRO = (
    "# explorer\n\nThe app on the pair given to `explorer lab` (this notebook is written anew at every start; "
    "the other notebooks of this folder are your copies). Drop two images onto the app to open your own pair."
)


def app_notebook(spec, outputs=(), execution_count=None, *, intro: bool = True):
    """The notebook (an ``nbformat`` node) of the app on ``spec``: with ``intro`` a markdown
    cell saying what it is, then the app cell (with ``outputs`` when it has run)."""
    import nbformat

    v4 = nbformat.v4
    cell = v4.new_code_cell(app_source(spec), outputs=list(outputs), execution_count=execution_count)
    nb = v4.new_notebook(cells=[v4.new_markdown_cell(INTRO), cell] if intro else [cell])
    nb.metadata["kernelspec"] = {"display_name": "Python 3", "language": "python", "name": "python3"}
    nb.metadata["language_info"] = {"name": "python"}
    return nb


def write_notebook(path: Path, nb, *, sign: bool = False) -> Path:
    """Write ``nb`` to ``path`` atomically; with ``sign``, record it as trusted in the user's
    notebook signatures first (as ``jupyter trust`` does: its saved widget output is shown)."""
    import nbformat

    from explorer.io import atomic_write_text

    if sign:
        from nbformat.sign import NotebookNotary

        NotebookNotary().sign(nb)
    return atomic_write_text(path, nbformat.writes(nb))
