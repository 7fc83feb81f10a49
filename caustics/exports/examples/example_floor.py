#!/usr/bin/env python3
"""Draw a caustic floor of any size from a ``caustics export tiles`` folder.

A standalone example for engine developers: moderngl and numpy (Pillow for the
PNG if it is installed, else a PGM/PPM), and nothing of the ``caustics``
package.  It reads only this folder: ``tiles.json``, each frame's atlas (the
default unorm16 export's 16-bit PNGs, ``atlas.FFFF.png``, decoded with zlib and
uploaded as R16 unsigned normalised with each slot's scale; a float export's raw
half floats, ``atlas.FFFF.f16``), the mapping table (``table.i32``), the shader
library ``caustics_mapping.glsl`` and the view's shader ``example_floor.frag``,
compiled in that order after a ``#version 330`` line.  It checks all of them
first (:func:`load_export`) and refuses a folder it cannot draw right in one
line (exit 2; 1 when the GL driver fails).

Two views, both from above, tone mapped as gray = clamp(irradiance * exposure,
0, 1), exposure = EXPOSURE_PEAKS / tiles.json's atlas.peak (the loop's peak), 8 bits:

* exact (default): cells rows [row0, row0 + rows), columns [col0, col0 + cols)
  of the seed's infinite tiling, one screen pixel per map pixel, every cell lit,
  by ``caustics_irradiance`` (texelFetch).  index.html draws the same image.
* ``--floor WxH``: a floor of W x H cells from (row0, col0), alone lit, fitted
  into ``--screen WxH`` pixels, by ``caustics_irradiance_filtered`` (mipmapped
  atlas; far away each cell's mean).  Its memory is the atlas, the table and
  one framebuffer, whatever the floor's size.

Run it here: ``python example_floor.py --out floor.png`` or
``python example_floor.py --floor 1000x1000 --screen 1024x1024``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import os
import stat
import struct
import sys
import zlib
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

import moderngl
import numpy as np

# BEGIN GENERATED tiles_py
# from caustics.formats.shipped (python -m caustics.gl.generated rewrites this block)
KIND = 'caustics-tiles'  # tiles.json's kind
VERSION = 5  # the tiles.json version this reads, and no other
ENCODINGS = ('unorm16', 'float')  # atlas.encoding: 16-bit PNGs, raw half floats
UNORM16 = 65535  # the PNG sample that stands for its slot's scale
EXPOSURE_PEAKS = 4.0  # exposure = this / the loop's peak irradiance
DOMAIN = 16777216  # cells each way from the origin (the library's domain)
MAX_SIDE = 16384  # pixels: the largest framebuffer side asked for
MAX_REACH = 2  # cells a map may reach beyond its own
TABLE_SHAPE = (20, 256, 4)  # caustics_table: rows, texels a row, RGBA32I
ROW_SLOTS = 17  # texel v: (slot x, slot y, offset x, offset y)
ROW_SIZES = 18  # texel v: (map width, map height, 0, 0)
ROW_HEADER = 19  # texel 0: (variants, pixels per tile, reach, channels)
# END GENERATED tiles_py
MANIFEST = "tiles.json"
FLOAT_MAX = float(np.finfo(np.float32).max)  # a float uniform's largest value
INT_MAX = 2**31 - 1                          # an int uniform's
CHANNELS = (["Y"], ["R", "G", "B"])
# caustics_table (caustics_mapping.glsl) is TABLE_SHAPE; the rows ROW_* are checked
# against tiles.json (texel v of a variant row is variant v's).
LIBRARY_NEEDS = "caustics_irradiance"  # what the view calls in the library
REDO = "export the tiles again (caustics export tiles --out DIR)"

VERTEX = """#version 330
void main() {
    vec2 corner = vec2(float((gl_VertexID & 1) << 2), float((gl_VertexID & 2) << 1)) - 1.0;
    gl_Position = vec4(corner, 0.0, 1.0);
}
"""

FRAGMENT = "example_floor.frag"  # the view's shader main, beside this script


class ExampleError(Exception):
    """Bad input: one line for the user, exit 2."""


class RunError(Exception):
    """A failed run (the GL driver, a write): one line for the user, exit 1."""


def _size(text: str, what: str) -> tuple[int, int]:
    """``WxH`` as (W, H), both >= 1."""
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ExampleError(f"{what} {text!r} must be WIDTHxHEIGHT, e.g. 1000x1000") from None
    if width < 1 or height < 1:
        raise ExampleError(f"{what} {text!r} must be at least 1x1")
    return width, height


# --- The folder, checked before any GL work ----------------------------------------
#
# Nothing in the folder is trusted.  tiles.json must be this script's kind and
# version, and every field the script reads of its type and range (the rules of
# the caustics package's TilesManifest.check that it relies on); every file it
# reads must lie in the folder, be a regular file and have the size tiles.json's
# shapes give; the table must say what tiles.json says.  Each refusal is one
# ExampleError naming the problem and its fix.


@dataclass(frozen=True)
class Variant:
    """Where one tile variant's map lies in the atlas (pixels, (x, y))."""

    slot: tuple[int, int]      # its slot's top-left
    offset: tuple[int, int]    # its map's top-left minus its cell's
    size: tuple[int, int]      # its map's (width, height); (0, 0) without a map


