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
    assert "explorer estimate corridor" in cmds[0] and "pytest" in cmds[1]
