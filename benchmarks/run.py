"""Benchmarks: the bake against this machine's raster floor, the CPU reference, the
pool's compositing, peak memory and scaling.  See BENCHMARKS.md for what each
figure means and what limits it.

    .venv/bin/python -m benchmarks.run [--quick] [--json FILE]

Every time is the median of several runs (``runs`` in the output); throughput
counts refracted triangles (2 N^2 per tile, frame and channel).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import moderngl
import numpy as np

from caustics.bake.maps import tile_grid
from caustics.bake.run import bake
from caustics.formats.bake import load_bake
from caustics.gl import info as glinfo
from caustics.gl import shaders
from caustics.gl.accumulate import Accumulator
from caustics.gl.context import GL, create_context
from caustics.light import optics
from caustics.model.params import BakeParams
from caustics.model.reference import reference_map
from caustics.pool.floor import DirectFloor, MappedFloor
from caustics.pool.make import PoolOptions, lay_cells, reach
from caustics.transport.refraction import CausticRenderer, MapGrid
from caustics.transport.walls import WallRenderer
from caustics.water.surface import (
    SurfaceParams,
    SurfaceSynthesizer,
    TiledSurface,
    grid_triangles,
    vertex_xy,
)

from .coverage import PulledRenderer, boxes_of, quad_indices

DEFAULT = BakeParams(surface=SurfaceParams(depth=2.0))  # `caustics bake --depth 2.0`
# The same bake with the paper's 17 tiles (one shared corner block): the tile set
# the bake had before the variants, kept for the comparison.
SHARED = replace(DEFAULT, surface=replace(DEFAULT.surface, corners="shared"))
FLOOR_TILES = (0, 5, 16)          # a sample of tiles for the raster floor
POOL_SIZE = (8, 5)
REPO = Path(__file__).resolve().parents[1]
GLSL = REPO / "benchmarks" / "glsl"  # shaders of the benchmarks only, not shipped


@dataclass(frozen=True)
class Mode:
    """How much to measure: repeats of each timing and the sizes of the slow items."""

    name: str
    runs: int                     # repeats of whole bakes (median reported)
    pool_frames: int              # pool frames timed per path
    scale_frames: int             # frames per tile in the scaling sweep
    large: BakeParams             # the large bake of the memory item (one tile)
    growth_frames: tuple[int, ...]  # frames of its memory-growth sweep (one tile)


QUICK = Mode("quick", runs=3, pool_frames=4, scale_frames=9,
             large=BakeParams(surface=SurfaceParams(tile_res=128, frames=64, depth=2.0),
                              map_res=256),
             growth_frames=(16, 32, 64))
FULL = Mode("full", runs=5, pool_frames=16, scale_frames=32,
            large=BakeParams(surface=SurfaceParams(tile_res=256, frames=128, depth=2.0),
                             map_res=512),
            growth_frames=(32, 64, 128))


def median_time(fn: Callable[[], object], runs: int) -> float:
    """Median wall time of ``runs`` calls of ``fn`` (seconds)."""
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def triangles(params: BakeParams, tiles: int) -> int:
    """Refracted triangles a bake of ``tiles`` tiles draws (all frames and channels)."""
    n = params.surface.tile_res
    return tiles * params.surface.frames * 2 * n * n * params.channels


def machine(gl: GL) -> dict[str, object]:
    """CPU model and count, OS and the GL renderer the numbers come from."""
    cpuinfo = Path("/proc/cpuinfo").read_text() if Path("/proc/cpuinfo").is_file() else ""
    model = next((line.split(":", 1)[1].strip() for line in cpuinfo.splitlines()
                  if line.startswith("model name")), platform.processor())
    return {"cpu": model, "cores": os.cpu_count(), "os": platform.platform(),
            "python": platform.python_version(), "numpy": np.__version__,
            "gpu": "none (no GPU machine lent to this task)", **glinfo.describe(gl)}


# --- 1. raster floor and end-to-end bake ------------------------------------------


class RasterFloor:
    """The refracted triangles themselves, pre-projected on the CPU and drawn with a
    pass-through shader and ONE, ONE float blending: the least GL work that puts the
    same triangles, of the same size, into the same maps."""

    def __init__(self, gl: GL, params: BakeParams) -> None:
        self.ctx, n = gl.ctx, params.surface.tile_res
        self.prog = shaders.program(self.ctx, GLSL / "floor.vert", GLSL / "floor.frag")
        self.vbo = self.ctx.buffer(reserve=(n + 1) ** 2 * 8)
        self.ibo = self.ctx.buffer(grid_triangles(n, n).tobytes())
        self.vao = self.ctx.vertex_array(self.prog, [(self.vbo, "2f", "in_floor")],
                                         index_buffer=self.ibo, index_element_size=4)
        self.targets = Accumulator(self.ctx, "map", "lower --map-res")

    def draw(self, floor_px: np.ndarray, grid: MapGrid) -> np.ndarray:
        """Upload one frame's floor points (map pixels), draw, read back (as the bake)."""
        self.vbo.write(floor_px.tobytes())
        shaders.set_uniforms(self.prog, {"u_map_pixels": (grid.cols, grid.rows)})
        return self.targets.accumulate(grid.rows, grid.cols, 1,
                                       lambda: self.vao.render(moderngl.TRIANGLES))

    def release(self) -> None:
        """Free the GL objects."""
        for obj in (self.targets, self.vao, self.ibo, self.vbo, self.prog):
            obj.release()


