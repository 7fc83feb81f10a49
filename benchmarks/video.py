"""The render folder's loop video: encode time per frame at two picture sizes.

    .venv/bin/python -m benchmarks.video [--runs N] [--frames F] [--threads T]

``F`` frames of the tests' smooth drifting pattern are streamed through
:class:`caustics.formats.render.LoopVideo` (H.264 MP4 and GIF) at 640 x 360 and
1280 x 720, x264 in ``T`` threads (default caustics.io.video.THREADS; the bytes
differ with the count).  ``gif`` is the GIF's share alone (downscaling, palette,
writing), ``mp4`` the rest (ffmpeg runs beside Python, so the two overlap).
Medians of ``runs``.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from benchmarks.fixtures import loop_frames
from caustics.formats import render
from caustics.io import video

from .run import median_time

SIZES = ((640, 360), (1280, 720))  # (width, height) pixels
FPS = 6.0


def encode(folder: Path, frames, size: tuple[int, int]) -> None:
    with render.LoopVideo(folder, FPS, size) as loop:
        for frame in frames:
            loop.add(frame)


def gif_only(folder: Path, frames) -> None:
    video.write_gif(folder / render.GIF, [video.gif_frame(f) for f in frames], FPS)


def per_frame_ms(folder: Path, size: tuple[int, int], count: int, runs: int
                 ) -> tuple[float, float]:
    """Median milliseconds a frame for the whole LoopVideo and for its GIF alone."""
    frames = loop_frames(count, *size)
    total = median_time(lambda: encode(folder, frames, size), runs)
    gif = median_time(lambda: gif_only(folder, frames), runs)
    return 1000 * total / count, 1000 * gif / count


def main(argv: list[str] | None = None) -> int:
    """Measure and print the table."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks.video", description=__doc__)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--frames", type=int, default=24)
    parser.add_argument("--threads", type=int, default=video.THREADS)
    args = parser.parse_args(argv)
    video.THREADS = args.threads
    print(f"{args.frames} frames, x264 preset {video.PRESET} CRF {video.CRF}, "
          f"{video.THREADS} threads; medians of {args.runs}")
    print(f"  {'size':<10} {'total ms/frame':>15} {'mp4 ms/frame':>13} {'gif ms/frame':>13}")
    totals = []
    with tempfile.TemporaryDirectory() as tmp:
        for width, height in SIZES:
            total, gif = per_frame_ms(Path(tmp), (width, height), args.frames, args.runs)
            totals.append(total)
            print(f"  {width}x{height:<6} {total:15.1f} {total - gif:13.1f} {gif:13.1f}")
    print(f"  1280x720 / 640x360: {totals[1] / totals[0]:.2f} x the time for 4 x the pixels")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
