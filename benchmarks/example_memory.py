"""Peak memory of the exported floor example against the floor's size.

``python -m benchmarks.example_memory [--tiles DIR] [--screen 1024x1024]`` runs
``example_floor.py --floor WxH`` of a tiles export (by default a small test bake
exported into a temporary folder) as a fresh child process per floor size and
prints its peak resident memory (ru_maxrss of that child alone, from
``os.wait4``, = its VmHWM) and wall time.  The example holds the atlas, the
table and one framebuffer, so the peak must not grow with the floor's area.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from .fixtures import small_params

FLOORS = ("10x10", "1000x1000")


def run_child(command: list[str]) -> tuple[float, float]:
    """Run ``command``; its peak RSS in MiB and its wall seconds (raises if it fails)."""
    start = time.perf_counter()
    child = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(child.pid, 0)
    seconds = time.perf_counter() - start
    child.returncode = os.waitstatus_to_exitcode(status)
    error = child.stderr.read().decode() if child.stderr else ""
    if child.returncode != 0:
        raise RuntimeError(f"{' '.join(command)} failed: {error}")
    return usage.ru_maxrss / 1024, seconds


def small_export(root: Path) -> Path:
    """tests.test_pool's small bake (73 star variants, 4 frames) exported under ``root``."""
    from caustics.bake.run import bake
    from caustics.exports.tiles import export_tiles
    from caustics.formats.bake import load_bake
    from caustics.gl.context import create_context

    bake(create_context(), small_params(frames=4), root / "bake")
    export_tiles(load_bake(root / "bake"), root / "tiles")
    return root / "tiles"


def table(tiles: Path, screen: str, floors: tuple[str, ...] = FLOORS) -> list[dict]:
    """One row per floor size: cells, peak RSS (MiB), seconds."""
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for floor in floors:
            peak, seconds = run_child([sys.executable, str(tiles / "example_floor.py"),
                                       str(tiles), "--floor", floor, "--screen", screen,
                                       "--out", str(Path(tmp) / f"{floor}.png")])
            rows.append({"floor": floor, "screen": screen, "peak_rss_mib": round(peak, 1),
                         "seconds": round(seconds, 2)})
    return rows


def main() -> None:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tiles", type=Path, help="a tiles export (default: a small one)")
    parser.add_argument("--screen", default="1024x1024")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tiles = args.tiles or small_export(Path(tmp))
        print(f"{'floor (cells)':>15} {'screen':>10} {'peak RSS (MiB)':>15} {'seconds':>8}")
        for row in table(tiles, args.screen):
            print(f"{row['floor']:>15} {row['screen']:>10} {row['peak_rss_mib']:>15} "
                  f"{row['seconds']:>8}")


if __name__ == "__main__":
    main()
