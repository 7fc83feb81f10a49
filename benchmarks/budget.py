"""The tiles export within a GPU-memory budget: bytes, error and time of each budget.

    .venv/bin/python -m benchmarks.budget --bake out/default-bake --pool out/default-pool
        [--runs N] [--budgets 16MiB,32MiB,...] [--json FILE]

Exports one bake (made with ``caustics bake --depth 2.0`` if ``--bake`` is missing,
its pool with ``caustics pool`` if ``--pool`` is) once a budget in ``--budgets``
(``export_tiles(bake, out, budget=B)``, the compressed default), once
``encoding="compressed", budget="full"`` (the bake's resolution, compressed), once
``budget="full"`` (unorm16, the old default) and once ``encoding="float"`` (the
reference), into a temporary folder, and prints one row a set:

- tile_pixels: the pixels a tile the set keeps (the bake's map_res when full);
- GPU MiB: tiles.json's ``budget.gpu_bytes`` (one codec's set: the block-compressed
  atlas's 4 mip levels, every frame a layer, caustics_table, caustics_scales and
  caustics_means); for unorm16, which records none, what it uploads computed the
  same way: R16 atlas layers with a full mip chain, table, scales and means;
- disk MB of each codec's own files: atlas.bc4.ktx2, atlas.eac_r11.ktx2 and
  atlas.bc4.dds each alone; unorm16's caustic atlas PNGs (atlas.*.png) together;
- the error tiles.json predicts by codec (``budget.predicted_rel_l1``);
- PSNR (dB) of ``render pool --tiles SET`` (frame 0, 1280x720; a compressed set's
  BC4 file, as :class:`caustics.mapping.lookup.FloorMapper` uploads it) at the fig7 and
  fig8 presets against the same render from the float set: both renders' linear
  EXRs tone-mapped with :func:`caustics.io.tone.tonemap` at
  :data:`caustics.io.tone.SCENE_EXPOSURE` (sRGB-encoded floats in [0, 1], not
  quantised to 8 bits; peak 1);
- rel L1 at fig7: the render writes no separate floor irradiance, so this is
  sum |blur(set) - blur(float)| / sum blur(float) of the two linear EXR pictures
  (radiance, every channel) after a 1-pixel blur (3x3 binomial, zeros outside);
- export time: the median of ``--runs`` exports, each into a fresh folder.

Then, for the 64 MiB set (the default), each codec's KTX2 written again with
:func:`caustics.formats.ktx2.encode_ktx2` from the decoded texture
(:func:`caustics.formats.tiles.read_set`) at zstd levels 3, 9 and 19 (and with
no supercompression): bytes, encode time and decode time (medians of ``--runs``).
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from caustics import formats
from caustics.core.errors import CausticsError
from caustics.exports import budget as budgets
from caustics.exports.tiles import ZSTD_LEVEL, export_tiles
from caustics.formats import ktx2
from caustics.formats import tiles as tiles_format
from caustics.formats.bake import load_bake
from caustics.formats.render import RENDER
from caustics.formats.tiles import TILES
from caustics.gl.context import GL, create_context
from caustics.io import exr, tone
from caustics.scenes.pool import render_pool
from caustics.scenes.pool_scene import PoolRenderOptions

from .run import machine, median_time

BUDGETS = ("16MiB", "32MiB", "64MiB", "128MiB", "256MiB")
FULL_COMPRESSED, UNORM16, FLOAT = "full-compressed", "unorm16", "float"
SIZE = (1280, 720)
PRESETS = ("fig7", "fig8")
ZSTD_LEVELS = (3, 9, 19)
SET_FILES = {"bc4.ktx2": "atlas.bc4.ktx2", "eac_r11.ktx2": "atlas.eac_r11.ktx2",
             "bc4.dds": "atlas.bc4.dds"}


def log(message: str) -> None:
    """A progress line on stderr (the table goes to stdout)."""
    print(f"[{time.strftime('%H:%M:%S')}] {message}", file=sys.stderr, flush=True)


def ensure_inputs(bake: Path, pool: Path) -> None:
    """Make the default bake and its pool with the command line if they are missing."""
    cli = [sys.executable, "-m", "caustics"]
    if not (bake / "manifest.json").is_file():
        log(f"making {bake} (caustics bake --depth 2.0)")
        subprocess.run([*cli, "bake", "--depth", "2.0", "--out", str(bake)], check=True)
    if not (pool / "manifest.json").is_file():
        log(f"making {pool} (caustics pool)")
        subprocess.run([*cli, "pool", "--bake", str(bake), "--out", str(pool)], check=True)


def export_kwargs(name: str) -> dict[str, str]:
    """export_tiles' keyword arguments of a row."""
    if name == FULL_COMPRESSED:
        return {"encoding": "compressed", "budget": "full"}
    if name == UNORM16:
        return {"budget": "full"}
    if name == FLOAT:
        return {"encoding": "float"}
    return {"budget": name}


