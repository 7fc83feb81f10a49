"""Bake work off the GL path: background map writes, and what a Dask task costs.

    .venv/bin/python -m benchmarks.cluster [--runs N]

1. Whole bakes with ``writers=0`` (each map encoded and fsynced before the next
   one renders) and ``writers=1`` (:mod:`caustics.core.writer`).
2. Per-task overhead on a 2-worker LocalCluster (separate processes, one thread
   each, like ``dask worker --nthreads 1``): every task submitted alone and
   waited for, minus the same render in this process (warm, both); medians
   over the tasks.  It is what scheduling, pickling and sending the maps back
   add, for a task of a whole tile and of one frame.
3. Whole bakes: ``--jobs 1`` against the cluster, tasks of a tile or of a frame.

Every time is a median; on a machine shared with other work, compare ratios.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import distributed

from caustics.bake.cluster import render_maps
from caustics.bake.maps import MapMaker
from caustics.bake.run import bake
from caustics.gl.context import GL, create_context
from caustics.model.params import BakeParams
from caustics.water.surface import SurfaceParams

from .run import median_time

PARAMS = BakeParams(surface=SurfaceParams(depth=2.0, frames=16, tile_res=64), map_res=128)
TILES = tuple(range(8))


def _seconds(fn: Callable[[], object]) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def whole_bake(gl: GL, runs: int, **options: object) -> float:
    """Median seconds of a bake of TILES into a fresh folder."""
    def once() -> None:
        with tempfile.TemporaryDirectory() as tmp:
            bake(gl, PARAMS, Path(tmp) / "b", tiles=TILES, **options)

    return median_time(once, runs)


def task_overhead(gl: GL, client: distributed.Client, frames: tuple[int, ...]
                  ) -> dict[str, float]:
    """Median seconds of one task of ``frames`` per tile, here and on the cluster."""
    maker = MapMaker(gl, PARAMS)
    for worker in client.scheduler_info()["workers"]:  # each makes its GL context once
        client.submit(render_maps, PARAMS, 0, frames, pure=False, workers=[worker]).result()
    list(maker.maps(0, frames))
    here = [_seconds(lambda t=t: list(maker.maps(t, frames))) for t in TILES]
    there = [_seconds(lambda t=t: client.submit(render_maps, PARAMS, t, frames,
                                                pure=False).result()) for t in TILES]
    maker.release()
    local, remote = statistics.median(here), statistics.median(there)
    return {"local": local, "cluster": remote, "overhead": remote - local}


def main(argv: list[str] | None = None) -> int:
    """Print the three tables."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3, help="repeats of each whole bake")
    args = parser.parse_args(argv)
    gl = create_context()
    frames = PARAMS.surface.frames
    print(f"bake of {len(TILES)} tiles x {frames} frames, tile_res "
          f"{PARAMS.surface.tile_res}, map_res {PARAMS.map_res}; medians")
    for writers in (0, 1):
        print(f"  writers={writers}: {whole_bake(gl, args.runs, writers=writers):7.3f} s")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as local, \
            distributed.Client(local, set_as_default=False) as client:
        print(f"\nper task (median over {len(TILES)} tasks, one at a time)"
              "      local s  cluster s  overhead s")
        for name, task in (("a tile", tuple(range(frames))), ("one frame", (0,))):
            r = task_overhead(gl, client, task)
            print(f"  {name:<10} ({len(task):2d} maps){'':24}{r['local']:8.4f}"
                  f"{r['cluster']:11.4f}{r['overhead']:12.4f}")
        address = local.scheduler_address
        print("\nwhole bake                                   seconds")
        print(f"  --jobs 1                                {whole_bake(gl, args.runs):8.3f}")
        for label, task_frames in (("tasks of a tile", None), ("tasks of one frame", 1)):
            seconds = whole_bake(gl, args.runs, scheduler=address, task_frames=task_frames)
            print(f"  cluster, 2 workers, {label:<19}{seconds:8.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
