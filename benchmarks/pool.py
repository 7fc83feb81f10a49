"""``caustics pool`` as a pipeline (issue #22): this tree against an older one, side by side.

    .venv/bin/python -m benchmarks.pool [--runs N] [--bake DIR] [--old DIR | --old-rev REV]
                                        [--keep DIR] [--parts 1,2,3]

The 8x5 pool (``--size 8x5 --frames 0-7``, every output: walls, surface, GIF and
box picture) of a 9-frame default bake (``caustics bake --frames 9``, made in a
temporary folder unless ``--bake`` names one; about 2 minutes here).

1. **Whole runs**: ``caustics pool`` as a child process from the old tree
   (``--old``: a folder holding an older ``caustics`` package, such as one made
   by ``git archive REV | tar -x -C DIR``; by default made so from ``--old-rev``,
   :data:`OLD_REV`, the last commit before the pipeline) and from this tree,
   interleaved, ``runs`` times each: wall
   seconds, CPU seconds (user + system) and peak RSS of the child, medians.  The
   last two pools are then compared file by file: byte for byte, and PNGs that
   differ by their pixels.
2. **Where a frame's time goes**: this tree's ``make_pool`` in this process with
   timers on its stages, per thread, with the pipeline and in turn
   (``background=False``): seconds a frame, medians over ``runs``.
3. **Encoder settings**: frame 0's floor, walls, box picture and surface from the
   new pool, encoded at each zlib level (PNG) and with each EXR compression:
   milliseconds and MB a frame, medians of ``runs``.
"""

from __future__ import annotations

import argparse
import collections
import functools
import io
import os
import re
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import OpenEXR
from PIL import Image

from caustics import formats
from caustics.formats import pool as pool_format
from caustics.formats.bake import load_bake
from caustics.formats.pool import POOL
from caustics.io import exr, png, tiled_exr, tone
from caustics.pool import floor as pool_floor
from caustics.pool import make

REPO = Path(__file__).resolve().parents[1]
OLD_REV = "7e7cb47"  # the pool before issue #22: PNGs at zlib 9, every frame in turn
FRAMES = 8       # pool frames timed
LOOP_FRAMES = 9  # the bake's loop: 8 frames of the default band are refused as a strobe
POOL_ARGS = ["--size", "8x5", "--frames", f"0-{FRAMES - 1}", "--quiet"]
PNG_LEVELS = (1, 2, 3, 4, 6, 9)
TILED_COMPRESSIONS = ("zip", "zips", "piz", "rle", "none")   # OpenImageIO's names
EXR_COMPRESSIONS = ("ZIP", "ZIPS", "PIZ", "RLE", "NO")      # OpenEXR's

# Stages timed in part 2: (owner, attribute, label); the thread is recorded per call.
STAGES = [
    (make._Sides, "frame", "walls: GL"),
    (pool_floor.MappedFloor, "frame", "floor: maps read, atlas uploaded"),
    (pool_floor.MappedFloor, "window", "floor: GL"),
    (pool_format.FloorWriter, "add", "floor: tiled EXR, level 0"),
    (tiled_exr.TiledExrWriter, "close", "floor: tiled EXR, MIP levels"),
    (tiled_exr, "read_level", "floor: EXR read back (PNG, GIF, box)"),
    (png, "_filtered_rows", "PNG rows filtered"),
    (tone, "tonemap", "tone curve"),
    (tone, "to_png_array", "quantised"),
    (make, "repetition", "floor: measures"),
    (make, "corner_figures", "floor: measures"),
    (pool_format, "preview_frame", "GIF frame"),
    (exr, "write_exr", "walls, surface: OpenEXR encode"),
    (pool_format, "write_walls", "walls: files"),
    (pool_format, "write_surface", "surface: files"),
    (pool_format, "write_box", "box picture"),
    (make.TiledSurface, "frame", "surface: synthesis"),
]


