"""Pixel digests of the canvas's views in a page (canvas_page.py): what a test compares to
know that two paints gave the same pixels, every one of them."""

from __future__ import annotations

# FNV-1a of every pixel of both images and the loupe, after two animation frames
DIGEST_JS = """const frames = () => new Promise((ok) => requestAnimationFrame(() => requestAnimationFrame(ok)));
  const digest = () => [...root.querySelectorAll('.ex-left, .ex-right, .ex-loupe')].map((c) => {
    const d = new Uint32Array(c.getContext('2d').getImageData(0, 0, c.width, c.height).data.buffer);
    let h = 2166136261 >>> 0;
    for (let i = 0; i < d.length; i++) h = Math.imul(h ^ d[i], 16777619) >>> 0;
    return h; });"""


def drawn_and_redrawn(page) -> tuple[list, list]:
    """The digests of the views as the canvas drew them, then after a full redraw of every layer
    (``root.explorerRedraw()``)."""
    return page.evaluate(
        f"""async () => {{ const root = window.root; {DIGEST_JS}
          await frames(); const a = digest(); root.explorerRedraw(); await frames(); return [a, digest()]; }}"""
    )


def frames(page) -> None:
    """Wait until the page has drawn two animation frames (what is pending is painted)."""
    page.evaluate("() => new Promise((ok) => requestAnimationFrame(() => requestAnimationFrame(ok)))")
