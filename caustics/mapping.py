"""Render-time texture mapping: the seed's infinite tiling looked up on the GPU.

``glsl/caustics_mapping.glsl`` is a GLSL library (no ``#version`` line: it is
included by GLSL 3.30 core and GLSL ES 3.00 shaders alike) whose
``caustics_tile(ivec2 cell, uint seed)`` returns the Ammann tile at a cell of the
seed's tiling by the same descent as :func:`caustics.tiling.window`, in 32-bit
integers: cells within +-2^24 of the origin, cell.x the column (east) and cell.y
the row (south, row 0 north).  Its tables (the substitution, block shapes, and
each tile's expansion per level) are :func:`glsl_tables`, which a test keeps
equal to the file.  :class:`TileLookup` runs it into an integer texture.
"""

from __future__ import annotations

import moderngl
import numpy as np

from . import shaders, tiling
from .context import GL

LIBRARY = "caustics_mapping.glsl"
BEGIN, END = "// BEGIN TABLES", "// END TABLES"


def _array(name: str, values: np.ndarray) -> str:
    flat = [str(int(v)) for v in np.asarray(values).ravel()]
    lines = [", ".join(flat[i:i + 16]) for i in range(0, len(flat), 16)]
    return (f"const int {name}[{len(flat)}] = int[{len(flat)}](\n    "
            + ",\n    ".join(lines) + ");")


def fibonacci(count: int) -> np.ndarray:
    """1, 1, 2, 3, 5, ...: ``count`` Fibonacci numbers (int64)."""
    out = [1, 1]
    while len(out) < count:
        out.append(out[-1] + out[-2])
    return np.array(out[:count], dtype=np.int64)


def glsl_tables() -> str:
    """The library's table block: constants and arrays derived from ammann16.json.

    A row whose first tile t has a block b rows tall spans Fibonacci(k + b)
    finest rows after k levels (columns likewise), so one Fibonacci table and the
    block shapes stand for :func:`caustics.tiling.expansion`; checked here.
    """
    ts = tiling.ammann()
    rows, cols = tiling.expansion()
    levels = rows.shape[1] - 1
    fib = fibonacci(levels + 2)
    for axis, table in enumerate((rows, cols)):
        shift = ts.shape[:, axis, None] - 1 + np.arange(levels + 1)[None, :]
        if not np.array_equal(table, fib[shift]):
            raise RuntimeError("the tile set's expansions are not Fibonacci numbers")
    return "\n".join([
        BEGIN + " (caustics.mapping.glsl_tables(); tests/test_mapping.py checks them)",
        f"const int CAUSTICS_DOMAIN = {tiling.DOMAIN};",
        f"const int CAUSTICS_LEVELS = {levels};",
        f"const int CAUSTICS_ROOT = {tiling._ROOT};",
        f"const uint CAUSTICS_OFFSET_MASK = {(1 << tiling._OFFSET_BITS) - 1}u;",
        "// children[t][i][j] at 4 t + 2 i + j (-1: none); block rows, columns of tile t",
        _array("CAUSTICS_CHILDREN", ts.children),
        _array("CAUSTICS_BLOCK_ROWS", ts.shape[:, 0]),
        _array("CAUSTICS_BLOCK_COLS", ts.shape[:, 1]),
        "// a row starting with tile t spans CAUSTICS_FIB[k + CAUSTICS_BLOCK_ROWS[t] - 1] rows",
        "// after k levels, and a column CAUSTICS_FIB[k + CAUSTICS_BLOCK_COLS[t] - 1] columns",
        _array("CAUSTICS_FIB", fib),
        END])


def library_tables(text: str) -> str:
    """The table block of a library text (for the test that keeps it current)."""
    start, stop = text.index(BEGIN), text.index(END) + len(END)
    return text[start:stop]


class TileLookup:
    """``caustics_tile`` of every cell of a window, drawn into an R32I texture."""

    def __init__(self, gl: GL) -> None:
        self.ctx = gl.ctx
        self.prog = shaders.program(self.ctx, "fullscreen.vert", "tile_lookup.frag")
        self.vao = self.ctx.vertex_array(self.prog, [])
        self._fbo: moderngl.Framebuffer | None = None

    def window(self, row: int, col: int, height: int, width: int, seed: int) -> np.ndarray:
        """Tiles ``[row, col]`` of that window of the seed's tiling (int32)."""
        if self._fbo is None or self._fbo.size != (width, height):
            self._release_target()
            self._fbo = self.ctx.framebuffer(
                color_attachments=[self.ctx.texture((width, height), 1, dtype="i4")])
        self._fbo.use()
        self.ctx.viewport = (0, 0, width, height)
        self.ctx.disable(moderngl.BLEND)
        shaders.set_uniforms(self.prog, {"u_first_cell": (col, row), "u_seed": seed})
        self.vao.render(moderngl.TRIANGLES, vertices=3)
        data = np.frombuffer(self._fbo.read(components=1, dtype="i4"), dtype="i4")
        return data.reshape(height, width).copy()

    def _release_target(self) -> None:
        if self._fbo is not None:
            for attachment in self._fbo.color_attachments:
                attachment.release()
            self._fbo.release()
            self._fbo = None

    def release(self) -> None:
        """Free the GL objects."""
        self._release_target()
        self.vao.release()
        self.prog.release()
