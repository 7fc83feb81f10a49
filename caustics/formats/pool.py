"""The pool folder: per frame the floor's caustics and the water surface, a preview.

::

    POOLDIR/.caustics-kind               "caustics-pool"
    POOLDIR/floor.FFFF.exr               floor irradiance (Y, or R, G, B), row 0 north
    POOLDIR/floor.FFFF.png               the same, tone-mapped for people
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

import math
from pathlib import Path

import numpy as np
from PIL import Image

from .. import exr, png
from ..atomic import atomic_path
from . import POOL, surface, write_manifest

PREVIEW = "floor_preview.gif"
PREVIEW_MAX_SIDE = 512  # pixels; larger floors are box-downscaled in the GIF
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


def write_floor(folder: Path, frame: int, image: np.ndarray, tone: np.ndarray,
                channels: tuple[str, ...], bake_hash: str, bits: int) -> dict[str, str]:
    """The floor of one frame as EXR (linear irradiance) and PNG (``tone``, in [0, 1])."""
    names = {"floor_exr": floor_name(frame, "exr"), "floor_png": floor_name(frame, "png")}
    exr.write_exr(folder / names["floor_exr"], exr.named_planes(image, channels),
                  attributes={BAKE_ATTR: bake_hash, FRAME_ATTR: frame})
    png.write_png(folder / names["floor_png"], png.to_png_array(tone, bits), bits)
    return names


def write_walls(folder: Path, frame: int, images: dict[str, np.ndarray],
                tones: dict[str, np.ndarray], channels: tuple[str, ...], bake_hash: str,
                bits: int) -> dict[str, str]:
    """Each wall of one frame as EXR and PNG (as :func:`write_floor`)."""
    names = {}
    for wall, image in images.items():
        exr_name, png_name = wall_name(wall, frame, "exr"), wall_name(wall, frame, "png")
        exr.write_exr(folder / exr_name, exr.named_planes(image, channels),
                      attributes={BAKE_ATTR: bake_hash, FRAME_ATTR: frame})
        png.write_png(folder / png_name, png.to_png_array(tones[wall], bits), bits)
        names.update({f"wall_{wall}_exr": exr_name, f"wall_{wall}_png": png_name})
    return names


def write_box(folder: Path, floor_tone: np.ndarray, wall_tones: dict[str, np.ndarray],
              bits: int) -> str:
    """Tone-mapped floor and walls unfolded into one PNG (:func:`unfolded_box`)."""
    png.write_png(folder / BOX, png.to_png_array(unfolded_box(floor_tone, wall_tones), bits),
                  bits)
    return BOX


def unfolded_box(floor: np.ndarray, walls: dict[str, np.ndarray]) -> np.ndarray:
    """Floor and walls in one picture, as the pool's box folded flat: each wall
    hinged outwards at its floor edge (north above, east right, south below, west
    left), so light crossing a floor edge continues onto the wall beyond it.
    ``floor`` is (rows, cols[, c]), the walls as
    :meth:`caustics.walls.WallRenderer.render` gives them; the corners outside the cross are 0."""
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


def preview_frame(tone: np.ndarray) -> Image.Image:
    """One GIF frame of the tone-mapped floor, box-downscaled to PREVIEW_MAX_SIDE."""
    frame = Image.fromarray(png.to_png_array(tone, 8))
    factor = math.ceil(max(frame.size) / PREVIEW_MAX_SIDE)
    if factor > 1:
        frame = frame.resize((max(frame.width // factor, 1), max(frame.height // factor, 1)),
                             Image.Resampling.BOX)
    return frame


def write_preview(folder: Path, frames: list[Image.Image], period_ms: int) -> str:
    """A GIF that loops forever, one frame every ``period_ms`` milliseconds."""
    with atomic_path(folder / PREVIEW) as tmp:
        frames[0].save(tmp, format="GIF", save_all=True, append_images=frames[1:], loop=0,
                       duration=period_ms)
    return PREVIEW


def write_pool_manifest(folder: Path, body: dict) -> Path:
    """The pool folder's manifest (see :func:`caustics.pool.make_pool` for ``body``)."""
    return write_manifest(folder, POOL, body)
