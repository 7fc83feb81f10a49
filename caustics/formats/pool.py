"""The pool folder: per frame the floor's caustics and the water surface, a preview.

::

    POOLDIR/.caustics-kind               "caustics-pool"
    POOLDIR/floor.FFFF.exr               floor irradiance (Y, or R, G, B), row 0 north,
                                           float32, tiled (64 px) and mip-mapped
    POOLDIR/floor.FFFF.png               the same (its first MIP level at most 16384
                                           pixels a side), tone-mapped for people
    POOLDIR/wall_WALL.FFFF.exr           a side wall's irradiance (WALL north, east,
    POOLDIR/wall_WALL.FFFF.png             south, west), row 0 at the water line
    POOLDIR/box.png                      the first frame's floor and walls unfolded
    POOLDIR/surface_height.FFFF.exr      the pool's water surface (see .surface)
    POOLDIR/surface_normal.FFFF.exr
    POOLDIR/floor_preview.gif            a looping preview
    POOLDIR/manifest.json                written last

Each per-frame output is one function ``(folder, frame) -> {key: file name}``
whose keys are stored in the frame's manifest entry; a new output (walls,
atlases, video) is one more such function here, chosen in :mod:`caustics.pool`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, TypeVar

import numpy as np
from PIL import Image

from caustics.core.errors import CausticsError
from caustics.core.shared import WALLS
from caustics.formats import FolderKind, read_typed, surface
from caustics.formats.bake import BakeSource
from caustics.formats.schema import FileName, encode
from caustics.io import exr, png, tiled_exr, tone, video
from caustics.io.atomic import atomic_path
from caustics.model.box import pool_walls, wall_rows
from caustics.model.params import BakeParams
from caustics.tiling import ammann as tiling
from caustics.tiling.variants import variant_set

PREVIEW = "floor_preview.gif"
PREVIEW_MAX_SIDE = video.GIF_MAX_SIDE  # pixels; larger floors are box-downscaled
BAKE_ATTR = "caustics:bake"    # EXR header of a floor: the bake's parameter hash
FRAME_ATTR = "caustics:frame"  # EXR header of a floor: its frame
WALL_ATTR = "caustics:wall"    # EXR header of a wall: which one it is
FREEBOARD_ATTR = "caustics:freeboard"  # and the freeboard (m, as text: EXR floats are
# float32) whose shade it holds
T = TypeVar("T")


def floor_name(frame: int, ext: str) -> str:
    """The floor of ``frame`` as ``ext`` ("exr" or "png")."""
    return f"floor.{frame:04d}.{ext}"


def wall_name(wall: str, frame: int, ext: str) -> str:
    """Wall ``wall`` (north, east, south, west) of ``frame`` as ``ext``."""
    return f"wall_{wall}.{frame:04d}.{ext}"


BOX = "box.png"


def surface_names(frame: int) -> dict[str, str]:
    """The pool surface's height and normal files of ``frame``."""
    return {q: f"surface_{q}.{frame:04d}.exr" for q in ("height", "normal")}


class FloorWriter:
    """One frame's floor, given in chunks: ``floor.FFFF.exr``, tiled and mip-mapped
    (:mod:`caustics.io.tiled_exr`; memory independent of the floor's area), and
    ``floor.FFFF.png`` of its first MIP level at most :data:`PNG_MAX_SIDE` a side
    (level 0 for floors up to 64 tiles of 256 pixels), streamed in bands of rows.
    ``size`` is the floor's (columns, rows) of pixels."""

    def __init__(self, folder: Path, frame: int, size: tuple[int, int],
                 channels: tuple[str, ...], bake_hash: str) -> None:
        self.names = {"floor_exr": floor_name(frame, "exr"),
                      "floor_png": floor_name(frame, "png")}
        self.folder, self.size, self.mono = folder, size, len(channels) == 1
        self.exr_path = folder / self.names["floor_exr"]
        with ExitStack() as files:  # kept open until close(), dropped on any failure here
            tmp = files.enter_context(atomic_path(self.exr_path))
            self.exr = tiled_exr.TiledExrWriter(tmp, *size, channels,
                                                {BAKE_ATTR: bake_hash, FRAME_ATTR: frame})
            self._files = files.pop_all()

    def add(self, x: int, y: int, image: np.ndarray) -> None:
        """Floor pixels from column ``x``, row ``y`` (float32 (rows, cols[, 3]))."""
        self.exr.add(x, y, image)

    def close(self, exposure: float, bits: int,
              check: Callable[[], None] | None = None) -> dict[str, str]:
        """Finish the EXR, then write the PNG from it; the two files' names.
        ``check`` is called before each band of the PNG and may raise to stop
        (:meth:`caustics.pool.pipeline.Lanes.check`)."""
        with self._files:
            self.exr.close()
        level = png_level(self.size)
        width, height = tiled_exr.level_sizes(*self.size)[level]
        png.write_png_bands(self.folder / self.names["floor_png"], width, height,
                            (tone.to_png_array(self._plane(band, exposure), bits) for band in
                             _checked(read_bands(self.exr_path, level, height), check)),
                            bits, PNG_LEVEL, colour="srgb")
        return self.names

    def _plane(self, band: np.ndarray, exposure: float) -> np.ndarray:
        return tone.tonemap(band[..., 0] if self.mono else band, exposure)

    def abort(self) -> None:
        """Drop the unfinished EXR."""
        self.exr.abort()
        self._files.__exit__(RuntimeError, RuntimeError("aborted"), None)


