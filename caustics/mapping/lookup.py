"""Render-time texture mapping: the seed's infinite tiling looked up on the GPU.

``glsl/library/caustics_mapping.glsl`` is a GLSL library (no ``#version`` line: it is
included by GLSL 3.30 core and GLSL ES 3.00 shaders alike) whose
``caustics_tile(ivec2 cell, uint seed)`` returns the Ammann tile at a cell of the
seed's tiling by the same descent as :func:`caustics.tiling.ammann.window`, in 32-bit
integers: cells within +-2^24 of the origin, cell.x the column (east) and cell.y
the row (south, row 0 north).  Its tables (the substitution, block shapes, and
each tile's expansion per level) and the numbers it shares with this module
(the table's layout, the reach) are generated from Python when it is loaded or
exported (:mod:`caustics.gl.generated`).  :class:`TileLookup` runs it into an
integer texture, :class:`FloorMapper` draws a floor from a tiles export.
"""

from __future__ import annotations

import ctypes
from pathlib import Path

import moderngl
import numpy as np

from caustics import formats
from caustics.core.errors import CausticsError
from caustics.core.shared import (
    MAX_REACH,
    TABLE_ROW_HEADER,
    TABLE_ROWS,
    TABLE_WIDTH,
)
from caustics.formats import ktx2
from caustics.formats import tiles as tiles_format
from caustics.formats.lookup import table
from caustics.formats.tiles import TILES
from caustics.gl import shaders
from caustics.gl.accumulate import Accumulator
from caustics.gl.context import GL, GLObjects
from caustics.tiling import ammann as tiling

# The texture target and parameter moderngl does not wrap for compressed arrays.
_GL_TEXTURE_2D_ARRAY, _GL_TEXTURE_MAX_LEVEL = 0x8C1A, 0x813D


def compressed_array(gl: GL, texture: ktx2.Texture) -> moderngl.TextureArray:
    """A 2D array texture holding ``texture``'s blocks and every mip level of them as
    the GPU decodes them (moderngl makes the object, glCompressedTexImage3D fills it);
    RunFailure if the driver refuses the codec."""
    array = gl.ctx.texture_array((4, 4, 1), 1, dtype="f1")  # storage replaced below
    try:
        _compressed_levels(gl, array, texture, "glCompressedTexImage3D")
    except BaseException:
        array.release()
        raise
    array.filter = moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR
    return array


def rewrite_compressed(gl: GL, array: moderngl.TextureArray, texture: ktx2.Texture) -> None:
    """Replace the blocks of every level of ``array`` (made by :func:`compressed_array`
    from a texture of ``texture``'s codec and shape) by ``texture``'s, in place."""
    _compressed_levels(gl, array, texture, "glCompressedTexSubImage3D")