@dataclass(frozen=True)
class Manifest:
    """The fields of tiles.json the script reads, checked (:func:`check_fields`)."""

    tile_pixels: int           # a cell's side in map pixels
    channels: int              # 1 (Y) or 3 (R, G, B)
    reach: int                 # cells beyond its own any map reaches
    loop_seconds: float
    atlas_size: tuple[int, int]   # (width, height) pixels
    encoding: str              # atlas.encoding, one of ENCODINGS
    peak: float                # atlas.peak: the loop's largest irradiance
    variants: tuple[Variant, ...]  # by id
    atlases: tuple[str, ...]   # each frame's atlas, by frame
    scales: tuple[tuple[float, ...], ...]  # each frame's scales (by variant id), by frame
    table: str                 # mapping.table_i32
    library: str               # mapping.library


@dataclass(frozen=True)
class Files:
    """The folder's files the script reads, checked (:func:`check_files`)."""

    atlases: tuple[Path, ...]  # by frame
    table: np.ndarray          # TABLE_SHAPE int32
    library: Path
    source: str                # the library's text, then example_floor.frag's


class _Corrupt(Exception):
    """A field of tiles.json missing or out of range (the text names it)."""


def _show(value: object) -> str:
    text = json.dumps(value)
    return text if len(text) <= 40 else text[:37] + "..."


def _integer(value: object, where: str, low: int, high: int = INT_MAX) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise _Corrupt(f"{where} is {_show(value)}, not an integer from {low} to {high}")
    return value