PNG_MAX_SIDE = 16384  # pixels: floor PNGs are the first MIP level at most this wide
_BAND_ROWS = 4 * tiled_exr.TILE
# zlib level of the pool's PNGs (floor, walls, box): chosen by time against size, see
# BENCHMARKS.md ("Pool frames as a pipeline"); the pixels do not depend on it.
PNG_LEVEL = 4


def _checked(items: Iterable[T], check: Callable[[], None] | None) -> Iterator[T]:
    """``items``, calling ``check`` before each."""
    for item in items:
        if check is not None:
            check()
        yield item


def png_level(size: tuple[int, int]) -> int:
    """The MIP level of a floor of ``size`` (columns, rows) that its PNG shows."""
    return tiled_exr.fitting_level(*size, PNG_MAX_SIDE)


def read_bands(path: Path, level: int, height: int) -> Iterator[np.ndarray]:
    """A floor EXR's MIP level ``level`` (``height`` rows) in bands of rows, top first."""
    for first in range(0, height, _BAND_ROWS):
        yield tiled_exr.read_level(path, level, (first, min(first + _BAND_ROWS, height)))


def floor_level(folder: Path, frame: int, level: int) -> np.ndarray:
    """MIP level ``level`` of a frame's floor EXR, float32 (rows, cols[, 3])."""
    image = tiled_exr.read_level(folder / floor_name(frame, "exr"), level)
    return image[..., 0] if image.shape[2] == 1 else image


def write_walls(folder: Path, frame: int, images: dict[str, np.ndarray],
                tones: dict[str, np.ndarray], channels: tuple[str, ...], bake_hash: str,
                bits: int, freeboard: float, check: Callable[[], None] | None = None
                ) -> dict[str, str]:
    """Each wall of one frame as EXR and PNG (as the floor's :class:`FloorWriter`), its
    EXR stamped with the bake, the frame, the wall and the ``freeboard`` (m) that shaded
    it; ``check`` is called before each wall (see :meth:`FloorWriter.close`)."""
    names = {}
    for wall, image in _checked(images.items(), check):
        exr_name, png_name = wall_name(wall, frame, "exr"), wall_name(wall, frame, "png")
        exr.write_exr(folder / exr_name, exr.named_planes(image, channels),
                      attributes={BAKE_ATTR: bake_hash, FRAME_ATTR: frame, WALL_ATTR: wall,
                                  FREEBOARD_ATTR: repr(float(freeboard))})
        png.write_png(folder / png_name, tone.to_png_array(tones[wall], bits), bits, PNG_LEVEL,
                      colour="srgb")
        names.update({f"wall_{wall}_exr": exr_name, f"wall_{wall}_png": png_name})
    return names


def write_box(folder: Path, floor_tone: np.ndarray, wall_tones: dict[str, np.ndarray],
              bits: int) -> str:
    """Tone-mapped floor and walls unfolded into one PNG (:func:`unfolded_box`)."""
    png.write_png(folder / BOX, tone.to_png_array(unfolded_box(floor_tone, wall_tones), bits),
                  bits, PNG_LEVEL, colour="srgb")
    return BOX


