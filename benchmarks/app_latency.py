"""The app's latencies in a real browser (Debian chromium through Playwright), measured by the
browser tests and collected here -- never asserted (this machine is shared and noisy).

    python benchmarks/app_latency.py            # writes docs/benchmarks/app.md
    python benchmarks/app_latency.py --raster   # and the raster comparison only, printed

Runs the timing tests of tests/browser: with 1,010-1,030 matches and the epipolar lines of
every match on and off, click -> Python -> redrawn overlay (one click at a time, and rapid
clicks sent without waiting), hover -> the pointer's epipolar line drawn, the bytes sent per
click, the JS redraw of every layer and the animation frames; the planes overlay's redraw. Then
where a click's time goes (benchmarks/click_legs.py: page -> kernel, the kernel, kernel ->
page, JupyterLab, the canvas, by the wall clock the page and the kernel share). Then the floor
of a round trip and what Nagle's algorithm costs (benchmarks/kernel_echo.py: an anywidget echo
and the app's click, with TCP_NODELAY of the lab's sockets off and on, alternately, in one
lab). Then, side by side in one page (so that the ratios mean something on a loaded machine),
the same 1,000 epipolar lines and 1,000 markers drawn the ways the canvas could: Skia strokes
of 1.3 CSS px (the canvas before issue 13), Skia hairlines, the JS rasteriser of canvas.js;
crosses stroked or stamped as sprites. The issue's goal: with the lines on and 1,000 matches, a
click redrawn within 50 ms median and 100 ms max, a hover line within 50 ms.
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

RASTER_JS = r"""
() => {
  const W = 512, H = 512, N = 1000, ROUNDS = 15;
  const canvas = () => { const c = document.createElement('canvas'); c.width = W; c.height = H; return c; };
  const c = canvas(), ctx = c.getContext('2d');
  let seed = 1;
  const rnd = () => (seed = (seed * 16807) % 2147483647) / 2147483647;
  const L = [], P = [];
  for (let i = 0; i < N; i++) L.push([rnd() * 50, rnd() * H, W - rnd() * 50, rnd() * H]);
  for (let i = 0; i < N; i++) P.push([rnd() * W, rnd() * H]);
  const median = (f) => {
    const t = [];
    for (let k = 0; k < ROUNDS; k++) {
      const t0 = performance.now();
      ctx.setTransform(1, 0, 0, 1, 0, 0);
      ctx.clearRect(0, 0, W, H);
      f();
      ctx.getImageData(0, 0, 1, 1); // the raster happens here, not in the draw calls
      t.push(performance.now() - t0);
    }
    return t.sort((a, b) => a - b)[ROUNDS >> 1];
  };
  const stroke = (width) => () => {
    ctx.lineWidth = width; ctx.strokeStyle = 'rgb(40,160,70)'; ctx.beginPath();
    for (const l of L) { ctx.moveTo(l[0], l[1]); ctx.lineTo(l[2], l[3]); }
    ctx.stroke();
  };
  const img = new ImageData(W, H), u32 = new Uint32Array(img.data.buffer);
  const raster = () => {
    u32.fill(0);
    for (const l of L) {
      const n = Math.ceil(Math.max(Math.abs(l[2] - l[0]), Math.abs(l[3] - l[1])));
      const sx = (l[2] - l[0]) / n, sy = (l[3] - l[1]) / n;
      let x = l[0], y = l[1];
      for (let k = 0; k <= n; k++, x += sx, y += sy) {
        const xi = Math.floor(x), yi = Math.floor(y);
        if (xi >= 0 && xi < W && yi >= 0 && yi < H) u32[yi * W + xi] = 0xff28a046;
      }
    }
    ctx.putImageData(img, 0, 0);
  };
  const sp = document.createElement('canvas'); sp.width = sp.height = 12;
  const sc = sp.getContext('2d'); sc.lineWidth = 1.5; sc.strokeStyle = '#23d160'; sc.beginPath();
  sc.moveTo(2, 6); sc.lineTo(10, 6); sc.moveTo(6, 2); sc.lineTo(6, 10); sc.stroke();
  return {
    'lines: Skia strokes 1.3 px (before)': median(stroke(1.3)),
    'lines: Skia strokes 1.02 px (1.3 CSS px at 0.79 backing px per CSS px)': median(stroke(1.02)),
    'lines: Skia hairlines (1 px)': median(stroke(1)),
    'lines: JS rasteriser (canvas.js rasterLines)': median(raster),
    'crosses: stroked 1.5 px (before)': median(() => {
      ctx.lineWidth = 1.5; ctx.strokeStyle = '#23d160'; ctx.beginPath();
      for (const p of P) {
        ctx.moveTo(p[0] - 4, p[1]); ctx.lineTo(p[0] + 4, p[1]); ctx.moveTo(p[0], p[1] - 4); ctx.lineTo(p[0], p[1] + 4);
      }
      ctx.stroke();
    }),
    'crosses: sprites at whole pixels (canvas.js stampMarkers)': median(() => {
      for (const p of P) ctx.drawImage(sp, Math.round(p[0]) - 6, Math.round(p[1]) - 6);
    }),
  };
}
"""


def raster_comparison() -> list[str]:
    """Lines of the side-by-side raster comparison (medians of 15 rounds, ms), in one page."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        browser = pw.chromium.launch(
            executable_path=os.environ.get("EXPLORER_CHROMIUM", "/usr/bin/chromium"),
            headless=True,
            args=["--headless", "--no-sandbox", "--disable-gpu"],
        )
        try:
            page = browser.new_page()
            page.set_content("<html><body></body></html>")
            page.evaluate(RASTER_JS)  # a warm-up round
            got = page.evaluate(RASTER_JS)
        finally:
            browser.close()
    return [f"{name}: {ms:.1f} ms" for name, ms in got.items()]


