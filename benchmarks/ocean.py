"""The ocean render's memory against its number of tiles (Stam 1997, Fig. 9's 3600).

    .venv/bin/python -m benchmarks.ocean [--bake DIR] [--runs 3]

Renders one frame (no video) of 6x6, 30x30 and 60x60 tiles, each run in a fresh
process so that its peak resident memory (VmHWM) is its own, and prints per
size the medians over the runs of the peak RSS, the bytes of the GL buffers and
textures the renderer holds (all, and without the cells texture) and the
seconds, with their ratios to 36 tiles.  Without ``--bake`` it bakes a small
bake (N = 32, 8 frames) into a temporary folder first.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.peak import peak_rss_mib
from caustics.bake.run import bake
from caustics.formats.bake import load_bake
from caustics.gl.context import create_context
from caustics.model.params import BakeParams
from caustics.scenes.ocean import OceanOptions, render_ocean
from caustics.water.surface import SurfaceParams
from caustics.water.waves import WaterParams

SIDES = (6, 30, 60)  # tiles a side: 36, 900 and 3600 tiles
SMALL = BakeParams(surface=SurfaceParams(
    tile_res=32, frames=8, depth=2.0, water=WaterParams(min_wavelength=0.1, loop_seconds=1.0)),
    map_res=32)


def child(bake_dir: str, side: int) -> dict:
    """One frame of a side x side ocean from ``bake_dir``: peak memory, GPU bytes, time."""
    gl = create_context()
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        manifest = render_ocean(gl, load_bake(bake_dir), Path(tmp) / "ocean",
                                OceanOptions(tiles=(side, side), frames=[0], video=False))
    gpu = manifest["gpu_bytes"]
    return {"seconds": time.perf_counter() - start, "peak_rss_mib": peak_rss_mib(),
            "gpu_mib": sum(gpu.values()) / 2**20,
            "gpu_mib_without_cells": (sum(gpu.values()) - gpu["cells"]) / 2**20,
            "draw_calls": manifest["draw_calls"], "instances": manifest["instances"]}


def measure(bake_dir: str, side: int, runs: int) -> dict:
    """Medians of ``runs`` child processes."""
    results = [json.loads(subprocess.run(
        [sys.executable, "-m", "benchmarks.ocean", "--child", bake_dir, str(side)],
        check=True, capture_output=True, text=True).stdout) for _ in range(runs)]
    return {key: statistics.median(r[key] for r in results) for key in results[0]}


def table(rows: dict[int, dict]) -> str:
    """The results as a text table, ratios to the smallest ocean."""
    base = rows[SIDES[0]]
    lines = [f"{'tiles':>6} {'instances':>9} {'draws':>5} {'peak RSS MiB':>13} {'ratio':>6} "
             f"{'GPU MiB':>8} {'w/o cells':>9} {'ratio':>6} {'seconds':>8} {'ratio':>6}"]
    for side, r in rows.items():
        lines.append(
            f"{side * side:>6} {r['instances']:>9.0f} {r['draw_calls']:>5.0f} "
            f"{r['peak_rss_mib']:>13.1f} {r['peak_rss_mib'] / base['peak_rss_mib']:>6.3f} "
            f"{r['gpu_mib']:>8.3f} {r['gpu_mib_without_cells']:>9.3f} "
            f"{r['gpu_mib_without_cells'] / base['gpu_mib_without_cells']:>6.3f} "
            f"{r['seconds']:>8.2f} {r['seconds'] / base['seconds']:>6.2f}")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bake", help="a bake folder (default: a small bake made first)")
    parser.add_argument("--runs", type=int, default=3, help="runs per size (median)")
    parser.add_argument("--child", nargs=2, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(child(args.child[0], int(args.child[1]))))
        return
    with tempfile.TemporaryDirectory() as tmp:
        bake_dir = args.bake
        if bake_dir is None:
            bake_dir = str(Path(tmp) / "bake")
            bake(create_context(), SMALL, Path(bake_dir))
        rows = {side: measure(bake_dir, side, args.runs) for side in SIDES}
    print(f"bake {args.bake or 'small (N = 32)'}, one 640x360 frame, medians of "
          f"{args.runs} runs")
    print(table(rows))


if __name__ == "__main__":
    main()
