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

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from caustics.core.errors import CausticsError
from caustics.core.shared import (
    MAX_REACH,
    STAR_BASE,
    TABLE_ROW_CODES,
    TABLE_ROW_HEADER,
    TABLE_ROW_SIZES,
    TABLE_ROW_SLOTS,
    TABLE_ROWS,
    TABLE_WIDTH,
    VARIANT_BASE,
)
from caustics.formats import TILES, read_typed, surface, write_manifest
from caustics.formats.bake import BakeSource
from caustics.formats.pool import BAKE_ATTR, FRAME_ATTR
from caustics.formats.schema import FileName, encode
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


# --- The manifest ------------------------------------------------------------------


@dataclass(frozen=True)
class LookupVariant:
    """Where one tile variant's map lies in an atlas (pixels, (x, y) = (column, row);
    a variant without a map has map_px (0, 0))."""

    id: int
    tile: int                        # its Ammann tile
    corners: tuple[int, int, int, int]  # corner ids at (nw, ne, se, sw)
    slot_px: tuple[int, int]         # its slot's top-left in the atlas
    map_px: tuple[int, int]          # its map's (width, height)
    offset_px: tuple[int, int]       # its map's top-left minus its cell's


@dataclass(frozen=True)
class Lookup:
    """What the render-time mapping's table is made from
    (:func:`caustics.mapping.lookup.table`): a tiles.json's fields, or a pool's
    own atlas."""

    tile_pixels: int                 # a cell's side in map pixels
    channels: tuple[str, ...]
    reach_cells: int                 # cells beyond its own any map reaches
    corner_scheme: str
    corner_keys: tuple[tuple[int, ...], ...]  # corner id -> its key
    variants: tuple[LookupVariant, ...]

    def check(self) -> None:
        if self.tile_pixels < 1 or self.reach_cells < 0:
            raise ValueError("tile_pixels must be positive and reach_cells not negative")
        if self.channels not in (("Y",), ("R", "G", "B")):
            raise ValueError(f"channels {list(self.channels)} are not [Y] or [R, G, B]")
        ids = [v.id for v in self.variants]
        if not ids or sorted(ids) != list(range(len(ids))):
            raise ValueError("variants' ids are not 0 to their count - 1")
        if any(not 0 <= c < len(self.corner_keys) for v in self.variants for c in v.corners) \
                or any(not 0 <= v.tile < VARIANT_BASE for v in self.variants):
            raise ValueError("a variant names a tile or corner id that does not exist")
        if any(min(v.slot_px) < 0 or min(v.map_px) < 0 for v in self.variants):
            raise ValueError("a variant's slot or map size is negative")


@dataclass(frozen=True)
class TilesVariant(LookupVariant):
    """A variant's entry in tiles.json: its place in the caustic atlas, and in the water
    atlases, its map's margin (pixels) and the floor it covers (m, its cell at (0, 0, L, L))."""

    water_slot_px: tuple[int, int] = (0, 0)
    margin_px: int = 0
    rect: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class PngScale:
    """How the caustic PNGs' values map to irradiance."""

    bits: int
    scale: float                     # the largest irradiance of the loop
    levels: int                      # the value that stands for ``scale``
    decode: str

    def check(self) -> None:
        if self.bits not in (8, 16) or self.levels != png_levels(self.bits) or self.scale <= 0:
            raise ValueError(f"png bits {self.bits}, levels {self.levels} and scale "
                             f"{self.scale} do not make a PNG scale")


@dataclass(frozen=True)
class CausticAtlas:
    """The caustic atlas's layout: square slots of ``slot_px``, columns x rows of them."""

    slot_px: int
    columns: int
    rows: int
    size_px: tuple[int, int]         # (width, height)
    gutter_px: int
    align_px: int
    why: str
    exr: str
    png: PngScale

    def check(self) -> None:
        if min(self.slot_px, self.columns, self.rows) < 1 or self.size_px != (
                self.columns * self.slot_px, self.rows * self.slot_px):
            raise ValueError(f"atlas size_px {list(self.size_px)} is not its slots'")