def unfolded_box(floor: np.ndarray, walls: dict[str, np.ndarray]) -> np.ndarray:
    """Floor and walls in one picture, as the pool's box folded flat: each wall
    hinged outwards at its floor edge (north above, east right, south below, west
    left), so light crossing a floor edge continues onto the wall beyond it.
    ``floor`` is (rows, cols[, c]), the walls as
    :meth:`caustics.transport.walls.WallRenderer.render` gives them; the corners
    outside the cross are 0."""
    depth = walls["north"].shape[0]
    rows, cols = floor.shape[:2]
    box = np.zeros((rows + 2 * depth, cols + 2 * depth) + floor.shape[2:], floor.dtype)
    box[depth:depth + rows, depth:depth + cols] = floor
    box[:depth, depth:depth + cols] = walls["north"]                     # water line on top
    box[depth:depth + rows, depth + cols:] = walls["east"][::-1].swapaxes(0, 1)
    box[depth + rows:, depth:depth + cols] = walls["south"][::-1, ::-1]
    box[depth:depth + rows, :depth] = walls["west"].swapaxes(0, 1)[::-1]
    return box


def write_surface(folder: Path, frame: int, water: dict[str, np.ndarray], bake_hash: str
                  ) -> dict[str, str]:
    """The pool's water surface of one frame (height and normal EXRs, stamped with the
    bake and the frame as the floor is)."""
    names = surface_names(frame)
    surface.write_frame(folder, names, water, {BAKE_ATTR: bake_hash, FRAME_ATTR: frame})
    return {f"surface_{q}": name for q, name in names.items()}


def preview_frame(floor: np.ndarray, exposure: float) -> Image.Image:
    """One GIF frame of a floor's MIP level (linear), tone-mapped and box-downscaled
    to at most PREVIEW_MAX_SIDE (:func:`caustics.io.video.gif_frame`)."""
    return video.gif_frame(tone.to_png_array(tone.tonemap(floor, exposure), 8))


def preview_level(size: tuple[int, int]) -> int:
    """The MIP level of a floor of ``size`` (columns, rows) the preview is made from:
    the first at most twice PREVIEW_MAX_SIDE (read whole, then box-downscaled)."""
    return tiled_exr.fitting_level(*size, 2 * PREVIEW_MAX_SIDE)


def write_preview(folder: Path, frames: list[Image.Image], fps: float) -> str:
    """A GIF that loops forever at ``fps`` frames a second (:func:`caustics.io.video.write_gif`)."""
    video.write_gif(folder / PREVIEW, frames, fps)
    return PREVIEW


# --- The manifest -----------------------------------------------------------------


@dataclass(frozen=True)
class WallEntry:
    """Where one side wall's image lies in the world (m, z up; see
    :meth:`caustics.transport.walls.Wall.world`)."""

    left: tuple[float, float, float]    # its left end at the water line, seen from inside
    right: tuple[float, float, float]
    u: tuple[float, float, float]       # unit vector of its columns
    v: tuple[float, float, float]       # of its rows (down)
    normal: tuple[float, float, float]  # inward
    z: tuple[float, float]              # from the floor to the still water line
    length_m: float
    pixels: tuple[int, int]             # its image's (columns, rows)


@dataclass(frozen=True)
class PoolWalls:
    """The manifest's ``walls``: each side wall's place, by name, in :data:`WALLS` order."""

    order: tuple[str, ...]
    rows: str
    columns: str
    north: WallEntry
    east: WallEntry
    south: WallEntry
    west: WallEntry

    def check(self) -> None:
        if self.order != WALLS:
            raise ValueError(f"walls.order is {list(self.order)}, not {list(WALLS)}")
        if any(self.entry(w).pixels[0] < 1 or self.entry(w).pixels[1] < 1 for w in WALLS):
            raise ValueError("a wall image has no pixels")

    def entry(self, wall: str) -> WallEntry:
        """The wall named ``wall`` (one of :data:`WALLS`)."""
        return getattr(self, wall)


def walls_entry(params: BakeParams, floor_px: tuple[int, int]) -> PoolWalls:
    """The manifest's ``walls`` of a pool of ``floor_px`` (columns, rows) floor pixels
    of a bake of ``params``: each wall's place in the world and its image's size."""
    p, depth = params.pixel_size, params.depth
    height = wall_rows(depth, p)
    return PoolWalls(order=WALLS, rows="row 0 at the still water line, down to the floor",
                     columns="along the wall, left to right as seen from inside the pool",
                     **{w.name: WallEntry(**{k: tuple(v) if isinstance(v, list) else v
                                             for k, v in w.world(p, floor_px, depth).items()},
                                          pixels=(w.length_px, height))
                        for w in pool_walls(floor_px)})


