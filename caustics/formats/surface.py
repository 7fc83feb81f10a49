"""The surface folder and the water-surface maps (the pool writes the same maps).

::

    SURFACEDIR/.caustics-kind               "caustics-surface"
    SURFACEDIR/height_vVVV.FFFF.exr         channel "height": metres above still water
    SURFACEDIR/normal_vVVV.FFFF.exr         channels X, Y, Z: unit normal, world frame
    SURFACEDIR/manifest.json                written last

Maps are vertex grids: sample (i, j) of a tile at x = j*L/N, y = L - i*L/N.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from caustics.formats import FolderKind
from caustics.formats.schema import FileName, Json
from caustics.io import exr
from caustics.light.optics import normals
from caustics.tiling.variants import VariantSet

SAMPLES = "vertex grid: sample (i, j) at x = j*L/N, y = L - i*L/N"


def map_name(quantity: str, variant: int, frame: int) -> str:
    """``quantity`` ("height" or "normal") of tile ``variant`` at ``frame``, e.g.
    height_v003.0007.exr."""
    return f"{quantity}_v{variant:03d}.{frame:04d}.exr"


def write_frame(folder: Path, names: dict[str, str], water: dict[str, np.ndarray],
                attributes: dict[str, object] | None = None) -> None:
    """Write one frame's height and normal EXRs (float32) under ``names`` ("height",
    "normal" -> file name), with header ``attributes`` (a pool's stamp); ``water``
    holds "height" (m) and world "grad_x", "grad_y"."""
    exr.write_exr(folder / names["height"],
                  {"height": np.asarray(water["height"], dtype=np.float32)}, attributes=attributes)
    normal = normals(water["grad_x"], water["grad_y"]).astype(np.float32)
    exr.write_exr(folder / names["normal"], {axis: normal[..., i] for i, axis in enumerate("XYZ")},
                  attributes=attributes)


@dataclass(frozen=True)
class SurfaceFile:
    """One map of the surface folder."""

    file: FileName
    quantity: Literal["height", "normal"]
    variant: int
    tile: int                        # the variant's Ammann tile
    frame: int
    time_s: float
    rect: tuple[float, float, float, float]  # m: the tile at (0, 0, L, L)
    resolution: tuple[int, int]      # vertices (columns, rows)


@dataclass(frozen=True)
class SurfaceManifest:
    """``manifest.json`` of a surface folder (besides kind and version)."""

    params: Json                     # SurfaceParams.to_dict() (SurfaceParams.from_dict)
    focus_gain: float                # the bake's whose water this is (1: none)
    amplitude_m: float               # the RMS height "auto" became for that gain
    tiles: int                       # variants
    frames: int                      # per loop
    variants: tuple[tuple[int, int, int, int, int], ...]  # id -> (tile, nw, ne, se, sw)
    corners: tuple[tuple[int, ...], ...]                  # corner id -> its key
    samples: str
    files: tuple[SurfaceFile, ...]

    def check(self) -> None:
        if len(self.variants) != self.tiles or self.frames < 1:
            raise ValueError("tiles is not the number of variants, or frames < 1")
        if len(self.files) != 2 * self.tiles * self.frames or not all(
                0 <= f.variant < self.tiles and 0 <= f.frame < self.frames for f in self.files):
            raise ValueError("files do not list a height and a normal map of every variant "
                             "and frame")

    def names(self) -> tuple[FileName, ...]:
        """Every file the manifest names."""
        return tuple(f.file for f in self.files)


def surface_manifest(params: dict, gain: tuple[float, float], variants: VariantSet,
                     frames: int, files: list[SurfaceFile]) -> SurfaceManifest:
    """The surface folder's manifest: parameters, the focus gain and the amplitude it
    gave, the tile variants (each one's Ammann tile and (nw, ne, se, sw) corner ids,
    and every corner id's key, as in a bake), and one entry per file."""
    return SurfaceManifest(
        params=params, focus_gain=gain[0], amplitude_m=gain[1],
        tiles=len(variants.variants), frames=frames,
        variants=tuple(map(tuple, variants.variants)),
        corners=tuple(map(tuple, variants.corners)), samples=SAMPLES, files=tuple(files))


SURFACE = FolderKind("caustics-surface", 3, "surface", SurfaceManifest,
                     "re-run caustics surface --out {folder}")  # 3: focus_gain, amplitude_m