def floor_frames(params: BakeParams, tiles: tuple[int, ...]
                 ) -> list[tuple[np.ndarray, MapGrid]]:
    """Every frame of ``tiles`` refracted on the CPU: floor points in map pixels."""
    synth, light = SurfaceSynthesizer(params.rendered_surface), params.optics()
    n, size = params.surface.tile_res, params.surface.tile_size
    xy = vertex_xy((0.0, 0.0, size, size), n)
    out = []
    for tile in tiles:
        spectrum = synth.spectrum(tile)
        grid, _, _ = tile_grid(params, spectrum)
        for f in range(params.surface.frames):
            surf = spectrum.frame(f)
            hits, _ = optics.floor_hits(xy, surf["height"], surf["grad_x"], surf["grad_y"],
                                        light.sun, light.ior[0], params.depth)
            px = np.stack([hits[..., 0] - grid.x0, grid.y1 - hits[..., 1]], -1)
            out.append(((px / grid.pixel_size).astype("f4"), grid))
    return out


def raster_floor(gl: GL, params: BakeParams, runs: int) -> dict[str, float]:
    """Triangles per second of the floor draw over FLOOR_TILES' frames (median of runs)."""
    frames = floor_frames(params, FLOOR_TILES)
    floor = RasterFloor(gl, params)
    try:
        floor.draw(*frames[0])  # compile and allocate outside the timing
        seconds = median_time(lambda: [floor.draw(px, grid) for px, grid in frames], runs)
    finally:
        floor.release()
    count = triangles(params, len(FLOOR_TILES))
    return {"triangles": count, "seconds": seconds, "triangles_per_s": count / seconds}


def bake_end_to_end(gl: GL, params: BakeParams, runs: int, jobs: int = 1,
                    keep: Path | None = None) -> dict[str, float]:
    """Median seconds of whole bakes into fresh folders (the last one kept in ``keep``)."""
    def once() -> None:
        with tempfile.TemporaryDirectory() as tmp:
            bake(gl, params, Path(tmp), jobs=jobs)

    seconds = median_time(once, runs)
    if keep is not None:
        bake(gl, params, keep, jobs=jobs)
    count = triangles(params, len(params.tiles))
    return {"triangles": count, "seconds": seconds, "triangles_per_s": count / seconds}


# --- 2. GL against the CPU reference ---------------------------------------------


