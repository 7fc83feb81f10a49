"""The pool's four side walls: the light that would land beyond the floor's edge.

A ray whose floor-plane hit lies outside the pool's footprint crossed a wall
first (the box is convex and every ray starts inside it) and ends there.  The
light a tile throws on a wall depends on how far the tile lies from that wall,
so walls cannot be baked once per tile as the floor is.  Instead, every frame,
the strip of the pool's own assembled surface within the light's reach of a
wall (the bake's widest map margin) is refracted directly onto that wall by
``glsl/transport/wall.geom``: exact, in the floor's piecewise-linear model, and its cost
grows with the perimeter times the reach, not with the floor's area, so the
floor keeps the tile method's cost.  The floor pass keeps the part of each
triangle's light inside the footprint and the walls the rest, so floor + walls
= the light that entered the water (without absorption, to float32 rounding).

Wall maps are ``[row, col]`` images at the floor's pixel size: row 0 at the
still water line going down to the floor (``rows`` = depth / pixel size,
rounded up), columns along the wall from left to right as seen from inside the
pool.  Values are irradiance on the wall in units of the sun's perpendicular
irradiance, as the floor's.  Light from a wave crest above the still line,
within millimetres of a wall, is counted in row 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import moderngl
import numpy as np

from caustics.core.shared import SHADE_BLOCKED, SHADE_LIT
from caustics.gl import shaders
from caustics.gl.accumulate import Accumulator
from caustics.gl.context import GL
from caustics.light.optics import Optics, map_flux
from caustics.model.box import pool_walls, wall_rows
from caustics.transport.refraction import (
    REFRACT,
    draw_channels,
    grid_cells,
    refraction_uniforms,
)
from caustics.water.surface import grid_triangles


@dataclass(frozen=True)
class Deck:
    """Walls standing ``freeboard`` metres above the still water of a pool of
    ``size`` (width east, length north) metres: sunlight that would have to pass
    through them never reaches the water near the sunward walls."""

    freeboard: float
    size: tuple[float, float]

    def uniforms(self, keep: str, map_origin: tuple[float, float]) -> dict[str, object]:
        """refract.vert's shading uniforms: ``keep`` "lit" (the light that clears
        the walls) or "blocked" (only the light they stop); ``map_origin`` is the
        world (x, y) of the target's north-west corner."""
        return {"u_shade": SHADE_LIT if keep == "lit" else SHADE_BLOCKED,
                "u_freeboard": self.freeboard, "u_pool_size": self.size,
                "u_map_origin": map_origin}

    def bands(self, sun: tuple[float, float, float], height: float) -> tuple[float, float]:
        """Widths (m) of the surface bands the walls can shade, along the sunward
        west/east wall and south/north wall, for crests up to ``height`` m."""
        rise = (self.freeboard + height) / -sun[2]   # ray length that climbs over the wall
        return abs(sun[0]) * rise, abs(sun[1]) * rise


class _Strip:
    """A (rows+1) x (cols+1) vertex grid starting at the pool's vertex ``first``
    (col, row), on one program; its surface is re-filled from the pool's."""

    def __init__(self, ctx: moderngl.Context, prog: moderngl.Program, rows: int, cols: int,
                 first: tuple[int, int] = (0, 0)) -> None:
        self.prog, self.rows, self.cols, self.first = prog, rows, cols, first
        self.cells = ctx.buffer(grid_cells(rows, cols).tobytes())
        self.surface = ctx.buffer(reserve=(rows + 1) * (cols + 1) * 12)
        self.index = ctx.buffer(grid_triangles(rows, cols).tobytes())
        self.vao = ctx.vertex_array(
            prog, [(self.cells, "2f", "in_cell"), (self.surface, "3f", "in_surface")],
            index_buffer=self.index, index_element_size=4)

    def upload(self, water: dict[str, np.ndarray], first: tuple[int, int] | None = None
               ) -> tuple[int, int]:
        """This strip's window of the pool's surface ``water`` into the vertex buffer,
        starting at ``first`` (default: the strip's own); returns that vertex."""
        c0, r0 = self.first if first is None else first
        window = (slice(r0, r0 + self.rows + 1), slice(c0, c0 + self.cols + 1))
        self.surface.write(np.stack([water[q][window] for q in ("height", "grad_x", "grad_y")],
                                    -1).astype("f4").tobytes())
        return c0, r0

    def draw(self, optics: Optics) -> None:
        """Refract the uploaded surface, one pass per channel."""
        draw_channels(self.prog, self.vao, optics)

    def release(self) -> None:
        for obj in (self.vao, self.index, self.surface, self.cells):
            obj.release()


NEAR_CELLS = 4  # lattice cells next to a wall drawn with SPLIT (see glsl/transport/wall.geom)


