"""The two ways to make a pool floor's caustics for one frame (the GL side of the pool).

* :class:`CompositeFloor` (the method): every tile's oversized baked map summed
  at its place (:mod:`caustics.composite`), cropped to the floor;
* :class:`DirectFloor` (the reference): the same surface tiles assembled into
  one pool surface and refracted in one pass by
  :class:`caustics.refraction.CausticRenderer` onto the same pixel grid.

Both follow the package conventions (row 0 north) with ``map_res`` pixels per
tile, and both lose the light that leaves the floor.
"""

from __future__ import annotations

import numpy as np

from .bake_dir import Bake
from .composite import Compositor
from .context import GL
from .refraction import CausticRenderer, MapGrid
from .surface import TiledSurface


class CompositeFloor:
    """Floor frames composited from the baked maps."""

    def __init__(self, gl: GL, bake: Bake, tiles: np.ndarray) -> None:
        self.bake = bake
        self.compositor = Compositor(gl, tiles, bake.params.map_res, bake.params.channels)

    def frame(self, frame: int) -> np.ndarray:
        """The floor irradiance of ``frame``, float32 (rows, cols[, 3])."""
        used = self.compositor.used
        # One map at a time: the EXR reader swaps sys.stdout to catch the bindings'
        # warnings, which is not safe from several threads.
        maps = {t: self.bake.read(t, frame) for t in used}
        offsets = {t: self.bake.records[t, frame].offset_px for t in used}
        return self.compositor.composite(maps, offsets)

    def release(self) -> None:
        """Free the GL objects."""
        self.compositor.release()


class DirectFloor:
    """Floor frames refracted from the assembled pool surface in one pass (reference)."""

    def __init__(self, gl: GL, bake: Bake, tiles: np.ndarray, water: TiledSurface) -> None:
        rows, cols = tiles.shape
        self.water = water
        params = bake.params
        size, n, res = params.surface.tile_size, params.surface.tile_res, params.map_res
        self.optics = params.optics()
        # The pool's pixel grid: the composite's, with pixel (0, 0) at the north-west corner.
        self.grid = MapGrid(x0=0.0, y1=rows * size, pixel_size=params.pixel_size,
                            rows=rows * res, cols=cols * res)
        self.renderer = CausticRenderer(gl, rows=rows * n, cols=cols * n)
        self.renderer.set_tile((0.0, 0.0, cols * size, rows * size))

    def frame(self, frame: int) -> np.ndarray:
        """The floor irradiance of ``frame``, float32 (rows, cols[, 3])."""
        water = self.water.frame(frame)
        return self.renderer.render(water["height"], water["grad_x"], water["grad_y"],
                                    self.grid, self.optics)

    def release(self) -> None:
        """Free the GL objects."""
        self.renderer.release()
