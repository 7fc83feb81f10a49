"""Render-time mapping against the compositor: what a floor pixel costs each way.

    .venv/bin/python -m benchmarks.mapping [--runs N]

A small bake (32 px tiles, 73 variants, 4 frames) is exported, then one frame of
a 64 x 40-tile floor (2048 x 1280 pixels, the default pool's pixel count) is
made three ways: the compositor (:class:`caustics.floor.CompositeFloor`: the
placed maps drawn as quads, the tiling known in advance), and the mapping
library's ``caustics_irradiance`` and ``caustics_irradiance_filtered``
(:class:`caustics.mapping.FloorMapper`: every pixel finds its own tiles by
descent).  Also ``caustics_tile`` over 1000 x 1000 cells.  Medians of ``runs``.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from caustics.bake import bake
from caustics.bake_dir import load_bake
from caustics.context import create_context
from caustics.export import export_tiles
from caustics.floor import CompositeFloor
from caustics.mapping import FloorMapper, TileLookup
from caustics.pool import PoolOptions, lay_cells
from tests.test_pool import small_params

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
        composite = CompositeFloor(gl, source, cells)
        mapper = FloorMapper(gl, root / "tiles", seed=0)
        lookup = TileLookup(gl)
        width, height = FLOOR
        lit = (0, 0, height, width)
        times = {
            "compositor (maps drawn as quads)": median_time(lambda: composite.frame(0), runs),
            "caustics_irradiance (exact)": median_time(
                lambda: mapper.render(0, 0, height, width, 0.0, lit=lit), runs),
            "caustics_irradiance_filtered, 1 map px a pixel": median_time(
                lambda: mapper.render(0, 0, height, width, 0.0, lit=lit, filtered=True), runs),
            "caustics_tile, 1000 x 1000 cells": median_time(
                lambda: lookup.window(0, 0, 1000, 1000, 0), runs)}
        for part in (composite, mapper, lookup):
            part.release()
    pixels = width * height * source.params.map_res ** 2
    print(f"one frame of a {width}x{height}-tile floor, {pixels / 1e6:.2f} M pixels; "
          f"medians of {runs}")
    for name, seconds in times.items():
        print(f"  {name:<48} {seconds:8.3f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
