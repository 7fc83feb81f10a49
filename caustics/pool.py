"""The pool: lay baked tiles along a tiling, composite every frame, export the floor
and the water surface of the same pool.

A pool of W x H tiles of side L (m) covers x in [0, W*L], y in [0, H*L]; its
floor images have ``map_res`` pixels per tile and follow the package
conventions (row 0 north).  Frames are processed one at a time, so memory holds
one floor frame (plus, for the surface export or ``direct``, the used tiles'
surface spectra, independent of the number of frames).

Two ways to make the floor of a frame:

* composite (default): every tile's oversized baked map summed at its place
  (:mod:`caustics.composite`), cropped to the floor;
* direct (reference): the same surface tiles assembled into one pool surface and
  refracted in one pass by :class:`caustics.refraction.CausticRenderer` onto the
  same pixel grid.

Both lose the light that leaves the floor; it is reported per frame as
``lost`` = (flux of the used maps, one per tile placement) - (floor total),
fluxes in units of sun irradiance x m^2.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

from . import bake as bake_mod
from . import exr, png, tiling
from .atomic import atomic_path, ensure_dir, write_json_atomic
from .bake_dir import Bake, check_frames, check_maps
from .composite import Compositor
from .context import GL
from .errors import CausticsError
from .noise import assemble
from .optics import normals
from .progress import ProgressFn
from .refraction import CausticRenderer, MapGrid
from .surface import SurfaceParams, SurfaceSynthesizer
from .water import FIRST_ORDER

FORMAT = "caustics-pool"
FORMAT_VERSION = 1
PREVIEW_MAX_SIDE = 512  # pixels; larger floors are box-downscaled in the GIF
REPETITION = ("mean over frames of max(r_x, r_y), where r_d is the autocorrelation of "
              "the floor (channel mean for RGB) minus its mean at a lag of one tile "
              "(map_res pixels) along d, divided by its zero-lag value (the variance); "
              "1 = repeats every tile, about 0 = no repetition")


# --- the water surface of the pool --------------------------------------------


class PoolSurface:
    """The pool's water surface, one frame at a time, from the same surface tiles.

    Holds the used tiles' surface spectra (complex; used tiles x kept harmonics x
    (N+1)^2 x 48 bytes, independent of the frame count) and assembles a frame's
    (H*N+1) x (W*N+1) vertex grids on demand, as :func:`caustics.noise.assemble`.
    """

    def __init__(self, params: SurfaceParams, tiles: np.ndarray,
                 progress: ProgressFn | None = None) -> None:
        synth = SurfaceSynthesizer(params)
        used = np.unique(tiles)
        self.tile_res = params.tile_res
        self._local = np.searchsorted(used, tiles)  # the tiling in indices into _spectra
        self._spectra = []
        self._last: tuple[int, dict[str, np.ndarray]] | None = None
        for k, tile in enumerate(used):
            self._spectra.append(synth.spectrum(int(tile)))
            if progress:
                progress(k + 1, len(used), "surface tiles")

    def frame(self, frame: int) -> dict[str, np.ndarray]:
        """Height (m) and world gradients, float32 (H*N+1, W*N+1) each."""
        # The export and the direct path both ask for the frame: assemble it once.
        if self._last is None or self._last[0] != frame:
            tiles = [s.frame(frame) for s in self._spectra]
            self._last = (frame, {name: assemble([t[name].astype(np.float32) for t in tiles],
                                                 self._local, self.tile_res)
                                  for name in FIRST_ORDER})
        return self._last[1]


# --- the floor ------------------------------------------------------------------


class CompositeFloor:
    """Floor frames composited from the baked maps."""

    def __init__(self, gl: GL, bake: Bake, tiles: np.ndarray) -> None:
        self.bake = bake
        self.compositor = Compositor(gl, tiles, bake.params.map_res, bake.params.channels)

    def frame(self, frame: int) -> np.ndarray:
        """The floor irradiance of ``frame``, float32 (rows, cols[, 3])."""
        used = self.compositor.used
        maps = {t: self.bake.read(t, frame) for t in used}
        offsets = {t: self.bake.records[t, frame].offset_px for t in used}
        return self.compositor.composite(maps, offsets)

    def release(self) -> None:
        """Free the GL objects."""
        self.compositor.release()


class DirectFloor:
    """Floor frames refracted from the assembled pool surface in one pass (reference)."""

    def __init__(self, gl: GL, bake: Bake, tiles: np.ndarray, water: PoolSurface) -> None:
        rows, cols = tiles.shape
        self.water = water
        params = bake.params
        size, n, res = params.surface.tile_size, params.surface.tile_res, params.map_res
        self.optics = params.optics()
        # The pool's pixel grid: the composite's, with pixel (0, 0) at the north-west corner.
        self.grid = MapGrid(x0=0.0, y1=rows * size, pixel_size=params.pixel_size,
                            rows=rows * res, cols=cols * res)
        self.renderer = CausticRenderer(gl, rows=rows * n, cols=cols * n)
        self.renderer.set_tile((0.0, 0.0, cols * size, rows * size))

    def frame(self, frame: int) -> np.ndarray:
        """The floor irradiance of ``frame``, float32 (rows, cols[, 3])."""
        water = self.water.frame(frame)
        return self.renderer.render(water["height"], water["grad_x"], water["grad_y"],
                                    self.grid, self.optics)

    def release(self) -> None:
        """Free the GL objects."""
        self.renderer.release()


def repetition(image: np.ndarray, lag: int) -> float | None:
    """How much a floor repeats at a lag of ``lag`` pixels (one tile): see REPETITION.

    Returns max(r_x, r_y) for one image, None if the floor is not longer than
    the lag along either axis, 0 for a uniform image.
    """
    values = image if image.ndim == 2 else image.mean(axis=-1)
    centred = values.astype(np.float64) - values.mean()
    variance = float(np.mean(centred**2))
    lags = []
    if centred.shape[1] > lag:
        lags.append(float(np.mean(centred[:, :-lag] * centred[:, lag:])))
    if centred.shape[0] > lag:
        lags.append(float(np.mean(centred[:-lag] * centred[lag:])))
    if not lags:
        return None
    return max(lags) / variance if variance > 0 else 0.0


# --- the pipeline ---------------------------------------------------------------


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


def _check_out(out: Path, bake: Bake) -> Path:
    if out.resolve() == bake.path.resolve():
        raise CausticsError(f"--out {out} is the bake folder: choose another --out")
    manifest = out / "manifest.json"
    if manifest.is_file():
        try:
            kind = json.loads(manifest.read_text()).get("format")
        except (OSError, UnicodeDecodeError, ValueError, AttributeError):
            kind = None
        if kind != FORMAT:
            raise CausticsError(f"{out} holds something other than a pool (its manifest.json "
                                "is not a caustics pool's): choose another --out")
    return ensure_dir(out)


def make_pool(gl: GL, bake: Bake, out: str | Path, options: PoolOptions = PoolOptions(),
              progress: ProgressFn | None = None) -> dict:
    """Make and export the pool's floor (and surface) for the selected frames.

    Everything that can be checked is checked before the first file is written;
    each file is written atomically and ``manifest.json`` last.  Returns the
    manifest (also written).
    """
    tiles = lay_tiles(options)
    frames = check_frames(list(range(bake.frames)) if options.frames is None
                          else list(options.frames), bake.frames)
    if options.png_bits not in (8, 16):
        raise CausticsError(f"PNG bits {options.png_bits} must be 8 or 16")
    used = tuple(int(t) for t in np.unique(tiles))
    if not options.direct:
        check_maps(bake, used, frames)
    out = _check_out(Path(out), bake)
    water = (PoolSurface(bake.params.surface, tiles, progress)
             if options.surface or options.direct else None)
    floor = (DirectFloor(gl, bake, tiles, water) if options.direct
             else CompositeFloor(gl, bake, tiles))
    try:
        records, gif, exposure = _frames(bake, tiles, frames, options, out, floor,
                                         water if options.surface else None, progress)
    finally:
        floor.release()
    if gif:
        _write_gif(out / "floor_preview.gif", gif, bake)
    manifest = _manifest(bake, tiles, frames, options, records, exposure)
    write_json_atomic(out / "manifest.json", manifest)
    return manifest


def _frames(bake: Bake, tiles: np.ndarray, frames: list[int], options: PoolOptions,
            out: Path, floor: CompositeFloor | DirectFloor, water: PoolSurface | None,
            progress: ProgressFn | None) -> tuple[list[dict], list[Image.Image], float]:
    """Make, measure and write every frame; ``water`` is the surface to export, if any."""
    records, gif = [], []
    exposure = 1.0
    for k, frame in enumerate(frames):
        image = floor.frame(frame)
        if k == 0:  # one exposure for the sequence, so the animation does not flicker
            exposure = png.auto_exposure(image)
        tone = png.tonemap(image, exposure)
        record = _write_floor(out, frame, image, tone, bake, options.png_bits)
        if water is not None:
            record.update(_write_surface(out, frame, water.frame(frame)))
        incoming = sum(bake.records[int(t), frame].flux for t in tiles.ravel())
        total = bake_mod.map_flux(image, bake.params.pixel_size)
        record.update(flux_in=incoming, flux_total=total, flux_lost=incoming - total,
                      repetition=repetition(image, bake.params.map_res),
                      time_s=frame * bake.params.surface.water.loop_seconds / bake.frames)
        records.append(record)
        if options.preview:
            gif.append(_preview_frame(tone))
        if progress:
            progress(k + 1, len(frames), "pool")
    return records, gif, exposure


def _write_floor(out: Path, frame: int, image: np.ndarray, tone: np.ndarray, bake: Bake,
                 bits: int) -> dict:
    planes = [image] if image.ndim == 2 else list(np.moveaxis(image, -1, 0))
    exr_name, png_name = f"floor.{frame:04d}.exr", f"floor.{frame:04d}.png"
    exr.write_exr(out / exr_name, dict(zip(bake.channels, planes, strict=True)),
                  attributes={"caustics:bake": bake.params_hash, "caustics:frame": frame})
    png.write_png(out / png_name, png.to_png_array(tone, bits), bits)
    return {"frame": frame, "floor_exr": exr_name, "floor_png": png_name}


def _write_surface(out: Path, frame: int, water: dict[str, np.ndarray]) -> dict:
    height_name = f"surface_height.{frame:04d}.exr"
    normal_name = f"surface_normal.{frame:04d}.exr"
    exr.write_exr(out / height_name, {"height": water["height"]})
    normal = normals(water["grad_x"], water["grad_y"]).astype(np.float32)
    exr.write_exr(out / normal_name, {axis: normal[..., i] for i, axis in enumerate("XYZ")})
    return {"surface_height": height_name, "surface_normal": normal_name}


def _preview_frame(tone: np.ndarray) -> Image.Image:
    frame = Image.fromarray(png.to_png_array(tone, 8))
    factor = math.ceil(max(frame.size) / PREVIEW_MAX_SIDE)
    if factor > 1:
        frame = frame.resize((max(frame.width // factor, 1), max(frame.height // factor, 1)),
                             Image.Resampling.BOX)
    return frame


def _write_gif(path: Path, frames: list[Image.Image], bake: Bake) -> None:
    """A GIF that loops forever at the bake's frame rate."""
    period_ms = round(1000 * bake.params.surface.water.loop_seconds / bake.frames)
    with atomic_path(path) as tmp:
        frames[0].save(tmp, format="GIF", save_all=True, append_images=frames[1:], loop=0,
                       duration=period_ms)


def _manifest(bake: Bake, tiles: np.ndarray, frames: list[int], options: PoolOptions,
              records: list[dict], exposure: float) -> dict:
    p, size, res = bake.params.pixel_size, bake.params.surface.tile_size, bake.params.map_res
    height, width = tiles.shape
    known = [r["repetition"] for r in records if r["repetition"] is not None]
    return {"format": FORMAT, "version": FORMAT_VERSION, "tiling": tiles.tolist(),
            "size": [width, height], "seed": None if options.periodic else options.seed,
            "periodic": options.periodic, "method": "direct" if options.direct else "composite",
            "tile_size": size, "pixel_size": p, "tile_pixels": res,
            "world_size": [width * size, height * size], "pixels": [width * res, height * res],
            "surface_vertices": ([width * bake.params.surface.tile_res + 1,
                                  height * bake.params.surface.tile_res + 1]
                                 if options.surface else None),
            "channels": list(bake.channels), "frames": frames, "loop_frames": bake.frames,
            "exposure": exposure, "png_bits": options.png_bits,
            "preview": "floor_preview.gif" if options.preview else None,
            "repetition": {"value": float(np.mean(known)) if known else None,
                           "definition": REPETITION},
            "files": records, "bake": bake.describe()}
