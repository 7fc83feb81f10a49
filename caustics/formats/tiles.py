"""The tiles folder: a bake's tile set as per-frame atlases, ready for a GPU.

::

    TILESDIR/.caustics-kind        "caustics-tiles"

    encoding "compressed" (the default, within ``--budget``, 64 MiB by default):
    TILESDIR/atlas.bc4.ktx2        every frame's caustic atlas as a layer of one KTX2 2D
    TILESDIR/atlas.eac_r11.ktx2    array texture, BC4 (desktop GPUs) or EAC R11 (WebGL 2,
                                   GLES 3), with mip levels 0-3, zstd supercompressed;
                                   texel value = sqrt(irradiance / scales[variant]) of
                                   its frame's tiles.json entry (caustics.formats.blocks)
    TILESDIR/atlas.bc4.dds         the BC4 set as DDS (DX10 header), for DirectX engines
                                   (no water: the page's water is still pool-wide)

    encoding "unorm16" (``--budget full``, the bake's own set):
    TILESDIR/atlas.FFFF.png        every variant's caustic map of frame FFFF (Y, or R, G,
                                   B), 16-bit, linear, one scale per slot: irradiance =
                                   value / 65535 * scales[variant] of the frame's
                                   tiles.json entry (the map's largest value); every
                                   row Up-filtered (PNG filter 2)
    TILESDIR/height.FFFF.exr       every variant's water heights (channel "height", m)
    TILESDIR/normal.FFFF.exr       and unit normals (X, Y, Z), vertex grids (see
                                   .surface), half floats

    encoding "float" (``export tiles --encoding float``):
    TILESDIR/atlas.FFFF.exr        the caustic atlas as float32 irradiance: the bake's
                                   values exactly
    TILESDIR/atlas.FFFF.png        the same, linear, quantised with one scale for the
                                   loop: irradiance = value / (2^bits - 1) * png scale
    TILESDIR/atlas.FFFF.f16        the same, raw for a browser or an engine: little-endian
                                   IEEE 754 half floats, [row][col][channel] (rows =
                                   atlas size_px[1], cols = size_px[0], channels as in
                                   tiles.json), row 0 north, no header; its scales are 1
    TILESDIR/height.FFFF.exr       water heights and normals as above, float32
    TILESDIR/normal.FFFF.exr
    TILESDIR/table.i32             caustics_table (glsl/library/caustics_mapping.glsl), raw:
                                   little-endian int32, [row][texel][component], 20 x 256
                                   x 4 (caustics.formats.lookup.table of tiles.json)
    TILESDIR/caustics_mapping.glsl the render-time mapping library, byte for byte
    TILESDIR/example_floor.py      two small examples that draw a floor from this folder
    TILESDIR/index.html, example.js  (moderngl; WebGL 2 in a browser), see their headers,
    TILESDIR/example_floor.frag    and the view's shader main they share
    TILESDIR/common.js              the pages' tiles.json checks and 16-bit PNG decoder
    TILESDIR/tiles.json            written last: everything a renderer needs

``table.i32``, the library and the examples are written when the render-time
mapping reads the bake (corner schemes star and shared, maps reaching at most
2 cells); tiles.json's ``mapping`` names them (null otherwise).

Each frame's ``atlas`` is the one a renderer uploads (the PNG, or the half
floats), with its SHA-256 in tiles.json; :mod:`caustics.formats.unorm16` is the
default encoding (filtered as stored: a scale spans every footprint up to mip
level 3, see :data:`SLOT_WHY`).

An atlas is a grid of equal square slots, one per variant in variant order,
each holding its image at the slot's top-left and zeros elsewhere; row 0 of
every image is north.  :data:`CONVENTIONS` is the text ``tiles.json`` carries
so that a renderer needs nothing else; :func:`caustics.exports.tiles.export_tiles`
writes the folder.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Literal

import numpy as np

from caustics.core.errors import CausticsError
from caustics.core.shared import (
    TABLE_ROWS,
    TABLE_WIDTH,
)
from caustics.formats import FolderKind, ktx2, surface, tiles_sets, unorm16
from caustics.formats.bake import BakeSource
from caustics.formats.lookup import Lookup, LookupVariant, table
from caustics.formats.pool import BAKE_ATTR, FRAME_ATTR
from caustics.formats.schema import FileName
from caustics.formats.tiles_sets import REDO_TILES, AtlasSet, Budget, file_checksum
from caustics.io import exr, png, tone
from caustics.io.atomic import write_bytes_atomic
from caustics.light.optics import normals
from caustics.model.params import BakeParams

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
    "atlas": "frame f's caustic atlas is layer f of caustics_atlas; the irradiance of a "
             "texel of variant v's slot is its decoded value times the frame's scales[v] "
             "(caustics_scales, texel (v, frame)); compressed (atlas.transfer sqrt): one KTX2 "
             "or DDS array texture for the loop, layer f frame f, BC4 or EAC R11 blocks with "
             "atlas.levels mip levels, irradiance = value^2 * scale (square each texel, then "
             "filter); "
             "unorm16: each frame's 16-bit PNG (grey or RGB, every row Up-filtered), value = "
             "sample / 65535, linear, so it is filtered and mipmapped as it is; float: raw "
             "half floats, scales 1",
    "means": "frames[f].means[v] is variant v's mean irradiance over its own cell in frame f "
             "(its map's light / the cell's area): caustics_means, the far field of the "
             "filtered lookup",
    "raw": "atlas .f16 files (encoding float) are the caustic atlas (the EXR's values rounded to "
           "half floats) as little-endian IEEE 754 half floats, [row][col][channel], atlas "
           "size_px[1] rows of size_px[0] columns of len(channels) values, row 0 north, no "
           "header; table.i32 is "
           "caustics_table as little-endian int32, [row][texel][component], 20 rows of 256 "
           "texels of 4 (RGBA32I, row 0 first: upload it as is)",
}
SLOT_WHY = ("slot sides are multiples of 8 and every slot keeps at least gutter_px zero "
            "pixels right of and below its map: 4x4 and 8x8 compression blocks and the texels "
            "of mip levels 1 to 3 never straddle two slots, and bilinear filtering up to mip "
            "level 3 reads zeros, not the next slot")


FLOAT32_MAX = float(np.finfo(np.float32).max)  # a Python float: no cast of a huge int
ENCODINGS = ("compressed", "unorm16", "float")  # the first is the default
def atlas_name(frame: int, ext: str) -> str:
    """The caustic atlas of ``frame`` as ``ext`` ("exr", "png" or "f16")."""
    return f"atlas.{frame:04d}.{ext}"


def water_names(frame: int) -> dict[str, str]:
    """The height and normal atlases of ``frame``: {"height": ..., "normal": ...}."""
    return {q: f"{q}.{frame:04d}.exr" for q in ("height", "normal")}


TABLE_NAME = "table.i32"
LIBRARY_NAME = "caustics_mapping.glsl"  # the glsl/ library keeps its name in an export
LIBRARY = f"library/{LIBRARY_NAME}"      # the render-time lookup, under glsl/
COMMON_JS = "common.js"   # the pages' shared checks and decoders (these, export web's)
EXAMPLE_NAMES = ("example_floor.py", "example_floor.frag", "index.html", "example.js", COMMON_JS,
                 "three.html", "three_floor.js")
# The library's ports for other shading languages (caustics.exports.ports), by language.
PORT_NAMES = {"hlsl": "caustics_mapping.hlsl", "wgsl": "caustics_mapping.wgsl",
              "metal": "caustics_mapping.metal"}


# --- The manifest ------------------------------------------------------------------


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
    """The caustic atlas's layout: square slots of ``slot_px``, columns x rows of them;
    its encoding (:data:`ENCODINGS`) and the loop's largest irradiance."""

    slot_px: int
    columns: int
    rows: int
    size_px: tuple[int, int]         # (width, height)
    gutter_px: int
    align_px: int
    why: str
    encoding: Literal["compressed", "unorm16", "float"]
    decode: str
    peak: float                      # the largest irradiance of the loop
    exr: str | None                  # float: the EXRs' meaning
    png: PngScale | None             # float: the preview PNGs' scale
    levels: int                      # mip levels stored (compressed), else 1
    transfer: Literal["linear", "sqrt"]  # value -> irradiance / scale (core.shared.TRANSFERS)

    def check(self) -> None:
        if min(self.slot_px, self.columns, self.rows) < 1 or self.size_px != (
                self.columns * self.slot_px, self.rows * self.slot_px):
            raise ValueError(f"atlas size_px {list(self.size_px)} is not its slots'")
        compressed = self.encoding == "compressed"
        if (self.transfer == "sqrt") != compressed or (self.levels > 1) != compressed \
                or self.levels < 1 or (max(self.size_px) >> (self.levels - 1)) < 1:
            raise ValueError(f"atlas transfer {self.transfer!r} and levels {self.levels} are "
                             f"not those of the {self.encoding} encoding")
        if self.peak <= 0 or (self.encoding == "float") != (self.png is not None) \
                or (self.exr is None) != (self.png is None):
            raise ValueError(f"atlas peak {self.peak} must be positive, and only the float "
                             "encoding has EXRs and a png scale")