def timed_export(source, root: Path, name: str, runs: int) -> tuple[Path, float]:
    """Export ``runs`` times into fresh folders (the time's median); the last folder."""
    made: list[Path] = []

    def once() -> None:
        made.append(root / f"tiles-{name}.{len(made)}")
        export_tiles(source, made[-1], **export_kwargs(name))

    seconds = median_time(once, runs)
    for old in made[:-1]:
        _remove(old)
    return made[-1], seconds


def _remove(folder: Path) -> None:
    shutil.rmtree(folder, ignore_errors=True)


def unorm16_gpu_bytes(manifest) -> int:
    """What a renderer uploads for a unorm16 set (it records no budget): R16 atlas
    layers (one a frame, one a channel) with a full mip chain, caustics_table,
    caustics_scales and caustics_means (as :func:`caustics.exports.budget.side_bytes`)."""
    width, height = manifest.atlas.size_px
    chain = sum(max(1, width >> k) * max(1, height >> k)
                for k in range(ktx2.max_levels(width, height)))
    atlas = chain * 2 * len(manifest.channels) * len(manifest.frames)
    return atlas + budgets.side_bytes(len(manifest.variants), len(manifest.frames))


def disk_bytes(folder: Path, name: str) -> dict[str, int]:
    """Bytes of each codec's own files: the compressed sets' files alone, or
    unorm16's caustic atlas PNGs (atlas.*.png) together."""
    if name == UNORM16:
        return {"png": sum(p.stat().st_size for p in folder.glob("atlas.*.png"))}
    if name == FLOAT:
        return {"exr": sum(p.stat().st_size for p in folder.glob("atlas.*.exr"))}
    return {kind: (folder / file).stat().st_size for kind, file in SET_FILES.items()}


def render(gl: GL, pool: Path, tiles: Path, out: Path, preset: str) -> np.ndarray:
    """``render pool --pool POOL --tiles TILES --size 1280x720 --preset PRESET
    --frames 0 --no-video --out OUT``: frame 0's linear picture (rows, cols, 3)."""
    options = PoolRenderOptions(size=SIZE, frames=[0], preset=preset, video=False,
                                tiles=tiles)
    render_pool(gl, pool, out, options)
    manifest = formats.read_typed(out, RENDER)
    planes, _ = exr.read_exr(out / manifest.files[0].exr, ("R", "G", "B"))
    return np.stack([planes[c] for c in "RGB"], -1).astype(np.float64)


def psnr(picture: np.ndarray, reference: np.ndarray) -> float:
    """PSNR (dB, peak 1) of the two linear pictures tone-mapped as render writes its
    PNGs (tonemap at SCENE_EXPOSURE), kept as floats."""
    a = tone.tonemap(picture, tone.SCENE_EXPOSURE)
    b = tone.tonemap(reference, tone.SCENE_EXPOSURE)
    mse = float(np.mean((a - b) ** 2))
    return math.inf if mse == 0 else 10 * math.log10(1.0 / mse)


def blur(image: np.ndarray) -> np.ndarray:
    """A 1-pixel blur of each channel (the 3x3 binomial kernel, zeros beyond)."""
    padded = np.pad(image, ((1, 1), (1, 1), (0, 0)))
    rows = padded[:-2] + 2 * padded[1:-1] + padded[2:]
    return (rows[:, :-2] + 2 * rows[:, 1:-1] + rows[:, 2:]) / 16


