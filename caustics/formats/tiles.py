"""The tiles folder: a bake's tile set as per-frame atlases, ready for a GPU.

::

    TILESDIR/.caustics-kind        "caustics-tiles"
    TILESDIR/atlas.FFFF.exr        every variant's caustic map of frame FFFF, float32
                                   irradiance (Y, or R, G, B): the bake's values exactly
    TILESDIR/atlas.FFFF.png        the same, linear, quantised: irradiance =
                                   value / (2^bits - 1) * png scale (tiles.json)
    TILESDIR/atlas.FFFF.f16        the same, raw for a browser or an engine: little-endian
                                   IEEE 754 half floats, [row][col][channel] (rows =
                                   atlas size_px[1], cols = size_px[0], channels as in
                                   tiles.json), row 0 north, no header
    TILESDIR/height.FFFF.exr       every variant's water heights (channel "height", m)
    TILESDIR/normal.FFFF.exr       and unit normals (X, Y, Z), vertex grids (see .surface)
    TILESDIR/table.i32             caustics_table (glsl/library/caustics_mapping.glsl), raw:
                                   little-endian int32, [row][texel][component], 20 x 256
                                   x 4 (caustics.mapping.lookup.table of tiles.json)
    TILESDIR/caustics_mapping.glsl the render-time mapping library, byte for byte
    TILESDIR/example_floor.py      two small examples that draw a floor from this folder
    TILESDIR/index.html, example.js  (moderngl; WebGL 2 in a browser), see their headers,
    TILESDIR/example_floor.frag    and the view's shader main they share
    TILESDIR/tiles.json            written last: everything a renderer needs

``table.i32``, the library and the examples are written when the render-time
mapping reads the bake (corner schemes star and shared, maps reaching at most
2 cells); tiles.json's ``mapping`` names them (null otherwise).

An atlas is a grid of equal square slots, one per variant in variant order,
each holding its image at the slot's top-left and zeros elsewhere; row 0 of
every image is north.  :data:`CONVENTIONS` is the text ``tiles.json`` carries
so that a renderer needs nothing else; :func:`caustics.exports.tiles.export_tiles`
writes the folder.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from caustics.formats import TILES, read_manifest, surface, write_manifest
from caustics.formats.pool import BAKE_ATTR, FRAME_ATTR
from caustics.io import exr, png, tone
from caustics.io.atomic import write_bytes_atomic

# What tiles.json states about its numbers (one string each, for people writing renderers).
CONVENTIONS = {
    "units": "lengths in metres, times in seconds; irradiance in units of the sun's "
             "irradiance on a plane perpendicular to its rays",
    "axes": "right-handed, z up, x east, y north; still water at z = 0, the floor at "
            "z = -depth",
    "images": "arrays and images are [row, col] with row 0 at the north (the top) and col 0 "
              "at the west; EXR scanline 0 and the PNG's first row are row 0",
    "cells": "a floor of tiles is an array cells[row, col] of variant ids, row 0 north; "
             "with its north-west corner at (x0, y1), cell (col, row) covers x in "
             "[x0 + col*L, x0 + (col+1)*L], y in [y1 - (row+1)*L, y1 - row*L], L = tile_size",
    "placement": "pixel (i, j) (row i, col j) of the map of the variant at cell (col, row), "
                 "with offset_px (ox, oy), is floor pixel (row*tile_pixels + oy + i, "
                 "col*tile_pixels + ox + j): it covers x in [x0 + (col*tile_pixels + ox + j)"
                 "*p, x0 + (col*tile_pixels + ox + j + 1)*p], y in [y1 - (row*tile_pixels "
                 "+ oy + i + 1)*p, y1 - (row*tile_pixels + oy + i)*p], p = pixel_size; in "
                 "the atlas it is pixel (slot_px[1] + i, slot_px[0] + j), for 0 <= i < "
                 "map_px[1], 0 <= j < map_px[0]",
    "sum": "overlap-add (additive blending ONE, ONE, no normalisation): the irradiance of a "
           "floor pixel in cell (col, row) is the sum, over the cells (col + dc, row + dr) "
           "with |dc|, |dr| <= reach_cells, of the map pixel of that cell's variant that "
           "lands on it (by 'placement'; none if outside the map); cells beyond the floor "
           "add nothing",
    "time": "frame f is at time f * loop_seconds / loop_frames; at time t, with u = (t mod "
            "loop_seconds) / loop_seconds * loop_frames, f = floor(u), w = u - f, the value "
            "is (1 - w) * frame f + w * frame (f + 1) mod loop_frames (every frame exported)",
    "water": "height and normal atlases hold each variant's vertex grid of (tile_res + 1)^2 "
             "samples: sample (i, j) of the cell (col, row) lies at x = x0 + col*L + "
             "j*L/tile_res, y = y1 - row*L - i*L/tile_res; the border samples of "
             "neighbouring cells are equal",
    "raw": "atlas_f16 files are the caustic atlas (the EXR's values rounded to half floats) as "
           "little-endian IEEE 754 half floats, [row][col][channel], atlas size_px[1] rows of "
           "size_px[0] columns of len(channels) values, row 0 north, no header; table.i32 is "
           "caustics_table as little-endian int32, [row][texel][component], 20 rows of 256 "
           "texels of 4 (RGBA32I, row 0 first: upload it as is)",
}
SLOT_WHY = ("slot sides are multiples of 8 and every slot keeps at least gutter_px zero "
            "pixels right of and below its map: 4x4 and 8x8 compression blocks and the texels "
            "of mip levels 1 to 3 never straddle two slots, and bilinear filtering up to mip "
            "level 3 reads zeros, not the next slot")


def atlas_name(frame: int, ext: str) -> str:
    """The caustic atlas of ``frame`` as ``ext`` ("exr", "png" or "f16")."""
    return f"atlas.{frame:04d}.{ext}"


def water_names(frame: int) -> dict[str, str]:
    """The height and normal atlases of ``frame``: {"height": ..., "normal": ...}."""
    return {q: f"{q}.{frame:04d}.exr" for q in ("height", "normal")}


TABLE_NAME = "table.i32"
LIBRARY_NAME = "caustics_mapping.glsl"  # the glsl/ library keeps its name in an export
EXAMPLE_NAMES = ("example_floor.py", "example_floor.frag", "index.html", "example.js")


def mapping_entry(table_shape: tuple[int, ...]) -> dict:
    """tiles.json's ``mapping``: the names of the render-time mapping's files and the
    table's shape."""
    return {"table_i32": TABLE_NAME, "table_shape": list(table_shape),
            "library": LIBRARY_NAME, "examples": list(EXAMPLE_NAMES)}


