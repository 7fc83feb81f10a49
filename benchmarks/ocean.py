"""The ocean render (Stam 1997, Fig. 9's 3600 tiles): its frame time with level of
detail, with the full mesh and from an older tree, and its memory against its tiles.

    .venv/bin/python -m benchmarks.ocean [--bake DIR] [--runs 2] [--frames 3]
                                         [--old DIR | --old-rev REV]
                                         [--parts frame,cpu,memory,shallow]

1. **frame**: the README's view (``caustics render ocean --bake DIR``: 640x360,
   60x60 tiles, the default camera and light) rendered by a child process per
   run, ``--frames`` frames each, no video: with level of detail (``--lod on``,
   the default), with every tile the full mesh (``--lod off``) and by the old
   tree (``--old``: a folder holding an older ``caustics`` package; by default
   ``--old-rev``, :data:`OLD_REV`, the last commit before level of detail, made
   so by ``git archive``), all from this venv.  A frame's seconds are the time
   between two frames' progress (after the first, so neither the water's
   spectra nor the GL set-up count): medians over every such frame of every run,
   and their ratios to the old tree's.  The last runs' frame 0 are compared: the
   LOD picture's PSNR (sRGB at the full mesh's exposure) against ``--lod off``'s,
   and whether ``--lod off``'s is the old tree's, bit for bit.
2. **cpu**: where a LOD frame's time goes, in this process: the water's layers
   (numpy), the level of detail's choice (numpy), the GL render (mipmaps, draws,
   read-back), the exposure and writing the EXR and PNG; medians of ``--frames``.
3. **memory**: one frame of 6x6, 30x30 and 60x60 tiles of a small bake, each in
   a fresh process: peak RSS, the GL buffers' and textures' bytes (all, and
   without the cells' textures) and the seconds, with their ratios to 36 tiles.
4. **shallow**: the README's view's frame with and without ``--shallow`` (the sand
   floor lit by the caustics lookup; the bake's sun), timed as part 1, side by
   side, and the deep frame's look: the share of its PNG's pixels clipped (any
   channel 255) and its water's peak over its median in linear light.

Without ``--bake`` it bakes the 8-frame default bake (about 2 minutes) for parts 1
and 2, and part 3 a small bake (N = 32, 8 frames), into a temporary folder.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.peak import peak_rss_mib
from benchmarks.pool import load, make_bake, old_tree
from caustics import formats
from caustics.bake.run import bake
from caustics.formats import render as render_format
from caustics.formats.bake import load_bake
from caustics.formats.render import RENDER
from caustics.gl.context import create_context
from caustics.io import exr, tone
from caustics.model.params import BakeParams, water_spectra
from caustics.scenes import ocean
from caustics.scenes.camera import Camera
from caustics.scenes.ocean import OceanOptions, render_ocean
from caustics.scenes.sea import exposure_for, slope_variance
from caustics.water.surface import SurfaceParams
from caustics.water.waves import WaterParams

REPO = Path(__file__).resolve().parents[1]
OLD_REV = "7e7cb47"   # the ocean before level of detail: every tile the full mesh
SIDES = (6, 30, 60)   # tiles a side: 36, 900 and 3600 tiles
SMALL = BakeParams(surface=SurfaceParams(
    tile_res=32, frames=8, depth=2.0, water=WaterParams(min_wavelength=0.1, loop_seconds=1.0)),
    map_res=32)
MODES = ("old", "off", "lod")
# One run of the README's view, by whichever tree is first on the path: the only API
# it uses (render_ocean, its options and progress) is the same in the old tree.
FRAME_CHILD = """
import json, sys, time
from pathlib import Path
import caustics
from caustics.formats.bake import load_bake
from caustics.gl.context import create_context
from caustics.scenes.ocean import OceanOptions, render_ocean
bake_dir, mode, frames, out = sys.argv[1], sys.argv[2], int(sys.argv[3]), Path(sys.argv[4])
stamps = []
def progress(done, total, what):
    if what == "ocean":
        stamps.append(time.perf_counter())
baked = load_bake(bake_dir)
extra = {} if mode == "old" else {"lod": mode != "off"}
if mode == "shallow":
    extra.update(shallow=True, sun=(baked.params.sun_elevation, baked.params.sun_azimuth))
options = OceanOptions(frames=list(range(frames)), video=False, **extra)
render_ocean(create_context(), baked, out, options, progress)
print(json.dumps({"package": caustics.__file__,
                  "seconds": [b - a for a, b in zip(stamps, stamps[1:])]}))