def run_child(command: list[str], env: dict[str, str]) -> dict[str, float]:
    """Run ``command``: its wall and CPU seconds and peak RSS (MiB); raises if it fails."""
    start = time.perf_counter()
    child = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                             env=env, cwd=tempfile.gettempdir())
    _, status, usage = os.wait4(child.pid, 0)
    wall = time.perf_counter() - start
    error = child.stderr.read().decode() if child.stderr else ""
    if os.waitstatus_to_exitcode(status) != 0:
        raise RuntimeError(f"{' '.join(command)} failed: {error}")
    return {"wall": wall, "cpu": usage.ru_utime + usage.ru_stime,
            "rss": usage.ru_maxrss / 1024}


def whole_runs(bake: Path, old: Path, root: Path, runs: int) -> dict[str, dict[str, float]]:
    """Part 1: medians of interleaved child runs of the old tree and this one."""
    trees = {"old": old, "new": REPO}
    seen: dict[str, list[dict[str, float]]] = {name: [] for name in trees}
    for _ in range(runs):
        for name, tree in trees.items():
            env = {**os.environ, "PYTHONPATH": str(tree)}
            seen[name].append(run_child(
                [sys.executable, "-m", "caustics", "pool", "--bake", str(bake), "--out",
                 str(root / name), *POOL_ARGS], env))
    return {name: {key: statistics.median(r[key] for r in results) for key in results[0]}
            for name, results in seen.items()}


def compare(old: Path, new: Path) -> dict[str, list[str]]:
    """The two pools' files: equal bytes, PNGs of equal pixels only, and different."""
    verdict: dict[str, list[str]] = {"bytes": [], "pixels": [], "different": []}
    names = sorted({p.name for p in old.iterdir()} | {p.name for p in new.iterdir()})
    for name in names:
        a, b = old / name, new / name
        if a.is_file() and b.is_file() and a.read_bytes() == b.read_bytes():
            verdict["bytes"].append(name)
        elif name.endswith(".png") and a.is_file() and b.is_file() and \
                np.array_equal(np.asarray(Image.open(a)), np.asarray(Image.open(b))):
            verdict["pixels"].append(name)
        else:
            verdict["different"].append(name)
    return verdict


def stage_times(gl: object, bake: Path, root: Path, background: bool
                ) -> tuple[float, dict[tuple[str, str], float]]:
    """Part 2, once: wall seconds of make_pool and seconds in each (thread, stage)."""
    spent: dict[tuple[str, str], float] = collections.defaultdict(float)
    lock = threading.Lock()

    def timed(fn: Callable, label: str) -> Callable:
        @functools.wraps(fn)
        def call(*args: object, **kwargs: object) -> object:
            start = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                thread = re.sub(r"[-_]\d+$", "", threading.current_thread().name)
                with lock:
                    spent[thread, label] += time.perf_counter() - start
        return call

    saved = [(owner, name, getattr(owner, name)) for owner, name, _ in STAGES]
    try:
        for (owner, name, label), (_, _, fn) in zip(STAGES, saved, strict=True):
            setattr(owner, name, timed(fn, label))
        start = time.perf_counter()
        make.make_pool(gl, load_bake(bake), root / ("bg" if background else "in-turn"),
                       make.PoolOptions(frames=list(range(FRAMES))), background=background)
        return time.perf_counter() - start, dict(spent)
    finally:
        for owner, name, fn in saved:
            setattr(owner, name, fn)


def per_frame(bake: Path, root: Path, runs: int) -> dict[str, object]:
    """Part 2: medians over ``runs`` of the stages' seconds a frame, both ways, the
    runs interleaved."""
    from caustics.gl.context import create_context

    gl = create_context()
    walls: dict[bool, list[float]] = {True: [], False: []}
    stages: dict[bool, dict] = {True: collections.defaultdict(list),
                                False: collections.defaultdict(list)}
    for _ in range(runs):
        for background in (True, False):
            wall, spent = stage_times(gl, bake, root, background)
            walls[background].append(wall / FRAMES)
            for key, seconds in spent.items():
                stages[background][key].append(seconds / FRAMES)
    return {"pipeline" if background else "in turn": {
        "wall": statistics.median(walls[background]),
        "stages": {key: statistics.median(v) for key, v in stages[background].items()}}
        for background in (True, False)}


