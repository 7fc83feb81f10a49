"""GL: the render target of the scene renders (pool, ocean), with a depth buffer.

Unlike :mod:`caustics.gl.accumulate` (maps, row 0 at framebuffer y = 0) a scene is
a picture: GL's y axis points up the picture, so :meth:`SceneTarget.read` flips
the rows to give row 0 at the top.
"""

from __future__ import annotations

import moderngl
import numpy as np

from caustics.core.errors import CausticsError


class SceneTarget:
    """A ``width`` x ``height`` RGBA32F colour buffer (linear radiance) and a depth
    buffer on ``ctx``; call :meth:`release`."""

    def __init__(self, ctx: moderngl.Context, width: int, height: int) -> None:
        limit = ctx.info["GL_MAX_RENDERBUFFER_SIZE"]
        if max(width, height) > limit:
            raise CausticsError(f"picture of {width}x{height} pixels exceeds this GL's limit "
                                f"of {limit}: use a smaller --size")
        self.ctx, self.size = ctx, (width, height)
        self._colour = ctx.renderbuffer((width, height), 4, dtype="f4")
        self._depth = ctx.depth_renderbuffer((width, height))
        self._fbo = ctx.framebuffer(color_attachments=[self._colour],
                                    depth_attachment=self._depth)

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