def gl_vs_reference(gl: GL, params: BakeParams, frames: int = 3) -> dict[str, float]:
    """One tile's first frames refracted by the GL pass and by the numpy reference."""
    spectrum = SurfaceSynthesizer(params.rendered_surface).spectrum(0)
    grid, _, _ = tile_grid(params, spectrum)
    size, light = params.surface.tile_size, params.optics()
    renderer = CausticRenderer(gl, params.surface.tile_res)
    renderer.set_tile((0.0, 0.0, size, size))
    surfaces = [spectrum.frame(f) for f in range(frames)]
    inputs = [tuple(s[k].astype("f4") for k in ("height", "grad_x", "grad_y")) for s in surfaces]
    try:
        renderer.render(*inputs[0], grid, light)  # compile outside the timing
        gl_s = median_time(lambda: [renderer.render(*i, grid, light) for i in inputs], 3)
        gpu = [renderer.render(*i, grid, light) for i in inputs]
    finally:
        renderer.release()

    def cpu() -> list[np.ndarray]:
        return [reference_map(*i, (0.0, 0.0, size, size), grid.rect, (grid.rows, grid.cols),
                              depth=params.depth, ior=light.ior[0], sun=light.sun).irradiance
                for i in inputs]

    cpu_s = median_time(cpu, 1 if frames > 1 else 3)
    ref = cpu()
    rel_l1 = max(float(np.abs(g - r).sum() / np.abs(r).sum()) for g, r in zip(gpu, ref,
                                                                              strict=True))
    return {"frames": frames, "gl_s_per_frame": gl_s / frames,
            "cpu_s_per_frame": cpu_s / frames, "speedup": cpu_s / gl_s, "rel_l1": rel_l1}


# --- 2b. the coverage pass against its floor ---------------------------------------


class BoxFloor(RasterFloor):
    """The coverage floor: the pixel bounding boxes the bake's geometry shader emits
    (pre-computed, :func:`benchmarks.coverage.pixel_boxes`) drawn as plain quads with
    the raster floor's trivial shaders and the same ONE, ONE float blending."""

    def __init__(self, gl: GL, params: BakeParams) -> None:
        super().__init__(gl, params)
        quads = 2 * params.surface.tile_res ** 2
        for obj in (self.vao, self.ibo, self.vbo):
            obj.release()
        self.vbo = self.ctx.buffer(reserve=quads * 4 * 8)
        self.ibo = self.ctx.buffer(quad_indices(quads).tobytes())
        self.vao = self.ctx.vertex_array(self.prog, [(self.vbo, "2f", "in_floor")],
                                         index_buffer=self.ibo, index_element_size=4)


def measure_coverage(gl: GL, params: BakeParams, tiles: tuple[int, ...], frames: int,
                     runs: int) -> dict[str, object]:
    """Seconds per frame (medians over ``runs`` interleaved repeats of ``frames`` frames
    of each of ``tiles``) of the bake's pass with the geometry shader, the same pass by
    vertex pulling (instanced and indexed), and the coverage floor."""
    synth, light, n = SurfaceSynthesizer(params.rendered_surface), params.optics(), \
        params.surface.tile_res
    work = []
    for tile in tiles:
        spectrum = synth.spectrum(tile)
        grid, _, _ = tile_grid(params, spectrum)
        work.append((spectrum, grid, [boxes_of(params, spectrum, grid, f)
                                      for f in range(frames)]))
    passes = {"geometry_shader": CausticRenderer(gl, n), "pulled_instanced": PulledRenderer(gl, n),
              "pulled_indexed": PulledRenderer(gl, n, instanced=False)}
    floor = BoxFloor(gl, params)
    times: dict[str, list[float]] = {name: [] for name in [*passes, "coverage_floor"]}
    try:
        for renderer in passes.values():
            renderer.set_tile((0.0, 0.0, params.surface.tile_size, params.surface.tile_size))

        def run_pass(renderer: CausticRenderer) -> list[np.ndarray]:
            out = []
            for spectrum, grid, _ in work:
                renderer.load_spectrum(spectrum)
                out += [renderer.render_frame(f, grid, light) for f in range(frames)]
            return out

        def run_floor() -> None:
            for _, grid, boxes in work:
                for b in boxes:
                    floor.draw(b, grid)

        maps = {name: run_pass(r) for name, r in passes.items()}  # compile, and compare
        run_floor()
        for _ in range(runs):
            for name, renderer in passes.items():
                times[name].append(median_time(lambda r=renderer: run_pass(r), 1))
            times["coverage_floor"].append(median_time(run_floor, 1))
    finally:
        floor.release()
        for renderer in passes.values():
            renderer.release()
    count = len(tiles) * frames
    out: dict[str, object] = {name: statistics.median(t) / count for name, t in times.items()}
    out["ratio_to_coverage_floor"] = out["coverage_floor"] / out["geometry_shader"]
    out["max_rel_diff_pulled"] = max(
        float(np.abs(a - b).max() / np.abs(a).max()) for name in passes if name != "geometry_shader"
        for a, b in zip(maps["geometry_shader"], maps[name], strict=True))
    out["frames"] = count
    return out