def median_ms(fn: Callable[[], object], runs: int) -> float:
    times = []
    for _ in range(runs):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return 1000 * statistics.median(times)


class _TiledAs(tiled_exr.TiledExrWriter):
    """The floor's tiled EXR writer with another compression (for part 3 only)."""

    compression = "zip"

    def _spec(self, level: int) -> object:
        spec = super()._spec(level)
        spec.attribute("compression", self.compression)
        return spec


def encoders(pool: Path, runs: int) -> dict[str, dict[str, tuple[float, float]]]:
    """Part 3: {output: {setting: (ms, MB) a frame}} from frame 0 of ``pool``."""
    manifest = formats.read_typed(pool, POOL)
    entry, exposure = manifest.files[0], manifest.exposure
    floor = pool_format.floor_level(pool, 0, 0)
    walls = {w: image[..., 0] for w, image in pool_format.read_walls(pool, manifest,
                                                                       entry).items()}
    tones = {w: tone.tonemap(image, exposure) for w, image in walls.items()}
    floor_tone = tone.tonemap(floor, exposure)
    pictures = {"floor PNG": [tone.to_png_array(floor_tone)],
                "walls PNG (4)": [tone.to_png_array(t) for t in tones.values()],
                "box PNG (once a pool)": [tone.to_png_array(
                    pool_format.unfolded_box(floor_tone, tones))]}
    out: dict[str, dict[str, tuple[float, float]]] = {}
    for what, images in pictures.items():
        out[what] = {}
        for level in PNG_LEVELS:
            size = sum(len(png.encode_png(image, 8, level, colour="srgb")) for image in images)
            ms = median_ms(lambda images=images, level=level: [
                png.encode_png(image, 8, level, colour="srgb") for image in images], runs)
            out[what][f"zlib {level}"] = (ms, size / 1e6)
    with tempfile.TemporaryDirectory(dir=pool.parent) as tmp:
        target = Path(tmp) / "floor.exr"
        out["floor tiled EXR"] = {}
        for compression in TILED_COMPRESSIONS:
            def write(compression: str = compression) -> None:
                _TiledAs.compression = compression
                writer = _TiledAs(target, floor.shape[1], floor.shape[0], ("Y",), {})
                writer.add(0, 0, floor)
                writer.close()
            ms = median_ms(write, runs)
            out["floor tiled EXR"][compression] = (ms, target.stat().st_size / 1e6)
    surface = pool_format.read_surface(pool, manifest, entry)
    planes = {"walls EXR (4)": [{"Y": image} for image in walls.values()],
              "surface EXRs (2)": [{"height": surface["height"]},
                                   {a: surface["normal"][..., i] for i, a in enumerate("XYZ")}]}
    for what, files in planes.items():
        out[what] = {}
        for name in EXR_COMPRESSIONS:
            header = {"compression": getattr(OpenEXR, f"{name}_COMPRESSION"),
                      "type": OpenEXR.scanlineimage}

            def encode(files: list = files, header: dict = header) -> int:
                total = 0
                for channels in files:
                    buffer = io.BytesIO()
                    pixels = {k: np.ascontiguousarray(v, np.float32) for k, v in channels.items()}
                    with OpenEXR.File(dict(header), pixels) as image:  # it fills the dict in
                        image.write(buffer)
                    total += len(buffer.getvalue())
                return total
            out[what][name] = (median_ms(encode, runs), encode() / 1e6)
    return out


def make_bake(root: Path) -> Path:
    """The 9-frame default bake, in a child process (as a user would make it)."""
    print("baking the 9-frame default bake (about 2 minutes) ...", flush=True)
    out = root / "bake"
    subprocess.run([sys.executable, "-m", "caustics", "bake", "--frames", str(LOOP_FRAMES),
                    "--out", str(out), "--quiet"], check=True, cwd=tempfile.gettempdir(),
                   env={**os.environ, "PYTHONPATH": str(REPO)})
    return out


