"""A looping GIF of a ``caustics export web`` page, for the README.

Each GIF frame is the page in headless Chromium (WebGL 2 on SwiftShader, as
tests/test_web.py opens it) at one frame of the water's loop, its view swung
slowly about its target (``orbit=DEG``: a sine of ``--degrees`` over the GIF, so
the GIF loops in view as the water loops in time), screenshotted and encoded with
caustics.io.video's GIF encoder at the loop's frame rate.

    .venv/bin/python scripts/page_gif.py WEBDIR --out page.gif [--view fig7]
        [--size 480x270] [--degrees 20] [--loops 1]

Each frame costs one browser start and one draw of the lookup (about half a minute
at 480 x 270 on a 2-core machine without a GPU).
"""

from __future__ import annotations

import argparse
import math
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
from PIL import Image

from caustics import formats
from caustics.core.progress import Progress
from caustics.exports.web import HEADLESS_CHROMIUM
from caustics.formats.web import WEB
from caustics.io.video import gif_frame, write_gif

BROWSER_TIMEOUT_S = 600


def screenshot(page: Path, query: str, size: tuple[int, int], out: Path) -> np.ndarray:
    """The page at ``query`` as an sRGB (rows, cols, 3) uint8 picture."""
    browser = shutil.which("chromium")
    if browser is None:
        sys.exit("chromium is missing: apt-get install -y chromium")
    done = subprocess.run(
        [browser, *HEADLESS_CHROMIUM, f"--window-size={size[0]},{size[1]}",
         f"--screenshot={out}", f"{page.resolve().as_uri()}?{query}"],
        capture_output=True, text=True, timeout=BROWSER_TIMEOUT_S)
    if "caustics: ready" not in done.stderr or not out.is_file():
        errors = [line for line in done.stderr.splitlines() if "caustics: " in line]
        sys.exit(f"the page did not draw {query}: {errors[0] if errors else 'no picture'}")
    with Image.open(out) as image:
        return np.asarray(image.convert("RGB"))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("web", type=Path, help="a folder made by caustics export web")
    parser.add_argument("--out", type=Path, required=True, help="the GIF to write")
    parser.add_argument("--view", default="fig7", help="the page's preset view")
    parser.add_argument("--size", default="480x270", help="WxH pixels (default 480x270)")
    parser.add_argument("--degrees", type=float, default=20.0,
                        help="the swing's amplitude about the view's target (default 20)")
    parser.add_argument("--loops", type=int, default=1,
                        help="the water's loops the GIF spans (default 1)")
    parser.add_argument("--quiet", action="store_true", help="no progress line")
    args = parser.parse_args(argv)
    width, height = (int(v) for v in args.size.split("x"))
    manifest = formats.read_typed(args.web, WEB)
    count = manifest.loop_frames * max(args.loops, 1)
    progress = Progress(quiet=args.quiet)
    frames = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(count):
            turn = args.degrees * math.sin(2 * math.pi * k / count)
            query = (f"view={args.view}&frame={k % manifest.loop_frames}&size={width}x{height}"
                     f"&orbit={turn:.4f}")
            frames.append(gif_frame(screenshot(args.web / "index.html", query, (width, height),
                                               Path(tmp) / f"{k}.png")))
            progress(k + 1, count, "page gif")
    write_gif(args.out, frames, manifest.fps)
    progress.message(f"page gif: {count} frames, wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
