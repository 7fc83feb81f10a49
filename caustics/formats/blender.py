"""The Blender export folder: a pool's animated scene as pool.blend, beside the image
sequences it reads by relative paths, so the folder can be moved whole.

::

    BLENDERDIR/.caustics-kind              "caustics-blender"
    BLENDERDIR/pool.blend                  the scene (Blender 5), paths relative to it
    BLENDERDIR/floor/floor.FFFF.exr        floor irradiance, row 0 north, half float
    BLENDERDIR/walls/wall_WALL.FFFF.exr    a side wall's irradiance, row 0 at the water
                                             line (WALL north, east, south, west)
    BLENDERDIR/water/height.FFFF.exr       the water's height (Y, m, float32) and unit
    BLENDERDIR/water/normal.FFFF.exr         world normal (R G B = x y z), one pixel
                                             per vertex of the pool's surface grid
    BLENDERDIR/albedo/SURFACE.png          the tile colour of the floor and each wall
    BLENDERDIR/manifest.json               written last

Every frame of the pool's loop is there (FFFF 0000 to loop_frames - 1, the numbers
Blender's image sequences count), the irradiance in the pool's units (the sun's
irradiance perpendicular to its rays).  The file names are made here and nowhere
else; :mod:`caustics.exports.blender` writes the files and builds the scene.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from caustics.core.shared import WALLS
from caustics.formats import FolderKind
from caustics.formats.pool import PoolManifest
from caustics.formats.render import RenderCamera
from caustics.formats.schema import FileName
from caustics.io import exr
from caustics.io.atomic import write_bytes_atomic
from caustics.model.params import BakeParams

BLEND = "pool.blend"
SURFACES = ("floor", *(f"wall_{w}" for w in WALLS))  # the box's faces, with an albedo each


def floor_file(frame: int) -> str:
    """The floor's irradiance of ``frame``."""
    return f"floor/floor.{frame:04d}.exr"


def wall_file(wall: str, frame: int) -> str:
    """Wall ``wall``'s irradiance of ``frame``."""
    return f"walls/wall_{wall}.{frame:04d}.exr"


def water_files(frame: int) -> dict[str, str]:
    """The water's "height" and "normal" of ``frame``."""
    return {q: f"water/{q}.{frame:04d}.exr" for q in ("height", "normal")}


def albedo_file(surface: str) -> str:
    """The tile colour of ``surface`` (one of :data:`SURFACES`)."""
    return f"albedo/{surface}.png"


@dataclass(frozen=True)
class BlenderPool:
    """What a Blender scene is made of, read from a pool folder (lengths in m, world
    axes; :func:`caustics.exports.blender.read_pool`)."""

    folder: Path
    manifest: PoolManifest           # with walls and a surface, every frame of its loop
    params: BakeParams
    camera: RenderCamera             # Figure 7's view
    sun_direction: tuple[float, float, float]  # the way the sunlight travels
    # The dry surfaces around the basin (coping, deck, lawn) by name: their linear RGB
    # albedo and float32 (n, 3, 3) triangles, corners in m.
    surroundings: dict[str, tuple[tuple[float, float, float], np.ndarray]]

    @property
    def size(self) -> tuple[float, float]:
        """The pool's (width east, length north)."""
        return self.manifest.world_size

    @property
    def depth(self) -> float:
        return self.params.depth

    @property
    def fps(self) -> float:
        return self.manifest.loop_frames / self.params.surface.water.loop_seconds


@dataclass(frozen=True)
class BlenderFrame:
    """One frame's images."""

    frame: int
    time_s: float
    floor: FileName
    walls: dict[str, FileName]       # by wall name (WALLS)
    height: FileName
    normal: FileName

    def names(self) -> tuple[FileName, ...]:
        """Every file of the frame."""
        return (self.floor, *self.walls.values(), self.height, self.normal)