def _compressed_levels(gl: GL, array: moderngl.TextureArray, texture: ktx2.Texture,
                       entry: str) -> None:
    """Upload every level of ``texture`` into ``array`` with ``entry``
    (glCompressedTexImage3D: new storage; glCompressedTexSubImage3D: the same storage)."""
    sub = entry == "glCompressedTexSubImage3D"
    enum, num, data_p = ctypes.c_uint, ctypes.c_int, ctypes.c_char_p
    upload = gl.function(entry, None, *(
        # target, level, x/y/z offsets, width, height, depth, format, size, data
        (enum, num, num, num, num, num, num, num, enum, num, data_p) if sub else
        # target, level, internal format, width, height, depth, border, size, data
        (enum, num, enum, num, num, num, num, num, data_p)))
    parameter = gl.function("glTexParameteri", None, enum, enum, num)
    _ = gl.ctx.error        # clear a flag earlier moderngl calls left: only ours below
    array.use(location=0)   # binds it to unit 0's GL_TEXTURE_2D_ARRAY
    for level, data in enumerate(texture.levels):
        width, height = ktx2.level_size(texture.width, texture.height, level)
        code = ktx2.codec_of(texture.codec).gl_format
        if sub:
            upload(_GL_TEXTURE_2D_ARRAY, level, 0, 0, 0, width, height, texture.layers, code,
                   len(data), data)
        else:
            upload(_GL_TEXTURE_2D_ARRAY, level, code, width, height, texture.layers, 0,
                   len(data), data)
    if not sub:
        parameter(_GL_TEXTURE_2D_ARRAY, _GL_TEXTURE_MAX_LEVEL, len(texture.levels) - 1)
    error = gl.ctx.error
    if error != "GL_NO_ERROR":
        raise CausticsError(f"the GL driver refused {texture.codec} blocks ({error}): "
                            "render from an --encoding unorm16 export")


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
    ``layers`` atlas frames of ``size`` = (width, height) pixels, float32 or, with
    ``unorm16``, 16-bit unsigned normalised, each slot's scale and each variant's
    mean irradiance per frame (for the filtered lookup) and, with ``cached``, the
    per-window variant cache.  Layers are written by the caller (scales 1 until
    then)."""

    def __init__(self, gl: GL, lookup: np.ndarray, seed: int, size: tuple[int, int],
                 layers: int, loop_seconds: float, cached: bool = True,
                 unorm16: bool = False, compressed: ktx2.Texture | None = None) -> None:
        self.ctx = gl.ctx
        head = lookup[TABLE_ROW_HEADER, 0]
        self.variants, self.tile_px, self.channels = int(head[0]), int(head[1]), int(head[3])
        self._gl = GLObjects()
        try:
            if compressed is not None:  # its blocks and mip levels as they are
                self.atlas = self._gl.keep(compressed_array(gl, compressed))
            else:
                self.atlas = self._gl.keep(self.ctx.texture_array(
                    (*size, layers), 1 if self.channels == 1 else 3,
                    dtype="nu2" if unorm16 else "f4"))
                self.atlas.filter = moderngl.NEAREST, moderngl.NEAREST
            self.means = self._gl.keep(self.ctx.texture((self.variants, layers), 3, dtype="f4"))
            self.scales = self._gl.keep(self.ctx.texture(
                (self.variants, layers), 1, np.ones((layers, self.variants), "f4").tobytes(),
                dtype="f4"))
            self.table = self._gl.keep(self.ctx.texture((TABLE_WIDTH, TABLE_ROWS), 4, dtype="i4",
                                                    data=lookup.tobytes()))
            defines = {"CAUSTICS_VARIANT_CACHE": 1} if cached else {}
            self.prog = self._gl.keep(shaders.program(self.ctx, "common/fullscreen.vert",
                                                  "mapping/mapping_floor.frag", defines=defines))
            shaders.set_uniforms(self.prog, {
                "caustics_atlas": 0, "caustics_table": 1, "caustics_means": 2,
                "caustics_scales": 4,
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

    def write_layer(self, layer: int, atlas: np.ndarray | None, means: np.ndarray,
                    scales: tuple[float, ...] | None = None) -> None:
        """Atlas frame ``layer`` ((height, width[, 3]): float32 irradiance, or the
        unorm16 samples; None for a compressed atlas, uploaded whole), its variants'
        means (``(variants, 3)``, :func:`caustics.mapping.atlas.means`) and slot
        scales (by variant id; None: 1)."""
        if atlas is not None:
            width, height = self.atlas.size[:2]
            dtype = "u2" if self.atlas.dtype == "nu2" else "f4"
            self.atlas.write(np.ascontiguousarray(atlas, dtype=dtype).tobytes(),
                             viewport=(0, 0, layer, width, height, 1))
        self.means.write(np.ascontiguousarray(means, dtype="f4").tobytes(),
                         viewport=(0, layer, self.variants, 1))
        if scales is not None:
            self.scales.write(np.asarray(scales, dtype="f4").tobytes(),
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
        self.scales.use(location=4)
        px = self.tile_px
        return self._targets.accumulate(
            rows * px // scale, cols * px // scale, self.channels,
            lambda: self.vao.render(moderngl.TRIANGLES, vertices=3))

    def release(self) -> None:
        """Free the GL objects."""
        self._gl.release()


class FloorMapper(MappingPass):
    """caustics_irradiance over windows of a floor of any size, from a tiles export,
    uploaded as a host uploads it: a compressed export's ``codec`` set (BC4 by
    default, every desktop GPU's; or EAC R11) with its mip levels and scales, a
    unorm16 export's samples as R16 with its scales, a float export's float32 EXRs
    with scales 1 (both with mipmaps, for the filtered lookup); each frame's means
    from tiles.json.

    Every frame of the loop is a layer of the atlas array, read and uploaded once,
    unless ``still``: then the array holds one layer, the frame :meth:`show` last
    uploaded, and the lookup reads it at any time (``caustics_frames`` 1), so a
    renderer that draws frames one by one uploads only those frames (and reads only
    theirs of a unorm16 or float set; a compressed set is one file, read whole)."""

    def __init__(self, gl: GL, tiles_dir: str | Path, seed: int, cached: bool = True,
                 codec: str = "bc4", still: bool = False) -> None:
        folder = Path(tiles_dir)
        self.manifest = manifest = formats.read_typed(folder, TILES)
        frames = sorted(manifest.frames, key=lambda entry: entry.frame)
        if [f.frame for f in frames] != list(range(manifest.loop_frames)):
            raise CausticsError(f"{folder} holds frames {[f.frame for f in frames]} of "
                                f"the loop's {manifest.loop_frames}: export them all")
        # Everything that can refuse is checked before a GL object exists.
        seed, lookup = tiling.check_tiling_seed(seed), table(manifest.lookup())
        encoding = manifest.atlas.encoding
        self._gl_context, self._folder, self._frames = gl, folder, frames
        self._texture = (tiles_format.read_set(folder, manifest, codec)
                         if encoding == "compressed" else None)
        self._read = (tiles_format.read_atlas_unorm16 if encoding == "unorm16"
                      else tiles_format.read_atlas)
        light = np.zeros((len(frames), len(manifest.variants), 3), np.float32)
        for k, f in enumerate(frames):  # caustics_means: (frames, variants, 3)
            light[k, :, :len(manifest.channels)] = f.means
        self.variant_means = light
        self.still = still
        shown = [0] if still else list(range(len(frames)))
        stored = [self._atlas(k) for k in shown]
        texture = self._texture.layer(0) if still and self._texture else self._texture
        super().__init__(gl, lookup, seed, manifest.atlas.size_px, len(shown),
                         manifest.loop_seconds, cached, encoding == "unorm16", texture)
        for layer, (frame, values) in enumerate(zip(shown, stored, strict=True)):
            self.write_layer(layer, values, light[frame], frames[frame].scales)
        self.shown: int | None = 0 if still else None
        if self._texture is None:
            self.build_mipmaps()

    def _atlas(self, frame: int) -> np.ndarray | None:
        """Frame ``frame``'s atlas as write_layer takes it (None: a compressed set's,
        which is uploaded as blocks)."""
        if self._texture is not None:
            return None
        return self._read(self._folder, self.manifest, self._frames[frame])

    def show(self, frame: int) -> None:
        """Upload frame ``frame`` of the loop into a ``still`` mapper's one layer."""
        if not self.still:
            raise CausticsError("show() is for a FloorMapper made with still=True: "
                                "this one holds every frame")
        if isinstance(frame, bool) or not isinstance(frame, int) or \
                not 0 <= frame < len(self._frames):
            raise CausticsError(f"frame {frame!r} must be one of the loop's "
                                f"0 to {len(self._frames) - 1}")
        if frame == self.shown:
            return
        if self._texture is not None:
            rewrite_compressed(self._gl_context, self.atlas, self._texture.layer(frame))
        values = self._atlas(frame)
        self.write_layer(0, values, self.variant_means[frame], self._frames[frame].scales)
        if values is not None:
            self.build_mipmaps()
        self.shown = frame