def blurred_rel_l1(picture: np.ndarray, reference: np.ndarray) -> float:
    """sum |blur(picture) - blur(reference)| / sum blur(reference)."""
    ref = blur(reference)
    return float(np.abs(blur(picture) - ref).sum() / np.abs(ref).sum())


def zstd_levels(folder: Path, runs: int) -> list[dict[str, object]]:
    """Each codec's KTX2 of ``folder`` rewritten at ZSTD_LEVELS (and none): bytes,
    median encode and decode seconds."""
    manifest = formats.read_typed(folder, TILES)
    out = []
    for codec in ("bc4", "eac_r11"):
        texture = tiles_format.read_set(folder, manifest, codec)
        _, metadata = ktx2.decode_ktx2((folder / SET_FILES[f"{codec}.ktx2"]).read_bytes())
        metadata = {k: v for k, v in metadata.items() if not k.lower().startswith("ktx")}
        raw = sum(len(level) for level in texture.levels)
        for level in (*ZSTD_LEVELS, None):
            log(f"zstd: {codec} level {level}")
            data: list[bytes] = []
            encode = median_time(lambda t=texture, m=metadata, z=level, d=data: d.append(
                ktx2.encode_ktx2(t, m, z)), runs)
            decode = median_time(lambda d=data: ktx2.decode_ktx2(d[-1]), runs)
            out.append({"codec": codec, "level": level, "bytes": len(data[-1]),
                        "blocks_bytes": raw, "encode_s": encode, "decode_s": decode})
    return out


def measure(bake_dir: Path, pool: Path, names: list[str], runs: int) -> dict[str, object]:
    """Every row, the zstd sweep and the machine."""
    gl = create_context()
    source = load_bake(bake_dir)
    results: dict[str, object] = {
        "bake": str(bake_dir), "pool": str(pool), "runs": runs, "size": SIZE,
        "variants": len(source.params.tiles), "frames": source.frames,
        "map_res": source.params.map_res, "zstd_level_shipped": ZSTD_LEVEL,
        "machine": machine(gl), "rows": [], "zstd": []}
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(dir=bake_dir.parent) as tmp:
        root = Path(tmp)
        log("export float (the reference)")
        ref_dir, ref_time = timed_export(source, root, FLOAT, runs)
        refs = {}
        for preset in PRESETS:
            log(f"render float {preset}")
            refs[preset] = render(gl, pool, ref_dir, root / f"render-float-{preset}", preset)
        results["float"] = {"export_s": ref_time, "disk": disk_bytes(ref_dir, FLOAT)}
        for name in names:
            log(f"export {name}")
            try:
                folder, seconds = timed_export(source, root, name, runs)
            except CausticsError as exc:
                results["rows"].append({"name": name, "refused": str(exc)})
                log(f"  refused: {exc}")
                continue
            manifest = formats.read_typed(folder, TILES)
            row: dict[str, object] = {"name": name, "export_s": seconds,
                                      "disk": disk_bytes(folder, name),
                                      "size_px": manifest.atlas.size_px}
            if manifest.budget is not None:
                row.update(tile_pixels=manifest.budget.tile_pixels,
                           gpu_bytes=manifest.budget.gpu_bytes, gpu_computed=False,
                           predicted=dict(manifest.budget.predicted_rel_l1))
            else:
                row.update(tile_pixels=manifest.tile_pixels,
                           gpu_bytes=unorm16_gpu_bytes(manifest), gpu_computed=True,
                           predicted=None)
            row["psnr"] = {}
            for preset in PRESETS:
                log(f"render {name} {preset}")
                picture = render(gl, pool, folder, root / f"render-{name}-{preset}", preset)
                row["psnr"][preset] = psnr(picture, refs[preset])
                if preset == "fig7":
                    row["rel_l1_fig7"] = blurred_rel_l1(picture, refs[preset])
                _remove(root / f"render-{name}-{preset}")
            results["rows"].append(row)
            if name == "64MiB":
                results["zstd"] = zstd_levels(folder, runs)
            _remove(folder)
    results["seconds"] = time.perf_counter() - start
    return results