@dataclass(frozen=True)
class WaterAtlas:
    """The height and normal atlases' layout (vertex grids of tile_res + 1 a side)."""

    slot_px: int
    columns: int
    rows: int
    size_px: tuple[int, int]
    height: str
    normal: str
    pixels: Literal["half", "float"]  # the EXRs' pixel type

    def check(self) -> None:
        if min(self.slot_px, self.columns, self.rows) < 1 or self.size_px != (
                self.columns * self.slot_px, self.rows * self.slot_px):
            raise ValueError(f"water size_px {list(self.size_px)} is not its slots'")


@dataclass(frozen=True)
class TilesFrame:
    """One frame's files in tiles.json: the atlas a renderer uploads (the unorm16 PNG
    or the float form's half floats; a compressed export's frames are layers of its
    sets), its checksum and each variant's scale (by variant id: irradiance = decoded
    atlas value x scale) and mean irradiance (its "means"), the water's, and the
    float form's EXR and preview PNG."""

    frame: int
    time_s: float
    atlas: FileName | None
    atlas_checksum: str | None
    scales: tuple[float, ...]
    means: tuple[tuple[float, ...], ...]
    height: FileName | None
    normal: FileName | None
    atlas_exr: FileName | None = None
    atlas_png: FileName | None = None

    def check(self) -> None:
        if not all(0 < s <= FLOAT32_MAX for s in self.scales):
            raise ValueError(f"frame {self.frame}'s scales must be positive float32 numbers")
        if len(self.means) != len(self.scales) or not all(
                0 <= m <= FLOAT32_MAX for row in self.means for m in row):
            raise ValueError(f"frame {self.frame}'s means must be one row of non-negative "
                             "float32 numbers a variant")


