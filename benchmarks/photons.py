"""Exact maps against photon splatting at equal error (BENCHMARKS.md, "Photons").

    .venv/bin/python -m benchmarks.photons [--runs R]

For one tile and frame of the default bake, P photons (2^14 to 2^24, jittered
over the tile, in batches of 2^20 points) are refracted as the bake refracts
its vertices and splatted as GL points with the same ONE, ONE float32 blending
into a map of the same grid (``benchmarks/glsl/photon.*``).  Reported per P: relative L1
against the bake's exact map of that tile and frame, and the splatting time
(median of R); then the fewest photons within 2 % and the exact map's time.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import moderngl
import numpy as np

from caustics.bake.maps import tile_grid
from caustics.gl import shaders
from caustics.gl.accumulate import Accumulator
from caustics.gl.context import GL, create_context
from caustics.light.optics import Optics
from caustics.model.params import BakeParams
from caustics.transport.refraction import CausticRenderer, MapGrid
from caustics.water.surface import SurfaceParams, SurfaceSynthesizer

from .coverage import RayCapture, _own

BATCH = 1 << 20          # photons per draw call
TARGET_ERROR = 0.02      # relative L1 of "equal error"
PHOTONS = tuple(1 << k for k in range(14, 25))

GLSL = Path(__file__).resolve().parent / "glsl"  # the benchmarks' own shaders


class PhotonSplatter:
    """Photon maps of a renderer's current surface (evaluated by its render_frame)."""

    def __init__(self, gl: GL, renderer: CausticRenderer, seed: int = 1) -> None:
        self.ctx, self.renderer, self.seed = gl.ctx, renderer, seed
        self.rays = RayCapture(renderer)
        self.prog = shaders.program(self.ctx, GLSL / "photon.vert", GLSL / "photon.frag")
        self.vao = self.ctx.vertex_array(self.prog, [])
        self.targets = Accumulator(self.ctx, "map", "lower --map-res")

    def splat(self, photons: int, grid: MapGrid, optics: Optics) -> np.ndarray:
        """A map (rows, cols) of ``photons`` photons (a power of 2) of channel 0."""
        rows = 1 << (photons.bit_length() - 1) // 2  # a jitter grid as square as it gets
        strata = (photons // rows, rows)
        uniforms = self.renderer._uniforms(grid, optics)
        self.rays.capture(uniforms, optics.ior[0], optics.absorption[0])
        shaders.set_uniforms(self.prog, {**_own(self.prog, uniforms), "u_rays": 0,
                                         "u_cells": self.renderer.cols, "u_strata": strata,
                                         "u_seed": self.seed})

        def draw() -> None:
            for first in range(0, photons, BATCH):
                shaders.set_uniforms(self.prog, {"u_first": first})
                self.vao.render(moderngl.POINTS, vertices=min(BATCH, photons - first))

        return self.targets.accumulate(grid.rows, grid.cols, 1, draw)

    def release(self) -> None:
        """Free the GL objects."""
        for obj in (self.targets, self.vao, self.prog, self.rays):
            obj.release()


def _median_seconds(fn, runs: int) -> tuple[float, object]:
    times, out = [], None
    for _ in range(runs):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), out


def compare(gl: GL, params: BakeParams, tile: int = 0, frame: int = 0, runs: int = 3
            ) -> dict[str, object]:
    """Exact map and photon maps of one tile and frame: errors and times."""
    spectrum = SurfaceSynthesizer(params.rendered_surface).spectrum(tile)
    grid, _, _ = tile_grid(params, spectrum)
    light = params.optics()
    renderer = CausticRenderer(gl, params.surface.tile_res)
    renderer.set_tile((0.0, 0.0, params.surface.tile_size, params.surface.tile_size))
    renderer.load_spectrum(spectrum)
    splatter = PhotonSplatter(gl, renderer)
    try:
        renderer.render_frame(frame, grid, light)  # compile outside the timing
        splatter.splat(PHOTONS[0], grid, light)
        exact_s, exact = _median_seconds(lambda: renderer.render_frame(frame, grid, light),
                                         max(runs, 5))
        rows = []
        for photons in PHOTONS:
            # The surface of this frame is in the renderer's buffer from render_frame.
            seconds, image = _median_seconds(lambda p=photons: splatter.splat(p, grid, light),
                                             runs)
            error = float(np.abs(image - exact).sum() / np.abs(exact).sum())
            rows.append({"photons": photons, "rel_l1": error, "seconds": seconds})
    finally:
        splatter.release()
        renderer.release()
    within = [r for r in rows if r["rel_l1"] <= TARGET_ERROR]
    return {"exact_seconds": exact_s, "map": [grid.rows, grid.cols], "rows": rows,
            "equal_error": within[0] if within else None,
            "speedup": within[0]["seconds"] / exact_s if within else None}


def main(argv: list[str] | None = None) -> int:
    """Print the table."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks.photons", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=3, help="repeats per timing (median)")
    args = parser.parse_args(argv)
    result = compare(create_context(), BakeParams(surface=SurfaceParams(depth=2.0)),
                     runs=args.runs)
    print(f"map {result['map'][1]}x{result['map'][0]}; exact map "
          f"{result['exact_seconds'] * 1000:.1f} ms (GPU evaluation + coverage pass)")
    print(f"  {'photons':>10}  {'rel L1':>8}  {'seconds':>8}")
    for row in result["rows"]:
        print(f"  {row['photons']:>10}  {row['rel_l1']:>8.4f}  {row['seconds']:>8.3f}")
    hit = result["equal_error"]
    if hit is None:
        print(f"no photon count reached {TARGET_ERROR:.0%} relative L1")
    else:
        print(f"{hit['photons']} photons reach {TARGET_ERROR:.0%}: {hit['seconds']:.3f} s, "
              f"{result['speedup']:.0f}x the exact map's time")
    return 0


if __name__ == "__main__":
    sys.exit(main())
