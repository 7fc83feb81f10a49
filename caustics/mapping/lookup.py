"""Render-time texture mapping: the seed's infinite tiling looked up on the GPU.

``glsl/library/caustics_mapping.glsl`` is a GLSL library (no ``#version`` line: it is
included by GLSL 3.30 core and GLSL ES 3.00 shaders alike) whose
``caustics_tile(ivec2 cell, uint seed)`` returns the Ammann tile at a cell of the
seed's tiling by the same descent as :func:`caustics.tiling.ammann.window`, in 32-bit
integers: cells within +-2^24 of the origin, cell.x the column (east) and cell.y
the row (south, row 0 north).  Its tables (the substitution, block shapes, and
each tile's expansion per level) are :func:`glsl_tables`, which a test keeps
equal to the file.  :class:`TileLookup` runs it into an integer texture.
"""

from __future__ import annotations

from pathlib import Path

import moderngl
import numpy as np

from caustics.core.errors import CausticsError
from caustics.formats import tiles as tiles_format
from caustics.gl import shaders
from caustics.gl.accumulate import Accumulator
from caustics.gl.context import GL, GLObjects
from caustics.tiling import ammann as tiling

LIBRARY = f"library/{tiles_format.LIBRARY_NAME}"  # under glsl/; an export keeps its name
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
    block shapes stand for :func:`caustics.tiling.ammann.expansion`; checked here.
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
        BEGIN + " (caustics.mapping.lookup.glsl_tables(); tests/test_mapping.py checks them)",
        f"const int CAUSTICS_DOMAIN = {tiling.DOMAIN};",
        f"const int CAUSTICS_LEVELS = {levels};",
        f"const int CAUSTICS_ROOT = {tiling._ROOT};",
        f"const uint CAUSTICS_OFFSET_MASK = {(1 << tiling._OFFSET_BITS) - 1}u;",
        "// children[t][i][j] at 4 t + 2 i + j (-1: none); block rows, columns of tile t",
        _array("CAUSTICS_CHILDREN", ts.children),
        "// edge colours [west, north, east, south] of tile t at 4 t + side",
        _array("CAUSTICS_EDGES", ts.edges[:ts.count]),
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
        self.prog = shaders.program(self.ctx, "common/fullscreen.vert", "mapping/tile_lookup.frag")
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


TABLE_WIDTH, TABLE_ROWS = 256, 20  # caustics_table's layout (glsl/library/caustics_mapping.glsl)
MAX_REACH = 2                      # cells: CAUSTICS_MAX_REACH


def table(manifest: dict, corners: bool = True) -> np.ndarray:
    """caustics_table, ``(TABLE_ROWS, TABLE_WIDTH, 4)`` int32, from a tiles.json
    (:func:`caustics.formats.tiles.read_tiles_manifest`): corner ids by star code,
    the sorted variant codes, each variant's slot, offset and map size, the maps'
    reach beyond their cells.  Without
    ``corners`` rows 0-16 stay 0: for a host that gives every cell's variant in
    the variant cache, so any corner scheme (and a periodic tiling) is drawn."""
    scheme, variants = manifest["corner_scheme"], manifest["variants"]
    if scheme not in ("star", "shared") and corners:
        raise CausticsError(f"render-time mapping reads corner schemes star and shared, not "
                            f"{scheme!r}: bake with --corners star")
    if manifest["reach_cells"] > MAX_REACH:
        raise CausticsError(f"this bake's maps reach {manifest['reach_cells']} cells "
                            f"(at most {MAX_REACH} are looked up): bake with a lower --depth")
    if len(variants) > TABLE_WIDTH or max(v["id"] for v in variants) >= TABLE_WIDTH:
        raise CausticsError(f"this bake has {len(variants)} tile variants, more than the "
                            f"{TABLE_WIDTH} the lookup table holds: bake with --corners star")
    out = np.zeros((TABLE_ROWS, TABLE_WIDTH, 4), dtype=np.int32)
    if corners:
        _corner_rows(out, manifest)
    for v in variants:
        out[17, v["id"]] = [*v["slot_px"], *v["offset_px"]]
        out[18, v["id"], :2] = v["map_px"]
    px = manifest["tile_pixels"]
    out[19, 0] = [len(variants), px, manifest["reach_cells"], len(manifest["channels"])]
    out[19, 1] = np.max([(-ox, -oy, ox + w - px, oy + h - px) for v in variants
                         if v["map_px"][0] > 0
                         for (ox, oy), (w, h) in [(v["offset_px"], v["map_px"])]]
                        + [(0, 0, 0, 0)], axis=0).clip(0)
    return out


def _corner_rows(out: np.ndarray, manifest: dict) -> None:
    """Rows 0-16 of caustics_table: corner ids by star code, sorted variant codes."""
    scheme, variants = manifest["corner_scheme"], manifest["variants"]
    corners = out[:16].reshape(-1, 4)
    corners[:, 0] = -1 if scheme == "star" else 0
    for index, key in enumerate(manifest["corner_keys"]):
        if scheme == "star" and max(key) < 8:  # the periodic tile's key is never looked up
            north, east, south, west = key
            corners[512 * north + 64 * east + 8 * south + west, 0] = index
    codes = sorted(((v["tile"] * 64 + v["corners"][0]) * 64**3 + v["corners"][1] * 64**2
                    + v["corners"][2] * 64 + v["corners"][3], v["id"]) for v in variants)
    out[16, :len(codes), :2] = codes


