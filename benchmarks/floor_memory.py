"""Peak memory of a pool's floor against the floor's area (floors of any size).

``python -m benchmarks.floor_memory [--sides 16,64,200]`` bakes tests.test_pool's
small bake (32 px tiles) once, then runs ``caustics pool --size NxN --frames 0
--no-walls --no-surface`` as a fresh child process per size and prints its peak
resident memory (ru_maxrss of that child alone), wall time and the floor EXR's
size on disk.  The floor is made in chunks and streamed into a tiled,
mip-mapped EXR, so the peak must not grow with the area (the tiling and the
manifest's cell lists do, by 4 bytes a cell, far below a pixel's).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

from .example_memory import run_child
from .fixtures import small_params

SIDES = (16, 64, 200)


def main(argv: list[str] | None = None) -> int:
    """Measure and print the table."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks.floor_memory",
                                     description=__doc__)
    parser.add_argument("--sides", default=",".join(map(str, SIDES)),
                        help="pool sides in tiles, comma-separated")
    sides = [int(s) for s in parser.parse_args(argv).sides.split(",")]
    from caustics.bake.run import bake
    from caustics.gl.context import create_context

    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        bake(create_context(), small_params(frames=3), root / "bake")
        res = small_params().map_res
        print(f"pool floor only (--no-walls --no-surface), one frame, {res} px tiles")
        print(f"{'tiles':>9} {'pixels':>13} {'peak RSS MiB':>13} {'seconds':>8} {'EXR MiB':>8}")
        for side in sides:
            out = root / f"pool{side}"
            peak, seconds = run_child([sys.executable, "-m", "caustics", "pool", "--bake",
                                       str(root / "bake"), "--out", str(out), "--size",
                                       f"{side}x{side}", "--frames", "0", "--no-walls",
                                       "--no-surface", "--quiet"])
            size = (out / "floor.0000.exr").stat().st_size / 2**20
            pixels = f"{side * res}x{side * res}"
            print(f"{side}x{side:<5} {pixels:>13} {peak:13.1f} {seconds:8.1f} {size:8.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