@dataclass(frozen=True)
class WaterAtlas:
    """The height and normal atlases' layout (vertex grids of tile_res + 1 a side)."""

    slot_px: int
    columns: int
    rows: int
    size_px: tuple[int, int]
    height: str
    normal: str


@dataclass(frozen=True)
class TilesFrame:
    """One frame's files in tiles.json."""

    frame: int
    time_s: float
    atlas_exr: FileName
    atlas_png: FileName
    atlas_f16: FileName
    height: FileName
    normal: FileName


@dataclass(frozen=True)
class MappingFiles:
    """The render-time mapping's files (tiles.json's ``mapping``)."""

    table_i32: FileName
    table_shape: tuple[int, int, int]
    library: FileName
    examples: tuple[FileName, ...]

    def check(self) -> None:
        if self.table_shape != (TABLE_ROWS, TABLE_WIDTH, 4):
            raise ValueError(f"mapping.table_shape {list(self.table_shape)} is not "
                             f"{[TABLE_ROWS, TABLE_WIDTH, 4]}")


@dataclass(frozen=True)
class TilesManifest:
    """``tiles.json`` (besides kind and version): lengths in m, times in s, pixels
    (x, y) = (column, row) with row 0 north; :data:`CONVENTIONS` says the rest."""

    conventions: dict[str, str]
    tile_size: float
    pixel_size: float
    tile_res: int
    atlas: CausticAtlas
    water: WaterAtlas
    tile_pixels: int
    channels: tuple[str, ...]
    reach_cells: int
    corner_scheme: str
    corner_keys: tuple[tuple[int, ...], ...]
    variants: tuple[TilesVariant, ...]
    loop_frames: int
    loop_seconds: float
    frames: tuple[TilesFrame, ...]
    bake: BakeSource
    mapping: MappingFiles | None

    def check(self) -> None:
        self.lookup().check()
        if min(self.tile_size, self.pixel_size, self.loop_seconds) <= 0 or self.tile_res < 1:
            raise ValueError("tile_size, pixel_size, loop_seconds and tile_res must be positive")
        if len(self.variants) > self.atlas.columns * self.atlas.rows:
            raise ValueError("the atlas has fewer slots than variants")
        for k, v in enumerate(self.variants):  # slot k holds the k-th variant's map
            if v.slot_px != _slot(k, self.atlas.columns, self.atlas.slot_px) \
                    or v.water_slot_px != _slot(k, self.water.columns, self.water.slot_px) \
                    or max(v.map_px) > self.atlas.slot_px:
                raise ValueError(f"variant {v.id}'s map is not in slot {k} of the atlases")
        frames = [f.frame for f in self.frames]
        if (not frames or len(set(frames)) != len(frames) or self.loop_frames < 1
                or not all(0 <= f < self.loop_frames for f in frames)):
            raise ValueError("frames do not list distinct frames of the loop")

    def lookup(self) -> Lookup:
        """The fields the render-time mapping's table is made from."""
        return Lookup(self.tile_pixels, self.channels, self.reach_cells, self.corner_scheme,
                      self.corner_keys, self.variants)

    def names(self) -> tuple[FileName, ...]:
        """Every file tiles.json names."""
        files = [n for f in self.frames for n in (f.atlas_exr, f.atlas_png, f.atlas_f16,
                                                    f.height, f.normal)]
        if self.mapping is not None:
            files += [self.mapping.table_i32, self.mapping.library, *self.mapping.examples]
        return tuple(files)