# --- 3. the pool: composite against direct ----------------------------------------


def pool_composite_vs_direct(gl: GL, bake_dir: Path, frames: int) -> dict[str, float]:
    """Per-frame seconds of an 8x5 pool's floor, composited from maps (the mapping
    shader, :class:`MappedFloor`) and refracted whole."""
    bake_ = load_bake(bake_dir)
    _, cells = lay_cells(PoolOptions(size=POOL_SIZE), bake_.variants)
    selected = list(range(frames))
    composite = MappedFloor(gl, bake_, cells, (0, 0))
    water = TiledSurface(bake_.params.rendered_surface, cells)
    direct = DirectFloor(gl, bake_, cells, water)
    p, n = bake_.params, bake_.params.surface.tile_res
    walls = WallRenderer(gl, (POOL_SIZE[1] * n, POOL_SIZE[0] * n), p.surface.tile_size / n,
                         p.map_res / n, reach(bake_))
    def whole(floor: MappedFloor | DirectFloor, frame: int) -> np.ndarray:
        floor.frame(frame)
        return floor.window(0, 0, *cells.shape)

    paths = {"composite": lambda f: whole(composite, f), "direct": lambda f: whole(direct, f),
             "walls": lambda f: walls.render(water.frame(f), p.optics())}
    try:
        times: dict[str, list[float]] = {name: [] for name in paths}
        images: dict[str, list] = {name: [] for name in paths}
        for path in paths.values():
            path(0)  # compile and allocate outside the timing
        for f in selected:
            water.frame(f)  # assembled once per frame, for direct and walls alike
            for name, path in paths.items():
                start = time.perf_counter()
                images[name].append(path(f))
                times[name].append(time.perf_counter() - start)
    finally:
        composite.release()
        direct.release()
        walls.release()
    c, d, w = (statistics.median(times[k]) for k in ("composite", "direct", "walls"))
    rel_l1 = max(float(np.abs(a - b).sum() / np.abs(b).sum())
                 for a, b in zip(images["composite"], images["direct"], strict=True))
    return {"frames": frames, "composite_s_per_frame": c, "direct_s_per_frame": d,
            "walls_s_per_frame": w, "speedup": d / c, "rel_l1_composite_vs_direct": rel_l1}


# --- 4. peak memory ----------------------------------------------------------------


def peak_memory(params: BakeParams, tiles: list[int] | None) -> dict[str, float]:
    """Peak resident memory of a fresh process baking ``tiles`` (None = whole bake)."""
    spec = json.dumps({"params": params.to_dict(), "tiles": tiles})
    done = subprocess.run([sys.executable, "-m", "benchmarks.peak", spec], cwd=REPO,
                          capture_output=True, text=True, check=True)
    return json.loads(done.stdout)


def memory(mode: Mode) -> dict[str, object]:
    """Baseline, default bake, and one large tile against its frame count."""
    large = mode.large
    growth = {frames: peak_memory(replace(large, surface=replace(large.surface, frames=frames)),
                                  [0])["peak_rss_mib"] for frames in mode.growth_frames}
    return {"baseline_mib": peak_memory(DEFAULT, [])["peak_rss_mib"],
            "default_bake_mib": peak_memory(DEFAULT, None)["peak_rss_mib"],
            "shared_bake_mib": peak_memory(SHARED, None)["peak_rss_mib"],
            "large_tile_res": large.surface.tile_res, "large_map_res": large.map_res,
            "large_mib_by_frames": growth}


