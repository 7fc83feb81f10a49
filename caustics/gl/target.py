"""GL: the render target of the scene renders (pool, ocean), with a depth buffer.

Unlike :mod:`caustics.gl.accumulate` (maps, row 0 at framebuffer y = 0) a scene is
a picture: GL's y axis points up the picture, so :meth:`SceneTarget.read` flips
the rows to give row 0 at the top.

The limits: a target's side is bounded by what the context reports
(GL_MAX_TEXTURE_SIZE, GL_MAX_RENDERBUFFER_SIZE, GL_MAX_VIEWPORT_DIMS) and its
colour buffer by :data:`caustics.core.limits.GL_MAX_IMAGE_BYTES`, which no query
reports.  :func:`check_picture` refuses a picture (at a supersampling) beyond
them before anything is allocated; a target the driver still cannot complete is a
:class:`caustics.core.errors.RunFailure`, not a traceback.
"""

from __future__ import annotations

import math

import moderngl
import numpy as np

from caustics.core import limits
from caustics.core.errors import CausticsError, RunFailure

COLOUR_BYTES = 16    # bytes a target pixel: RGBA32F colour (the depth buffer's 4 are less)
SIZE_FIX = "use a smaller --size"


def target_limits(ctx: moderngl.Context) -> tuple[int, int]:
    """(side, pixels): the largest side (pixels) of a scene target on ``ctx``, the
    least of the sides its GL reports, and the most pixels one target may hold (its
    colour buffer within :data:`caustics.core.limits.GL_MAX_IMAGE_BYTES`)."""
    info = ctx.info
    side = min(int(info["GL_MAX_TEXTURE_SIZE"]), int(info["GL_MAX_RENDERBUFFER_SIZE"]),
               *(int(v) for v in info["GL_MAX_VIEWPORT_DIMS"]))
    return side, limits.GL_MAX_IMAGE_BYTES // COLOUR_BYTES


def largest_picture(ctx: moderngl.Context, supersample: int = 1) -> tuple[int, int]:
    """(side, pixels): the largest picture side (pixels) and area (pixels) whose
    target, ``supersample`` target pixels a picture pixel side, ``ctx`` allows."""
    side, pixels = target_limits(ctx)
    return side // supersample, pixels // supersample**2


def _example(size: tuple[int, int], side: int, pixels: int) -> tuple[int, int]:
    """``size`` scaled down to fit ``side`` and ``pixels``, sides even (for videos)
    where they are above 1."""
    width, height = size
    scale = min(1.0, side / max(width, height), math.sqrt(pixels / (width * height)))

    def fit(v: int) -> int:
        v = max(1, math.floor(v * scale))
        return v - v % 2 if v > 1 else v
    return fit(width), fit(height)


def check_picture(ctx: moderngl.Context, size: tuple[int, int], supersample: int = 1,
                  fix: str = SIZE_FIX) -> None:
    """CausticsError (one line: the size asked, the largest allowed, ``fix``) unless a
    picture of ``size`` (width, height) pixels, drawn ``supersample`` x
    ``supersample`` target pixels a picture pixel, fits a :class:`SceneTarget` on
    ``ctx``.  Allocates nothing: call it before the work starts."""
    width, height = size
    side, pixels = largest_picture(ctx, supersample)
    if max(width, height) <= side and width * height <= pixels:
        return
    s = supersample
    at = f" at {s}x{s} supersampling" if s > 1 else ""
    tw, th = width * s, height * s
    raise CausticsError(
        f"a picture of {width}x{height} pixels{at} needs a GL target of {tw}x{th} pixels "
        f"({limits.gib(COLOUR_BYTES * tw * th)} of RGBA32F colour), more than this GL "
        f"allows ({target_limits(ctx)[0]} pixels a side, "
        f"{limits.gib(limits.GL_MAX_IMAGE_BYTES)} an image): the largest picture{at} "
        f"is {side} pixels a side and {pixels} pixels in all, e.g. "
        "{}x{}; {}".format(*_example(size, side, pixels), fix))


class SceneTarget:
    """A ``width`` x ``height`` RGBA32F colour buffer (linear radiance) and a depth
    buffer on ``ctx``; call :meth:`release`.

    Refused with :class:`CausticsError` beyond :func:`check_picture`'s limits (a
    caller that supersamples checks the picture first, to name the size asked);
    :class:`RunFailure` when the driver cannot complete the framebuffer anyway."""

    def __init__(self, ctx: moderngl.Context, width: int, height: int,
                 fix: str = SIZE_FIX) -> None:
        check_picture(ctx, (width, height), 1, fix)
        self.ctx, self.size = ctx, (width, height)
        made: list = []
        try:
            self._colour = ctx.renderbuffer((width, height), 4, dtype="f4")
            made.append(self._colour)
            self._depth = ctx.depth_renderbuffer((width, height))
            made.append(self._depth)
            # moderngl checks the framebuffer's completeness and raises if it is not.
            self._fbo = ctx.framebuffer(color_attachments=[self._colour],
                                        depth_attachment=self._depth)
        except moderngl.Error as exc:
            for part in reversed(made):
                part.release()
            reason = (str(exc).splitlines() or [type(exc).__name__])[0]
            raise RunFailure(f"GL could not make a {width}x{height} RGBA32F target ({reason}), "
                             "though this GL reports it within its limits: the driver is "
                             f"out of memory or allows less; {fix}") from exc

    def use(self) -> None:
        """Bind the target, set the viewport, clear colour (to 0) and depth, and
        enable the depth test (blending off: each fragment is the final radiance)."""
        self._fbo.use()
        self.ctx.viewport = (0, 0, *self.size)
        self._fbo.clear(0.0, 0.0, 0.0, 0.0, depth=1.0)
        self.ctx.disable(moderngl.BLEND)
        self.ctx.enable(moderngl.DEPTH_TEST)

    def read(self) -> np.ndarray:
        """The picture as float32 (height, width, 3) linear radiance, row 0 at the top."""
        width, height = self.size
        data = np.frombuffer(self._fbo.read(components=4, dtype="f4"), dtype=np.float32)
        return data.reshape(height, width, 4)[::-1, :, :3].copy()

    def release(self) -> None:
        """Free the framebuffer and its buffers."""
        for part in (self._fbo, self._colour, self._depth):
            part.release()