def print_table(r: dict) -> None:
    """The machine, the rows, the zstd sweep."""
    m = r["machine"]
    print(f"{m['cpu']}, {m['cores']} cores; {m['renderer']} ({m['gl_version']}); "
          f"medians of {r['runs']} runs, {r['seconds']:.0f} s")
    print(f"tiles export of {r['bake']}: {r['variants']} variants x {r['frames']} frames, "
          f"map_res {r['map_res']}; renders of {r['pool']} at {r['size'][0]}x{r['size'][1]}, "
          "frame 0, against the float set's")
    print("  PSNR: tone-mapped floats (tonemap at SCENE_EXPOSURE, peak 1, not 8-bit); "
          "rel L1: linear EXR pictures after a 3x3 binomial blur (no separate floor "
          "irradiance is written); GPU MiB of unorm16 computed (*)")
    head = (f"  {'set':<16} {'tile px':>7} {'GPU MiB':>8} {'disk MB: bc4.ktx2':>17} "
            f"{'eac.ktx2':>8} {'bc4.dds':>8} {'pred bc4':>8} {'pred eac':>8} "
            f"{'PSNR fig7':>9} {'PSNR fig8':>9} {'rel L1 f7':>9} {'export s':>8}")
    print(head)
    for row in r["rows"]:
        if "refused" in row:
            print(f"  {row['name']:<16} refused: {row['refused']}")
            continue
        disk = row["disk"]
        if "png" in disk:
            files = f"{'png ' + format(disk['png'] / 1e6, '.2f'):>17} {'-':>8} {'-':>8}"
        else:
            files = (f"{disk['bc4.ktx2'] / 1e6:17.2f} {disk['eac_r11.ktx2'] / 1e6:8.2f} "
                     f"{disk['bc4.dds'] / 1e6:8.2f}")
        pred = row["predicted"]
        preds = (f"{pred['bc4'] * 100:7.2f}% {pred['eac_r11'] * 100:7.2f}%" if pred
                 else f"{'-':>8} {'-':>8}")
        gpu = f"{row['gpu_bytes'] / 2**20:.2f}{'*' if row['gpu_computed'] else ''}"
        print(f"  {row['name']:<16} {row['tile_pixels']:>7} {gpu:>8} {files} {preds} "
              f"{row['psnr']['fig7']:9.2f} {row['psnr']['fig8']:9.2f} "
              f"{row['rel_l1_fig7'] * 100:8.3f}% {row['export_s']:8.1f}")
    f = r["float"]
    exr_mb = f"exr {f['disk']['exr'] / 1e6:.2f}"
    print(f"  {'float (ref)':<16} {'':>7} {'':>8} {exr_mb:>17}"
          f" {'':>8} {'':>8} {'':>8} {'':>8} {'':>9} {'':>9} {'':>9} {f['export_s']:8.1f}")
    if r["zstd"]:
        print(f"  64MiB set's KTX2 rewritten (encode_ktx2 of read_set's texture; shipped "
              f"level {r['zstd_level_shipped']}):")
        print(f"  {'codec':<8} {'zstd':>5} {'MB':>8} {'of blocks':>9} {'encode s':>8} "
              f"{'decode s':>8}")
        for z in r["zstd"]:
            level = "none" if z["level"] is None else z["level"]
            print(f"  {z['codec']:<8} {level:>5} {z['bytes'] / 1e6:8.2f} "
                  f"{z['bytes'] / z['blocks_bytes']:9.3f} {z['encode_s']:8.2f} "
                  f"{z['decode_s']:8.2f}")


def main(argv: list[str] | None = None) -> int:
    """Measure, print the table, optionally write the JSON."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks.budget",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--bake", type=Path, required=True,
                        help="a bake folder (made with caustics bake --depth 2.0 if missing)")
    parser.add_argument("--pool", type=Path, required=True,
                        help="its pool folder (made with caustics pool if missing)")
    parser.add_argument("--runs", type=int, default=1)
    parser.add_argument("--budgets", default=",".join(BUDGETS),
                        help=f"the budgets' rows (default {','.join(BUDGETS)})")
    parser.add_argument("--json", type=Path, default=None, help="also write the results here")
    args = parser.parse_args(argv)
    ensure_inputs(args.bake, args.pool)
    names = [b for b in args.budgets.split(",") if b] + [FULL_COMPRESSED, UNORM16]
    results = measure(args.bake, args.pool, names, args.runs)
    print_table(results)
    if args.json is not None:
        args.json.write_text(json.dumps(results, indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