# --- 5. scaling --------------------------------------------------------------------


def tile_throughput(gl: GL, params: BakeParams, runs: int) -> float:
    """Triangles per second of baking tile 0 end to end (synthesis, GL, EXR)."""
    def once() -> None:
        with tempfile.TemporaryDirectory() as tmp:
            bake(gl, params, Path(tmp), tiles=(0,))

    return triangles(params, 1) / median_time(once, runs)


def scaling(gl: GL, mode: Mode) -> dict[str, object]:
    """Throughput against surface grid and map size (one tile), and against --jobs."""
    base = replace(DEFAULT, surface=replace(DEFAULT.surface, frames=mode.scale_frames))
    # kernel_half_width=None: re-derive the default K = N/4 for each grid size.
    by_grid = {n: tile_throughput(gl, replace(base, surface=replace(
        base.surface, tile_res=n, kernel_half_width=None)), mode.runs) for n in (64, 128, 256)}
    by_map = {m: tile_throughput(gl, replace(base, map_res=m), mode.runs)
              for m in (128, 256, 512)}
    by_jobs = {jobs: bake_end_to_end(gl, DEFAULT, 1 if mode.name == "quick" else 3,
                                     jobs=jobs)["triangles_per_s"] for jobs in (1, 2, 4)}
    return {"frames": mode.scale_frames, "triangles_per_s_by_tile_res": by_grid,
            "triangles_per_s_by_map_res": by_map, "triangles_per_s_by_jobs": by_jobs}


# --- the table ---------------------------------------------------------------------


def measure(gl: GL, mode: Mode) -> dict[str, object]:
    """Every item, in order; the default bake is kept for the pool item."""
    results: dict[str, object] = {"mode": mode.name, "runs": mode.runs,
                                  "machine": machine(gl)}
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        floor = raster_floor(gl, DEFAULT, mode.runs)
        e2e = bake_end_to_end(gl, DEFAULT, mode.runs, keep=Path(tmp))
        shared = bake_end_to_end(gl, SHARED, mode.runs)
        results["raster_floor"] = floor
        results["bake"] = {**e2e, "ratio_to_floor": e2e["triangles_per_s"]
                           / floor["triangles_per_s"]}
        results["shared_bake"] = {**shared, "variants_over_shared": e2e["seconds"]
                                  / shared["seconds"]}
        results["reference"] = gl_vs_reference(gl, DEFAULT)
        # The GL pass against the same pixel boxes drawn with trivial shaders.
        results["coverage"] = measure_coverage(gl, DEFAULT, FLOOR_TILES, mode.scale_frames,
                                               mode.runs)
        results["pool"] = pool_composite_vs_direct(gl, Path(tmp), mode.pool_frames)
    # End to end against the GL pass alone (per map: GPU evaluation, refraction, read-back).
    per_map = results["bake"]["seconds"] / (len(DEFAULT.tiles) * DEFAULT.surface.frames)
    results["bake"]["ratio_to_gl_pass"] = results["coverage"]["geometry_shader"] / per_map
    results["memory"] = memory(mode)
    results["scaling"] = scaling(gl, mode)
    results["seconds"] = time.perf_counter() - start
    return results


