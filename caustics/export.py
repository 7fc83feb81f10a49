"""``caustics export tiles``: a bake's tile set as per-frame atlases for a renderer.

A renderer that holds the atlases and ``tiles.json`` (the folder format is
:mod:`caustics.formats.tiles`') looks up each floor cell's tile variant at
render time and overlap-adds the maps of the cell and its neighbours, so the
export depends on the bake alone (variants x frames), never on a floor's size.
No GL is needed.

Memory: frames are made one at a time, so a run holds one frame's caustic
atlas (with its PNG encoding) and water atlases, plus every variant's surface
spectra (variants x kept harmonics x (N+1)^2 x 48 bytes, independent of the
frame count: about 0.5 GB for the default bake).  Every map is read twice:
once for the PNG scale (the largest value of the whole loop, so that one scale
serves every frame) and once for its frame's atlas.

Beside the atlases it writes what a renderer needs to start: caustics_table
(:func:`caustics.mapping.table`) raw, the GLSL library, and two examples from
``caustics/examples`` (a moderngl script and a WebGL 2 page) that draw a floor
from the folder.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import formats, limits, shaders
from .bake_dir import Bake, check_frames, check_maps
from .errors import CausticsError
from .formats import tiles as tiles_format
from .formats.bake import MapRecord
from .progress import ProgressFn
from .surface import SurfaceSynthesizer
from .water import FIRST_ORDER, FieldSpectrum, harmonics_bound

EXAMPLES_DIR = Path(__file__).resolve().parent / "examples"
SLOT_ALIGN = 8               # pixels: slot sides are multiples of this (see SLOT_WHY)
GUTTER_PX = 8                # zero pixels at least right of and below every map
MAX_SIDE = limits.GL_MAX_SIDE  # pixels: the largest texture side GPUs take


@dataclass(frozen=True)
class Grid:
    """``count`` square slots of ``slot`` pixels, ``columns`` across, filled row by
    row (slot k at column k % columns, row k // columns), row 0 north."""

    count: int
    slot: int
    columns: int

    @property
    def rows(self) -> int:
        """Rows of slots."""
        return -(-self.count // self.columns)

    @property
    def size(self) -> tuple[int, int]:
        """The atlas's (width, height) in pixels."""
        return self.columns * self.slot, self.rows * self.slot

    def origin(self, k: int) -> tuple[int, int]:
        """Slot ``k``'s top-left pixel (x = column, y = row)."""
        return (k % self.columns) * self.slot, (k // self.columns) * self.slot

    def place(self, images: Sequence[np.ndarray], dtype: type) -> np.ndarray:
        """The atlas of ``images`` (one per slot, (rows, cols[, C]), each at its slot's
        top-left), zeros elsewhere."""
        width, height = self.size
        atlas = np.zeros((height, width) + images[0].shape[2:], dtype=dtype)
        for k, image in enumerate(images):
            x, y = self.origin(k)
            atlas[y: y + image.shape[0], x: x + image.shape[1]] = image
        return atlas

    def to_json(self) -> dict:
        """The layout, for tiles.json."""
        return {"slot_px": self.slot, "columns": self.columns, "rows": self.rows,
                "size_px": list(self.size)}


def layout(count: int, side: int, what: str, fix: str) -> Grid:
    """The near-square grid of ``count`` slots of ``side`` pixels (as few columns as
    rows or one more); CausticsError if a side would exceed :data:`MAX_SIDE`."""
    grid = Grid(count, side, math.ceil(math.sqrt(count)))
    width, height = grid.size
    if max(width, height) > MAX_SIDE:
        raise CausticsError(f"the {what} atlas would be {width}x{height} pixels, more than "
                            f"the {MAX_SIDE} pixels a side GPUs take: {fix}")
    return grid


def slot_side(records: Sequence[MapRecord]) -> int:
    """The caustic slot side: the largest map side plus :data:`GUTTER_PX`, rounded up
    to a multiple of :data:`SLOT_ALIGN` (the reasons: formats.tiles.SLOT_WHY)."""
    largest = max(max(r.pixels) for r in records)
    return -(-(largest + GUTTER_PX) // SLOT_ALIGN) * SLOT_ALIGN


def placements(bake: Bake) -> list[MapRecord]:
    """Frame 0's record of every variant, in variant order, after checking that each
    variant's map keeps its size, offset and margin over the loop (a bake fixes them
    per variant from a bound over all time), so tiles.json states them once."""
    first = []
    for variant in bake.params.tiles:
        record = bake.records[variant, 0]
        for frame in range(1, bake.frames):
            other = bake.records[variant, frame]
            if (other.pixels, other.offset_px, other.margin_px, other.rect) != \
                    (record.pixels, record.offset_px, record.margin_px, record.rect):
                raise CausticsError(f"{bake.path}: the map of tile variant {variant} covers "
                                    f"another rectangle in frame {frame} than in frame 0, "
                                    "which caustics bake never does: bake it again with "
                                    f"caustics bake --out {bake.path} --force")
        first.append(record)
    return first


def reach_cells(records: Sequence[MapRecord], tile_px: int) -> int:
    """How many cells beyond its own any map reaches, on any side."""
    reach = 0
    for r in records:
        (ox, oy), (w, h) = r.offset_px, r.pixels
        beyond = (-ox, -oy, ox + w - tile_px, oy + h - tile_px)
        reach = max(reach, *(-(-max(b, 0) // tile_px) for b in beyond))
    return reach


def memory_estimate(bake: Bake, caustic: Grid, water: Grid) -> int:
    """Peak bytes of one frame of the export: the caustic atlas with its PNG
    quantisation and encoding (about 40 bytes a pixel and channel), the water
    atlases and normals (about 150 bytes a sample), and every variant's spectra."""
    surface = bake.params.rendered_surface
    width, height = caustic.size
    samples = water.size[0] * water.size[1]
    spectra = (len(bake.params.tiles) * 48 * harmonics_bound(surface.water, surface.geometry)
               * (surface.tile_res + 1) ** 2)
    return (40 * width * height * bake.params.channels + 150 * samples + spectra
            + surface.memory_estimate())


def loop_peak(bake: Bake, progress: ProgressFn | None = None) -> float:
    """The largest irradiance of any map of any frame of the bake (each map's
    checksum verified on the way), or 1 for an all-black bake."""
    peak, count = 0.0, len(bake.records)
    for k, (variant, frame) in enumerate(sorted(bake.records)):
        peak = max(peak, float(bake.read(variant, frame).max()))
        if progress:
            progress(k + 1, count, "tiles: loop peak")
    return peak if peak > 0 else 1.0


def _spectra(bake: Bake, progress: ProgressFn | None) -> list[FieldSpectrum]:
    """Every variant's surface spectra, of the water the bake refracted."""
    synth = SurfaceSynthesizer(bake.params.rendered_surface)
    spectra = []
    for k, variant in enumerate(bake.params.tiles):
        spectra.append(synth.spectrum(variant))
        if progress:
            progress(k + 1, len(bake.params.tiles), "tiles: surface spectra")
    return spectra


@dataclass(frozen=True)
class _Plan:
    """What every frame of an export shares."""

    caustic: Grid
    water: Grid
    spectra: list[FieldSpectrum]
    scale: float
    bits: int


def _write_frame(out: Path, bake: Bake, frame: int, plan: _Plan) -> dict:
    """One frame's caustic and water atlases; its tiles.json entry."""
    maps = [bake.read(v, frame) for v in bake.params.tiles]
    names = tiles_format.write_atlas(out, frame, plan.caustic.place(maps, np.float32),
                                     bake.channels, bake.params_hash, plan.scale, plan.bits)
    water = [s.frame(frame) for s in plan.spectra]
    atlases = {q: plan.water.place([w[q] for w in water], np.float64) for q in FIRST_ORDER}
    names.update(tiles_format.write_water(out, frame, atlases))
    loop = bake.params.surface.water.loop_seconds
    return {"frame": frame, "time_s": frame * loop / bake.frames, **names}


def export_tiles(bake: Bake, out: str | Path, frames: list[int] | None = None,
                 png_bits: int = 16, progress: ProgressFn | None = None) -> dict:
    """Write the tiles folder of ``bake`` for ``frames`` (None = all) into ``out``.

    Everything is checked before the first file is written (the selection, the
    folder, every map's header and checksum, the atlas sizes, the memory); the
    folder is built beside ``out`` and switched in whole, ``tiles.json`` last.
    Returns the manifest (also written).
    """
    frames = check_frames(list(range(bake.frames)) if frames is None else list(frames),
                          bake.frames)
    if png_bits not in (8, 16) or isinstance(png_bits, bool):
        raise CausticsError(f"PNG bits {png_bits!r} must be 8 or 16")
    out = formats.check_out(out, formats.TILES, bake.path)
    check_maps(bake, bake.params.tiles, list(range(bake.frames)))
    records = placements(bake)
    n = bake.params.surface.tile_res
    caustic = layout(len(records), slot_side(records), "caustic",
                     "bake with a lower --map-res, or fewer tile variants (--corners)")
    water = layout(len(records), n + 1, "water", "bake with a lower --tile-res")
    limits.check_memory(f"a tile export of {caustic.size[0]}x{caustic.size[1]} atlas pixels",
                        memory_estimate(bake, caustic, water),
                        "bake with a lower --map-res or --tile-res")
    scale = loop_peak(bake, progress)
    plan = _Plan(caustic, water, _spectra(bake, progress), scale, png_bits)
    with formats.building(out, formats.TILES, (bake.path,)) as staging:
        entries = []
        for k, frame in enumerate(frames):
            entries.append(_write_frame(staging, bake, frame, plan))
            if progress:
                progress(k + 1, len(frames), "tiles: frames")
        body = _manifest(bake, records, plan, entries)
        body["mapping"] = _write_mapping(staging, body)
        tiles_format.write_tiles_manifest(staging, body)
    return {"kind": formats.TILES.name, "version": formats.TILES.version, **body}


def _write_mapping(out: Path, body: dict) -> dict | None:
    """caustics_table, the mapping library and the examples, if the render-time mapping
    reads this tile set (else None: tiles.json's ``mapping`` is null)."""
    from .mapping import LIBRARY, table  # imports moderngl, which a plain export never uses

    try:
        values = table(body)
    except CausticsError:
        return None
    missing = [n for n in tiles_format.EXAMPLE_NAMES if not (EXAMPLES_DIR / n).is_file()]
    if missing:
        raise CausticsError(f"{', '.join(missing)} missing from {EXAMPLES_DIR}: reinstall caustics")
    examples = {name: (EXAMPLES_DIR / name).read_bytes() for name in tiles_format.EXAMPLE_NAMES}
    library = (shaders.glsl_dir() / LIBRARY).read_bytes()
    return tiles_format.write_mapping(out, values, library, examples)


def lookup_body(bake: Bake, records: Sequence[MapRecord], caustic: Grid,
                packed: Sequence[int]) -> dict:
    """The part of tiles.json that :func:`caustics.mapping.table` reads, for an atlas
    of the ``packed`` variants (slot k holds ``packed[k]``'s map; every other
    variant of ``records`` has no map, size 0)."""
    table, slot = bake.variants.variants, {v: k for k, v in enumerate(packed)}
    return {
        "tile_pixels": bake.params.map_res, "channels": list(bake.channels),
        "reach_cells": reach_cells(records, bake.params.map_res),
        "corner_scheme": bake.params.surface.corners,
        "corner_keys": [list(c) for c in bake.manifest.corners],
        "variants": [{"id": r.variant, "tile": table[r.variant][0],
                      "corners": list(table[r.variant][1:]),
                      "slot_px": list(caustic.origin(slot[r.variant]))
                      if r.variant in slot else [0, 0],
                      "map_px": list(r.pixels) if r.variant in slot else [0, 0],
                      "offset_px": list(r.offset_px)} for r in records]}


def packed_tiles(bake: Bake, used: Sequence[int]) -> tuple[Grid, list[int], dict]:
    """The atlas layout of the ``used`` variants' maps alone, the variant of each
    slot, and the atlas's :func:`lookup_body` (the pool's per-frame atlas)."""
    records = placements(bake)
    chosen = [r for r in records if r.variant in set(used)]
    caustic = layout(len(chosen), slot_side(chosen), "caustic", "use a smaller --size, "
                     "or bake with a lower --map-res")
    packed = [r.variant for r in chosen]
    return caustic, packed, lookup_body(bake, records, caustic, packed)


def _lookup(bake: Bake, records: Sequence[MapRecord], plan: _Plan) -> dict:
    """:func:`lookup_body` of every variant, each entry with its water slot, margin
    and rectangle too."""
    body = lookup_body(bake, records, plan.caustic, [r.variant for r in records])
    body["variants"] = [{**entry, "water_slot_px": list(plan.water.origin(k)),
                         "margin_px": r.margin_px, "rect": list(r.rect)}
                        for k, (entry, r) in enumerate(zip(body["variants"], records,
                                                           strict=True))]
    return body


def _manifest(bake: Bake, records: Sequence[MapRecord], plan: _Plan,
              entries: list[dict]) -> dict:
    """tiles.json's body: conventions, sizes, layouts, variants, frames, the bake."""
    params = bake.params
    levels = tiles_format.png_levels(plan.bits)
    return {
        "conventions": tiles_format.CONVENTIONS,
        "tile_size": params.surface.tile_size, "pixel_size": params.pixel_size,
        "tile_res": params.surface.tile_res,
        "atlas": {**plan.caustic.to_json(), "gutter_px": GUTTER_PX, "align_px": SLOT_ALIGN,
                  "why": tiles_format.SLOT_WHY, "exr": "float32 irradiance, the maps' values",
                  "png": {"bits": plan.bits, "scale": plan.scale, "levels": levels,
                          "decode": f"irradiance = value / {levels} * scale (linear, "
                                    "scale = the largest irradiance of the whole loop)"}},
        "water": {**plan.water.to_json(), "height": "channel height: metres above the still "
                  "water", "normal": "channels X, Y, Z: the unit normal, world frame"},
        **_lookup(bake, records, plan),
        "loop_frames": bake.frames, "loop_seconds": params.surface.water.loop_seconds,
        "frames": entries, "bake": bake.describe(),
    }


def water_spectra(bake: Bake, progress: ProgressFn | None = None) -> list[FieldSpectrum]:
    """Every variant's surface spectra, in variant order, of the water ``bake``
    refracted (its height and normal atlases' source; also the ocean render's)."""
    return _spectra(bake, progress)
