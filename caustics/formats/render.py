"""The render folder: a scene (pool or ocean) seen through a camera, per frame, and its loop.

::

    RENDERDIR/.caustics-kind      "caustics-render"
    RENDERDIR/frame.FFFF.exr      linear RGB radiance (R, G, B, float32) in the scene
                                  renders' units (relative to the sun's irradiance,
                                  see glsl/scenes/sky.glsl), row 0 at the top of the picture
    RENDERDIR/frame.FFFF.png      the same, 8-bit sRGB (caustics.io.tone.tonemap at the
                                  manifest's exposure)
    RENDERDIR/loop.mp4            the PNG frames as a looping H.264 yuv420p video at
                                  loop frames / loop seconds (see caustics.io.video)
    RENDERDIR/loop.gif            the same as a GIF that loops forever, box-downscaled
                                  to caustics.io.video.GIF_MAX_SIDE (512) px a side
    RENDERDIR/frames.mp4, .gif    instead of loop.*, when --frames chose less than the
                                  whole loop (the video jumps where it repeats)
    RENDERDIR/manifest.json       written last

The last frame of a whole loop leads into the first, so its video repeats
without a jump; a selection's video is named frames.* to say it does not.  The
manifest is :class:`RenderManifest`; the folder is built through
:func:`caustics.formats.building` with :data:`RENDER`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from caustics.formats import FolderKind
from caustics.formats.bake import BakeSource
from caustics.formats.pool import FRAME_ATTR
from caustics.formats.schema import FileName
from caustics.io import exr, png, tone
from caustics.io.video import LoopEncoder, check_video_size

__all__ = ["VIDEO_NAMES", "whole_loop", "frame_names", "write_frame", "check_video_size",
           "LoopVideo", "RENDER", "RenderManifest",
           "RenderFrame", "RenderCamera", "RenderVideo", "PoolView", "OceanView", "OceanLod",
           "OceanShallow", "Sun",
           "RADIANCE"]

@dataclass(frozen=True)
class RenderVideo:
    """The loop's video files."""

    mp4: FileName
    gif: FileName


# The video of a whole loop repeats without a jump; a selection's would jump back,
# so its files say so in their names.
VIDEO_NAMES = {True: RenderVideo("loop.mp4", "loop.gif"),
               False: RenderVideo("frames.mp4", "frames.gif")}


def whole_loop(frames: list[int], loop_frames: int) -> bool:
    """Whether ``frames`` are every frame of the loop in order (their video loops)."""
    return list(frames) == list(range(loop_frames))


def frame_names(frame: int) -> dict[str, str]:
    """The EXR and PNG file names of ``frame``."""
    return {ext: f"frame.{frame:04d}.{ext}" for ext in ("exr", "png")}


def write_frame(folder: Path, frame: int, linear: np.ndarray, exposure: float
                ) -> tuple[dict[str, str], np.ndarray]:
    """Write one rendered frame as EXR (``linear``) and PNG (tone-mapped at ``exposure``,
    a linear multiplier on radiance; see :func:`caustics.io.tone.tonemap`).

    ``linear`` is float32 (rows, cols, 3) scene-linear radiance, row 0 at the top.
    Returns the file names and the PNG's uint8 (rows, cols, 3) pixels (for the video).
    """
    if linear.ndim != 3 or linear.shape[2] != 3:
        raise ValueError(f"a rendered frame must be (rows, cols, 3), got {linear.shape}")
    names = frame_names(frame)
    exr.write_exr(folder / names["exr"], exr.named_planes(linear, ("R", "G", "B")),
                  attributes={FRAME_ATTR: frame})
    srgb = tone.to_png_array(tone.tonemap(linear, exposure), 8)
    png.write_png(folder / names["png"], srgb, 8, colour="srgb")
    return names, srgb


class LoopVideo(LoopEncoder):
    """The folder's videos (a :class:`caustics.io.video.LoopEncoder`): ``fps`` frames
    a second, frames of ``size`` = (width, height) pixels, named loop.* when they
    are the whole loop (``looping``), frames.* otherwise."""

    def __init__(self, folder: Path, fps: float, size: tuple[int, int],
                 looping: bool) -> None:
        self.names = VIDEO_NAMES[looping]
        super().__init__(folder / self.names.mp4, folder / self.names.gif, fps, size)

    def close(self) -> RenderVideo:
        """Write both files; their names, for the manifest."""
        super().close()
        return self.names


# --- The manifest -----------------------------------------------------------------


@dataclass(frozen=True)
class RenderFrame:
    """One rendered frame's files."""

    frame: int
    time_s: float
    exr: FileName
    png: FileName


