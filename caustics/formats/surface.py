"""The surface folder and the water-surface maps (the pool writes the same maps).

::

    SURFACEDIR/.caustics-kind               "caustics-surface"
    SURFACEDIR/height_tTT.FFFF.exr          channel "height": metres above still water
    SURFACEDIR/normal_tTT.FFFF.exr          channels X, Y, Z: unit normal, world frame
    SURFACEDIR/manifest.json                written last

Maps are vertex grids: sample (i, j) of a tile at x = j*L/N, y = L - i*L/N.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import exr
from ..optics import normals
from . import SURFACE, write_manifest

SAMPLES = "vertex grid: sample (i, j) at x = j*L/N, y = L - i*L/N"


def map_name(quantity: str, tile: int, frame: int) -> str:
    """``quantity`` ("height" or "normal") of ``tile`` at ``frame``, e.g. height_t03.0007.exr."""
    return f"{quantity}_t{tile:02d}.{frame:04d}.exr"


def write_frame(folder: Path, names: dict[str, str], water: dict[str, np.ndarray]) -> None:
    """Write one frame's height and normal EXRs (float32) under ``names`` ("height",
    "normal" -> file name); ``water`` holds "height" (m) and world "grad_x", "grad_y"."""
    exr.write_exr(folder / names["height"],
                  {"height": np.asarray(water["height"], dtype=np.float32)})
    normal = normals(water["grad_x"], water["grad_y"]).astype(np.float32)
    exr.write_exr(folder / names["normal"], {axis: normal[..., i] for i, axis in enumerate("XYZ")})


def write_surface_manifest(folder: Path, params: dict, tiles: int, frames: int,
                           files: list[dict]) -> Path:
    """The surface folder's manifest: parameters, counts and one entry per file."""
    return write_manifest(folder, SURFACE, {"params": params, "tiles": tiles,
                                            "frames": frames, "samples": SAMPLES,
                                            "files": files})