class _Fields:
    """A JSON object of tiles.json and its place there (``atlas.png``), read a field
    at a time, each field's type and range checked (else _Corrupt)."""

    def __init__(self, value: object, where: str) -> None:
        if not isinstance(value, dict):
            raise _Corrupt(f"{where or MANIFEST} is {_show(value)}, not an object")
        self.value, self.where = value, where

    def get(self, key: str) -> tuple[object, str]:
        where = f"{self.where}.{key}" if self.where else key
        if key not in self.value:
            raise _Corrupt(f"{where} is missing")
        return self.value[key], where

    def child(self, key: str) -> _Fields:
        return _Fields(*self.get(key))

    def children(self, key: str) -> list[_Fields]:
        items, where = self.get(key)
        if not isinstance(items, list):
            raise _Corrupt(f"{where} is {_show(items)}, not a list")
        return [_Fields(item, f"{where}[{i}]") for i, item in enumerate(items)]

    def integer(self, key: str, low: int, high: int = INT_MAX) -> int:
        return _integer(*self.get(key), low, high)

    def integers(self, key: str, count: int, low: int = -INT_MAX) -> tuple[int, ...]:
        value, where = self.get(key)
        if not isinstance(value, list) or len(value) != count:
            raise _Corrupt(f"{where} is {_show(value)}, not a list of {count} integers")
        return tuple(_integer(v, f"{where}[{i}]", low) for i, v in enumerate(value))

    def positive(self, key: str) -> float:
        value, where = self.get(key)
        if isinstance(value, bool) or not isinstance(value, (int, float)) \
                or not 0 < value <= FLOAT_MAX:
            raise _Corrupt(f"{where} is {_show(value)}, not a positive number")
        return float(value)

    def numbers(self, key: str, count: int) -> tuple[float, ...]:
        """A list of ``count`` positive numbers."""
        value, where = self.get(key)
        if not isinstance(value, list) or len(value) != count:
            raise _Corrupt(f"{where} is {_show(value)}, not a list of {count} numbers")
        for i, v in enumerate(value):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v <= FLOAT_MAX:
                raise _Corrupt(f"{where}[{i}] is {_show(v)}, not a positive number")
        return tuple(float(v) for v in value)

    def name(self, key: str) -> str:
        """A file of the folder: relative, no ``..``, ``.`` or backslash."""
        value, where = self.get(key)
        parts = PurePosixPath(value).parts if isinstance(value, str) else ()
        if not parts or value.startswith("/") or "\\" in value or "\x00" in value \
                or any(p in (".", "..") for p in parts):
            raise _Corrupt(f"{where} is {_show(value)}, not a file name inside the folder")
        return value


def read_manifest(folder: Path) -> dict:
    """tiles.json of ``folder`` as JSON, checked to be this script's kind and version
    of a tiles export with the mapping files."""
    path = folder / MANIFEST
    if not folder.is_dir():
        raise ExampleError(f"{folder} is not a folder: pass a caustics export tiles folder")
    try:
        doc = json.loads(path.read_text(encoding="utf-8")) if path.is_file() else None
    except (OSError, ValueError):  # UnicodeDecodeError is a ValueError
        doc = None
    if doc is None:
        raise ExampleError(f"{folder} has no readable {MANIFEST}: pass a caustics export "
                           "tiles folder")
    if not isinstance(doc, dict) or doc.get("kind") != KIND:
        raise ExampleError(f"{path} is not a tiles export (kind {KIND!r}): pass a caustics "
                           "export tiles folder")
    version = doc.get("version")
    if isinstance(version, bool) or not isinstance(version, int) or version != VERSION:
        raise ExampleError(f"{path} is version {_show(version)}, and this example_floor.py "
                           f"reads version {VERSION}: run the example_floor.py exported with "
                           f"it, or {REDO}")
    if not doc.get("mapping"):
        raise ExampleError(f"{folder} has no mapping table (its corner scheme or reach is "
                           "not read at render time): bake with --corners star")
    return doc


