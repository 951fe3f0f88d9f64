"""The app's latencies in a real browser (Debian chromium through Playwright), measured by the
browser tests and collected here -- never asserted (this machine is shared and noisy).

    python benchmarks/app_latency.py

Runs the two timing tests of tests/browser (the click -> Python -> redrawn overlay round trip
with 1,000 matches and every epipolar line on screen, the hover -> epipolar line round trip,
the JS redraw time of 1,000 epipolar lines; the planes overlay with 1,000 matches coloured by
plane, a hypothesis and 50 gates) and writes docs/benchmarks/app.md. The issue's goal: a click
redrawn within 50 ms with 1,000 matches.
"""

from __future__ import annotations

import os
import platform
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
TESTS = ["tests/browser/test_app_browser.py::test_timings_with_1000_matches",
         "tests/browser/test_app_planes_browser.py::test_draw_time_of_a_busy_planes_overlay"]  # fmt: skip


def main() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "timings.txt"
        env = dict(os.environ, EXPLORER_TIMINGS=str(out))
        run = subprocess.run(
            [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *TESTS], cwd=ROOT, env=env
        )
        lines = out.read_text().splitlines() if out.is_file() else []
    if run.returncode or not lines:
        print("the timing tests did not run (is chromium installed?)", file=sys.stderr)
        return 1
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    text = [
        "# The app's latencies in Chromium (`python benchmarks/app_latency.py`)",
        "",
        f"Machine: {platform.machine()}, {os.cpu_count()} cores, load average {load:.1f} at the start; headless Debian"
        " chromium (software rendering) driven by Playwright; JupyterLab and the kernel on the same machine.",
        "Medians of one run; rerun to see the spread (a loaded machine doubles the round trips).",
        "",
        *[f"- {line}" for line in lines],
        "",
    ]
    (ROOT / "docs/benchmarks/app.md").write_text("\n".join(text))
    print("\n".join(text))
    return 0


if __name__ == "__main__":
    sys.exit(main())
