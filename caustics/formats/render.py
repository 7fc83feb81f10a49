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
    RENDERDIR/manifest.json       written last

The last frame of a whole loop leads into the first, so the video repeats
without a jump.  The renderers choose the manifest's body; the folder is built
through :func:`caustics.formats.building` with :data:`caustics.formats.RENDER`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from caustics.formats import RENDER, read_manifest, write_manifest
from caustics.formats.pool import FRAME_ATTR
from caustics.io import exr, png, tone
from caustics.io.video import LoopEncoder, check_video_size

__all__ = ["MP4", "GIF", "frame_names", "write_frame", "check_video_size", "LoopVideo",
           "write_render_manifest", "read_render_manifest"]

MP4 = "loop.mp4"
GIF = "loop.gif"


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
    png.write_png(folder / names["png"], srgb, 8)
    return names, srgb


class LoopVideo(LoopEncoder):
    """The folder's loop.mp4 and loop.gif (a :class:`caustics.io.video.LoopEncoder`):
    ``fps`` frames a second, frames of ``size`` = (width, height) pixels."""

    def __init__(self, folder: Path, fps: float, size: tuple[int, int]) -> None:
        super().__init__(folder / MP4, folder / GIF, fps, size)

    def close(self) -> dict[str, str]:
        """Write both files; their names, for the manifest."""
        super().close()
        return {"mp4": MP4, "gif": GIF}


def write_render_manifest(folder: Path, body: dict) -> Path:
    """The render folder's manifest (kind and version, then ``body``)."""
    return write_manifest(folder, RENDER, body)


def read_render_manifest(folder: Path) -> dict:
    """The manifest of a finished render folder; CausticsError if it is not one."""
    return read_manifest(folder, RENDER, f"re-run caustics render with --out {folder}")