def check_fields(doc: _Fields) -> Manifest:
    """The fields the script reads, each of its type and range, and the rules between
    them (variant ids 0 to n - 1, maps inside the atlas, every frame of the loop once);
    _Corrupt otherwise."""
    atlas, mapping = doc.child("atlas"), doc.child("mapping")
    channels, where = doc.get("channels")
    if channels not in CHANNELS:
        raise _Corrupt(f"{where} is {_show(channels)}, not [\"Y\"] or [\"R\", \"G\", \"B\"]")
    table_shape, where = mapping.get("table_shape")
    if table_shape != list(TABLE_SHAPE):
        raise _Corrupt(f"{where} is {_show(table_shape)}, not {list(TABLE_SHAPE)}")
    width, height = atlas.integers("size_px", 2, low=1)
    entries, variants = doc.children("variants"), {}
    for entry in entries:
        (x, y), (w, h) = entry.integers("slot_px", 2, low=0), entry.integers("map_px", 2, low=0)
        if x + w > width or y + h > height:
            raise _Corrupt(f"{entry.where}'s map ({w}x{h} at {x}, {y}) does not fit the "
                           f"{width}x{height} atlas")
        variants[entry.integer("id", 0)] = Variant((x, y), entry.integers("offset_px", 2), (w, h))
    if not 1 <= len(entries) <= TABLE_SHAPE[1] or sorted(variants) != list(range(len(entries))):
        raise _Corrupt(f"variants' ids are not 0 to their count - 1 (at most {TABLE_SHAPE[1]})")
    loop_frames = doc.integer("loop_frames", 1)
    encoding, where = atlas.get("encoding")
    if encoding == "compressed":  # BC4/EAC blocks: an engine's set, see three.html
        raise ExampleError("this folder holds the compressed (KTX2, DDS) set, which this "
                           "script does not read: open three.html, or export with "
                           "caustics export tiles --encoding unorm16")
    if encoding not in ENCODINGS:
        raise _Corrupt(f"{where} is {_show(encoding)}, not one of {list(ENCODINGS)}")
    atlases, scales = {}, {}
    for entry in doc.children("frames"):
        frame = entry.integer("frame", 0, loop_frames - 1)
        if frame in atlases:
            raise _Corrupt(f"{entry.where} repeats frame {frame}")
        scales[frame] = entry.numbers("scales", len(entries))
        atlases[frame] = entry.name("atlas")
    if len(atlases) != loop_frames:
        raise ExampleError(f"{MANIFEST} lists {len(atlases)} of the loop's {loop_frames} "
                           "frames: export them all")
    return Manifest(
        tile_pixels=doc.integer("tile_pixels", 1, MAX_SIDE), channels=len(channels),
        reach=doc.integer("reach_cells", 0, MAX_REACH),
        loop_seconds=doc.positive("loop_seconds"), atlas_size=(width, height),
        encoding=encoding, peak=atlas.positive("peak"),
        variants=tuple(v for _, v in sorted(variants.items())),
        atlases=tuple(atlases[f] for f in range(loop_frames)),
        scales=tuple(scales[f] for f in range(loop_frames)),
        table=mapping.name("table_i32"), library=mapping.name("library"))


def member(folder: Path, name: str, size: int | None = None) -> Path:
    """``folder/name``, a regular file that (links resolved) lies inside ``folder``,
    of ``size`` bytes if given; ExampleError otherwise."""
    path = folder / name
    try:
        real = path.resolve(strict=True)
        inside, found = folder.resolve(strict=True), real.stat()
    except FileNotFoundError:
        raise ExampleError(f"{path} is missing: {REDO}") from None
    except (OSError, RuntimeError) as exc:  # RuntimeError: a loop of links
        raise ExampleError(f"{path} cannot be read ({exc}): {REDO}") from None
    if inside != real and inside not in real.parents:
        raise ExampleError(f"{path} leads outside {folder} (to {real}): the folder's files "
                           f"must be its own; {REDO}")
    if not stat.S_ISREG(found.st_mode):
        raise ExampleError(f"{path} is not a regular file: {REDO}")
    if size is not None and found.st_size != size:
        raise ExampleError(f"{path} is {found.st_size} bytes, not the {size} its shape in "
                           f"{MANIFEST} gives: {REDO}")
    return path


def _text(path: Path, needs: str) -> str:
    """The UTF-8 text of ``path``, which must contain ``needs``."""
    try:
        text = path.read_bytes().decode("utf-8")
    except OSError as exc:
        raise ExampleError(f"{path} cannot be read ({exc.strerror}): {REDO}") from None
    except UnicodeDecodeError:
        raise ExampleError(f"{path} is not UTF-8 text: {REDO}") from None
    if "\x00" in text or needs not in text:
        raise ExampleError(f"{path} has no {needs}: it is not the file this script needs; "
                           f"{REDO}")
    return text