"""


def frame_runs(bake_dir: Path, old: Path | None, root: Path, runs: int, frames: int,
               modes: tuple[str, ...] = MODES) -> dict:
    """Parts 1 and 4: per mode, every frame's seconds of every run (the modes
    interleaved, so the machine's load falls on each alike); the last run's folders
    in ``root``."""
    seconds: dict[str, list[float]] = {mode: [] for mode in modes}
    for run in range(runs):
        for mode in modes:
            out = root / f"ocean-{mode}"
            shutil.rmtree(out, ignore_errors=True)
            tree = old if mode == "old" else REPO
            result = subprocess.run(
                [sys.executable, "-c", FRAME_CHILD, str(bake_dir), mode, str(frames), str(out)],
                check=True, capture_output=True, text=True, cwd=tempfile.gettempdir(),
                env={**os.environ, "PYTHONPATH": str(tree)})
            reply = json.loads(result.stdout)
            if not Path(reply["package"]).resolve().is_relative_to(Path(tree).resolve()):
                raise SystemExit(f"the {mode} run imported {reply['package']}, not {tree}")
            seconds[mode] += reply["seconds"]
            print(f"  run {run + 1} {mode}: "
                  f"{' '.join(f'{s:.2f}' for s in reply['seconds'])} s a frame", flush=True)
    return seconds


def _picture(folder: Path) -> np.ndarray:
    """Frame 0's linear picture of a render folder."""
    planes, _ = exr.read_exr(folder / "frame.0000.exr")
    return np.stack([planes[c] for c in "RGB"], axis=-1)


def compare_pictures(root: Path) -> dict:
    """Part 1's pictures: the LOD picture's PSNR (dB, sRGB at the full mesh's exposure)
    against --lod off's, and whether --lod off's is the old tree's bit for bit."""
    full, lod, old = (_picture(root / f"ocean-{mode}") for mode in ("off", "lod", "old"))
    level = formats.read_typed(root / "ocean-off", RENDER).exposure
    full_srgb, lod_srgb = (tone.to_png_array(tone.tonemap(p, level), 8).astype(float)
                           for p in (full, lod))
    mse = float(np.mean((lod_srgb - full_srgb) ** 2))
    manifest = formats.read_typed(root / "ocean-lod", RENDER)
    return {"psnr": 10 * np.log10(255.0**2 / mse) if mse else float("inf"),
            "off_is_old": bool(np.array_equal(full, old)),
            "triangles": manifest.ocean.lod.triangles[0],
            "full_triangles": formats.read_typed(
                root / "ocean-off", RENDER).ocean.lod.triangles[0]}


def print_frames(seconds: dict, pictures: dict, runs: int) -> None:
    """Part 1's table."""
    medians = {mode: statistics.median(values) for mode, values in seconds.items()}
    print(f"\n1. one ocean frame at the README's view (640x360, 60x60 tiles of the bake), "
          f"medians of {len(seconds['lod'])} frames of {runs} runs ({load()} at the end)")
    print(f"  {'':<34}{'s a frame':>10}{'/ old':>8}")
    for mode, name in (("old", f"old tree ({OLD_REV})"), ("off", "--lod off (full mesh)"),
                       ("lod", "--lod on (level of detail)")):
        print(f"  {name:<34}{medians[mode]:10.2f}{medians[mode] / medians['old']:8.3f}")
    print(f"  frame 0: LOD PSNR {pictures['psnr']:.1f} dB against --lod off, "
          f"{pictures['triangles']} of {pictures['full_triangles']} triangles; --lod off "
          f"{'is' if pictures['off_is_old'] else 'is NOT'} the old tree's picture bit for bit",
          flush=True)


def cpu_split(bake_dir: Path, frames: int) -> dict:
    """Part 2: seconds of each stage of a LOD frame at the README's view, per frame."""
    loaded = load_bake(bake_dir)
    options = OceanOptions(video=False)
    surface = loaded.params.rendered_surface
    camera = ocean.default_camera(options.tiles, surface.tile_size)
    cells = ocean.lay_cells(options.tiles, options.seed, loaded)
    spectra = water_spectra(loaded.params, None)
    look = ocean.sea_uniforms(options, loaded.params.viewing_ior)
    sea = ocean.OceanRenderer(create_context(), cells, surface.tile_res, surface.tile_size,
                              len(loaded.params.tiles), options.size)
    stages: dict[str, list[float]] = {}

    def timed(name, work, *args):
        start = time.perf_counter()
        value = work(*args)
        stages.setdefault(name, []).append(time.perf_counter() - start)
        return value

    with tempfile.TemporaryDirectory() as tmp:
        for frame in range(frames):
            layers = timed("water layers (numpy)", ocean.water_layers, spectra, frame)
            picture = timed("render (LOD, GL draws, read-back)", sea.render, layers, camera,
                            look)
            timed("  of which level errors (numpy)", ocean.level_errors, layers[..., 3],
                  sea.steps)
            level = timed("exposure", exposure_for, options.sun[0], slope_variance(layers),
                          loaded.params.viewing_ior)
            timed("EXR and PNG", render_format.write_frame, Path(tmp), frame, picture, level)
    sea.release()
    return {name: statistics.median(values) for name, values in stages.items()}


def print_cpu(stages: dict, frames: int) -> None:
    """Part 2's table."""
    print(f"\n2. where a LOD frame's time goes, this tree in this process (medians of "
          f"{frames} frames, {load()} at the end)")
    for name, seconds in stages.items():
        print(f"  {name:<40}{seconds:8.3f} s", flush=True)


