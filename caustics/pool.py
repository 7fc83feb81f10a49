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
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

from . import bake as bake_mod
from . import exr, png, tiling
from .atomic import atomic_path, ensure_dir, write_json_atomic
from .bake import BakeParams, MapRecord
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


# --- the bake --------------------------------------------------------------------


@dataclass(frozen=True)
class Bake:
    """A validated bake directory: its manifest, parameters and map records."""

    path: Path
    params: BakeParams
    params_hash: str
    records: dict[tuple[int, int], MapRecord]   # (tile, frame) -> record

    @property
    def frames(self) -> int:
        """Frames per loop."""
        return self.params.surface.frames

    @property
    def channels(self) -> tuple[str, ...]:
        """EXR channel names of the maps ("Y" or "R", "G", "B")."""
        return self.params.channel_names

    def read(self, tile: int, frame: int) -> np.ndarray:
        """One map, float32 (rows, cols) or (rows, cols, 3) irradiance."""
        return bake_mod.read_map(self.path, self.records[tile, frame], self.channels)

    def describe(self) -> dict[str, object]:
        """Where a pool came from, for its manifest."""
        return {"path": str(self.path.resolve()), "params_hash": self.params_hash,
                "params": self.params.to_dict()}


def load_bake(path: str | Path) -> Bake:
    """Read and check ``path/manifest.json`` and that every map it lists exists.

    Any problem (missing folder, no or corrupt manifest, another format or
    version, a partial bake) raises one CausticsError naming it and the fix.
    """
    path = Path(path)
    redo = f"re-run caustics bake --out {path} with the same options"
    if not path.is_dir():
        raise CausticsError(f"bake directory {path} not found: run caustics bake --out {path} "
                            "first, or point --bake at an existing bake")
    doc = _read_manifest(path, redo)
    try:
        params = BakeParams.from_dict(doc["params"])
        records = [MapRecord(**{**r, "rect": tuple(r["rect"]), "pixels": tuple(r["pixels"]),
                                "offset_px": tuple(r["offset_px"])}) for r in doc["maps"]]
        digest = str(doc["params_hash"])
    except (KeyError, TypeError, ValueError, CausticsError) as exc:
        raise CausticsError(f"{path / 'manifest.json'} is corrupt ({exc}): {redo} "
                            "and --force") from exc
    if params.digest() != digest:
        raise CausticsError(f"{path / 'manifest.json'} is inconsistent: its params do not "
                            f"give its params_hash {digest}; {redo} and --force")
    index = {(r.tile, r.frame): r for r in records}
    _check_complete(path, params, index, redo)
    return Bake(path, params, digest, index)


def _read_manifest(path: Path, redo: str) -> dict:
    manifest = path / "manifest.json"
    if not manifest.is_file():
        raise CausticsError(f"{path} has no manifest.json, so it is not a finished bake: "
                            f"{redo} to complete it")
    try:
        doc = json.loads(manifest.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise CausticsError(f"{manifest} is unreadable or corrupt ({exc}): {redo} and "
                            "--force") from exc
    if not isinstance(doc, dict) or doc.get("format") != bake_mod.FORMAT:
        found = doc.get("format") if isinstance(doc, dict) else None
        raise CausticsError(f"{manifest} is not a caustics bake (format {found!r}): point "
                            "--bake at a folder made by caustics bake")
    if doc.get("version") != bake_mod.FORMAT_VERSION:
        raise CausticsError(f"{manifest} is bake format version {doc.get('version')!r} but "
                            f"this caustics reads version {bake_mod.FORMAT_VERSION}: bake it "
                            "again with this version (caustics bake ... --force)")
    return doc


def _check_complete(path: Path, params: BakeParams, index: dict[tuple[int, int], MapRecord],
                    redo: str) -> None:
    for tile in bake_mod.BAKED_TILES:
        for frame in range(params.surface.frames):
            record = index.get((tile, frame))
            if record is None:
                raise CausticsError(f"{path / 'manifest.json'} has no map of tile {tile} "
                                    f"frame {frame} (a partial bake): {redo} to complete it")
            if not (path / record.file).is_file():
                raise CausticsError(f"bake {path} is partial: map {record.file} is missing; "
                                    f"{redo} to complete it")


def check_maps(bake: Bake, tiles: tuple[int, ...], frames: list[int]) -> None:
    """Check the header of every map a pool will read against the manifest (its
    ``caustics:params`` hash and pixel size), before anything is written."""
    for tile in tiles:
        for frame in frames:
            record = bake.records[tile, frame]
            file = bake.path / record.file
            size, header = exr.read_header(file)
            disagree = (f"(the manifest disagrees with its files): bake it again with "
                        f"caustics bake --out {bake.path} --force")
            if header.get("caustics:params") != bake.params_hash:
                raise CausticsError(f"{file} comes from a bake with other parameters than "
                                    f"{bake.path / 'manifest.json'} {disagree}")
            if size != tuple(record.pixels):
                raise CausticsError(f"{file} is {size[0]}x{size[1]} pixels but the manifest "
                                    f"says {record.pixels[0]}x{record.pixels[1]} {disagree}")


def parse_frames(text: str, count: int) -> list[int]:
    """Frames of a selection like ``0``, ``0-15``, ``0,4,8`` or ``0-3,8`` (inclusive
    ranges), sorted and unique; CausticsError if malformed or not in 0..count-1."""
    frames: set[int] = set()
    for part in text.split(","):
        match = re.fullmatch(r"\s*(\d+)\s*(?:-\s*(\d+)\s*)?", part)
        if not match:
            raise CausticsError(f"frame selection {text!r} is malformed: write frames like "
                                "0, 0-15 or 0,4,8")
        first = int(match.group(1))
        last = int(match.group(2)) if match.group(2) is not None else first
        if last < first:
            raise CausticsError(f"frame range {part.strip()!r} runs backwards: write "
                                f"{last}-{first}")
        frames.update(range(first, last + 1))
    return check_frames(sorted(frames), count)


def check_frames(frames: list[int], count: int) -> list[int]:
    """``frames`` if it is a non-empty list of frames of a ``count``-frame bake."""
    if not frames:
        raise CausticsError("no frames selected: give e.g. --frames 0-15, or leave it out "
                            "for all frames")
    for frame in frames:
        if not 0 <= frame < count:
            raise CausticsError(f"frame {frame} is out of range: the bake has {count} frames "
                                f"(0-{count - 1})")
    return frames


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
