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

from . import formats, limits, png, tiling
from .bake import BakeParams, map_flux
from .bake_dir import Bake, check_frames, check_maps
from .context import GL
from .errors import CausticsError
from .floor import CompositeFloor, DirectFloor
from .formats import pool as pool_format
from .metrics import CORNERS, REPETITION, corner_figures, repetition
from .progress import ProgressFn
from .surface import TiledSurface
from .variants import VariantSet
from .water import harmonics_bound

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

    def __post_init__(self) -> None:
        if not isinstance(self.size, (tuple, list)) or len(self.size) != 2:
            raise CausticsError(f"pool size {self.size!r} must be (width, height) in tiles, "
                                "e.g. (8, 5)")
        tiling.check_size(*self.size)
        limits.check_seed("seed", self.seed)
        if self.frames is not None and (isinstance(self.frames, (str, bytes)) or not all(
                isinstance(f, (int, np.integer)) and not isinstance(f, bool) and f >= 0
                for f in self.frames)):
            raise CausticsError(f"frames {self.frames!r} must be a list of frame numbers "
                                ">= 0, or None for all")
        for name in ("periodic", "direct", "preview", "surface"):
            if not isinstance(getattr(self, name), bool):
                raise CausticsError(f"{name} {getattr(self, name)!r} must be True or False")
        if self.png_bits not in (8, 16) or isinstance(self.png_bits, bool):
            raise CausticsError(f"PNG bits {self.png_bits!r} must be 8 or 16")

    def floor_pixels(self, params: BakeParams) -> tuple[int, int]:
        """The floor's (columns, rows) of pixels for a bake of ``params``."""
        width, height = self.size
        return width * params.map_res, height * params.map_res

    def memory_estimate(self, params: BakeParams) -> int:
        """Peak bytes of making this pool from a bake of ``params``: a floor frame (GL
        target, read-back, tone curve and encoders, about 70 bytes a pixel and channel),
        and for the surface export or ``direct`` the assembled surface grids, the used
        tiles' spectra and the direct renderer's vertex buffers."""
        width, height = self.size
        columns, rows = self.floor_pixels(params)
        channels, target = params.channels, 4 if params.rgb else 1
        need = columns * rows * (8 * target + 64 * channels)
        if self.surface or self.direct:
            n = params.surface.tile_res
            vertices = (width * n + 1) * (height * n + 1)
            used = min(width * height, len(params.tiles))
            harmonics = harmonics_bound(params.surface.water, params.surface.geometry)
            need += (36 * vertices + used * 48 * harmonics * (n + 1) ** 2
                     + (250 * vertices if self.direct else 0))
        return need + params.surface.memory_estimate()

    def check_floor(self, params: BakeParams) -> None:
        """Refuse, before any tile is laid, a floor larger than GL allows or than the
        memory budget for a bake of ``params``."""
        columns, rows = self.floor_pixels(params)
        if max(columns, rows) > limits.GL_MAX_SIDE:
            raise CausticsError(f"pool floor of {columns}x{rows} pixels exceeds the limit of "
                                f"{limits.GL_MAX_SIDE} pixels a side: use a smaller --size "
                                "or bake with a lower --map-res")
        limits.check_memory(f"a pool of {columns}x{rows} floor pixels"
                            + (" and its water surface" if self.surface or self.direct
                               else ""), self.memory_estimate(params),
                            "use a smaller --size, --no-surface, or a bake with a lower "
                            "--map-res or --tile-res")


def lay_tiles(options: PoolOptions, margin: int = 0) -> np.ndarray:
    """The pool's tiling ``tiles[row, col]`` (H x W, ``caustics tiling``'s for the
    same size and seed), with ``margin`` more tiles around it on every side."""
    width, height = options.size
    if options.periodic:
        return tiling.periodic(width, height, margin)
    return tiling.aperiodic(width, height, options.seed, margin)


def lay_cells(options: PoolOptions, variants: VariantSet) -> tuple[np.ndarray, np.ndarray]:
    """The pool's Ammann tiling and the tile variant of each of its cells, both H x W;
    the tiles around the pool decide the corners on its border."""
    around = lay_tiles(options, margin=1)
    return around[1:-1, 1:-1], variants.assign(around)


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
    options.check_floor(bake.params)
    tiles, cells = lay_cells(options, bake.variants)
    frames = check_frames(list(range(bake.frames)) if options.frames is None
                          else list(options.frames), bake.frames)
    if not options.direct:
        check_maps(bake, tuple(int(t) for t in np.unique(cells)), frames)
    if Path(out).resolve() == bake.path.resolve():
        raise CausticsError(f"--out {out} is the bake folder: choose another --out")
    formats.check_kind(out, formats.POOL)
    water = (TiledSurface(bake.params.rendered_surface, cells, progress)
             if options.surface or options.direct else None)
    floor = (DirectFloor(gl, bake, cells, water) if options.direct
             else CompositeFloor(gl, bake, cells))
    outputs = _outputs(bake, options, water if options.surface else None)
    # Built beside ``out`` and switched in whole: a failed or killed run keeps the old pool.
    with formats.building(out, formats.POOL) as staging:
        try:
            records, gif, exposure = _frames(bake, cells, frames, options, staging, floor,
                                             outputs, progress)
        finally:
            floor.release()
        period_ms = round(1000 * bake.params.surface.water.loop_seconds / bake.frames)
        preview = pool_format.write_preview(staging, gif, period_ms) if gif else None
        manifest = _manifest(bake, tiles, cells, frames, options, records, exposure, preview)
        pool_format.write_pool_manifest(staging, manifest)
    return {"kind": formats.POOL.name, "version": formats.POOL.version, **manifest}


def _frames(bake: Bake, cells: np.ndarray, frames: list[int], options: PoolOptions,
            out: Path, floor: CompositeFloor | DirectFloor, outputs: list[Output],
            progress: ProgressFn | None) -> tuple[list[dict], list, float]:
    """Make, measure and write every frame of the pool of tile variants ``cells``."""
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
        incoming = sum(bake.records[int(v), frame].flux for v in cells.ravel())
        total = map_flux(image, bake.params.pixel_size)
        record.update(flux_in=incoming, flux_total=total, flux_lost=incoming - total,
                      repetition=repetition(image, bake.params.map_res),
                      corners=corner_figures(image, cells.shape, bake.params.map_res),
                      time_s=frame * bake.params.surface.water.loop_seconds / bake.frames)
        records.append(record)
        if options.preview:
            gif.append(pool_format.preview_frame(tone))
        if progress:
            progress(k + 1, len(frames), "pool")
    return records, gif, exposure


def _manifest(bake: Bake, tiles: np.ndarray, cells: np.ndarray, frames: list[int],
              options: PoolOptions, records: list[dict], exposure: float,
              preview: str | None) -> dict:
    p, size, res = bake.params.pixel_size, bake.params.surface.tile_size, bake.params.map_res
    height, width = tiles.shape
    known = [r["repetition"] for r in records if r["repetition"] is not None]
    corners = {}
    for name in ("corners", "edges", "inside"):
        values = [r["corners"][name] for r in records if r["corners"][name] is not None]
        corners[name] = float(np.mean(values)) if values else None
    return {"tiling": tiles.tolist(), "variants": cells.tolist(),
            "corner_scheme": bake.params.surface.corners,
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
            "corners": {"value": corners, "definition": CORNERS},
            "files": records, "bake": bake.describe()}
