"""A PNG of an exported scene at a given time, rendered by headless Chromium (Playwright).

    python -m ama_pin.viz.snapshot out/scene.html docs/figures/scene.png --time 2.5

Chromium renders WebGL in software with :data:`CHROMIUM_FLAGS` (``--enable-unsafe-swiftshader``;
never ``--use-gl=swiftshader``, which gives a blank canvas) and makes no background network
traffic. Playwright gives each launch a fresh temporary profile. The executable is Debian's
``/usr/bin/chromium`` unless the environment variable ``AMA_CHROMIUM`` names another one.
Playwright is imported inside the functions only.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from ama_pin.core.io import write_bytes_atomic

CHROMIUM = os.environ.get("AMA_CHROMIUM", "/usr/bin/chromium")  # Debian's; override by env
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--enable-unsafe-swiftshader",
                  "--disable-background-networking", "--disable-component-update",
                  "--disable-sync", "--no-first-run", "--disable-quic")
LOADED_JS = "() => window.viewer !== undefined && viewer.animator.duration > 0"


def snapshot_html(html: str | Path, png: str | Path, time_s: float | None = None,
                  size_px: tuple[int, int] = (1200, 800), chromium: str = CHROMIUM,
                  timeout_s: float = 60.0) -> Path:
    """Render an exported scene file and save the canvas as PNG (atomically).

    Args:
        html: the file written by :func:`ama_pin.viz.scene.export_run_html`.
        png: the image to write.
        time_s: animation time to show [s] (None: the end of the animation).
        size_px: (width, height) of the page [px].
        chromium: the Chromium executable.
        timeout_s: how long to wait for the scene to load [s].

    Returns:
        The path written.
    """
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium, args=list(CHROMIUM_FLAGS))
        try:
            page = browser.new_page(viewport={"width": size_px[0], "height": size_px[1]})
            page.goto(Path(html).resolve().as_uri())
            page.wait_for_function(LOADED_JS, timeout=timeout_s * 1000)
            seek = "viewer.animator.duration" if time_s is None else repr(float(time_s))
            page.evaluate(f"() => {{ viewer.animator.pause(); viewer.animator.seek({seek}); }}")
            page.wait_for_timeout(500)  # a few frames for the meshes to finish decoding
            image = page.locator("canvas").first.screenshot()
        finally:
            browser.close()
    return write_bytes_atomic(png, image)


def main(argv: list[str] | None = None) -> int:
    """``python -m ama_pin.viz.snapshot HTML PNG [--time T]``."""
    parser = argparse.ArgumentParser(description="PNG of an exported meshcat scene")
    parser.add_argument("html", help="scene file written by ama run (scene.html)")
    parser.add_argument("png", help="image to write")
    parser.add_argument("--time", type=float, default=None, help="animation time [s] "
                        "(default: the end)")
    parser.add_argument("--size", type=int, nargs=2, default=(1200, 800), metavar=("W", "H"))
    args = parser.parse_args(argv)
    print(snapshot_html(args.html, args.png, args.time, tuple(args.size)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