def check_table(path: Path, table: np.ndarray, manifest: Manifest) -> None:
    """The table's header texel and its slot and size rows against tiles.json: a
    table of another export, or a damaged one, would draw a wrong floor."""
    header = [len(manifest.variants), manifest.tile_pixels, manifest.reach, manifest.channels]
    if table[ROW_HEADER, 0].tolist() != header:
        raise ExampleError(f"{path}'s header (row {ROW_HEADER}, texel 0) is "
                           f"{table[ROW_HEADER, 0].tolist()}, not {MANIFEST}'s (variants, "
                           f"tile_pixels, reach_cells, channels) {header}: {REDO}")
    want = np.zeros(TABLE_SHAPE, dtype=np.int32)
    for k, v in enumerate(manifest.variants):
        want[ROW_SLOTS, k] = [*v.slot, *v.offset]
        want[ROW_SIZES, k, :2] = v.size
    for row, what in ((ROW_SLOTS, "slot_px and offset_px"), (ROW_SIZES, "map_px")):
        wrong = np.flatnonzero((table[row] != want[row]).any(axis=1))
        if wrong.size:
            raise ExampleError(f"{path}'s row {row}, texel {wrong[0]} is "
                               f"{table[row, wrong[0]].tolist()}, not variant {wrong[0]}'s "
                               f"{what} in {MANIFEST} ({want[row, wrong[0]].tolist()}): {REDO}")


def check_files(folder: Path, manifest: Manifest) -> Files:
    """Every file the script reads: in the folder, of its size, the table agreeing with
    tiles.json, the library and the view's shader readable text."""
    width, height = manifest.atlas_size
    raw = height * width * manifest.channels * 2 if manifest.encoding == "float" else None
    atlases = tuple(member(folder, name, raw) for name in manifest.atlases)
    path = member(folder, manifest.table, int(np.prod(TABLE_SHAPE)) * 4)
    table = np.fromfile(path, dtype="<i4").astype(np.int32).reshape(TABLE_SHAPE)
    check_table(path, table, manifest)
    library = member(folder, manifest.library)
    source = _text(library, LIBRARY_NEEDS) + _text(member(folder, FRAGMENT), "void main")
    return Files(atlases, table, library, source)


# BEGIN GENERATED png16_py
# caustics.formats.unorm16.decode_png (python -m caustics.gl.generated rewrites this block)
PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'


def decode_png(data: bytes, width: int, height: int, channels: int) -> np.ndarray:
    """A 16-bit grey or RGB PNG as caustics writes it (no interlace, every row
    Up-filtered) as (height, width, channels) uint16; ValueError otherwise.

    Its source is also the exported example_floor.py's decoder (a generated block,
    :mod:`caustics.formats.shipped`): it uses only struct, zlib, numpy and
    PNG_SIGNATURE."""
    if data[:8] != PNG_SIGNATURE:
        raise ValueError("no PNG signature")
    at, header, idat = 8, None, []
    while at + 8 <= len(data):
        length, kind = struct.unpack(">I4s", data[at:at + 8])
        body, crc = data[at + 8:at + 8 + length], data[at + 8 + length:at + 12 + length]
        if len(crc) != 4 or zlib.crc32(kind + body) != struct.unpack(">I", crc)[0]:
            raise ValueError(f"its {kind.decode('latin-1')} chunk is cut short or damaged")
        if kind == b"IHDR":
            header = struct.unpack(">IIBBBBB", body)
        idat += [body] if kind == b"IDAT" else []
        at += 12 + length
    if header != (width, height, 16, 0 if channels == 1 else 2, 0, 0, 0):
        raise ValueError(f"its header is {header}")
    row = width * channels * 2
    try:
        raw = np.frombuffer(zlib.decompress(b"".join(idat)), np.uint8)
    except zlib.error as exc:
        raise ValueError(f"its pixels do not inflate: {exc}") from None
    if raw.size != height * (row + 1):
        raise ValueError(f"it holds {raw.size} bytes of rows, not {height * (row + 1)}")
    rows = raw.reshape(height, row + 1)
    if not (rows[1:, 0] == 2).all() or rows[0, 0] not in (0, 2):
        raise ValueError("a row is filtered other than Up")
    # Up adds the row above, byte by byte mod 256 (above the first row: zeros).
    decoded = np.cumsum(rows[:, 1:], axis=0, dtype=np.uint8)
    return decoded.view(">u2").astype(np.uint16).reshape(height, width, channels)
# END GENERATED png16_py


