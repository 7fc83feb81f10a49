"""What a GL context can do, found by drawing rather than by reading extension strings."""

from __future__ import annotations

from dataclasses import dataclass

import moderngl
import numpy as np

from caustics.gl import shaders
from caustics.gl.accumulate import Accumulator
from caustics.gl.context import GL

PROBE_SIZE = 32  # pixels per side of the probe target


@dataclass(frozen=True)
class ProbeQuad:
    """An axis-aligned rectangle in pixels (two triangles) carrying a weight."""

    x0: int
    y0: int
    x1: int
    y1: int
    weight: float

    def expected(self) -> float:
        """Analytic sum of the quad over the target: coverage (pixels) x weight."""
        return (self.x1 - self.x0) * (self.y1 - self.y0) * self.weight


# Overlapping quads with weights that are exact in float32: sums are exact too.
PROBE_QUADS = (ProbeQuad(0, 0, 20, 12, 0.25), ProbeQuad(8, 4, 32, 32, 0.5),
               ProbeQuad(10, 2, 14, 30, 1.75))


def quad_vertices(quads: tuple[ProbeQuad, ...], size: int) -> np.ndarray:
    """Clip-space (x, y, weight) rows of ``quads`` on a size x size target, six per quad
    (two triangles), for probe.vert."""
    rows = []
    for q in quads:
        a, b = 2 * np.array([q.x0, q.y0]) / size - 1, 2 * np.array([q.x1, q.y1]) / size - 1
        corners = [(a[0], a[1]), (b[0], a[1]), (b[0], b[1]), (a[0], b[1])]
        for k in (0, 1, 2, 0, 2, 3):
            rows.append((*corners[k], q.weight))
    return np.array(rows, dtype="f4")


def draw_probe(gl: GL, components: int, quads: tuple[ProbeQuad, ...] = PROBE_QUADS,
               size: int = PROBE_SIZE) -> np.ndarray:
    """Draw ``quads`` with ONE, ONE blending into a float32 target of 1 or 4 channels
    (R32F, RGBA32F); return the read-back image (size, size, components) as float32,
    row 0 at GL's y = 0."""
    ctx = gl.ctx
    prog = shaders.program(ctx, "probe/probe.vert", "probe/probe.frag")
    vbo = ctx.buffer(quad_vertices(quads, size).tobytes())
    vao = ctx.vertex_array(prog, [(vbo, "2f 1f", "in_position", "in_weight")])
    targets = Accumulator(ctx)
    try:
        image = targets.accumulate(size, size, components,
                                   lambda: vao.render(moderngl.TRIANGLES))
    finally:
        for obj in (targets, vao, vbo, prog):
            obj.release()
    return image.reshape(size, size, components)


def additive_float_works(gl: GL) -> bool:
    """True when R32F and RGBA32F targets sum ONE, ONE blended draws exactly."""
    expected = sum(q.expected() for q in PROBE_QUADS)
    try:
        return all(float(draw_probe(gl, c).sum(dtype=np.float64)) == expected * c
                   for c in (1, 4))
    except moderngl.Error:
        return False


def describe(gl: GL) -> dict[str, object]:
    """Backend, renderer, version, limits and the additive float32 probe result."""
    info = gl.ctx.info
    return {
        "backend": gl.backend,
        "renderer": info["GL_RENDERER"],
        "vendor": info["GL_VENDOR"],
        "gl_version": info["GL_VERSION"],
        "max_texture_size": int(info["GL_MAX_TEXTURE_SIZE"]),
        "float32_additive_blending": additive_float_works(gl),
    }


# Mesa's CPU drivers name themselves in GL_RENDERER: "llvmpipe (LLVM 15.0.6, 256 bits)",
# "softpipe", and "swrast" or "Software Rasterizer" for the classic one.
SOFTWARE_RENDERERS = ("llvmpipe", "softpipe", "swrast", "software rasterizer")


def software_rasteriser(renderer: str) -> bool:
    """True when ``renderer`` (a context's GL_RENDERER string) names a software
    rasteriser: the GPU is the CPU, so a bake gains from one process per core (each
    process's Python, synthesis and EXR writes run beside another's rasterising),
    where on hardware GL one process already keeps the GPU busy."""
    name = renderer.lower()
    return any(word in name for word in SOFTWARE_RENDERERS)
