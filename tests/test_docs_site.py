"""The documentation site builds with no warning (mkdocs --strict: every page in the nav, every
link resolving, every API docstring parsed), and every page of docs/ is in the nav."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def test_every_docs_page_is_in_the_nav():
    nav = (ROOT / "mkdocs.yml").read_text()
    pages = {p.relative_to(ROOT / "docs").as_posix() for p in (ROOT / "docs").rglob("*.md")}
    listed = set(re.findall(r":\s*([\w/.-]+\.md)\s*$", nav, flags=re.M))
    assert pages - listed == set(), f"pages missing from mkdocs.yml's nav: {sorted(pages - listed)}"
    assert listed - pages == set(), f"nav entries without a page: {sorted(listed - pages)}"


@pytest.mark.slow
def test_site_builds_strict(tmp_path):
    import mkdocstrings  # noqa: F401  (a dev extra: a missing one fails here, never skips)

    out = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "-d", str(tmp_path / "site")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    html = (tmp_path / "site/api/reconstruction/index.html").read_text()
    assert "cameras_from_basis" in html and "A.2.2" in html  # the API pages carry the docstrings
