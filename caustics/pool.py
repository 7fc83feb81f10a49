"""The pool: lay baked tiles along a tiling, make every frame's floor, export it
with the water surface of the same pool.

A pool of W x H tiles of side L (m) covers x in [0, W*L], y in [0, H*L]; its
floor images have ``map_res`` pixels per tile and follow the package
conventions (row 0 north).  Frames are processed one at a time, so memory holds
one floor frame (plus, for the surface export or ``direct``, the used tiles'
surface spectra, independent of the number of frames).

The floor comes from :mod:`caustics.floor` (composited, or refracted directly
as a reference), its measures from :mod:`caustics.metrics`, and every file is
written by :mod:`caustics.formats.pool`.  The light that leaves the floor is
reported per frame as ``lost`` = (flux of the used maps, one per tile
placement) - (floor total), fluxes in units of sun irradiance x m^2.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import formats, png, tiling
from .bake import map_flux
from .bake_dir import Bake, check_frames, check_maps
from .context import GL
from .errors import CausticsError
from .floor import CompositeFloor, DirectFloor
from .formats import pool as pool_format
from .metrics import REPETITION, repetition
from .progress import ProgressFn
from .surface import TiledSurface

# One per-frame output: (folder, frame, floor irradiance, tone-mapped floor) -> files.
Output = Callable[[Path, int, np.ndarray, np.ndarray], dict[str, str]]


@dataclass(frozen=True)
class PoolOptions:
    """What to make: ``size`` (W, H) tiles, tiling ``seed``, ``frames`` (None =
    all), ``periodic`` comparison tiling, ``direct`` reference path, PNG bits,
    a looping GIF ``preview``, and the water ``surface`` export."""

    size: tuple[int, int] = (8, 5)
    seed: int = 0
    frames: list[int] | None = None
    periodic: bool = False
    direct: bool = False
    png_bits: int = 8
    preview: bool = True
    surface: bool = True


def lay_tiles(options: PoolOptions) -> np.ndarray:
    """The pool's tiling ``tiles[row, col]`` (H x W)."""
    width, height = options.size
    if options.periodic:
        return tiling.periodic(width, height)
    if isinstance(options.seed, bool) or not isinstance(options.seed, int) or options.seed < 0:
        raise CausticsError(f"seed {options.seed!r} is invalid: use a non-negative integer")
    return tiling.aperiodic(width, height, options.seed)


def _outputs(bake: Bake, options: PoolOptions, water: TiledSurface | None) -> list[Output]:
    """The per-frame outputs the options ask for (see :mod:`caustics.formats.pool`)."""
    def floor(out: Path, frame: int, image: np.ndarray, tone: np.ndarray) -> dict[str, str]:
        return pool_format.write_floor(out, frame, image, tone, bake.channels,
                                       bake.params_hash, options.png_bits)

    def surface(out: Path, frame: int, image: np.ndarray, tone: np.ndarray) -> dict[str, str]:
        return pool_format.write_surface(out, frame, water.frame(frame))

    return [floor] + ([surface] if water is not None else [])


def make_pool(gl: GL, bake: Bake, out: str | Path, options: PoolOptions = PoolOptions(),
              progress: ProgressFn | None = None) -> dict:
    """Make and export the pool's floor (and surface) for the selected frames.

    Everything that can be checked is checked before the first file is written;
    the pool is built beside ``out`` and replaces it as a whole when complete,
    ``manifest.json`` written last.  Returns the manifest (also written).
    """
    tiles = lay_tiles(options)
    frames = check_frames(list(range(bake.frames)) if options.frames is None
                          else list(options.frames), bake.frames)
    if options.png_bits not in (8, 16):
        raise CausticsError(f"PNG bits {options.png_bits} must be 8 or 16")
    if not options.direct:
        check_maps(bake, tuple(int(t) for t in np.unique(tiles)), frames)
    if Path(out).resolve() == bake.path.resolve():
        raise CausticsError(f"--out {out} is the bake folder: choose another --out")
    formats.check_kind(out, formats.POOL)
    water = (TiledSurface(bake.params.rendered_surface, tiles, progress)
             if options.surface or options.direct else None)
    floor = (DirectFloor(gl, bake, tiles, water) if options.direct
             else CompositeFloor(gl, bake, tiles))
    outputs = _outputs(bake, options, water if options.surface else None)
    # Built beside ``out`` and switched in whole: a failed or killed run keeps the old pool.
    with formats.building(out, formats.POOL) as staging:
        try:
            records, gif, exposure = _frames(bake, tiles, frames, options, staging, floor,
                                             outputs, progress)
        finally:
            floor.release()
        period_ms = round(1000 * bake.params.surface.water.loop_seconds / bake.frames)
        preview = pool_format.write_preview(staging, gif, period_ms) if gif else None
        manifest = _manifest(bake, tiles, frames, options, records, exposure, preview)
        pool_format.write_pool_manifest(staging, manifest)
    return {"kind": formats.POOL.name, "version": formats.POOL.version, **manifest}


def _frames(bake: Bake, tiles: np.ndarray, frames: list[int], options: PoolOptions,
            out: Path, floor: CompositeFloor | DirectFloor, outputs: list[Output],
            progress: ProgressFn | None) -> tuple[list[dict], list, float]:
    """Make, measure and write every frame."""
    records, gif = [], []
    exposure = 1.0
    for k, frame in enumerate(frames):
        image = floor.frame(frame)
        if k == 0:  # one exposure for the sequence, so the animation does not flicker
            exposure = png.auto_exposure(image)
        tone = png.tonemap(image, exposure)
        record = {"frame": frame}
        for output in outputs:
            record.update(output(out, frame, image, tone))
        incoming = sum(bake.records[int(t), frame].flux for t in tiles.ravel())
        total = map_flux(image, bake.params.pixel_size)
        record.update(flux_in=incoming, flux_total=total, flux_lost=incoming - total,
                      repetition=repetition(image, bake.params.map_res),
                      time_s=frame * bake.params.surface.water.loop_seconds / bake.frames)
        records.append(record)
        if options.preview:
            gif.append(pool_format.preview_frame(tone))
        if progress:
            progress(k + 1, len(frames), "pool")
    return records, gif, exposure


def _manifest(bake: Bake, tiles: np.ndarray, frames: list[int], options: PoolOptions,
              records: list[dict], exposure: float, preview: str | None) -> dict:
    p, size, res = bake.params.pixel_size, bake.params.surface.tile_size, bake.params.map_res
    height, width = tiles.shape
    known = [r["repetition"] for r in records if r["repetition"] is not None]
    return {"tiling": tiles.tolist(),
            "size": [width, height], "seed": None if options.periodic else options.seed,
            "periodic": options.periodic, "method": "direct" if options.direct else "composite",
            "tile_size": size, "pixel_size": p, "tile_pixels": res,
            "world_size": [width * size, height * size], "pixels": [width * res, height * res],
            "surface_vertices": ([width * bake.params.surface.tile_res + 1,
                                  height * bake.params.surface.tile_res + 1]
                                 if options.surface else None),
            "channels": list(bake.channels), "frames": frames, "loop_frames": bake.frames,
            "exposure": exposure, "png_bits": options.png_bits, "preview": preview,
            "repetition": {"value": float(np.mean(known)) if known else None,
                           "definition": REPETITION},
            "files": records, "bake": bake.describe()}