@dataclass(frozen=True)
class PoolFiles:
    """One frame's entry in ``files``: its files (None for outputs the pool was made
    without) and its light budget (sun irradiance x m^2)."""

    frame: int
    time_s: float
    floor_exr: FileName
    floor_png: FileName
    flux_in: float                 # refracted into the water over the pool
    flux_blocked: float            # kept off the water by the walls above it
    flux_total: float              # on the floor
    flux_walls: dict[str, float] | None  # on each wall (None: no walls)
    flux_lost: float               # in minus floor and walls
    repetition: float | None       # this frame's metrics (see PoolManifest)
    corners: dict[str, float | None]
    wall_north_exr: FileName | None = None
    wall_north_png: FileName | None = None
    wall_east_exr: FileName | None = None
    wall_east_png: FileName | None = None
    wall_south_exr: FileName | None = None
    wall_south_png: FileName | None = None
    wall_west_exr: FileName | None = None
    wall_west_png: FileName | None = None
    surface_height: FileName | None = None
    surface_normal: FileName | None = None

    def wall(self, wall: str, ext: str) -> FileName | None:
        """The file of wall ``wall`` as ``ext`` ("exr" or "png"), None if none."""
        return getattr(self, f"wall_{wall}_{ext}")

    def names(self) -> tuple[FileName, ...]:
        """Every file of the frame."""
        return tuple(n for n in (self.floor_exr, self.floor_png,
                                 *(self.wall(w, e) for w in WALLS for e in ("exr", "png")),
                                 self.surface_height, self.surface_normal) if n is not None)


@dataclass(frozen=True)
class Figure:
    """A measured number and the definition it is measured by."""

    value: float | None
    definition: str


@dataclass(frozen=True)
class Figures:
    """Several measured numbers under one definition."""

    value: dict[str, float | None]
    definition: str


@dataclass(frozen=True)
class PoolManifest:
    """``manifest.json`` of a pool (besides kind and version): lengths in m, images
    [row, col] with row 0 north, sizes (columns, rows)."""

    tiling: tuple[tuple[int, ...], ...]    # Ammann tile of each cell, [row][col]
    variants: tuple[tuple[int, ...], ...]  # tile variant of each cell
    corner_scheme: str
    size: tuple[int, int]                  # cells (columns, rows)
    seed: int | None                       # None when periodic
    origin: tuple[int, int] | None         # the window's (row, col) in the seed's tiling
    periodic: bool
    method: Literal["direct", "composite"]
    tile_size: float
    pixel_size: float
    tile_pixels: int
    world_size: tuple[float, float]
    pixels: tuple[int, int]                # the floor's
    floor_png_level: int                   # the MIP level its PNGs show
    surface_vertices: tuple[int, int] | None  # None: made with --no-surface
    walls: PoolWalls | None                # None: made with --no-walls
    freeboard: float
    channels: tuple[str, ...]
    frames: tuple[int, ...]
    loop_frames: int
    exposure: float                        # the PNGs' tone map (caustics.io.tone)
    png_bits: int
    preview: FileName | None
    box: FileName | None
    repetition: Figure
    corners: Figures
    files: tuple[PoolFiles, ...]           # one per frame, in frame order
    bake: BakeSource

    def _check_cells(self) -> None:
        """ValueError unless the tiling and the variants are the ones the pool's seed (or
        the periodic tiling) lays at its origin: an edited cell would light the floor,
        the page and the renders from another tile, or from none (variant -1, 999)."""
        columns, rows = self.size
        if self.periodic != (self.seed is None) or (self.seed is None) != (self.origin is None):
            raise ValueError("seed and origin must be null exactly when periodic")
        around = (tiling.periodic(columns, rows, 1) if self.periodic
                  else tiling.aperiodic(columns, rows, self.seed, 1, at=tuple(self.origin)))
        if not np.array_equal(around[1:-1, 1:-1], np.asarray(self.tiling)):
            raise ValueError("tiling is not the window its seed and origin lay")
        if not np.array_equal(variant_set(self.corner_scheme).assign(around),
                              np.asarray(self.variants)):
            raise ValueError("variants are not the ones its tiling's corners give")

    def check(self) -> None:
        params = self.bake.bake_params()
        check_made_by(self, params)  # its sizes are its bake's
        if self.walls is not None and encode(self.walls) != encode(walls_entry(params,
                                                                                self.pixels)):
            raise ValueError("walls are not where a pool of its size and bake has them")
        columns, rows = self.size
        if (columns < 1 or rows < 1 or len(self.tiling) != rows or len(self.variants) != rows
                or any(len(r) != columns for r in (*self.tiling, *self.variants))):
            raise ValueError(f"tiling or variants is not {rows} rows of {columns} cells")
        self._check_cells()
        if self.tile_pixels < 1 or self.pixels != (columns * self.tile_pixels,
                                                   rows * self.tile_pixels):
            raise ValueError(f"pixels {list(self.pixels)} are not size x tile_pixels")
        if min(self.tile_size, self.pixel_size) <= 0 or self.exposure <= 0:
            raise ValueError("tile_size, pixel_size and exposure must be positive")
        if self.channels not in (("Y",), ("R", "G", "B")):
            raise ValueError(f"channels {list(self.channels)} are not [Y] or [R, G, B]")
        if self.png_bits not in (8, 16):
            raise ValueError(f"png_bits {self.png_bits} is not 8 or 16")
        if self.surface_vertices is not None and min(self.surface_vertices) < 2:
            raise ValueError(f"surface_vertices {list(self.surface_vertices)} are fewer "
                             "than 2 a side")
        if (not self.frames or self.loop_frames < 1 or len(set(self.frames)) != len(self.frames)
                or not all(0 <= f < self.loop_frames for f in self.frames)
                or [f.frame for f in self.files] != list(self.frames)):
            raise ValueError("frames and files do not list the same frames of the loop")
        for entry in self.files:
            self._check_files(entry)

    def _check_files(self, entry: PoolFiles) -> None:
        walls = [entry.wall(w, e) for w in WALLS for e in ("exr", "png")]
        if any((name is None) != (self.walls is None) for name in walls):
            raise ValueError(f"frame {entry.frame}'s wall files do not match walls")
        surface = (entry.surface_height, entry.surface_normal)
        if any((name is None) != (self.surface_vertices is None) for name in surface):
            raise ValueError(f"frame {entry.frame}'s surface files do not match "
                             "surface_vertices")

    def frame(self, frame: int) -> PoolFiles:
        """The entry of ``frame``; KeyError if the pool lacks it."""
        for entry in self.files:
            if entry.frame == frame:
                return entry
        raise KeyError(frame)

    def names(self) -> tuple[FileName, ...]:
        """Every file the manifest names."""
        return (*(n for n in (self.preview, self.box) if n is not None),
                *(n for entry in self.files for n in entry.names()))

    def scene_names(self, floor: bool) -> tuple[FileName, ...]:
        """The files a scene reads (:func:`read_scene_pool`): every frame's wall and
        surface EXRs, and its floor EXR if ``floor`` (a render lit from a tiles
        export reads no floor file, so it may be missing)."""
        return tuple(n for entry in self.files
                     for n in ((entry.floor_exr,) if floor else ())
                     + tuple(entry.wall(w, "exr") for w in WALLS)
                     + (entry.surface_height, entry.surface_normal) if n is not None)