def mapping_files(manifest: dict) -> list[str]:
    """Every file of tiles.json's ``mapping`` (none if it is null)."""
    entry = manifest.get("mapping")
    return [] if entry is None else [entry["table_i32"], entry["library"], *entry["examples"]]


def write_mapping(folder: Path, table: np.ndarray, library: bytes,
                  examples: dict[str, bytes]) -> dict:
    """``table.i32`` (``table``, int32), the library's bytes and the examples' (by
    name, :data:`EXAMPLE_NAMES`); returns tiles.json's ``mapping``."""
    if set(examples) != set(EXAMPLE_NAMES):
        raise ValueError(f"examples {sorted(examples)} are not {EXAMPLE_NAMES}")
    write_bytes_atomic(folder / TABLE_NAME, np.ascontiguousarray(table, dtype="<i4").tobytes())
    write_bytes_atomic(folder / LIBRARY_NAME, library)
    for name in EXAMPLE_NAMES:
        write_bytes_atomic(folder / name, examples[name])
    return mapping_entry(np.shape(table))


def read_table(folder: Path, manifest: dict) -> np.ndarray:
    """``table.i32`` of a tiles folder as int32 of tiles.json's ``table_shape``."""
    entry = manifest["mapping"]
    data = np.fromfile(Path(folder) / entry["table_i32"], dtype="<i4")
    return data.reshape(entry["table_shape"]).astype(np.int32)


def read_atlas_f16(folder: Path, manifest: dict, entry: dict) -> np.ndarray:
    """The half-float caustic atlas of one of tiles.json's ``frames`` entries:
    (rows, cols, channels) float16."""
    width, height = manifest["atlas"]["size_px"]
    data = np.fromfile(Path(folder) / entry["atlas_f16"], dtype="<f2")
    return data.reshape(height, width, len(manifest["channels"])).astype(np.float16)


def png_levels(bits: int) -> int:
    """The PNG value that stands for the png scale: 65535 (16 bits) or 255 (8)."""
    return (1 << bits) - 1


def write_atlas(folder: Path, frame: int, atlas: np.ndarray, channels: tuple[str, ...],
                bake_hash: str, scale: float, bits: int) -> dict[str, str]:
    """One frame's caustic atlas: float32 EXR of ``atlas`` (irradiance, (rows, cols)
    or (rows, cols, 3)), a linear PNG of ``atlas / scale`` in ``bits`` bits, and the
    raw half floats (see :data:`CONVENTIONS` "raw")."""
    names = {"atlas_exr": atlas_name(frame, "exr"), "atlas_png": atlas_name(frame, "png"),
             "atlas_f16": atlas_name(frame, "f16")}
    exr.write_exr(folder / names["atlas_exr"], exr.named_planes(atlas, channels),
                  attributes={BAKE_ATTR: bake_hash, FRAME_ATTR: frame})
    linear = np.asarray(atlas, dtype=np.float64) / scale
    png.write_png(folder / names["atlas_png"], tone.to_png_array(linear, bits), bits)
    write_bytes_atomic(folder / names["atlas_f16"],
                       np.ascontiguousarray(atlas, dtype="<f2").tobytes())
    return names


def read_atlas(folder: Path, entry: dict, channels: tuple[str, ...]) -> np.ndarray:
    """The float32 caustic atlas of one of tiles.json's ``frames`` entries:
    (rows, cols, channels), whatever the channel count."""
    planes = exr.read_exr(Path(folder) / entry["atlas_exr"], expect=tuple(channels))[0]
    return np.stack([planes[c] for c in channels], -1).astype(np.float32)


def write_water(folder: Path, frame: int, water: dict[str, np.ndarray]) -> dict[str, str]:
    """One frame's height and normal atlases from ``water`` ("height" (m), "grad_x",
    "grad_y" atlases), written as the surface folder writes a tile's."""
    names = water_names(frame)
    surface.write_frame(folder, names, water)
    return names


def write_tiles_manifest(folder: Path, body: dict) -> Path:
    """``tiles.json`` (see :func:`caustics.exports.tiles.export_tiles` for ``body``)."""
    return write_manifest(folder, TILES, body)


def read_tiles_manifest(folder: Path) -> dict:
    """``tiles.json`` of a tiles folder, checked for kind and version."""
    return read_manifest(folder, TILES, f"re-run caustics export tiles --out {folder}")
