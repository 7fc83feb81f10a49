"""Caustic maps on the GPU: refract every surface triangle onto the floor and add
its light into a float32 map with ONE, ONE blending (Stam's alpha-buffer pass).

The shaders (glsl/transport/refract.*) implement the piecewise-linear model: per vertex
Snell refraction, Fresnel transmittance and Beer-Lambert attenuation; per
triangle its flux (area seen by the sun x mean weight) spread uniformly over its
refracted image with exact per-pixel coverage.  Maps hold irradiance in units of
the sun's perpendicular irradiance (see the package docstring).
"""

from __future__ import annotations

from dataclasses import dataclass

import moderngl
import numpy as np

from caustics.core.shared import SHADE_NONE
from caustics.gl import shaders
from caustics.gl.accumulate import Accumulator
from caustics.gl.context import GL
from caustics.light.optics import Optics
from caustics.transport.evaluate import SurfaceEvaluator
from caustics.water.kernel import FieldSpectrum
from caustics.water.surface import grid_triangles

# The vertex and fragment stages every refraction pass shares (bake, walls, blocked light).
REFRACT = ("transport/refract.vert", "transport/refract.frag")


@dataclass(frozen=True)
class MapGrid:
    """The floor pixels one map covers: north-west corner, pixel size, shape."""

    x0: float            # west edge (m)
    y1: float            # north edge (m)
    pixel_size: float    # m
    rows: int
    cols: int

    @property
    def rect(self) -> tuple[float, float, float, float]:
        """(x0, y0, x1, y1) in metres."""
        return (self.x0, self.y1 - self.rows * self.pixel_size,
                self.x0 + self.cols * self.pixel_size, self.y1)


def refraction_uniforms(optics: Optics, pixel_size: float, cell_size: float,
                        cell_pixels: float, grid_pixels: tuple[float, float],
                        map_pixels: tuple[int, int]) -> dict[str, object]:
    """refract.vert's and the geometry shaders' uniforms shared by every channel's
    pass: the light, the map's pixel size (m), the lattice spacing (m and map
    pixels), vertex (0, 0)'s map pixel and the map's (width, height) in pixels; no
    walls shade the rays (a pass with walls sets ``u_shade`` after these)."""
    return {"u_shade": SHADE_NONE, "u_sun_dir": tuple(optics.sun), "u_depth": optics.depth,
            "u_fresnel": optics.fresnel, "u_pixel_size": pixel_size,
            "u_grid_pixels": grid_pixels, "u_cell_pixels": float(cell_pixels),
            "u_cell_size": cell_size, "u_map_pixels": map_pixels}


def draw_channels(prog: moderngl.Program, vao: moderngl.VertexArray, optics: Optics) -> None:
    """Draw ``vao`` once per channel with that channel's ior and absorption; the
    fragment shader (refract.frag) writes only channel u_channel, so the passes add up."""
    for channel, (ior, absorption) in enumerate(zip(optics.ior, optics.absorption,
                                                    strict=True)):
        shaders.set_uniforms(prog, {"u_ior": ior, "u_absorption": absorption,
                                    "u_channel": channel})
        vao.render(moderngl.TRIANGLES)


def grid_cells(rows: int, cols: int) -> np.ndarray:
    """Lattice position (col, row) of every vertex of a (rows+1) x (cols+1) grid."""
    i, j = np.mgrid[0:rows + 1, 0:cols + 1]
    return np.stack([j, i], -1).astype("f4")