def old_tree(root: Path, rev: str) -> Path:
    """Commit ``rev`` of this checkout as a plain folder (``git archive``, which changes
    nothing in the checkout)."""
    out = root / "old-tree"
    out.mkdir(exist_ok=True)
    archive = subprocess.run(["git", "-C", str(REPO), "archive", rev], check=True,
                             capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(out)], input=archive, check=True)
    return out


def load() -> str:
    """The machine's load averages (1, 5, 15 minutes): others' work moves every time."""
    return "load average " + ", ".join(f"{v:.2f}" for v in os.getloadavg())


def print_runs(runs: dict, files: dict, count: int) -> None:
    """Part 1's table."""
    old, new = runs["old"], runs["new"]
    print(f"\n1. caustics pool {' '.join(POOL_ARGS[:-1])}, medians of {count} interleaved runs"
          f" ({load()} at the end)")
    print(f"  {'':<22}{'old':>9}{'new':>9}{'new/old':>9}")
    for key, name in (("wall", "wall s"), ("cpu", "CPU s (user+sys)"), ("rss", "peak RSS MiB")):
        print(f"  {name:<22}{old[key]:9.1f}{new[key]:9.1f}{new[key] / old[key]:9.2f}")
    print(f"  files: {len(files['bytes'])} byte-identical, {len(files['pixels'])} PNGs "
          f"pixel-identical ({', '.join(files['pixels'][:3])}"
          f"{', ...' if len(files['pixels']) > 3 else ''}), "
          f"{len(files['different'])} different {files['different']}", flush=True)


def print_frames(frames: dict, count: int) -> None:
    """Part 2's table."""
    pipe, serial = frames["pipeline"], frames["in turn"]
    print(f"\n2. seconds a frame (medians of {count}), this tree: wall {pipe['wall']:.2f} "
          f"with the pipeline, {serial['wall']:.2f} in turn ({load()} at the end)")
    order = [label for _, _, label in STAGES]
    labels = sorted({stage for _, stage in (*pipe["stages"], *serial["stages"])},
                    key=order.index)
    in_turn = {label: sum(v for (_, stage), v in serial["stages"].items() if stage == label)
               for label in labels}
    print(f"  {'stage':<40}{'in turn':>9}   pipeline, by thread")
    for label in labels:
        threads = ", ".join(f"{thread} {v:.2f}" for (thread, stage), v in
                            sorted(pipe["stages"].items()) if stage == label)
        print(f"  {label:<40}{in_turn[label]:9.2f}   {threads}", flush=True)


def print_settings(settings: dict, count: int) -> None:
    """Part 3's table."""
    print(f"\n3. encoder settings, frame 0 (medians of {count})")
    for what, options in settings.items():
        cells = "  ".join(f"{name} {ms:.0f} ms {mb:.3f} MB" for name, (ms, mb) in
                          options.items())
        print(f"  {what:<22} {cells}")


def main(argv: list[str] | None = None) -> int:
    """Measure and print the tables."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks.pool", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--bake", type=Path, help="an 8-frame default bake to reuse")
    parser.add_argument("--old", type=Path, help="a folder holding the old caustics package")
    parser.add_argument("--old-rev", default=OLD_REV,
                        help=f"the commit to compare with, without --old (default {OLD_REV})")
    parser.add_argument("--keep", type=Path, help="keep the pools in this folder")
    parser.add_argument("--parts", default="1,2,3",
                        help="which parts to measure (3 needs a new pool of part 1 kept)")
    args = parser.parse_args(argv)
    parts = {int(part) for part in args.parts.split(",")}
    with tempfile.TemporaryDirectory() as tmp:
        root = args.keep or Path(tmp)
        root.mkdir(parents=True, exist_ok=True)
        bake = args.bake or make_bake(root)
        print(f"{os.cpu_count()} cores, {load()}", flush=True)
        if 1 in parts:
            runs = whole_runs(bake, args.old or old_tree(root, args.old_rev), root, args.runs)
            print_runs(runs, compare(root / "old", root / "new"), args.runs)
        if 2 in parts:
            print_frames(per_frame(bake, root, args.runs), args.runs)
        if 3 in parts:
            print_settings(encoders(root / "new", args.runs), args.runs)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