def look(root: Path) -> dict:
    """Part 4's look of the deep frame 0 (``root``/ocean-lod): the share of its PNG's
    pixels clipped, and its water's peak over its median (linear, largest channel)."""
    folder = root / "ocean-lod"
    manifest = formats.read_typed(folder, RENDER)
    picture = _picture(folder)
    srgb = tone.to_png_array(tone.tonemap(picture, manifest.exposure), 8)
    camera = Camera(manifest.camera.eye, manifest.camera.target, manifest.camera.fov_deg)
    height, width = picture.shape[:2]
    y, x = np.mgrid[0:height, 0:width]
    water = picture.max(-1)[camera.ray(x, y, width, height)[1][..., 2] < 0]
    return {"clipped": float((srgb == 255).any(-1).mean()), "exposure": manifest.exposure,
            "glint": float(water.max() / np.median(water))}


def print_shallow(seconds: dict, looks: dict, runs: int) -> None:
    """Part 4's table."""
    medians = {mode: statistics.median(values) for mode, values in seconds.items()}
    print(f"\n4. one ocean frame at the README's view with and without --shallow, medians "
          f"of {len(seconds['lod'])} frames of {runs} runs ({load()} at the end)")
    print(f"  {'':<34}{'s a frame':>10}{'/ deep':>8}")
    for mode, name in (("lod", "deep water (the default)"), ("shallow", "--shallow")):
        print(f"  {name:<34}{medians[mode]:10.2f}{medians[mode] / medians['lod']:8.3f}")
    print(f"  the deep frame 0 at exposure {looks['exposure']:.3f}: "
          f"{100 * looks['clipped']:.2f} % of its pixels clipped, its glint's peak "
          f"{looks['glint']:.0f} times the water's median", flush=True)


def child(bake_dir: str, side: int) -> dict:
    """Part 3: one frame of a side x side ocean from ``bake_dir``: peak memory, GPU
    bytes, time."""
    gl = create_context()
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        manifest = render_ocean(gl, load_bake(bake_dir), Path(tmp) / "ocean",
                                OceanOptions(tiles=(side, side), frames=[0], video=False))
    gpu = manifest.ocean.gpu_bytes
    return {"seconds": time.perf_counter() - start, "peak_rss_mib": peak_rss_mib(),
            "gpu_mib": sum(gpu.values()) / 2**20,
            "gpu_mib_without_cells": (sum(gpu.values()) - gpu["cells"]) / 2**20,
            "draw_calls": manifest.ocean.draw_calls, "instances": manifest.ocean.instances}


def measure(bake_dir: str, side: int, runs: int) -> dict:
    """Medians of ``runs`` child processes."""
    results = [json.loads(subprocess.run(
        [sys.executable, "-m", "benchmarks.ocean", "--child", bake_dir, str(side)],
        check=True, capture_output=True, text=True).stdout) for _ in range(runs)]
    return {key: statistics.median(r[key] for r in results) for key in results[0]}


def table(rows: dict[int, dict]) -> str:
    """Part 3's results as a text table, ratios to the smallest ocean."""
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


def main(argv: list[str] | None = None) -> int:
    """Measure and print the tables."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks.ocean", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--bake", type=Path, help="a bake folder (default: one made first)")
    parser.add_argument("--runs", type=int, default=2, help="runs per mode or size (median)")
    parser.add_argument("--frames", type=int, default=3,
                        help="frames a run of parts 1 and 2 (part 1 times all but the first)")
    parser.add_argument("--old", type=Path, help="a folder holding the old caustics package")
    parser.add_argument("--old-rev", default=OLD_REV,
                        help=f"the commit to compare with, without --old (default {OLD_REV})")
    parser.add_argument("--parts", default="frame,cpu",
                        help="frame, cpu, memory and/or shallow")
    parser.add_argument("--child", nargs=2, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.frames < 2:
        parser.error("--frames must be 2 or more: a frame is timed from the one before")
    if args.child:
        print(json.dumps(child(args.child[0], int(args.child[1]))))
        return 0
    parts = set(args.parts.split(","))
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        print(f"{os.cpu_count()} cores, {load()}", flush=True)
        if parts & {"frame", "cpu", "shallow"}:
            bake_dir = args.bake or make_bake(root)
        if parts & {"frame", "cpu"}:
            if "frame" in parts:
                seconds = frame_runs(bake_dir, args.old or old_tree(root, args.old_rev), root,
                                     args.runs, args.frames)
                print_frames(seconds, compare_pictures(root), args.runs)
            if "cpu" in parts:
                print_cpu(cpu_split(bake_dir, args.frames), args.frames)
        if "shallow" in parts:
            seconds = frame_runs(bake_dir, None, root, args.runs, args.frames,
                                 ("lod", "shallow"))
            print_shallow(seconds, look(root), args.runs)
        if "memory" in parts:
            small = args.bake
            if small is None:
                small = root / "small-bake"
                bake(create_context(), SMALL, small)
            rows = {side: measure(str(small), side, args.runs) for side in SIDES}
            print(f"\n3. memory against tiles: bake {args.bake or 'small (N = 32)'}, one "
                  f"640x360 frame, medians of {args.runs} runs")
            print(table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
