"""Render-time mapping: what a floor pixel costs, with and without the variant cache.

    .venv/bin/python -m benchmarks.mapping [--runs N]

A small bake (32 px tiles, 73 variants, 4 frames) is exported, then one frame of
a 64 x 40-tile floor (2048 x 1280 pixels, the default pool's pixel count) is
made by the mapping library's ``caustics_irradiance``: as the pool does it
(:class:`caustics.pool.floor.MappedFloor`: the frame's maps read and packed into an
atlas, every cell's variant given by the host), and from the export
(:class:`caustics.mapping.lookup.FloorMapper`) with the variant cache filled on the GPU,
without it (every pixel descends the tiling for the 49 cells around it), and
filtered.  Also ``caustics_tile`` over 1000 x 1000 cells.  Medians of ``runs``.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from benchmarks.fixtures import small_params
from caustics.bake.run import bake
from caustics.exports.tiles import export_tiles
from caustics.formats.bake import load_bake
from caustics.gl.context import create_context
from caustics.mapping.lookup import FloorMapper, TileLookup
from caustics.pool.floor import MappedFloor
from caustics.pool.make import PoolOptions, lay_cells

from .run import median_time

FLOOR = (64, 40)  # tiles across, down


def main(argv: list[str] | None = None) -> int:
    """Measure and print the table."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks.mapping", description=__doc__)
    parser.add_argument("--runs", type=int, default=3)
    runs = parser.parse_args(argv).runs
    gl = create_context()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        bake(gl, small_params(frames=4), root / "bake")
        source = load_bake(root / "bake")
        export_tiles(source, root / "tiles")
        _, cells = lay_cells(PoolOptions(size=FLOOR), source.variants)
        pool = MappedFloor(gl, source, cells, (0, 0))
        mapper = FloorMapper(gl, root / "tiles", seed=0)
        plain = FloorMapper(gl, root / "tiles", seed=0, cached=False)
        lookup = TileLookup(gl)
        width, height = FLOOR
        lit = (0, 0, height, width)

        def pool_frame() -> None:
            pool.frame(0)
            pool.window(0, 0, height, width)

        times = {
            "pool frame (maps read, atlas, cells given)": median_time(pool_frame, runs),
            "caustics_irradiance, variant cache": median_time(
                lambda: mapper.render(0, 0, height, width, 0.0, lit=lit), runs),
            "caustics_irradiance, descent per pixel": median_time(
                lambda: plain.render(0, 0, height, width, 0.0, lit=lit), runs),
            "caustics_irradiance_filtered, 1 map px a pixel": median_time(
                lambda: mapper.render(0, 0, height, width, 0.0, lit=lit, filtered=True), runs),
            "caustics_tile, 1000 x 1000 cells": median_time(
                lambda: lookup.window(0, 0, 1000, 1000, 0), runs)}
        for part in (pool, mapper, plain, lookup):
            part.release()
    pixels = width * height * source.params.map_res ** 2
    print(f"one frame of a {width}x{height}-tile floor, {pixels / 1e6:.2f} M pixels; "
          f"medians of {runs}")
    for name, seconds in times.items():
        print(f"  {name:<48} {seconds:8.3f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