# --- Readers (a finished pool read back, e.g. by caustics.scenes.pool) ----------------

REDO_POOL = "make it again with caustics pool --out DIR"
# 3: the surface's EXRs stamped with the bake and frame, each wall's with its name and
# the freeboard that shaded it
POOL = FolderKind("caustics-pool", 3, "pool", PoolManifest, REDO_POOL)


def check_made_by(manifest: PoolManifest, params: BakeParams) -> None:
    """ValueError unless ``manifest``'s sizes are the ones its bake's ``params`` give."""
    surface = params.surface
    columns, rows = manifest.size
    want = {"tile_size": surface.tile_size, "pixel_size": params.pixel_size,
            "tile_pixels": params.map_res, "channels": params.channel_names,
            "loop_frames": surface.frames, "corner_scheme": surface.corners,
            "world_size": (columns * surface.tile_size, rows * surface.tile_size)}
    if manifest.surface_vertices is not None:
        want["surface_vertices"] = (columns * surface.tile_res + 1, rows * surface.tile_res + 1)
    for name, value in want.items():
        if getattr(manifest, name) != value:
            raise ValueError(f"{name} {getattr(manifest, name)!r} is not the {value!r} its "
                             "bake's parameters give")


def read_scene_pool(folder: Path, use: str,
                    names: Callable[[PoolManifest], Iterable[str]] | None = None
                    ) -> tuple[PoolManifest, BakeParams]:
    """The manifest of a finished pool folder that has the walls and the water
    surface a scene needs, and its bake's parameters; ``use`` names the scene in
    the error ("a render"), ``names`` the files it reads (default: every file;
    e.g. :meth:`PoolManifest.scene_names`)."""
    manifest = read_typed(folder, POOL, names)
    for value, option, what in ((manifest.walls, "--no-walls", "walls"),
                                (manifest.surface_vertices, "--no-surface", "water surface")):
        if value is None:
            raise CausticsError(f"pool {folder} was made with {option}: make it again "
                                f"without {option} ({use} needs its {what})")
    return manifest, manifest.bake.bake_params()


