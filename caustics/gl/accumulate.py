"""Additive float32 accumulation: the one GL pass shape every stage shares.

The caustic pass, the compositor, the capability probe and the benchmarks' raster
floor all clear a float32 target, add their draws into it with ONE, ONE blending
(Stam's alpha-buffer sum) and read it back.  :class:`Accumulator` owns that pass
and its targets: R32F for one channel, RGBA32F for more (GL 3.3 does not
require RGB32F to be renderable).

Read-back images keep GL's row order, row 0 at framebuffer y = 0: the bake's
and the compositor's shaders put map row r (north first) at y = r, so no flip
is needed for the package's ``[row, col]`` convention.
"""

from __future__ import annotations

from collections.abc import Callable

import moderngl
import numpy as np

from caustics.core.errors import CausticsError


def _components(channels: int) -> int:
    """Colour components of the float32 target holding ``channels`` output channels."""
    return 1 if channels == 1 else 4


class Accumulator:
    """Float32 targets on one context, cached by (rows, cols, components).

    ``what`` and ``fix`` word the error for a target larger than the GL allows,
    e.g. ``Accumulator(ctx, "map", "lower --map-res")``.  GL objects live as long
    as the accumulator; call :meth:`release`.
    """

    def __init__(self, ctx: moderngl.Context, what: str = "image",
                 fix: str = "draw a smaller image") -> None:
        self.ctx, self.what, self.fix = ctx, what, fix
        self._targets: dict[tuple[int, int, int], moderngl.Framebuffer] = {}

    def target(self, rows: int, cols: int, channels: int) -> moderngl.Framebuffer:
        """The framebuffer for a (rows, cols) image of ``channels``, made on first use.

        Raises :class:`CausticsError` when a side exceeds GL_MAX_TEXTURE_SIZE, so
        a caller can check its size before any other work.
        """
        key = (rows, cols, _components(channels))
        if key not in self._targets:
            limit = self.ctx.info["GL_MAX_TEXTURE_SIZE"]
            if max(rows, cols) > limit:
                raise CausticsError(f"{self.what} of {cols}x{rows} pixels exceeds this GL's "
                                    f"limit of {limit}: {self.fix}")
            color = self.ctx.renderbuffer((cols, rows), key[2], dtype="f4")
            self._targets[key] = self.ctx.framebuffer(color_attachments=[color])
        return self._targets[key]

    def accumulate(self, rows: int, cols: int, channels: int,
                   draw: Callable[[], None]) -> np.ndarray:
        """Clear the target, run ``draw`` (its draw calls add up) and read the sum back.

        Returns a new float32 array: (rows, cols) for one channel, else
        (rows, cols, channels).  The GL state is left bound and blending on.
        """
        fbo = self.target(rows, cols, channels)
        fbo.use()
        self.ctx.viewport = (0, 0, cols, rows)
        fbo.clear(0.0, 0.0, 0.0, 0.0)
        self.ctx.enable(moderngl.BLEND)
        self.ctx.blend_func = moderngl.ONE, moderngl.ONE
        draw()
        comps = _components(channels)
        data = np.frombuffer(fbo.read(components=comps, dtype="f4"), dtype="f4")
        image = data.reshape(rows, cols, comps)[..., :channels].copy()  # writable, own memory
        return image.reshape(rows, cols) if channels == 1 else image

    def release(self) -> None:
        """Free every target's framebuffer and renderbuffer."""
        for fbo in self._targets.values():
            for attachment in fbo.color_attachments:
                attachment.release()
            fbo.release()
        self._targets.clear()