def read_png16(path: Path, manifest: Manifest) -> np.ndarray:
    """A unorm16 atlas: the 16-bit grey or RGB PNG the export writes, decoded by
    caustics' own decoder (above), as (height, width, channels) uint16."""
    width, height = manifest.atlas_size
    try:
        return decode_png(path.read_bytes(), width, height, manifest.channels)
    except ValueError as exc:
        raise ExampleError(f"{path} is not a {width}x{height} 16-bit PNG of "
                           f"{manifest.channels} channels ({exc}): {REDO}") from None


def read_layer(path: Path, manifest: Manifest) -> np.ndarray:
    """One frame's atlas as uploaded: uint16 samples (unorm16) or half floats."""
    if manifest.encoding == "unorm16":
        return read_png16(path, manifest)
    width, height = manifest.atlas_size
    layer = np.fromfile(path, dtype="<f2").reshape(height, width, manifest.channels)
    if not np.isfinite(layer).all():
        raise ExampleError(f"{path} holds values that are not finite: {REDO}")
    return layer


def load_export(folder: Path) -> tuple[Manifest, Files]:
    """The export in ``folder``, every part the script reads checked (see above)."""
    doc = read_manifest(folder)
    try:
        manifest = check_fields(_Fields(doc, ""))
    except _Corrupt as exc:
        raise ExampleError(f"{folder / MANIFEST} is corrupt: {exc}; {REDO}") from None
    return manifest, check_files(folder, manifest)


def check_out(path: Path) -> None:
    """``--out``: an image file name in a folder that exists."""
    if path.is_dir():
        raise ExampleError(f"--out {path} is a folder: name the image, e.g. "
                           f"--out {path / 'floor.png'}")
    if not path.parent.is_dir():
        raise ExampleError(f"--out {path}: its folder {path.parent} does not exist; create "
                           "it first")


# --- Drawing -------------------------------------------------------------------------


class Floor:
    """The export on the GPU: the atlas frames as layers (16-bit unsigned normalised
    or half floats, mipmapped), the table, each slot's scale and each variant's mean
    per frame, and the two programs."""

    def __init__(self, ctx: moderngl.Context, manifest: Manifest, files: Files, seed: int,
                 exposure: float) -> None:
        self.ctx, self.manifest = ctx, manifest
        width, height = manifest.atlas_size
        channels, frames = manifest.channels, len(files.atlases)
        px = manifest.tile_pixels
        unorm = manifest.encoding == "unorm16"
        self.atlas = ctx.texture_array((width, height, frames), channels,
                                       dtype="nu2" if unorm else "f2")
        means = np.zeros((frames, len(manifest.variants), 3), dtype=np.float32)
        scales = np.array(manifest.scales, dtype=np.float32)  # (frames, variants)
        unit = 1 / UNORM16 if unorm else 1.0   # the value a stored unit stands for
        for frame, path in enumerate(files.atlases):
            layer = read_layer(path, manifest)
            self.atlas.write(layer.tobytes(), viewport=(0, 0, frame, width, height, 1))
            for k, v in enumerate(manifest.variants):  # each map's light over its own cell
                (x, y), (w, h) = v.slot, v.size
                total = layer[y:y + h, x:x + w].reshape(h * w, channels).sum(0, dtype="f8")
                means[frame, k, :channels] = total * unit * scales[frame, k] / px**2
            del layer
        self.atlas.build_mipmaps()
        self.atlas.filter = moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR
        table = files.table
        self.table = ctx.texture((table.shape[1], table.shape[0]), 4, table.tobytes(),
                                 dtype="i4")
        self.means = ctx.texture((means.shape[1], frames), 3, means.tobytes(), dtype="f4")
        self.scales = ctx.texture((scales.shape[1], frames), 1, scales.tobytes(), dtype="f4")
        self.programs = {}
        for filtered in (False, True):
            defines = "#define FILTERED\n" if filtered else ""
            try:
                prog = ctx.program(vertex_shader=VERTEX, fragment_shader="#version 330\n"
                                   + defines + files.source)
            except moderngl.Error as exc:
                raise ExampleError(f"{files.library} with {FRAGMENT} does not compile "
                                   f"({_first_error(exc)}): {REDO}") from None
            for name, value in {"caustics_atlas": 0, "caustics_table": 1,
                                "caustics_means": 2, "caustics_scales": 3,
                                "caustics_seed": seed,
                                "caustics_frames": frames,
                                "caustics_loop_seconds": manifest.loop_seconds,
                                "u_exposure": exposure}.items():
                if name in prog:
                    prog[name].value = value
            self.programs[filtered] = prog

    def draw(self, first: tuple[int, int], screen: tuple[int, int], scale: float,
             cells: tuple[int, int], lit: tuple[int, int, int, int], time: float,
             filtered: bool) -> np.ndarray:
        """The view (see the module docstring) as uint8 (height, width, channels),
        row 0 at the top.  ``first`` = (col0, row0), ``cells`` = (cols, rows) drawn,
        ``lit`` = caustics_cells (columns [x, z), rows [y, w))."""
        width, height = screen
        prog = self.programs[filtered]
        for name, value in {"u_first_cell": first, "u_height": height, "u_time": float(time),
                            "u_scale": float(scale), "u_floor": cells,
                            "caustics_cells": lit}.items():
            if name in prog:
                prog[name].value = value
        target = self.ctx.renderbuffer((width, height), 4)
        fbo = self.ctx.framebuffer(color_attachments=[target])
        fbo.use()
        self.ctx.viewport = (0, 0, width, height)
        for unit, texture in enumerate((self.atlas, self.table, self.means, self.scales)):
            texture.use(location=unit)
        vao = self.ctx.vertex_array(prog, [])
        vao.render(moderngl.TRIANGLES, vertices=3)
        pixels = np.frombuffer(fbo.read(components=4), dtype=np.uint8)
        for obj in (vao, fbo, target):
            obj.release()
        image = pixels.reshape(height, width, 4)[::-1]       # GL's row 0 is the bottom
        return np.ascontiguousarray(image[..., :1] if self.manifest.channels == 1
                                    else image[..., :3])