@dataclass(frozen=True)
class MappingFiles:
    """The render-time mapping's files (tiles.json's ``mapping``)."""

    table_i32: FileName
    table_shape: tuple[int, int, int]
    library: FileName
    examples: tuple[FileName, ...]
    ports: tuple[FileName, ...]  # the library in HLSL, WGSL and MSL

    def check(self) -> None:
        if sorted(self.ports) != sorted(PORT_NAMES.values()):
            raise ValueError(f"mapping.ports {list(self.ports)} are not "
                             f"{sorted(PORT_NAMES.values())}")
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
    water: WaterAtlas | None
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
    sets: tuple[AtlasSet, ...]
    budget: Budget | None

    def check(self) -> None:
        self.lookup().check()
        self._check_made_by(self.bake.bake_params())
        if min(self.tile_size, self.pixel_size, self.loop_seconds) <= 0 or self.tile_res < 1:
            raise ValueError("tile_size, pixel_size, loop_seconds and tile_res must be positive")
        if len(self.variants) > self.atlas.columns * self.atlas.rows:
            raise ValueError("the atlas has fewer slots than variants")
        compressed = self.atlas.encoding == "compressed"
        if (self.water is None) != compressed:
            raise ValueError(f"water must be null exactly for the compressed encoding, not "
                             f"{self.atlas.encoding}")
        for k, v in enumerate(self.variants):  # slot k holds the k-th variant's map
            water = v.water_slot_px == ((0, 0) if self.water is None else
                                        _slot(k, self.water.columns, self.water.slot_px))
            if v.slot_px != _slot(k, self.atlas.columns, self.atlas.slot_px) or not water \
                    or max(v.map_px) > self.atlas.slot_px:
                raise ValueError(f"variant {v.id}'s map is not in slot {k} of the atlases")
        for f in self.frames:
            if not self._frame_files_fit(f):
                raise ValueError(f"frame {f.frame}'s files or scales are not those of the "
                                 f"{self.atlas.encoding} encoding")
        if (not self.sets) != (not compressed) or (self.budget is None) != (not compressed) \
                or len({(s.codec, s.container) for s in self.sets}) != len(self.sets):
            raise ValueError("sets and budget must be given exactly for the compressed "
                             "encoding, each set once")
        frames = [f.frame for f in self.frames]
        if (not frames or len(set(frames)) != len(frames) or self.loop_frames < 1
                or not all(0 <= f < self.loop_frames for f in frames)):
            raise ValueError("frames do not list distinct frames of the loop")

    def _frame_files_fit(self, f: TilesFrame) -> bool:
        """Whether a frame entry names the files and scales of this encoding."""
        encoding = self.atlas.encoding
        float_files = None not in (f.atlas_exr, f.atlas_png)
        none = f.atlas_exr is None and f.atlas_png is None
        if len(f.scales) != len(self.variants) or not (float_files if encoding == "float"
                                                       else none) \
                or (encoding == "float" and set(f.scales) != {1.0}):
            return False
        if encoding == "compressed":
            return None is f.atlas is f.atlas_checksum is f.height is f.normal
        return None not in (f.atlas, f.atlas_checksum, f.height, f.normal) and \
            PurePosixPath(f.atlas).suffix == (".png" if encoding == "unorm16" else ".f16")

    def _check_made_by(self, params: BakeParams) -> None:
        """ValueError unless the sizes are the ones its bake's ``params`` give."""
        surface = params.surface
        kept = self.budget.tile_pixels if self.budget is not None else params.map_res
        if self.budget is not None and self.budget.bake_tile_pixels != params.map_res:
            raise ValueError(f"budget.bake_tile_pixels {self.budget.bake_tile_pixels} is not "
                             f"the {params.map_res} its bake's parameters give")
        want = {"tile_size": surface.tile_size, "pixel_size": pixel_size(params, kept),
                "tile_res": surface.tile_res, "tile_pixels": kept,
                "channels": params.channel_names, "corner_scheme": surface.corners,
                "loop_frames": surface.frames, "loop_seconds": surface.water.loop_seconds}
        for name, value in want.items():
            if getattr(self, name) != value:
                raise ValueError(f"{name} {getattr(self, name)!r} is not the {value!r} its "
                                 "bake's parameters give")

    def check_folder(self, folder: Path) -> None:
        """ValueError unless the folder's table.i32 is the table these fields give."""
        if self.mapping is not None and not np.array_equal(read_table(folder, self),
                                                           table(self.lookup())):
            raise ValueError(f"{self.mapping.table_i32} is not the table tiles.json's fields "
                             "give (one of them was edited)")

    def lookup(self) -> Lookup:
        """The fields the render-time mapping's table is made from."""
        return Lookup(self.tile_pixels, self.channels, self.reach_cells, self.corner_scheme,
                      self.corner_keys, self.variants, self.atlas.transfer)

    def names(self) -> tuple[FileName, ...]:
        """Every file tiles.json names."""
        files = [n for f in self.frames for n in (f.atlas, f.atlas_exr, f.atlas_png,
                                                    f.height, f.normal) if n is not None]
        files += [s.file for s in self.sets]
        if self.mapping is not None:
            files += [self.mapping.table_i32, self.mapping.library, *self.mapping.examples,
                      *self.mapping.ports]
        return tuple(files)