@dataclass(frozen=True)
class BlenderManifest:
    """``manifest.json`` of a Blender export (besides kind and version): lengths in m,
    world axes (z up, x east, y north, still water at z = 0), which are Blender's."""

    pool: str                        # the pool folder exported
    blend: FileName
    scene: str                       # the scene's name in the .blend
    blender: str                     # the version of bpy that wrote it
    objects: tuple[str, ...]         # the scene's objects
    loop_frames: int                 # Blender frames 0 to loop_frames - 1, looping
    fps: float
    floor_pixels: tuple[int, int]    # the floor images' (columns, rows)
    water_vertices: tuple[int, int]  # the water mesh's (columns, rows)
    channels: tuple[str, ...]        # of the irradiance images
    sun_direction: tuple[float, float, float]  # unit vector the sunlight travels along
    sun_strength: float              # the sun lamp's, W/m^2 (Blender's units)
    camera: RenderCamera             # the scene's camera (Figure 7's view)
    albedo: dict[str, FileName]      # the tile colour image of each of SURFACES
    albedo_source: str               # the --albedo image, or "pool tiles"
    files: tuple[BlenderFrame, ...]  # one per frame of the loop, in order

    def check(self) -> None:
        # The frames listed first: list(range(loop_frames)) of a hostile 2**70 would not end.
        if self.loop_frames != len(self.files) or \
                [f.frame for f in self.files] != list(range(self.loop_frames)):
            raise ValueError("files do not list every frame of the loop in order")
        if any(set(f.walls) != set(WALLS) for f in self.files):
            raise ValueError(f"a frame's walls are not {list(WALLS)}")
        if set(self.albedo) != set(SURFACES):
            raise ValueError(f"albedo is not given for {list(SURFACES)}")
        if self.fps <= 0 or self.sun_strength <= 0:
            raise ValueError("fps and sun_strength must be positive")

    def names(self) -> tuple[FileName, ...]:
        """Every file the manifest names."""
        return (self.blend, *self.albedo.values(), *(n for f in self.files for n in f.names()))


def _place(folder: Path, name: str) -> Path:
    """``folder/name``, its subfolder made."""
    path = folder / name
    path.parent.mkdir(parents=True, exist_ok=True)
    return path


def write_frame(folder: Path, frame: int, time_s: float, floor: np.ndarray,
                walls: dict[str, np.ndarray], water: dict[str, np.ndarray],
                channels: tuple[str, ...]) -> BlenderFrame:
    """One frame's images into ``folder`` under this format's names: the floor's and
    each wall's irradiance (rows, cols, channels; half-float EXRs of ``channels``),
    the water's height (m, float32) and normals (rows, cols, 3; half); its entry."""
    light = {floor_file(frame): floor, **{wall_file(w, frame): walls[w] for w in WALLS}}
    for name, image in light.items():
        exr.write_exr(_place(folder, name), exr.named_planes(
            image[..., 0] if len(channels) == 1 else image, channels), half=True)
    names = water_files(frame)
    exr.write_exr(_place(folder, names["height"]), {"Y": water["height"]})
    exr.write_exr(_place(folder, names["normal"]),
                  exr.named_planes(water["normal"], ("R", "G", "B")), half=True)
    return BlenderFrame(frame, time_s, FileName(floor_file(frame)),
                        {w: FileName(wall_file(w, frame)) for w in WALLS},
                        FileName(names["height"]), FileName(names["normal"]))


def write_albedo(folder: Path, pngs: dict[str, bytes]) -> dict[str, FileName]:
    """Each box surface's tile colour (PNG bytes by :data:`SURFACES`) into ``folder``."""
    names = {}
    for surface in SURFACES:
        names[surface] = FileName(albedo_file(surface))
        write_bytes_atomic(_place(folder, names[surface]), pngs[surface])
    return names


BLENDER = FolderKind("caustics-blender", 1, "export blender", BlenderManifest,
                     "re-run caustics export blender --out {folder}")  # a pool's loop
