"""``caustics render pool``: the floor from the pool's images against the floor looked up
at render time from a tiles export (``--tiles``, issue #23), side by side.

    .venv/bin/python -m benchmarks.render_pool [--runs N] [--size WxH] [--pool CxR]
                                               [--bake DIR --tiles DIR]

A bake (made in a temporary folder unless ``--bake`` names one, with ``--tiles`` its
tiles export: by default 4 frames of 1 m tiles at 32 map pixels, a few seconds), a
pool of ``--pool`` cells of it, then for each route, in this process: the
renderer's set-up (programs, textures; with tiles the atlases uploaded) and a
frame (its files read, drawn, read back) at ``--size``, Figure 7's view, medians
of ``runs`` frames (the loop's frames in turn, the two routes interleaved).  The
two routes' pictures of frame 0 are compared (PSNR of the tone-mapped pictures).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from caustics.bake.run import bake
from caustics.exports.tiles import export_tiles
from caustics.formats.bake import load_bake
from caustics.gl.context import create_context
from caustics.io import tone
from caustics.model.params import BakeParams
from caustics.pool.make import PoolOptions, make_pool
from caustics.scenes import pool as scene
from caustics.scenes import pool_draw as draw
from caustics.scenes import pool_scene
from caustics.water.surface import SurfaceParams, WaterParams


def small_bake_params() -> BakeParams:
    """A bake of seconds: 1 m tiles, 16 surface cells and 32 map pixels a side, 4 frames."""
    water = WaterParams(amplitude=0.008, loop_seconds=0.25, min_wavelength=0.15,
                        max_wavelength=0.6)
    surface = SurfaceParams(tile_size=1.0, tile_res=16, kernel_half_width=4, frames=4,
                            depth=0.75, water=water, corners="shared")
    return BakeParams(surface=surface, map_res=32, rgb=True, absorption=(0.3, 0.08, 0.04))


def routes(gl, pool: pool_scene.Pool, tiles: draw.PoolTiles, size: tuple[int, int],
           runs: int) -> dict[str, tuple[float, float, np.ndarray]]:
    """By route, set-up seconds, median seconds a frame and frame 0's picture; the
    routes' frames interleaved, so that a load on the machine falls on both."""
    camera = pool_scene.preset_camera(pool.geometry, "fig7")
    albedo = pool_scene.pool_albedo(pool_scene.PoolRenderOptions(size=size), pool.geometry.size)
    loop = pool.params.surface.water.loop_seconds
    renderers, setup = {}, {}
    try:
        for name, given in (("floor images", None), ("tiles lookup (--tiles)", tiles)):
            start = time.perf_counter()
            renderers[name] = scene.PoolRenderer(gl, pool.geometry, albedo, size, given)
            setup[name] = time.perf_counter() - start
        times: dict[str, list[float]] = {name: [] for name in renderers}
        first: dict[str, np.ndarray] = {}
        for k in range(runs):
            frame = pool.manifest.frames[k % len(pool.manifest.frames)]
            for name, renderer in renderers.items():
                start = time.perf_counter()
                inputs = pool_scene.frame_inputs(pool, frame, renderer.tiles is None)
                picture = renderer.render(camera, inputs,
                                          frame * loop / pool.manifest.loop_frames)
                times[name].append(time.perf_counter() - start)
                first.setdefault(name, picture)
    finally:
        for renderer in renderers.values():
            renderer.release()
    return {name: (setup[name], statistics.median(times[name]), first[name])
            for name in renderers}


def main(argv: list[str] | None = None) -> int:
    """Measure both routes and print the table."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks.render_pool", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--size", default="640x360", help="picture WxH (default 640x360)")
    parser.add_argument("--pool", default="8x5", help="pool cells CxR (default 8x5)")
    parser.add_argument("--bake", type=Path, default=None)
    parser.add_argument("--tiles", type=Path, default=None,
                        help="the tiles export of --bake (made if missing)")
    args = parser.parse_args(argv)
    size = tuple(int(v) for v in args.size.split("x"))
    cells = tuple(int(v) for v in args.pool.split("x"))
    gl = create_context()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        bake_dir = args.bake or folder / "bake"
        if args.bake is None:
            bake(gl, small_bake_params(), bake_dir)
        baked = load_bake(bake_dir)
        tiles_dir = args.tiles or folder / "tiles"
        if not (tiles_dir / "tiles.json").exists():
            export_tiles(baked, tiles_dir)
        make_pool(gl, baked, folder / "pool", PoolOptions(size=cells, preview=False))
        pool = pool_scene.read_pool(folder / "pool")
        start = time.perf_counter()
        tiles = pool_scene.read_pool_tiles(tiles_dir, pool)
        reading = time.perf_counter() - start
        measured = routes(gl, pool, tiles, size, args.runs)
    images = measured["floor images"]
    a, b = (tone.tonemap(r[2], tone.SCENE_EXPOSURE) for r in measured.values())
    psnr = 10 * np.log10(1.0 / np.mean((a - b) ** 2))
    print(f"render pool, {cells[0]}x{cells[1]} cells, {size[0]}x{size[1]} pixels "
          f"(x{draw.SUPERSAMPLE}^2 rays), medians of {args.runs} frames; "
          f"{gl.ctx.info['GL_RENDERER']}")
    print(f"{'route':<26}{'set-up s':>10}{'frame s':>10}{'frame vs images':>17}")
    for name, (setup, frame, _) in measured.items():
        print(f"{name:<26}{setup:>10.3f}{frame:>10.3f}{frame / images[1]:>16.2f}x")
    print(f"read_pool_tiles (checks, atlases decoded for the floor's mean light): {reading:.3f} s")
    print(f"frame 0, tone-mapped: the two routes' PSNR {psnr:.1f} dB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
