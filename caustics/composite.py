"""Compositing on the GPU: sum oversized tile maps into one pool floor.

Each tile of a W x H tiling throws light beyond its own square (the map margin).
For one frame every tile's map is drawn as a quad at its place on the floor
into a float32 target with ONE, ONE blending, so the light a tile throws onto
its neighbours is added where it lands (Stam 1997, §4).  Maps lie on the pool's
pixel grid (whole-pixel offsets), the quads sit on pixel boundaries and each
fragment reads its texel by integer address, so the sum is exact up to float32
addition.  The target is exactly the W x H floor: light falling outside it is
cropped, and the caller accounts for it as lost flux.

Floor images follow the package convention: ``[row, col]``, row 0 north, and
tile (row, col) starts at pixel (row * tile_px, col * tile_px).
"""

from __future__ import annotations

from collections.abc import Mapping

import moderngl
import numpy as np

from . import shaders
from .accumulate import Accumulator
from .context import GL


class Compositor:
    """Sums one frame of tile maps into a floor of ``tiling.shape`` tiles.

    ``tile_px`` is the number of floor pixels across one tile (the bake's
    map_res) and ``channels`` 1 (mono, R32F target) or 3 (RGB, RGBA32F target).
    GL objects live as long as the compositor; call :meth:`release`.
    """

    def __init__(self, gl: GL, tiling: np.ndarray, tile_px: int, channels: int) -> None:
        self.ctx = gl.ctx
        self.tiling = np.asarray(tiling, dtype=np.int64)
        self.tile_px, self.channels = tile_px, channels
        rows, cols = self.tiling.shape
        self.shape = (rows * tile_px, cols * tile_px)  # floor pixels (rows, cols)
        self._targets = Accumulator(self.ctx, "pool floor",
                                    "use a smaller --size or bake with a lower --map-res")
        self._targets.target(*self.shape, channels)  # refuse an oversized floor up front
        self.used = tuple(int(t) for t in np.unique(self.tiling))
        self.prog = shaders.program(self.ctx, "composite.vert", "composite.frag")
        shaders.set_uniforms(self.prog, {"u_floor_pixels": (self.shape[1], self.shape[0]),
                                         "u_maps": 0})  # the map array's texture unit
        self.instances = self.ctx.buffer(reserve=self.tiling.size * 5 * 4)
        self.vao = self.ctx.vertex_array(self.prog, [(
            self.instances, "2i 2i 1i/i", "in_map_origin", "in_map_pixels", "in_layer")])
        self._maps: moderngl.TextureArray | None = None

    def _map_array(self, rows: int, cols: int) -> moderngl.TextureArray:
        """The texture array, reallocated only when the largest map grows."""
        size = (cols, rows, len(self.used))
        if self._maps is None or self._maps.size != size:
            if self._maps is not None:
                self._maps.release()
            self._maps = self.ctx.texture_array(size, 1 if self.channels == 1 else 3,
                                                dtype="f4")
            self._maps.filter = moderngl.NEAREST, moderngl.NEAREST
        return self._maps

    def _upload(self, maps: Mapping[int, np.ndarray]) -> None:
        """Each used tile's map into its layer, once per frame."""
        rows = max(maps[t].shape[0] for t in self.used)
        cols = max(maps[t].shape[1] for t in self.used)
        array = self._map_array(rows, cols)
        for layer, tile in enumerate(self.used):
            image = np.ascontiguousarray(maps[tile], dtype="f4")
            h, w = image.shape[:2]
            array.write(image.tobytes(), viewport=(0, 0, layer, w, h, 1))

    def _instances(self, maps: Mapping[int, np.ndarray],
                   offsets: Mapping[int, tuple[int, int]]) -> np.ndarray:
        """Per tile placement: map origin (col, row), map size (cols, rows), layer."""
        r, c = np.mgrid[0:self.tiling.shape[0], 0:self.tiling.shape[1]]
        layer_of = {t: k for k, t in enumerate(self.used)}
        rows = []
        for i, j, t in zip(r.ravel(), c.ravel(), self.tiling.ravel(), strict=True):
            ox, oy = offsets[int(t)]
            h, w = maps[int(t)].shape[:2]
            rows.append((j * self.tile_px + ox, i * self.tile_px + oy, w, h, layer_of[int(t)]))
        return np.array(rows, dtype="i4")

    def composite(self, maps: Mapping[int, np.ndarray],
                  offsets: Mapping[int, tuple[int, int]]) -> np.ndarray:
        """The floor irradiance of one frame: float32 (rows, cols) or (rows, cols, 3).

        ``maps[tile]`` is that tile's map for the frame (float32 irradiance,
        (rows, cols) or (rows, cols, 3)); ``offsets[tile]`` its top-left pixel
        minus the tile's top-left pixel, (col, row) in whole floor pixels.
        """
        self._upload(maps)
        self.instances.write(self._instances(maps, offsets).tobytes())
        self._maps.use(location=0)
        return self._targets.accumulate(*self.shape, self.channels, self._draw)

    def _draw(self) -> None:
        """One instanced quad per tile of the tiling (corners from gl_VertexID)."""
        self.vao.render(moderngl.TRIANGLE_STRIP, vertices=4, instances=self.tiling.size)

    def release(self) -> None:
        """Free the GL objects."""
        self._targets.release()
        for obj in (self.vao, self.instances, self.prog, self._maps):
            if obj is not None:
                obj.release()