class WallRenderer:
    """Renders the four walls of a pool of ``cells`` (rows, cols) surface lattice
    cells of ``cell_size`` metres, ``cell_px`` floor pixels each, for light that
    reaches at most ``reach`` metres sideways from where it entered; ``deck``
    the walls above the water, if they shade it."""

    def __init__(self, gl: GL, cells: tuple[int, int], cell_size: float, cell_px: float,
                 reach: float, deck: Deck | None = None) -> None:
        self.ctx = gl.ctx
        rows, cols = cells
        self.cell_size, self.cell_px, self.deck = cell_size, cell_px, deck
        self.walls = pool_walls((round(cols * cell_px), round(rows * cell_px)))
        # Cells within reach of a wall, plus one for the triangle the reach ends in;
        # the nearest NEAR_CELLS of them split their triangles.
        k = min(math.ceil(reach / cell_size) + 1, rows, cols)
        near = min(NEAR_CELLS, k)
        self.progs = [shaders.program(self.ctx, *REFRACT, "transport/wall.geom", defines=defines)
                      for defines in ({"SPLIT": 1}, {})]
        self._bands: dict[str, list[_Strip]] = {}
        for wall in self.walls:
            self._bands[wall.name] = [
                _Strip(self.ctx, prog, *self._band(wall.name, start, depth, (rows, cols)))
                for prog, start, depth in ((self.progs[0], 0, near),
                                           (self.progs[1], near, k - near)) if depth]
        self._targets = Accumulator(self.ctx, "wall map", "lower --map-res or --depth")

    @staticmethod
    def _band(wall: str, start: int, depth: int, cells: tuple[int, int]
              ) -> tuple[int, int, tuple[int, int]]:
        """(rows, cols, first vertex (col, row)) of the cells ``start`` to
        ``start + depth`` away from ``wall``."""
        rows, cols = cells
        return {"north": (depth, cols, (0, start)),
                "south": (depth, cols, (0, rows - start - depth)),
                "west": (rows, depth, (start, 0)),
                "east": (rows, depth, (cols - start - depth, 0))}[wall]

    def render(self, water: dict[str, np.ndarray], optics: Optics) -> dict[str, np.ndarray]:
        """Every wall's irradiance for one frame of the pool's surface ``water``
        (height (m), grad_x, grad_y over the whole pool's vertex grid):
        ``{name: float32 (rows, length) or (rows, length, channels)}``."""
        p = self.cell_size / self.cell_px
        rows = wall_rows(optics.depth, p)
        images = {}
        for wall in self.walls:
            bands = self._bands[wall.name]
            for strip in bands:
                c0, r0 = strip.upload(water)
                shaders.set_uniforms(strip.prog, {
                    **refraction_uniforms(optics, p, self.cell_size, self.cell_px,
                                          (c0 * self.cell_px, r0 * self.cell_px),
                                          (wall.length_px, rows)),
                    "u_wall_along": wall.along, "u_wall_inward": wall.inward,
                    "u_wall_origin": wall.origin, "u_wall_length": float(wall.length_px)})
                if self.deck is not None:
                    shaders.set_uniforms(strip.prog, self.deck.uniforms(
                        "lit", (0.0, self.deck.size[1])))

            def draw(bands: list[_Strip] = bands) -> None:
                for strip in bands:
                    strip.draw(optics)

            images[wall.name] = self._targets.accumulate(rows, wall.length_px,
                                                         optics.channels, draw)
        return images

    def release(self) -> None:
        """Free the GL objects."""
        self._targets.release()
        for bands in self._bands.values():
            for strip in bands:
                strip.release()
        for prog in self.progs:
            prog.release()


class BlockedLight:
    """The light the walls above the water keep off the floor, for one frame.

    The composite floor is made from tiles baked without walls; near the sunward
    walls part of that light never entered the water.  This pass refracts only
    the surface bands the walls can shade (:meth:`Deck.bands`, from a bound on the
    crest height), with each vertex keeping the light its walls block, onto the
    floor grid widened by the light's reach; the floor is the composite minus
    the part inside it.  Same model, same triangles, so the subtraction is exact
    to float32 rounding.
    """

    def __init__(self, gl: GL, cells: tuple[int, int], cell_size: float, cell_px: float,
                 reach: float, deck: Deck, sun: tuple[float, float, float],
                 crest: float) -> None:
        self.ctx = gl.ctx
        rows, cols = cells
        self.cell_size, self.cell_px, self.deck = cell_size, cell_px, deck
        self.prog = shaders.program(self.ctx, *REFRACT, "transport/refract.geom")
        self.margin = math.ceil((reach + cell_size) / cell_size * cell_px)  # whole pixels
        self.floor_px = (round(cols * cell_px), round(rows * cell_px))
        across, along = (min(math.ceil(b / cell_size) + 1, n)
                         for b, n in zip(deck.bands(sun, crest), (cols, rows), strict=True))
        # The west/east band spans all rows; the south/north band the other columns.
        x0 = 0 if sun[0] > 0 else cols - across  # light travelling east: the west wall shades
        y0 = rows - along if sun[1] > 0 else 0   # travelling north: the south wall (last rows)
        rest = (across, 0) if x0 == 0 else (0, 0)
        self._strips = [_Strip(self.ctx, self.prog, rows, across, (x0, 0))] if across else []
        if along and cols > across:
            self._strips.append(_Strip(self.ctx, self.prog, along, cols - across,
                                       (rest[0], y0)))
        self._targets = Accumulator(self.ctx, "blocked-light map",
                                    "use a smaller --size or a lower --freeboard")

    def render(self, water: dict[str, np.ndarray], optics: Optics) -> tuple[np.ndarray, float]:
        """(blocked irradiance on the floor, float32 like a floor frame; the blocked
        flux in all, sun irradiance x m^2, the part beyond the floor included)."""
        p, m = self.cell_size / self.cell_px, self.margin
        cols, rows = self.floor_px
        shape = (rows + 2 * m, cols + 2 * m)
        origin = (-m * p, rows * p + m * p)

        def draw() -> None:
            for strip in self._strips:
                c0, r0 = strip.upload(water)
                shaders.set_uniforms(self.prog, {
                    **refraction_uniforms(optics, p, self.cell_size, self.cell_px,
                                          (c0 * self.cell_px + m, r0 * self.cell_px + m),
                                          (shape[1], shape[0])),
                    **self.deck.uniforms("blocked", origin)})
                strip.draw(optics)

        image = self._targets.accumulate(*shape, optics.channels, draw)
        return image[m:m + rows, m:m + cols], map_flux(image, p)

    def release(self) -> None:
        """Free the GL objects."""
        self._targets.release()
        for strip in self._strips:
            strip.release()
        self.prog.release()