@dataclass(frozen=True)
class RenderCamera:
    """The camera (m, world, z up): where it is, what it looks at, its vertical field
    of view (degrees) and the preset it came from (None: given)."""

    eye: tuple[float, float, float]
    target: tuple[float, float, float]
    fov_deg: float
    preset: str | None


@dataclass(frozen=True)
class PoolView:
    """What a pool render was made from, and the water it saw through."""

    pool: str                        # the pool folder
    pool_bake_hash: str
    albedo: str                      # the albedo image, or "pool tiles"
    absorption: tuple[float, float, float]  # 1/m, R G B (BakeParams.viewing_absorption)
    absorption_source: Literal["bake", "default"]
    tiles: str | None = None         # the tiles export that lit the floor at render
                                     # time (None: the pool's floor images)


@dataclass(frozen=True)
class Sun:
    """Where the sun is (degrees; azimuth clockwise from north)."""

    elevation_deg: float
    azimuth_deg: float


@dataclass(frozen=True)
class OceanLod:
    """How the ocean's tiles were meshed: ``mode`` "on", level of detail (each tile
    the coarsest grid whose height error moves the picture by at most ``error_px``
    pixels, tiles outside the view not drawn), or "off", every tile the bake's full
    grid (``error_px`` None); the grid ``steps`` (in the bake's vertices) a tile may
    be drawn with; each frame's water ``triangles``, in the order of ``files``."""

    mode: Literal["on", "off"]
    error_px: float | None
    steps: tuple[int, ...]
    triangles: tuple[int, ...]


@dataclass(frozen=True)
class OceanShallow:
    """A shallow sea's floor (``render ocean --shallow``): sand of albedo ``sand``
    (linear RGB) ``depth_m`` below the still water (the bake's depth), seen through
    water of ``absorption`` (1/m, R G B: BakeParams.viewing_absorption, whose
    ``absorption_source``), lit as ``light`` says."""

    depth_m: float
    sand: tuple[float, float, float]
    absorption: tuple[float, float, float]
    absorption_source: Literal["bake", "default"]
    light: str


@dataclass(frozen=True)
class OceanView:
    """What an ocean render was made from: the tiles laid, the meshes, the light and
    the bake."""

    tiles: tuple[int, int]           # cells (columns, rows)
    seed: int
    variants: tuple[tuple[int, ...], ...]  # tile variant of each cell, [row][col]
    tile_size: float
    world_size: tuple[float, float]
    loop_seconds: float
    instances: int
    draw_calls: int                  # the most of any frame
    gpu_bytes: dict[str, int]
    sun: Sun
    haze_m: float
    deep_water: tuple[float, float, float]  # linear RGB
    horizon: str
    lod: OceanLod
    shallow: OceanShallow | None     # None: deep water
    bake: BakeSource


@dataclass(frozen=True)
class RenderManifest:
    """``manifest.json`` of a render (besides kind and version): the scene, the camera,
    the frames and the loop; exactly one of ``pool`` and ``ocean``, as ``scene`` says."""

    scene: Literal["pool", "ocean"]
    camera: RenderCamera
    size: tuple[int, int]            # pixels (width, height)
    frames: tuple[int, ...]
    loop_frames: int
    fps: float
    exposure: float                  # the PNGs' linear multiplier (caustics.io.tone)
    radiance: str
    ior: float                       # the view ray's (BakeParams.viewing_ior)
    video: RenderVideo | None        # None: --no-video
    files: tuple[RenderFrame, ...]
    pool: PoolView | None
    ocean: OceanView | None

    def check(self) -> None:
        if (self.pool is None) == (self.ocean is None) or \
                (self.pool is None) != (self.scene == "ocean"):
            raise ValueError(f"a {self.scene} render must have {self.scene} and only that")
        if [f.frame for f in self.files] != list(self.frames) or not all(
                0 <= f < self.loop_frames for f in self.frames):
            raise ValueError("frames and files do not list the same frames of the loop")
        if min(self.size) < 1 or self.fps <= 0 or self.exposure <= 0:
            raise ValueError("size, fps and exposure must be positive")

    def names(self) -> tuple[FileName, ...]:
        """Every file the manifest names."""
        videos = () if self.video is None else (self.video.mp4, self.video.gif)
        return (*(n for f in self.files for n in (f.exr, f.png)), *videos)


RADIANCE = "relative to the sun's irradiance, per sr"


# A pool or ocean rendered through a camera; 2: the scene's own fields under pool or
# ocean, each frame's time, frames.* videos for a selection; 3: the ocean's lod (mode,
# error_px, steps, each frame's triangles), draw_calls the most of a frame; 4: a pool
# render's tiles (the floor lit at render time from a tiles export), an ocean render's
# shallow floor.
RENDER = FolderKind("caustics-render", 4, "render", RenderManifest,
                    "re-run caustics render with --out {folder}")
