"""The surface folder and the water-surface maps (the pool writes the same maps).

::

    SURFACEDIR/.caustics-kind               "caustics-surface"
    SURFACEDIR/height_vVVV.FFFF.exr         channel "height": metres above still water
    SURFACEDIR/normal_vVVV.FFFF.exr         channels X, Y, Z: unit normal, world frame
    SURFACEDIR/manifest.json                written last

Maps are vertex grids: sample (i, j) of a tile at x = j*L/N, y = L - i*L/N.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from caustics.formats import SURFACE, write_manifest
from caustics.io import exr
from caustics.light.optics import normals
from caustics.tiling.variants import VariantSet

SAMPLES = "vertex grid: sample (i, j) at x = j*L/N, y = L - i*L/N"


def map_name(quantity: str, variant: int, frame: int) -> str:
    """``quantity`` ("height" or "normal") of tile ``variant`` at ``frame``, e.g.
    height_v003.0007.exr."""
    return f"{quantity}_v{variant:03d}.{frame:04d}.exr"


def write_frame(folder: Path, names: dict[str, str], water: dict[str, np.ndarray]) -> None:
    """Write one frame's height and normal EXRs (float32) under ``names`` ("height",
    "normal" -> file name); ``water`` holds "height" (m) and world "grad_x", "grad_y"."""
    exr.write_exr(folder / names["height"],
                  {"height": np.asarray(water["height"], dtype=np.float32)})
    normal = normals(water["grad_x"], water["grad_y"]).astype(np.float32)
    exr.write_exr(folder / names["normal"], {axis: normal[..., i] for i, axis in enumerate("XYZ")})


def write_surface_manifest(folder: Path, params: dict, variants: VariantSet, frames: int,
                           files: list[dict]) -> Path:
    """The surface folder's manifest: parameters, the tile variants (each one's Ammann
    tile and (nw, ne, se, sw) corner ids, and every corner id's key, as in a bake),
    and one entry per file."""
    return write_manifest(folder, SURFACE, {
        "params": params, "tiles": len(variants.variants), "frames": frames,
        "variants": [list(v) for v in variants.variants],
        "corners": [list(c) for c in variants.corners], "samples": SAMPLES, "files": files})