def _first_error(exc: Exception) -> str:
    """The first line of a GL error's log that names an error (else its first line)."""
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    errors = [line for line in lines if "error" in line.lower() and "failed" not in line.lower()]
    return (errors or lines or ["no log"])[0]


def create_context() -> moderngl.Context:
    """A headless OpenGL 3.3 context: EGL (no display needed), else the platform's."""
    try:
        return moderngl.create_standalone_context(backend="egl", require=330)
    except Exception:  # noqa: BLE001 - any failure: try the platform's default
        try:
            return moderngl.create_standalone_context(require=330)
        except Exception as exc:  # noqa: BLE001 - whatever the platform raises
            raise RunError(f"no OpenGL 3.3 context ({_first_error(exc)}): install an EGL "
                           "or OSMesa driver, or run with a display") from None


def write_image(path: Path, image: np.ndarray) -> None:
    """``image`` (uint8, (h, w, 1 or 3)) as PNG (Pillow), or PGM/PPM without it;
    written under a temporary name and renamed, so a failed run leaves no file."""
    partial = path.with_name(f".{path.name}.partial")
    try:
        try:
            from PIL import Image
        except ImportError:
            height, width, channels = image.shape
            magic = b"P5" if channels == 1 else b"P6"
            partial.write_bytes(magic + f"\n{width} {height}\n255\n".encode() + image.tobytes())
        else:
            Image.fromarray(image[..., 0] if image.shape[2] == 1 else image).save(
                partial, format="PNG")
        os.replace(partial, path)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            partial.unlink(missing_ok=True)
        if isinstance(exc, OSError):
            raise RunError(f"cannot write {path} ({exc.strerror or exc}): check --out and "
                           "the disk") from None
        raise


def _number(value: float, what: str, positive: bool = False) -> float:
    """--time or --exposure: a finite number a float uniform holds (and > 0 if
    ``positive``)."""
    if not (math.isfinite(value) and abs(value) <= FLOAT_MAX and (value > 0 or not positive)):
        raise ExampleError(f"{what} {value} must be a {'positive ' if positive else ''}"
                           "finite number")
    return value