def pixel_size(params: BakeParams, tile_pixels: int) -> float:
    """The side (m) of a map pixel at ``tile_pixels`` pixels a tile: the bake's own
    pixel size at its own resolution."""
    if tile_pixels == params.map_res:
        return params.pixel_size
    return params.surface.tile_size / tile_pixels


def _slot(k: int, columns: int, side: int) -> tuple[int, int]:
    """The top-left pixel (x, y) of slot ``k`` of an atlas of ``columns`` slots of
    ``side`` pixels (caustics.mapping.atlas.Grid's packing: row by row)."""
    return (k % columns) * side, (k // columns) * side


def mapping_entry(table_shape: tuple[int, ...]) -> MappingFiles:
    """tiles.json's ``mapping``: the names of the render-time mapping's files and the
    table's shape."""
    return MappingFiles(TABLE_NAME, tuple(table_shape), LIBRARY_NAME, EXAMPLE_NAMES,
                        tuple(sorted(PORT_NAMES.values())))


def write_mapping(folder: Path, table: np.ndarray, library: bytes,
                  examples: dict[str, bytes], ports: dict[str, bytes]) -> MappingFiles:
    """``table.i32`` (``table``, int32), the library's bytes, the examples' (by name,
    :data:`EXAMPLE_NAMES`) and the ports' (by language, :data:`PORT_NAMES`); returns
    tiles.json's ``mapping``."""
    if set(examples) != set(EXAMPLE_NAMES):
        raise ValueError(f"examples {sorted(examples)} are not {EXAMPLE_NAMES}")
    if set(ports) != set(PORT_NAMES):
        raise ValueError(f"ports {sorted(ports)} are not {sorted(PORT_NAMES)}")
    write_bytes_atomic(folder / TABLE_NAME, np.ascontiguousarray(table, dtype="<i4").tobytes())
    write_bytes_atomic(folder / LIBRARY_NAME, library)
    for name in EXAMPLE_NAMES:
        write_bytes_atomic(folder / name, examples[name])
    for language, name in PORT_NAMES.items():
        write_bytes_atomic(folder / name, ports[language])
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
    """The half-float caustic atlas of one of a float export's ``frames`` entries:
    (rows, cols, channels) float16; CausticsError if its size is not the atlas's."""
    width, height = manifest.atlas.size_px
    return _raw(folder / entry.atlas, "<f2", (height, width, len(manifest.channels))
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


def write_atlas(folder: Path, frame: int, atlas: np.ndarray, manifest_part: CausticAtlas,
                variants: tuple[LookupVariant, ...], channels: tuple[str, ...],
                bake_hash: str) -> dict[str, object]:
    """One frame's caustic atlas (float32 irradiance, (rows, cols) or (rows, cols, 3))
    in ``manifest_part``'s encoding; returns its frame entry's atlas fields.

    unorm16: a 16-bit PNG of each slot's map over its largest value (see the module
    docstring); float: a float32 EXR, a linear PNG over the loop's peak and the raw
    half floats (see :data:`CONVENTIONS` "raw")."""
    if manifest_part.encoding == "unorm16":
        data, scales = unorm16.encode_png(atlas, _regions(variants))
        write_bytes_atomic(folder / atlas_name(frame, "png"), data)
        return {"atlas": atlas_name(frame, "png"),
                "atlas_checksum": file_checksum(data, tuple(scales)), "scales": scales}
    names = {"atlas": atlas_name(frame, "f16"), "atlas_exr": atlas_name(frame, "exr"),
             "atlas_png": atlas_name(frame, "png")}
    exr.write_exr(folder / names["atlas_exr"], exr.named_planes(atlas, channels),
                  attributes={BAKE_ATTR: bake_hash, FRAME_ATTR: frame})
    scale, bits = manifest_part.png.scale, manifest_part.png.bits
    linear = np.asarray(atlas, dtype=np.float64) / scale
    png.write_png(folder / names["atlas_png"], tone.to_png_array(linear, bits), bits,
                  colour="linear")
    data = np.ascontiguousarray(atlas, dtype="<f2").tobytes()
    write_bytes_atomic(folder / names["atlas"], data)
    ones = (1.0,) * len(variants)
    return {**names, "atlas_checksum": file_checksum(data, ones), "scales": ones}


def read_atlas_unorm16(folder: Path, manifest: TilesManifest, entry: TilesFrame) -> np.ndarray:
    """The 16-bit samples of a unorm16 export's atlas of one ``frames`` entry: (rows,
    cols, channels) uint16, checked against its checksum and tiles.json's size."""
    path = Path(folder) / entry.atlas
    width, height = manifest.atlas.size_px
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise CausticsError(f"{path} cannot be read ({exc.strerror or exc}): {REDO_TILES}") \
            from None
    if file_checksum(data, entry.scales) != entry.atlas_checksum:
        raise CausticsError(f"{path} and its scales are not the atlas of frame {entry.frame} "
                            f"its tiles.json records (their checksum differs): {REDO_TILES}")
    try:
        return unorm16.decode_png(data, width, height, len(manifest.channels))
    except ValueError as exc:
        raise CausticsError(f"{path} is not a {width}x{height} 16-bit PNG of "
                            f"{len(manifest.channels)} channels ({exc}): {REDO_TILES}") from None


def decode_unorm16(values: np.ndarray, variants: tuple[LookupVariant, ...],
                   scales: tuple[float, ...]) -> np.ndarray:
    """unorm16 samples as float32 irradiance (:func:`caustics.formats.unorm16.decode`)."""
    return unorm16.decode(values, _regions(variants), scales)


def _regions(variants: tuple[LookupVariant, ...]) -> list[unorm16.Region]:
    """The variants' maps in the atlas by id: ((x, y), (width, height))."""
    return [(v.slot_px, v.map_px) for v in sorted(variants, key=lambda v: v.id)]


def read_set(folder: Path, manifest: TilesManifest, codec: str, container: str = "ktx2"
             ) -> ktx2.Texture:
    """The compressed caustic atlas of one of tiles.json's ``sets``, checked
    (:func:`caustics.formats.tiles_sets.read_set`)."""
    frames = sorted(manifest.frames, key=lambda f: f.frame)
    return tiles_sets.read_set(Path(folder), manifest.sets, codec, container,
                               [f.scales for f in frames], manifest.atlas.levels,
                               manifest.atlas.size_px)


def read_atlas(folder: Path, manifest: TilesManifest, entry: TilesFrame) -> np.ndarray:
    """The float32 caustic irradiance of one of tiles.json's ``frames`` entries:
    (rows, cols, channels), whatever the channel count: a float export's EXR, or a
    unorm16 export's PNG decoded (:func:`decode_unorm16`); CausticsError if it is
    not the atlas's size, or not the file of that frame and bake."""
    if manifest.atlas.encoding == "unorm16":
        return decode_unorm16(read_atlas_unorm16(folder, manifest, entry), manifest.variants,
                              entry.scales)
    if manifest.atlas.encoding == "compressed":
        first = manifest.sets[0]
        layer = sorted(f.frame for f in manifest.frames).index(entry.frame)
        return tiles_sets.decode_layer(read_set(folder, manifest, first.codec, first.container),
                                       layer, _regions(manifest.variants), entry.scales)
    path = Path(folder) / entry.atlas_exr
    planes, found = exr.read_exr(path, expect=manifest.channels)
    atlas = np.stack([planes[c] for c in manifest.channels], -1).astype(np.float32)
    width, height = manifest.atlas.size_px
    if atlas.shape[:2] != (height, width) or found.get(BAKE_ATTR) != manifest.bake.params_hash \
            or found.get(FRAME_ATTR) != entry.frame:
        raise CausticsError(f"{path} is not the {width}x{height} atlas of frame {entry.frame} "
                            f"of bake {manifest.bake.params_hash} its tiles.json says: "
                            f"{REDO_TILES}")
    bad = ~np.isfinite(atlas) | (atlas < 0)
    if bad.any():  # one NaN spreads through every filtered lookup that touches it
        row, col = np.argwhere(bad)[0][:2]
        raise CausticsError(f"{path} has {int(bad.sum())} NaN, infinite or negative "
                            f"irradiance values (the first at row {row}, column {col}): "
                            f"{REDO_TILES}")
    return atlas


def write_water(folder: Path, frame: int, water: dict[str, np.ndarray],
                half: bool) -> dict[str, str]:
    """One frame's height and normal atlases from ``water`` ("height" (m), "grad_x",
    "grad_y" atlases), written as the surface folder writes a tile's, as half floats
    if ``half``."""
    names = water_names(frame)
    if not half:
        surface.write_frame(folder, names, water)
        return names
    exr.write_exr(folder / names["height"], {"height": np.asarray(water["height"])}, half=True)
    normal = normals(water["grad_x"], water["grad_y"])
    exr.write_exr(folder / names["normal"], {axis: normal[..., i] for i, axis in enumerate("XYZ")},
                  half=True)
    return names


# 3: atlas encodings; 4: each atlas's checksum covers its frame's scales; 5: the
# compressed encoding (KTX2, DDS) and its budget, every frame's means
TILES = FolderKind("caustics-tiles", 5, "export tiles", TilesManifest, REDO_TILES,
                   "tiles.json")