def means(manifest: dict, layers: list[np.ndarray]) -> np.ndarray:
    """caustics_means, ``(frames, variants, 3)`` float32: each variant's map's light
    spread over its own cell (the sum of its pixels / pixels per cell), per frame
    (mono in the first component)."""
    px = manifest["tile_pixels"]
    out = np.zeros((len(layers), len(manifest["variants"]), 3), dtype=np.float32)
    for f, atlas in enumerate(layers):
        for v in manifest["variants"]:
            (x, y), (w, h) = v["slot_px"], v["map_px"]
            total = atlas[y:y + h, x:x + w].reshape(h * w, -1).sum(0, dtype=np.float64)
            out[f, v["id"], :total.size] = total / px**2
    return out


class VariantCache:
    """caustics_block_variant of every cell of a window, drawn once into the R32I
    texture ``caustics_variant_cache`` that the mapping program compiled with
    CAUSTICS_VARIANT_CACHE reads (so a pixel does not descend the hierarchy)."""

    def __init__(self, ctx: moderngl.Context, seed: int) -> None:
        self.ctx = ctx
        self.prog = shaders.program(ctx, "common/fullscreen.vert", "mapping/variant_lookup.frag")
        shaders.set_uniforms(self.prog, {"caustics_table": 1, "caustics_seed": seed})
        self.vao = ctx.vertex_array(self.prog, [])
        self.texture: moderngl.Texture | None = None
        self._fbo: moderngl.Framebuffer | None = None

    def fill(self, row: int, col: int, rows: int, cols: int) -> moderngl.Texture:
        """The variants of cells [row, row + rows) x [col, col + cols), texel (x, y) =
        cell (col + x, row + y), with caustics_table bound to unit 1."""
        self._target(rows, cols)
        self._fbo.use()
        self.ctx.viewport = (0, 0, cols, rows)
        self.ctx.disable(moderngl.BLEND)
        shaders.set_uniforms(self.prog, {"u_first_cell": (col, row)})
        self.vao.render(moderngl.TRIANGLES, vertices=3)
        return self.texture

    def write(self, variants: np.ndarray) -> moderngl.Texture:
        """A window's variants given by the host (int32 ``[row, col]``) instead."""
        rows, cols = variants.shape
        self._target(rows, cols)
        self.texture.write(np.ascontiguousarray(variants, dtype="i4").tobytes())
        return self.texture

    def _target(self, rows: int, cols: int) -> None:
        if self.texture is None or self.texture.size != (cols, rows):
            self._release_target()
            self.texture = self.ctx.texture((cols, rows), 1, dtype="i4")
            self.texture.filter = moderngl.NEAREST, moderngl.NEAREST
            self._fbo = self.ctx.framebuffer(color_attachments=[self.texture])

    def _release_target(self) -> None:
        for obj in (self._fbo, self.texture):
            if obj is not None:
                obj.release()
        self._fbo = self.texture = None

    def release(self) -> None:
        """Free the GL objects."""
        self._release_target()
        self.vao.release()
        self.prog.release()


