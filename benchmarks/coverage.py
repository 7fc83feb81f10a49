"""The coverage pass, two ways, and its floor (BENCHMARKS.md, "Coverage pass").

* :class:`PulledRenderer`: the bake's map with the geometry shader replaced by
  vertex pulling: refract.vert's outputs captured by transform feedback, then
  an instanced draw of 4-vertex strips (``benchmarks/glsl/refract_pull.vert``) whose
  corners fetch their triangle's three vertices, and the same refract.frag.
* :func:`pixel_boxes`: the boxes of the coverage floor (``benchmarks.run.BoxFloor``),
  which draws them as plain quads with the raster floor's trivial shaders.
"""

from __future__ import annotations

from pathlib import Path

import moderngl
import numpy as np

from caustics.gl import shaders
from caustics.gl.context import GL
from caustics.light import optics
from caustics.light.optics import Optics
from caustics.model.params import BakeParams
from caustics.transport.refraction import CausticRenderer, MapGrid
from caustics.water.kernel import FieldSpectrum
from caustics.water.surface import grid_triangles, vertex_xy

RAYS = ["v_base", "v_shift", "v_weight", "v_height"]  # 6 floats per vertex, captured

GLSL = Path(__file__).resolve().parent / "glsl"  # the benchmarks' own shaders


def _own(prog: moderngl.Program, uniforms: dict[str, object]) -> dict[str, object]:
    """The uniforms ``prog`` has: the renderer's set is split between two programs."""
    return {k: v for k, v in uniforms.items() if isinstance(prog.get(k, None), moderngl.Uniform)}


class RayCapture:
    """refract.vert's outputs for a renderer's current surface, captured by transform
    feedback and copied into a texture (3 RG texels per vertex, ``u_rays``)."""

    def __init__(self, renderer: CausticRenderer) -> None:
        ctx, rows, cols = renderer.ctx, renderer.rows, renderer.cols
        self.prog = shaders.program(ctx, "transport/refract.vert", None, varyings=RAYS)
        self.vao = ctx.vertex_array(
            self.prog, [(renderer.cells, "2f", "in_cell"), (renderer.surface, "3f", "in_surface")])
        self.rays = ctx.buffer(reserve=(rows + 1) * (cols + 1) * 24)
        self.texture = ctx.texture((3 * (cols + 1), rows + 1), 2, dtype="f4")
        self.texture.filter = (moderngl.NEAREST, moderngl.NEAREST)

    def capture(self, uniforms: dict[str, object], ior: float, absorption: float) -> None:
        """Refract the surface for one channel and bind the rays to texture unit 0."""
        shaders.set_uniforms(self.prog, {**_own(self.prog, uniforms), "u_ior": ior,
                                         "u_absorption": absorption})
        self.vao.transform(self.rays, moderngl.POINTS)
        self.texture.write(self.rays)  # a copy on the GPU (pixel unpack buffer)
        self.texture.use(0)

    def release(self) -> None:
        """Free the GL objects."""
        for obj in (self.texture, self.rays, self.vao, self.prog):
            obj.release()


class PulledRenderer(CausticRenderer):
    """:class:`CausticRenderer` whose coverage pass pulls vertices instead of using
    the geometry shader; same inputs, same maps to float32 rounding.  ``instanced``:
    one instance of a 4-vertex strip per triangle, else one indexed draw of quads."""

    def __init__(self, gl: GL, rows: int, cols: int | None = None,
                 instanced: bool = True) -> None:
        super().__init__(gl, rows, cols)
        self.instanced = instanced
        self.rays = RayCapture(self)
        self.quad_prog = shaders.program(self.ctx, GLSL / "refract_pull.vert",
                                         "transport/refract.frag")
        self.quad_index = self.ctx.buffer(quad_indices(2 * self.rows * self.cols).tobytes())
        self.quad_vao = (self.ctx.vertex_array(self.quad_prog, []) if instanced else
                         self.ctx.vertex_array(self.quad_prog, [], index_buffer=self.quad_index,
                                               index_element_size=4))

    def _draw(self, grid: MapGrid, optics: Optics) -> np.ndarray:
        uniforms = self._uniforms(grid, optics)
        shaders.set_uniforms(self.quad_prog, {**_own(self.quad_prog, uniforms),
                                              "u_rays": 0, "u_cells": self.cols,
                                              "u_instanced": self.instanced})
        triangles = 2 * self.rows * self.cols

        def draw() -> None:
            for channel, (ior, absorption) in enumerate(zip(optics.ior, optics.absorption,
                                                            strict=True)):
                self.rays.capture(uniforms, ior, absorption)
                shaders.set_uniforms(self.quad_prog, {"u_channel": channel})
                if self.instanced:
                    self.quad_vao.render(moderngl.TRIANGLE_STRIP, vertices=4,
                                         instances=triangles)
                else:
                    self.quad_vao.render(moderngl.TRIANGLES)

        return self._targets.accumulate(grid.rows, grid.cols, optics.channels, draw)

    def release(self) -> None:
        for obj in (self.quad_vao, self.quad_index, self.quad_prog, self.rays):
            obj.release()
        super().release()


def quad_indices(quads: int) -> np.ndarray:
    """Two triangles (0, 1, 2), (2, 1, 3) per quad of 4 vertices in strip order."""
    quad = np.array([0, 1, 2, 2, 1, 3], "u4")
    return (np.arange(quads, dtype="u4")[:, None] * 4 + quad).ravel()


def pixel_boxes(floor_px: np.ndarray, rows: int, cols: int) -> np.ndarray:
    """The pixel bounding box of every grid triangle's floor image, as the geometry
    shader emits it: float32 (triangles, 4, 2) corners in map pixels, strip order."""
    tri = floor_px.reshape(-1, 2)[grid_triangles(rows, cols)]
    lo, hi = np.floor(tri.min(1) - 1e-3), np.floor(tri.max(1) + 1e-3) + 1.0
    return np.stack([lo, np.stack([hi[:, 0], lo[:, 1]], -1), np.stack([lo[:, 0], hi[:, 1]], -1),
                     hi], 1).astype("f4")


def boxes_of(params: BakeParams, spectrum: FieldSpectrum, grid: MapGrid, frame: int
              ) -> np.ndarray:
    """Frame ``frame``'s pixel boxes on ``grid``, from float64 floor hits (ior[0])."""
    light, n, size = params.optics(), params.surface.tile_res, params.surface.tile_size
    surf = spectrum.frame(frame)
    hits, _ = optics.floor_hits(vertex_xy((0.0, 0.0, size, size), n), surf["height"],
                                surf["grad_x"], surf["grad_y"], light.sun, light.ior[0],
                                params.depth)
    px = np.stack([hits[..., 0] - grid.x0, grid.y1 - hits[..., 1]], -1) / grid.pixel_size
    return pixel_boxes(px, n, n)