def _slot(k: int, columns: int, side: int) -> tuple[int, int]:
    """The top-left pixel (x, y) of slot ``k`` of an atlas of ``columns`` slots of
    ``side`` pixels (caustics.mapping.atlas.Grid's packing: row by row)."""
    return (k % columns) * side, (k // columns) * side


def table(lookup: Lookup, corners: bool = True) -> np.ndarray:
    """caustics_table, ``(TABLE_ROWS, TABLE_WIDTH, 4)`` int32, from a tiles.json's
    fields (:meth:`caustics.formats.tiles.TilesManifest.lookup`) or a pool's atlas:
    corner ids by star code, the sorted variant codes, each variant's slot, offset
    and map size, the maps' reach beyond their cells (the layout is
    :mod:`caustics.core.shared`'s).  Without ``corners`` the corner and code rows
    stay 0: for a host that gives every cell's variant in the variant cache, so
    any corner scheme (and a periodic tiling) is drawn."""
    scheme, variants = lookup.corner_scheme, lookup.variants
    if scheme not in ("star", "shared") and corners:
        raise CausticsError(f"render-time mapping reads corner schemes star and shared, not "
                            f"{scheme!r}: bake with --corners star")
    if lookup.reach_cells > MAX_REACH:
        raise CausticsError(f"this bake's maps reach {lookup.reach_cells} cells "
                            f"(at most {MAX_REACH} are looked up): bake with a lower --depth")
    if len(variants) > TABLE_WIDTH or max(v.id for v in variants) >= TABLE_WIDTH:
        raise CausticsError(f"this bake has {len(variants)} tile variants, more than the "
                            f"{TABLE_WIDTH} the lookup table holds: bake with --corners star")
    out = np.zeros((TABLE_ROWS, TABLE_WIDTH, 4), dtype=np.int32)
    if corners:
        _corner_rows(out, lookup)
    for v in variants:
        out[TABLE_ROW_SLOTS, v.id] = [*v.slot_px, *v.offset_px]
        out[TABLE_ROW_SIZES, v.id, :2] = v.map_px
    px = lookup.tile_pixels
    out[TABLE_ROW_HEADER, 0] = [len(variants), px, lookup.reach_cells, len(lookup.channels)]
    out[TABLE_ROW_HEADER, 1] = np.max([(-ox, -oy, ox + w - px, oy + h - px) for v in variants
                                       if v.map_px[0] > 0
                                       for (ox, oy), (w, h) in [(v.offset_px, v.map_px)]]
                                      + [(0, 0, 0, 0)], axis=0).clip(0)
    return out


def _code(digits: tuple[int, ...], base: int) -> int:
    """``digits`` (most significant first) as a number in ``base``."""
    code = 0
    for digit in digits:
        code = code * base + digit
    return code


def _corner_rows(out: np.ndarray, lookup: Lookup) -> None:
    """The corner and code rows of caustics_table: corner ids by star code, sorted
    variant codes."""
    scheme, variants = lookup.corner_scheme, lookup.variants
    corners = out[:TABLE_ROW_CODES].reshape(-1, 4)
    corners[:, 0] = -1 if scheme == "star" else 0
    for index, key in enumerate(lookup.corner_keys):
        # the periodic tile's key is never looked up
        if scheme == "star" and max(key) < STAR_BASE:
            corners[_code(key, STAR_BASE), 0] = index
    codes = sorted((_code((v.tile, *v.corners), VARIANT_BASE), v.id) for v in variants)
    out[TABLE_ROW_CODES, :len(codes), :2] = codes


def mapping_entry(table_shape: tuple[int, ...]) -> MappingFiles:
    """tiles.json's ``mapping``: the names of the render-time mapping's files and the
    table's shape."""
    return MappingFiles(TABLE_NAME, tuple(table_shape), LIBRARY_NAME, EXAMPLE_NAMES)


def write_mapping(folder: Path, table: np.ndarray, library: bytes,
                  examples: dict[str, bytes]) -> MappingFiles:
    """``table.i32`` (``table``, int32), the library's bytes and the examples' (by
    name, :data:`EXAMPLE_NAMES`); returns tiles.json's ``mapping``."""
    if set(examples) != set(EXAMPLE_NAMES):
        raise ValueError(f"examples {sorted(examples)} are not {EXAMPLE_NAMES}")
    write_bytes_atomic(folder / TABLE_NAME, np.ascontiguousarray(table, dtype="<i4").tobytes())
    write_bytes_atomic(folder / LIBRARY_NAME, library)
    for name in EXAMPLE_NAMES:
        write_bytes_atomic(folder / name, examples[name])
    return mapping_entry(np.shape(table))


def read_table(folder: Path, manifest: TilesManifest) -> np.ndarray:
    """``table.i32`` of a tiles folder as int32 of tiles.json's ``table_shape``;
    CausticsError if its size is not that shape's."""
    if manifest.mapping is None:
        raise CausticsError(f"{folder / TILES.manifest} has no mapping: this tile set is not "
                            "read by the render-time mapping")
    return _raw(folder / manifest.mapping.table_i32, "<i4", manifest.mapping.table_shape
                ).astype(np.int32)


def read_atlas_f16(folder: Path, manifest: TilesManifest, entry: TilesFrame) -> np.ndarray:
    """The half-float caustic atlas of one of tiles.json's ``frames`` entries:
    (rows, cols, channels) float16; CausticsError if its size is not the atlas's."""
    width, height = manifest.atlas.size_px
    return _raw(folder / entry.atlas_f16, "<f2", (height, width, len(manifest.channels))
                ).astype(np.float16)


def _raw(path: Path, dtype: str, shape: tuple[int, ...]) -> np.ndarray:
    expected = int(np.prod(shape)) * np.dtype(dtype).itemsize
    size = path.stat().st_size
    if size != expected:
        raise CausticsError(f"{path} is {size} bytes, not the {expected} of its "
                            f"{'x'.join(map(str, shape))} {np.dtype(dtype).name} values: "
                            f"{REDO_TILES}")
    return np.fromfile(path, dtype=dtype).reshape(shape)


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


def read_atlas(folder: Path, manifest: TilesManifest, entry: TilesFrame) -> np.ndarray:
    """The float32 caustic atlas of one of tiles.json's ``frames`` entries:
    (rows, cols, channels), whatever the channel count; CausticsError if it is not
    the atlas's size or its header names another bake or frame."""
    path = Path(folder) / entry.atlas_exr
    planes, found = exr.read_exr(path, expect=manifest.channels)
    atlas = np.stack([planes[c] for c in manifest.channels], -1).astype(np.float32)
    width, height = manifest.atlas.size_px
    if atlas.shape[:2] != (height, width) or found.get(BAKE_ATTR) != manifest.bake.params_hash \
            or found.get(FRAME_ATTR) != entry.frame:
        raise CausticsError(f"{path} is not the {width}x{height} atlas of frame {entry.frame} "
                            f"of bake {manifest.bake.params_hash} its tiles.json says: "
                            f"{REDO_TILES}")
    return atlas


def write_water(folder: Path, frame: int, water: dict[str, np.ndarray]) -> dict[str, str]:
    """One frame's height and normal atlases from ``water`` ("height" (m), "grad_x",
    "grad_y" atlases), written as the surface folder writes a tile's."""
    names = water_names(frame)
    surface.write_frame(folder, names, water)
    return names


def write_tiles_manifest(folder: Path, manifest: TilesManifest) -> Path:
    """``tiles.json`` (see :func:`caustics.exports.tiles.export_tiles`)."""
    return write_manifest(folder, TILES, encode(manifest))


REDO_TILES = "re-run caustics export tiles --out DIR"


def read_tiles_manifest(folder: Path) -> TilesManifest:
    """``tiles.json`` of a tiles folder, every field and every file it names checked,
    and its sizes against its bake's parameters."""
    folder = Path(folder)
    manifest = read_typed(folder, TILES, TilesManifest, REDO_TILES)
    if manifest.mapping is not None and not np.array_equal(read_table(folder, manifest),
                                                           table(manifest.lookup())):
        raise CausticsError(f"{folder / manifest.mapping.table_i32} disagrees with "
                            f"{folder / TILES.manifest} (one of them was edited): "
                            f"{REDO_TILES}")
    try:
        params = manifest.bake.bake_params()
        surface = params.surface
        want = {"tile_size": surface.tile_size, "pixel_size": params.pixel_size,
                "tile_res": surface.tile_res, "tile_pixels": params.map_res,
                "channels": params.channel_names, "corner_scheme": surface.corners,
                "loop_frames": surface.frames, "loop_seconds": surface.water.loop_seconds}
        for name, value in want.items():
            if getattr(manifest, name) != value:
                raise ValueError(f"{name} {getattr(manifest, name)!r} is not the {value!r} "
                                 "its bake's parameters give")
    except ValueError as exc:
        raise CausticsError(f"{folder / TILES.manifest} is corrupt ({exc}): {REDO_TILES}") \
            from None
    return manifest