def timing_tests(tests: list[str], **env) -> list[str] | None:
    """The lines the timing ``tests`` report (None when they fail), run with ``env`` added."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "timings.txt"
        env = dict(os.environ, EXPLORER_TIMINGS=str(out), **env)
        cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *tests]
        run = subprocess.run(cmd, cwd=ROOT, env=env)
        lines = out.read_text().splitlines() if out.is_file() else []
    return None if run.returncode or not lines else lines


def hand_written() -> list[str]:
    """The sections of docs/benchmarks/app.md after the generated one (from its first ``## ``
    heading on), kept as they are."""
    path = ROOT / "docs/benchmarks/app.md"
    text = path.read_text(encoding="utf-8") if path.is_file() else ""
    at = text.find("\n## ")
    return [] if at < 0 else text[at + 1 :].rstrip("\n").split("\n")


def main() -> int:
    if "--raster" in sys.argv:
        print("\n".join(raster_comparison()))
        return 0
    import click_legs
    from kernel_echo import measure, report

    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    lines = timing_tests(TESTS)
    if lines is None:
        print("the timing tests did not run (is chromium installed?)", file=sys.stderr)
        return 1
    legs = click_legs.measure(clicks=20)
    echo = report(measure(rounds=3))
    raster = raster_comparison()
    text = [
        "# The app's latencies in Chromium",
        "",
        "Command: `python benchmarks/app_latency.py` (the timing tests of tests/browser, benchmarks/click_legs.py,"
        " benchmarks/kernel_echo.py, then the raster comparison; `--raster` runs that alone).",
        "",
        f"Machine: {platform.machine()}, {os.cpu_count()} cores, load average {load:.1f} at the start; headless"
        " Debian chromium (software rendering) driven by Playwright; JupyterLab and the kernel on the same machine.",
        "Medians and maxima of one run (counts in brackets); rerun to see the spread (a loaded machine"
        " multiplies them).",
        "",
        *[f"- {line}" for line in lines],
        "",
        "Where a click's time goes, `python benchmarks/click_legs.py --clicks 20` (one lab of its own, 1,000"
        " matches, lines on, each click answered before the next; the legs of its first answer by the wall clock"
        " the page and the kernel share):",
        "",
        *[f"- {line}" for line in legs],
        "",
        "The floor and Nagle's algorithm, `python benchmarks/kernel_echo.py --rounds 3`: in one lab, an anywidget"
        " echo (JS model.send -> the kernel's on_msg -> an answer -> JS; its legs by the wall clock the page and"
        " the kernel share) and the app's click as above, TCP_NODELAY of the lab's sockets switched off (as"
        " JupyterLab ships) and on (explorer.app.nodelay) between rounds; and the kernel alone:",
        "",
        *[f"- {line}" for line in echo],
        "",
        "The same 1,000 lines and 1,000 markers drawn side by side in one page (median of 15 rounds, the raster"
        " included):",
        "",
        *[f"- {line}" for line in raster],
        "",
        *hand_written(),
        "",
    ]
    (ROOT / "docs/benchmarks/app.md").write_text("\n".join(text))
    print("\n".join(text))
    return 0


if __name__ == "__main__":
    sys.exit(main())