def _read_planes(folder: Path, name: str, channels: tuple[str, ...], size: tuple[int, int],
                 header: dict[str, object]) -> np.ndarray:
    """The EXR ``folder/name``'s ``channels`` stacked as float32 (rows, cols,
    len(channels)); CausticsError unless it is ``size`` (columns, rows) and its
    header holds ``header`` (a file of another frame, bake or pool size)."""
    path = folder / name
    planes, found = exr.read_exr(path, expect=channels)
    image = np.stack([planes[c] for c in channels], axis=-1)
    _check_file(path, image.shape[1::-1], found, size, header)
    return image


def _check_file(path: Path, got: tuple[int, int], found: dict[str, object],
                size: tuple[int, int], header: dict[str, object]) -> None:
    if tuple(got) != tuple(size):
        raise CausticsError(f"{path} is {got[0]}x{got[1]} pixels, not the {size[0]}x{size[1]} "
                            f"its pool's manifest says: {REDO_POOL}")
    for key, value in header.items():
        if found.get(key) != value:
            raise CausticsError(f"{path} has {key} {found.get(key)!r}, not the {value!r} its "
                                f"pool's manifest says (a file of another pool or frame, or "
                                f"an edited manifest): "
                                f"{REDO_POOL}")


def _stamp(manifest: PoolManifest, entry: PoolFiles) -> dict[str, object]:
    """What the header of every caustic EXR of ``entry`` repeats."""
    return {BAKE_ATTR: manifest.bake.params_hash, FRAME_ATTR: entry.frame}


def read_floor(folder: Path, manifest: PoolManifest, entry: PoolFiles,
               max_side: int | None = None) -> np.ndarray:
    """One frame's floor irradiance (rows, cols, channels), row 0 north, checked
    against ``manifest``.  With ``max_side`` (pixels), a larger floor gives its
    first MIP level that fits (:mod:`caustics.io.tiled_exr`)."""
    path = folder / entry.floor_exr
    if max_side is not None:
        size, found = exr.read_header(path)
        _check_file(path, size, found, manifest.pixels, _stamp(manifest, entry))
        level = tiled_exr.fitting_level(*size, max_side)
        if level > 0:
            return tiled_exr.read_level(path, level)
    return _read_planes(folder, entry.floor_exr, manifest.channels, manifest.pixels,
                        _stamp(manifest, entry))


def read_walls(folder: Path, manifest: PoolManifest, entry: PoolFiles
               ) -> dict[str, np.ndarray]:
    """One frame's wall images (rows, cols, channels) by name, in :data:`WALLS`
    order, checked against ``manifest`` (which must have walls)."""
    if manifest.walls is None:
        raise ValueError("the pool has no walls")
    return {wall: _read_planes(folder, entry.wall(wall, "exr"), manifest.channels,
                               manifest.walls.entry(wall).pixels,
                               {**_stamp(manifest, entry), WALL_ATTR: wall,
                                FREEBOARD_ATTR: repr(float(manifest.freeboard))})
            for wall in WALLS}


def read_surface(folder: Path, manifest: PoolManifest, entry: PoolFiles
                 ) -> dict[str, np.ndarray]:
    """One frame's water surface: "height" (rows, cols) in m and "normal"
    (rows, cols, 3) unit world normals, on the pool's vertex grid (the manifest's
    ``surface_vertices``, which it must have)."""
    if manifest.surface_vertices is None:
        raise ValueError("the pool has no surface")
    grid, stamp = manifest.surface_vertices, _stamp(manifest, entry)
    return {"height": _read_planes(folder, entry.surface_height, ("height",), grid,
                                   stamp)[..., 0],
            "normal": _read_planes(folder, entry.surface_normal, ("X", "Y", "Z"), grid, stamp)}


def picture(manifest: PoolManifest, entry: PoolFiles, surface: str) -> tuple[str, str]:
    """The PNG and EXR names of ``surface`` ("floor" or "wall_NAME") in ``entry``."""
    if surface == "floor":
        return entry.floor_png, entry.floor_exr
    wall = surface.removeprefix("wall_")
    return entry.wall(wall, "png"), entry.wall(wall, "exr")
