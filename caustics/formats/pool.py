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

from collections.abc import Iterator
from contextlib import ExitStack
from pathlib import Path

import numpy as np
from PIL import Image

from caustics.core.errors import CausticsError
from caustics.formats import POOL, read_manifest, surface, write_manifest
from caustics.io import exr, png, tiled_exr, tone, video
from caustics.io.atomic import atomic_path

PREVIEW = "floor_preview.gif"
PREVIEW_MAX_SIDE = video.GIF_MAX_SIDE  # pixels; larger floors are box-downscaled
BAKE_ATTR = "caustics:bake"    # EXR header of a floor: the bake's parameter hash
FRAME_ATTR = "caustics:frame"  # EXR header of a floor: its frame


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

    def close(self, exposure: float, bits: int) -> dict[str, str]:
        """Finish the EXR, then write the PNG from it; the two files' names."""
        with self._files:
            self.exr.close()
        level = png_level(self.size)
        width, height = tiled_exr.level_sizes(*self.size)[level]
        png.write_png_bands(self.folder / self.names["floor_png"], width, height,
                            (tone.to_png_array(self._plane(band, exposure), bits) for band in
                             read_bands(self.exr_path, level, height)), bits)
        return self.names

    def _plane(self, band: np.ndarray, exposure: float) -> np.ndarray:
        return tone.tonemap(band[..., 0] if self.mono else band, exposure)

    def abort(self) -> None:
        """Drop the unfinished EXR."""
        self.exr.abort()
        self._files.__exit__(RuntimeError, RuntimeError("aborted"), None)


PNG_MAX_SIDE = 16384  # pixels: floor PNGs are the first MIP level at most this wide
_BAND_ROWS = 4 * tiled_exr.TILE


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
                bits: int) -> dict[str, str]:
    """Each wall of one frame as EXR and PNG (as :func:`write_floor`)."""
    names = {}
    for wall, image in images.items():
        exr_name, png_name = wall_name(wall, frame, "exr"), wall_name(wall, frame, "png")
        exr.write_exr(folder / exr_name, exr.named_planes(image, channels),
                      attributes={BAKE_ATTR: bake_hash, FRAME_ATTR: frame})
        png.write_png(folder / png_name, tone.to_png_array(tones[wall], bits), bits)
        names.update({f"wall_{wall}_exr": exr_name, f"wall_{wall}_png": png_name})
    return names


def write_box(folder: Path, floor_tone: np.ndarray, wall_tones: dict[str, np.ndarray],
              bits: int) -> str:
    """Tone-mapped floor and walls unfolded into one PNG (:func:`unfolded_box`)."""
    png.write_png(folder / BOX, tone.to_png_array(unfolded_box(floor_tone, wall_tones), bits),
                  bits)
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


def write_surface(folder: Path, frame: int, water: dict[str, np.ndarray]) -> dict[str, str]:
    """The pool's water surface of one frame (height and normal EXRs)."""
    names = surface_names(frame)
    surface.write_frame(folder, names, water)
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


def write_pool_manifest(folder: Path, body: dict) -> Path:
    """The pool folder's manifest (see :func:`caustics.pool.make.make_pool` for ``body``)."""
    return write_manifest(folder, POOL, body)


# --- Readers (a finished pool read back, e.g. by caustics.scenes.pool) ----------------

REDO_POOL = "make it again with caustics pool --out DIR"


def read_pool_manifest(folder: Path) -> dict:
    """The manifest of a finished pool folder; CausticsError if it is not one."""
    return read_manifest(folder, POOL, REDO_POOL)


def read_scene_pool(folder: Path, use: str) -> dict:
    """The manifest of a finished pool folder that has the walls and the water
    surface a scene needs; ``use`` names the scene in the error ("a render")."""
    manifest = read_pool_manifest(folder)
    for key, option, what in (("walls", "--no-walls", "walls"),
                              ("surface_vertices", "--no-surface", "water surface")):
        if manifest.get(key) is None:
            raise CausticsError(f"pool {folder} was made with {option}: make it again "
                                f"without {option} ({use} needs its {what})")
    return manifest


def _read_planes(path: Path, channels: tuple[str, ...]) -> np.ndarray:
    """An EXR's ``channels`` stacked as float32 (rows, cols, len(channels))."""
    planes, _ = exr.read_exr(path, expect=channels)
    return np.stack([planes[c] for c in channels], axis=-1)


def read_floor(folder: Path, record: dict, channels: tuple[str, ...],
               max_side: int | None = None) -> np.ndarray:
    """One frame's floor irradiance (rows, cols, channels), row 0 north; ``record``
    is the frame's entry in the manifest's ``files``.  With ``max_side`` (pixels), a
    larger floor gives its first MIP level that fits (:mod:`caustics.io.tiled_exr`)."""
    path = folder / record["floor_exr"]
    if max_side is not None:
        (width, height), _ = exr.read_header(path)
        level = tiled_exr.fitting_level(width, height, max_side)
        if level > 0:
            return tiled_exr.read_level(path, level)
    return _read_planes(path, channels)


def read_walls(folder: Path, record: dict, channels: tuple[str, ...],
               walls: tuple[str, ...]) -> dict[str, np.ndarray]:
    """One frame's images (rows, cols, channels) of the ``walls`` named (the
    manifest's ``walls.order``), by name."""
    return {wall: _read_planes(folder / record[f"wall_{wall}_exr"], channels)
            for wall in walls}


def read_surface(folder: Path, record: dict) -> dict[str, np.ndarray]:
    """One frame's water surface: "height" (rows, cols) in m and "normal"
    (rows, cols, 3) unit world normals, on the pool's vertex grid."""
    height = _read_planes(folder / record["surface_height"], ("height",))[..., 0]
    return {"height": height, "normal": _read_planes(folder / record["surface_normal"],
                                                      ("X", "Y", "Z"))}
