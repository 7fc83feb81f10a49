"""The two ways to make a pool floor's caustics for one frame (the GL side of the pool).

* :class:`MappedFloor` (the method): the render-time mapping's
  ``caustics_irradiance`` (:mod:`caustics.mapping`, the shader every tiles export
  ships) over the pool's own cells, with the frame's baked maps as its atlas:
  every tile's oversized map summed at its place, cropped to the floor;
* :class:`DirectFloor` (the reference): the same surface tiles assembled into
  one pool surface and refracted in one pass by
  :class:`caustics.transport.refraction.CausticRenderer` onto the same pixel grid.

Both follow the package conventions (row 0 north) with ``map_res`` pixels per
tile, both lose the light that leaves the floor, and both give a frame in
windows of cells (:meth:`MappedFloor.window`), so a floor of any size is made a
chunk at a time.
"""

from __future__ import annotations

import numpy as np

from caustics.formats.bake import Bake
from caustics.gl.context import GL
from caustics.mapping import atlas
from caustics.mapping.lookup import MAX_REACH, MappingPass, table
from caustics.transport.refraction import CausticRenderer, MapGrid
from caustics.water.surface import TiledSurface


class MappedFloor:
    """Floor frames from caustics_irradiance over the pool's cells ``cells`` (variant
    ids, H x W), which lie at ``origin`` (row, col) of the tiling, and only they
    throw light.  The host gives every cell's variant (the variant cache), so any
    corner scheme and the periodic tiling are drawn alike."""

    def __init__(self, gl: GL, bake: Bake, cells: np.ndarray,
                 origin: tuple[int, int]) -> None:
        self.bake, self.origin = bake, origin
        self.grid, self.packed, body = atlas.packed_tiles(
            bake, sorted(int(v) for v in np.unique(cells)))
        lookup = table(body, corners=False)
        # Around the pool, MAX_REACH cells that are never lit (their variant is unused).
        self.cells = np.pad(np.asarray(cells, np.int32), MAX_REACH)
        self.lit = (*origin, *cells.shape)
        self.mapping = MappingPass(gl, lookup, 0, self.grid.size, layers=1, loop_seconds=1.0)
        self._none = np.zeros((self.mapping.variants, 3), np.float32)

    def frame(self, frame: int) -> None:
        """Make ``frame`` the one :meth:`window` draws: its maps into the atlas."""
        # One map at a time: the EXR reader swaps sys.stdout to catch the bindings'
        # warnings, which is not safe from several threads.
        maps = [self.bake.read(v, frame) for v in self.packed]
        self.mapping.write_layer(0, self.grid.place(maps, np.float32), self._none)

    def window(self, row: int, col: int, rows: int, cols: int) -> np.ndarray:
        """The irradiance of pool cells [row, row + rows) x [col, col + cols) of the
        current frame, float32 (rows, cols[, 3]) x map_res pixels."""
        variants = self.cells[row:row + rows + 2 * MAX_REACH, col:col + cols + 2 * MAX_REACH]
        return self.mapping.render(self.origin[0] + row, self.origin[1] + col, rows, cols,
                                   0.0, lit=self.lit, variants=variants)

    def release(self) -> None:
        """Free the GL objects."""
        self.mapping.release()


class DirectFloor:
    """Floor frames refracted from the assembled pool surface in one pass (reference)."""

    def __init__(self, gl: GL, bake: Bake, tiles: np.ndarray, water: TiledSurface) -> None:
        rows, cols = tiles.shape
        self.water = water
        params = bake.params
        size, n, res = params.surface.tile_size, params.surface.tile_res, params.map_res
        self.res = res
        self.optics = params.optics()
        # The pool's pixel grid: the composite's, with pixel (0, 0) at the north-west corner.
        self.grid = MapGrid(x0=0.0, y1=rows * size, pixel_size=params.pixel_size,
                            rows=rows * res, cols=cols * res)
        self.renderer = CausticRenderer(gl, rows=rows * n, cols=cols * n)
        self.renderer.set_tile((0.0, 0.0, cols * size, rows * size))

    def frame(self, frame: int) -> None:
        """Refract ``frame``'s whole floor, which :meth:`window` then cuts."""
        water = self.water.frame(frame)
        self._floor = self.renderer.render(water["height"], water["grad_x"], water["grad_y"],
                                           self.grid, self.optics)

    def window(self, row: int, col: int, rows: int, cols: int) -> np.ndarray:
        """As :meth:`MappedFloor.window`."""
        res = self.res
        return self._floor[row * res:(row + rows) * res, col * res:(col + cols) * res]

    def release(self) -> None:
        """Free the GL objects."""
        self.renderer.release()