def rows(r: dict) -> list[tuple[str, str]]:
    """The table: (figure, value) pairs."""
    mem, sc, ref, pool = r["memory"], r["scaling"], r["reference"], r["pool"]
    cov = r["coverage"]
    out = [
        ("raster floor (triangles/s)", f"{r['raster_floor']['triangles_per_s']:.3g}"),
        ("bake end to end (triangles/s)", f"{r['bake']['triangles_per_s']:.3g}"),
        ("bake / floor", f"{r['bake']['ratio_to_floor']:.2f}"),
        ("bake / GL pass alone (throughput)", f"{r['bake']['ratio_to_gl_pass']:.2f}"),
        ("default bake (s)", f"{r['bake']['seconds']:.2f}"),
        ("17-tile bake, --corners shared (s)", f"{r['shared_bake']['seconds']:.2f}"),
        ("default bake / 17-tile bake (time)",
         f"{r['shared_bake']['variants_over_shared']:.2f}"),
        ("GL pass (s/frame)", f"{ref['gl_s_per_frame']:.4f}"),
        ("CPU reference (s/frame)", f"{ref['cpu_s_per_frame']:.3f}"),
        ("GL speed-up over CPU reference", f"{ref['speedup']:.0f}x"),
        ("GL vs CPU reference (rel L1)", f"{ref['rel_l1']:.2e}"),
        ("GL pass, geometry shader (s/frame)", f"{cov['geometry_shader']:.4f}"),
        ("GL pass, vertex pulling instanced / indexed (s/frame)",
         f"{cov['pulled_instanced']:.4f} / {cov['pulled_indexed']:.4f}"),
        ("coverage floor (s/frame)", f"{cov['coverage_floor']:.4f}"),
        ("GL pass / coverage floor", f"{cov['ratio_to_coverage_floor']:.2f}"),
        (f"pool {POOL_SIZE[0]}x{POOL_SIZE[1]} composite (s/frame)",
         f"{pool['composite_s_per_frame']:.4f}"),
        (f"pool {POOL_SIZE[0]}x{POOL_SIZE[1]} direct (s/frame)",
         f"{pool['direct_s_per_frame']:.4f}"),
        ("composite speed-up over direct", f"{pool['speedup']:.1f}x"),
        (f"pool {POOL_SIZE[0]}x{POOL_SIZE[1]} four walls (s/frame)",
         f"{pool['walls_s_per_frame']:.4f}"),
        ("composite vs direct (rel L1)", f"{pool['rel_l1_composite_vs_direct']:.2e}"),
        ("peak memory: GL context only (MiB)", f"{mem['baseline_mib']:.0f}"),
        ("peak memory: default bake (MiB)", f"{mem['default_bake_mib']:.0f}"),
        ("peak memory: 17-tile bake (MiB)", f"{mem['shared_bake_mib']:.0f}"),
    ]
    out += [(f"peak memory: 1 tile, N={mem['large_tile_res']}, map {mem['large_map_res']}, "
             f"T={t} (MiB)", f"{v:.0f}") for t, v in mem["large_mib_by_frames"].items()]
    out += [(f"tile throughput, N={n} (triangles/s)", f"{v:.3g}")
            for n, v in sc["triangles_per_s_by_tile_res"].items()]
    out += [(f"tile throughput, map_res {m} (triangles/s)", f"{v:.3g}")
            for m, v in sc["triangles_per_s_by_map_res"].items()]
    out += [(f"bake throughput, --jobs {j} (triangles/s)", f"{v:.3g}")
            for j, v in sc["triangles_per_s_by_jobs"].items()]
    return out


def print_table(r: dict) -> None:
    """The machine, then one line per figure."""
    m = r["machine"]
    print(f"{m['cpu']}, {m['cores']} cores; {m['renderer']} ({m['gl_version']}); "
          f"{r['mode']} mode, medians of {r['runs']} runs, {r['seconds']:.0f} s")
    table = rows(r)
    width = max(len(name) for name, _ in table)
    for name, value in table:
        print(f"  {name:<{width}}  {value:>10}")


def main(argv: list[str] | None = None) -> int:
    """Measure, print the table, write the JSON."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks.run", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--quick", action="store_true",
                        help="fewer runs and smaller sizes (about 3 minutes)")
    parser.add_argument("--json", type=Path, default=REPO / "benchmarks" / "results.json",
                        help="where to write the results (default benchmarks/results.json)")
    args = parser.parse_args(argv)
    results = measure(create_context(), QUICK if args.quick else FULL)
    print_table(results)
    args.json.write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