class MappingPass:
    """caustics_irradiance over windows of the seed's floor (GL): the lookup table,
    ``layers`` atlas frames of ``size`` = (width, height) pixels, each variant's
    mean irradiance per frame (for the filtered lookup) and, with ``cached``, the
    per-window variant cache.  Layers are written by the caller."""

    def __init__(self, gl: GL, lookup: np.ndarray, seed: int, size: tuple[int, int],
                 layers: int, loop_seconds: float, cached: bool = True) -> None:
        self.ctx = gl.ctx
        head = lookup[19, 0]
        self.variants, self.tile_px, self.channels = int(head[0]), int(head[1]), int(head[3])
        self._gl = GLObjects()
        try:
            self.atlas = self._gl.keep(self.ctx.texture_array(
                (*size, layers), 1 if self.channels == 1 else 3, dtype="f4"))
            self.atlas.filter = moderngl.NEAREST, moderngl.NEAREST
            self.means = self._gl.keep(self.ctx.texture((self.variants, layers), 3, dtype="f4"))
            self.table = self._gl.keep(self.ctx.texture((TABLE_WIDTH, TABLE_ROWS), 4, dtype="i4",
                                                    data=lookup.tobytes()))
            defines = {"CAUSTICS_VARIANT_CACHE": 1} if cached else {}
            self.prog = self._gl.keep(shaders.program(self.ctx, "common/fullscreen.vert",
                                                  "mapping/mapping_floor.frag", defines=defines))
            shaders.set_uniforms(self.prog, {
                "caustics_atlas": 0, "caustics_table": 1, "caustics_means": 2,
                "caustics_frames": layers, "caustics_loop_seconds": float(loop_seconds),
                # with the cache only the cache's pass descends the tiling
                **({"caustics_variant_cache": 3} if cached else {"caustics_seed": seed})})
            self.vao = self._gl.keep(self.ctx.vertex_array(self.prog, []))
            self.cache = self._gl.keep(VariantCache(self.ctx, seed)) if cached else None
            self._targets = self._gl.keep(Accumulator(self.ctx, "mapped floor",
                                                  "draw a smaller window"))
        except BaseException:
            self.release()
            raise

    def write_layer(self, layer: int, atlas: np.ndarray, means: np.ndarray) -> None:
        """Atlas frame ``layer`` (float32 (height, width[, 3])) and its variants' means
        (``(variants, 3)``, :func:`means`)."""
        width, height = self.atlas.size[:2]
        self.atlas.write(np.ascontiguousarray(atlas, dtype="f4").tobytes(),
                         viewport=(0, 0, layer, width, height, 1))
        self.means.write(np.ascontiguousarray(means, dtype="f4").tobytes(),
                         viewport=(0, layer, self.variants, 1))

    def build_mipmaps(self) -> None:
        """Mipmaps for caustics_irradiance_filtered (the exact lookup fetches level 0)."""
        self.atlas.build_mipmaps()
        self.atlas.filter = moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR

    def render(self, row: int, col: int, rows: int, cols: int, time: float,
               lit: tuple[int, int, int, int] | None = None, scale: int = 1,
               filtered: bool = False, variants: np.ndarray | None = None) -> np.ndarray:
        """Irradiance of the ``rows`` x ``cols`` cells from cell (row, col) at ``time``
        (s), float32 (rows*tile_px/scale, cols*tile_px/scale[, 3]): one image pixel
        per ``scale`` map pixels, exact (``caustics_irradiance``, scale 1) or
        ``filtered``.  Only the cells in ``lit`` = (row0, col0, rows, cols) throw
        light (default: every cell, a floor without walls).  Row 0 north.
        ``variants`` (with the cache) gives the cells' variants instead of the
        tiling: ``[row, col]`` from (row, col) - MAX_REACH, MAX_REACH more each side."""
        low, high = -tiling.DOMAIN, tiling.DOMAIN
        r0, c0, nr, nc = lit if lit is not None else (low, low, high - low, high - low)
        if isinstance(scale, bool) or not isinstance(scale, int) or scale < 1:
            raise CausticsError(f"scale {scale!r} must be a whole number of map pixels >= 1")
        if (rows * self.tile_px) % scale or (cols * self.tile_px) % scale or \
                (scale != 1 and not filtered):
            raise CausticsError(f"scale {scale} must divide the window's pixels, and be 1 "
                                "for the exact lookup")
        self.table.use(location=1)
        uniforms = {"u_first_cell": (col, row), "u_time": float(time),
                    "caustics_cells": (c0, r0, c0 + nc, r0 + nr),
                    "u_scale": float(scale), "u_filtered": filtered}
        if self.cache is not None:  # the window and the neighbours whose light reaches it
            cache = (self.cache.write(variants) if variants is not None else
                     self.cache.fill(row - MAX_REACH, col - MAX_REACH, rows + 2 * MAX_REACH,
                                     cols + 2 * MAX_REACH))
            cache.use(location=3)
            uniforms["caustics_variant_origin"] = (col - MAX_REACH, row - MAX_REACH)
        shaders.set_uniforms(self.prog, uniforms)
        self.atlas.use(location=0)
        self.means.use(location=2)
        px = self.tile_px
        return self._targets.accumulate(
            rows * px // scale, cols * px // scale, self.channels,
            lambda: self.vao.render(moderngl.TRIANGLES, vertices=3))

    def release(self) -> None:
        """Free the GL objects."""
        self._gl.release()


class FloorMapper(MappingPass):
    """caustics_irradiance over windows of a floor of any size, from a tiles export:
    every exported frame uploaded once as a layer of the atlas array (with mipmaps,
    for the filtered lookup)."""

    def __init__(self, gl: GL, tiles_dir: str | Path, seed: int, cached: bool = True) -> None:
        folder = Path(tiles_dir)
        self.manifest = tiles_format.read_tiles_manifest(folder)
        frames = sorted(self.manifest["frames"], key=lambda entry: entry["frame"])
        if [f["frame"] for f in frames] != list(range(self.manifest["loop_frames"])):
            raise CausticsError(f"{folder} holds frames {[f['frame'] for f in frames]} of "
                                f"the loop's {self.manifest['loop_frames']}: export them all")
        # Everything that can refuse is checked before a GL object exists.
        seed, lookup = tiling.check_tiling_seed(seed), table(self.manifest)
        names = tuple(self.manifest["channels"])
        layers = [tiles_format.read_atlas(folder, f, names) for f in frames]
        height, width = layers[0].shape[:2]
        super().__init__(gl, lookup, seed, (width, height), len(layers),
                         self.manifest["loop_seconds"], cached)
        for f, (layer, mean) in enumerate(zip(layers, means(self.manifest, layers),
                                              strict=True)):
            self.write_layer(f, layer, mean)
        self.build_mipmaps()