class CausticRenderer:
    """Renders caustic maps for one surface-grid size on one GL context.

    The surface is a (rows+1) x (cols+1) vertex grid (a tile: rows = cols = N; a
    whole pool for the direct path) whose lattice is aligned with the map's pixel
    grid.  Lattice positions and triangle indices are uploaded once; each call
    uploads only the frame's heights and gradients.
    """

    def __init__(self, gl: GL, rows: int, cols: int | None = None) -> None:
        self.ctx = gl.ctx
        self.rows, self.cols = rows, rows if cols is None else cols
        self.prog = shaders.program(self.ctx, *REFRACT, "transport/refract.geom")
        vertices = (self.rows + 1) * (self.cols + 1)
        self.cells = self.ctx.buffer(grid_cells(self.rows, self.cols).tobytes())
        self.surface = self.ctx.buffer(reserve=vertices * 12)
        self.index = self.ctx.buffer(grid_triangles(self.rows, self.cols).tobytes())
        self.vao = self.ctx.vertex_array(
            self.prog, [(self.cells, "2f", "in_cell"), (self.surface, "3f", "in_surface")],
            index_buffer=self.index, index_element_size=4)
        self._rect = (0.0, 0.0, float(self.cols), float(self.rows))
        self._targets = Accumulator(self.ctx, "map",
                                    "lower --map-res or the margin (depth, slopes)")
        self._evaluator: SurfaceEvaluator | None = None  # made by load_spectrum

    def set_tile(self, rect: tuple[float, float, float, float]) -> None:
        """World rectangle (x0, y0, x1, y1) of the surface about to be rendered."""
        x0, y0, x1, y1 = rect
        if not np.isclose((x1 - x0) / self.cols, (y1 - y0) / self.rows):
            raise ValueError(f"surface rectangle {rect} does not have square cells")
        self._rect = rect

    def render(self, height: np.ndarray, grad_x: np.ndarray, grad_y: np.ndarray,
               grid: MapGrid, optics: Optics) -> np.ndarray:
        """One caustic map (rows, cols) or (rows, cols, channels), float32 irradiance.

        ``height`` (m) and the world gradients are (rows+1, cols+1) arrays over the
        rectangle set with :meth:`set_tile`.
        """
        self.surface.write(np.stack([height, grad_x, grad_y], -1).astype("f4").tobytes())
        return self._draw(grid, optics)

    def load_spectrum(self, spectrum: FieldSpectrum) -> None:
        """Upload a tile's spectra (once per tile) for :meth:`render_frame`."""
        if self._evaluator is None:
            self._evaluator = SurfaceEvaluator(self.ctx, self.rows, self.cols)
        self._evaluator.load(spectrum)

    def render_frame(self, frame: int, grid: MapGrid, optics: Optics) -> np.ndarray:
        """:meth:`render` of frame ``frame`` of the spectra given to :meth:`load_spectrum`,
        evaluated on the GPU into the vertex buffer (:mod:`caustics.transport.evaluate`)."""
        if self._evaluator is None:
            raise RuntimeError("load_spectrum before render_frame")
        self._evaluator.evaluate(frame, self.surface)
        return self._draw(grid, optics)

    def _draw(self, grid: MapGrid, optics: Optics) -> np.ndarray:
        """Refract the surface now in the vertex buffer into one map."""
        shaders.set_uniforms(self.prog, self._uniforms(grid, optics))
        return self._targets.accumulate(grid.rows, grid.cols, optics.channels,
                                        lambda: draw_channels(self.prog, self.vao, optics))

    def _lattice_on_map(self, grid: MapGrid) -> tuple[tuple[float, float], float, float]:
        """Map pixel position of vertex (0, 0), lattice spacing in pixels and metres."""
        x0, _, x1, y1 = self._rect
        cell = (x1 - x0) / self.cols
        origin = ((x0 - grid.x0) / grid.pixel_size, (grid.y1 - y1) / grid.pixel_size)
        if not np.allclose(origin, np.round(origin), atol=1e-6):
            raise ValueError(f"surface {self._rect} is not aligned with the map's pixels")
        return (float(round(origin[0])), float(round(origin[1]))), cell / grid.pixel_size, cell

    def _uniforms(self, grid: MapGrid, optics: Optics) -> dict[str, object]:
        """The uniforms shared by every channel's pass onto ``grid``."""
        origin, cell_pixels, cell = self._lattice_on_map(grid)
        return refraction_uniforms(optics, grid.pixel_size, cell, cell_pixels, origin,
                                   (grid.cols, grid.rows))

    def release(self) -> None:
        """Free the GL objects."""
        self._targets.release()
        if self._evaluator is not None:
            self._evaluator.release()
        for obj in (self.vao, self.index, self.surface, self.cells, self.prog):
            obj.release()
