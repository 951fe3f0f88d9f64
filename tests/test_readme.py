"""The README's two commands stay true: CI runs the test command word for word."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _readme_commands():
    return re.findall(r"```bash\n(.+?)\n```", (ROOT / "README.md").read_text())


def test_ci_runs_the_readme_test_command():
    ci = (ROOT / ".ci/run").read_text()
    test_cmd = re.search(r'TEST_CMD="(.+)"', ci).group(1)
    assert test_cmd in _readme_commands()


def test_readme_has_the_two_commands():
    cmds = _readme_commands()
    assert len(cmds) == 2
    assert cmds[0].endswith("explorer lab") and "pytest" in cmds[1]


def test_explorer_lab_starts_the_app_notebook(monkeypatch):
    import explorer.app.launch as launch
    from explorer.cli import main

    seen = {}

    def fake_lab(port=None, notebook=None, open_browser=True, **kw):
        seen.update(port=port, open_browser=open_browser, notebook=notebook or launch.DEFAULT_NOTEBOOK)
        return 0

    monkeypatch.setattr(launch, "lab", fake_lab)
    assert main(["lab", "--port", "8899", "--no-browser"]) == 0
    assert seen["port"] == 8899 and seen["open_browser"] is False and seen["notebook"].is_file()
    assert seen["notebook"].name == "01_explorer.ipynb"