def main(argv: list[str] | None = None) -> int:
    """Parse the command line, check the folder, draw, write the image; one line and
    exit 2 on bad input, 1 on a failed run."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("folder", nargs="?", default=str(Path(__file__).resolve().parent),
                        help="the tiles export (default: this script's folder)")
    parser.add_argument("--seed", type=int, default=0, help="tiling seed, 0 to 2^32-1")
    parser.add_argument("--row0", type=int, default=0)
    parser.add_argument("--col0", type=int, default=0)
    parser.add_argument("--rows", type=int, default=3, help="exact view: rows of cells")
    parser.add_argument("--cols", type=int, default=4, help="exact view: columns of cells")
    parser.add_argument("--time", type=float, default=0.0, help="seconds into the loop")
    parser.add_argument("--floor", help="WxH cells: draw a whole floor into --screen")
    parser.add_argument("--screen", default="1024x1024", help="WxH pixels, with --floor")
    parser.add_argument("--out", default="floor.png", help="the image written")
    parser.add_argument("--exposure", type=float, default=None,
                        help=f"gray = irradiance x this (default: {EXPOSURE_PEAKS:g} / the "
                        "loop's peak)")
    args = parser.parse_args(argv)
    try:
        if not 0 <= args.seed < 2**32:
            raise ExampleError(f"--seed {args.seed} must be within 0 to 2^32-1")
        _number(args.time, "--time")
        if args.exposure is not None:
            _number(args.exposure, "--exposure", positive=True)
        out = Path(args.out)
        check_out(out)
        folder = Path(args.folder)
        manifest, files = load_export(folder)
        px = manifest.tile_pixels
        if args.floor is None:
            cols, rows = args.cols, args.rows
            if min(cols, rows) < 1 or max(cols, rows) * px > MAX_SIDE:
                raise ExampleError(f"--rows {rows} --cols {cols} must be 1 to "
                                   f"{MAX_SIDE // px} (the image is {px} pixels a cell)")
            screen, scale = (cols * px, rows * px), 1.0
            lit = (-DOMAIN, -DOMAIN, DOMAIN, DOMAIN)
        else:
            cols, rows = _size(args.floor, "--floor")
            screen = _size(args.screen, "--screen")
            if max(screen) > MAX_SIDE:
                raise ExampleError(f"--screen {args.screen} must be at most {MAX_SIDE} a side")
            scale = max(cols * px / screen[0], rows * px / screen[1])
            lit = (args.col0, args.row0, args.col0 + cols, args.row0 + rows)
        for start, count, what in ((args.row0, rows, "--row0"), (args.col0, cols, "--col0")):
            if start < -DOMAIN or start + count > DOMAIN:
                raise ExampleError(f"{what} {start} with {count} cells leaves the tiling's "
                                   f"domain of +-2^24 cells")
        exposure = _number(EXPOSURE_PEAKS / manifest.peak if args.exposure is None
                           else args.exposure,
                           f"--exposure (default {EXPOSURE_PEAKS:g} / atlas.peak)", positive=True)
        try:
            floor = Floor(create_context(), manifest, files, args.seed, exposure)
            image = floor.draw((args.col0, args.row0), screen, scale, (cols, rows), lit,
                               args.time, filtered=args.floor is not None)
        except moderngl.Error as exc:
            raise RunError(f"the GL driver failed ({_first_error(exc)}): try a smaller "
                           "view or another driver") from None
        write_image(out, image)
    except ExampleError as exc:
        print(f"example_floor.py: {exc}", file=sys.stderr)
        return 2
    except RunError as exc:
        print(f"example_floor.py: {exc}", file=sys.stderr)
        return 1
    print(f"{args.out}: {screen[0]}x{screen[1]} pixels, {cols}x{rows} cells, "
          f"{scale:g} map pixels a pixel")
    return 0


if __name__ == "__main__":
    sys.exit(main())
