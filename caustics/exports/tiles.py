"""``caustics export tiles``: a bake's tile set as per-frame atlases for a renderer.

A renderer that holds the atlases and ``tiles.json`` (the folder format is
:mod:`caustics.formats.tiles`') looks up each floor cell's tile variant at
render time and overlap-adds the maps of the cell and its neighbours, so the
export depends on the bake alone (variants x frames), never on a floor's size.
No GL is needed.

The default encoding, unorm16, writes each frame's caustic atlas as one 16-bit PNG,
linear with one scale per slot (0.012 % relative L1 against the float32 maps on
the default bake), and the water atlases as half floats: a fifth of the float
form's bytes, which ``encoding="float"`` (``--encoding float``) still writes
(float32 EXR, preview PNG and raw half floats of the atlas; float32 water).

Memory: frames are made one at a time, so a run holds one frame's caustic
atlas (with its PNG encoding) and water atlases, plus every variant's surface
spectra (variants x kept harmonics x (N+1)^2 x 48 bytes, independent of the
frame count: about 0.5 GB for the default bake).  Every map is read twice:
once for the PNG scale (the largest value of the whole loop, so that one scale
serves every frame) and once for its frame's atlas.

Beside the atlases it writes what a renderer needs to start: caustics_table
(:func:`caustics.formats.lookup.table`) raw, the GLSL library, and two examples from
``caustics/exports/examples`` (a moderngl script and a WebGL 2 page) that draw a floor
from the folder.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from caustics import formats
from caustics.core import limits
from caustics.core.errors import CausticsError
from caustics.core.frames import select_frames
from caustics.core.progress import ProgressFn
from caustics.exports import ports
from caustics.formats import tiles as tiles_format
from caustics.formats import unorm16
from caustics.formats.bake import Bake, MapRecord, check_maps
from caustics.formats.lookup import table
from caustics.formats.tiles import (
    LIBRARY,
    TILES,
    CausticAtlas,
    MappingFiles,
    PngScale,
    TilesFrame,
    TilesManifest,
    TilesVariant,
    WaterAtlas,
)
from caustics.gl import sources
from caustics.mapping.atlas import (
    GUTTER_PX,
    SLOT_ALIGN,
    Grid,
    layout,
    lookup_body,
    lookup_variant,
    placements,
    slot_side,
)
from caustics.model.params import water_spectra
from caustics.water.kernel import FieldSpectrum
from caustics.water.waves import FIRST_ORDER, harmonics_bound

EXAMPLES_DIR = Path(__file__).resolve().parent / "examples"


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


@dataclass(frozen=True)
class _Plan:
    """What every frame of an export shares."""

    caustic: Grid
    water: Grid
    spectra: list[FieldSpectrum]
    atlas: CausticAtlas
    variants: tuple[TilesVariant, ...]


def _write_frame(out: Path, bake: Bake, frame: int, plan: _Plan) -> TilesFrame:
    """One frame's caustic and water atlases; its tiles.json entry."""
    maps = [bake.read(v, frame) for v in bake.params.tiles]
    names = tiles_format.write_atlas(out, frame, plan.caustic.place(maps, np.float32),
                                     plan.atlas, plan.variants, bake.channels,
                                     bake.params_hash)
    water = [s.frame(frame) for s in plan.spectra]
    atlases = {q: plan.water.place([w[q] for w in water], np.float64) for q in FIRST_ORDER}
    names.update(tiles_format.write_water(out, frame, atlases,
                                          half=plan.atlas.encoding == "unorm16"))
    loop = bake.params.surface.water.loop_seconds
    return TilesFrame(frame=frame, time_s=frame * loop / bake.frames, **names)


def export_tiles(bake: Bake, out: str | Path, frames: list[int] | None = None,
                 png_bits: int | None = None, progress: ProgressFn | None = None,
                 encoding: str = tiles_format.ENCODINGS[0], force: bool = False
                 ) -> TilesManifest:
    """Write the tiles folder of ``bake`` for ``frames`` (None = all) into ``out`` in
    ``encoding`` ("unorm16" or "float"; ``png_bits``, 8 or 16 (default), is the
    float form's preview PNGs').

    Everything is checked before the first file is written (the selection, the
    folder, every map's header and checksum, the atlas sizes, the memory); the
    folder is built beside ``out`` and switched in whole, ``tiles.json`` last;
    ``force`` moves what a user added to an earlier ``out`` aside.  Returns the
    manifest (also written).
    """
    with formats.reading(bake.path):  # an input rebuilt meanwhile is refused
        return _export_tiles(bake, out, frames, png_bits, progress, encoding, force)


def _export_tiles(bake: Bake, out: str | Path, frames: list[int] | None,
                  png_bits: int | None, progress: ProgressFn | None,
                  encoding: str, force: bool) -> TilesManifest:
    frames = select_frames(frames, bake.frames)
    if encoding not in tiles_format.ENCODINGS:
        raise CausticsError(f"encoding {encoding!r} must be one of "
                            f"{', '.join(tiles_format.ENCODINGS)}")
    if png_bits is not None and encoding != "float":
        raise CausticsError("PNG bits set the float encoding's preview PNGs: add "
                            "--encoding float, or leave --png-bits out")
    png_bits = 16 if png_bits is None else png_bits
    if png_bits not in (8, 16) or isinstance(png_bits, bool):
        raise CausticsError(f"PNG bits {png_bits!r} must be 8 or 16")
    out = formats.check_out(out, TILES, bake.path, force=force)
    check_maps(bake, bake.params.tiles, list(range(bake.frames)))
    records = placements(bake)
    n = bake.params.surface.tile_res
    caustic = layout(len(records), slot_side(records), "caustic",
                     "bake with a lower --map-res, or fewer tile variants (--corners)")
    water = layout(len(records), n + 1, "water", "bake with a lower --tile-res")
    limits.check_memory(f"a tile export of {caustic.size[0]}x{caustic.size[1]} atlas pixels",
                        memory_estimate(bake, caustic, water),
                        "bake with a lower --map-res or --tile-res")
    peak = loop_peak(bake, progress)
    atlas = _atlas(caustic, encoding, peak, png_bits)
    variants = _variants(bake, records, caustic, water)
    plan = _Plan(caustic, water, water_spectra(bake.params, progress), atlas, variants)
    with formats.building(out, TILES, (bake.path,), force=force) as staging:
        entries = []
        for k, frame in enumerate(frames):
            entries.append(_write_frame(staging, bake, frame, plan))
            if progress:
                progress(k + 1, len(frames), "tiles: frames")
        manifest = _manifest(bake, records, plan, entries)
        manifest = replace(manifest, mapping=_write_mapping(staging, manifest))
        formats.write_typed(staging, TILES, manifest)
    return manifest


def _write_mapping(out: Path, manifest: TilesManifest) -> MappingFiles | None:
    """caustics_table, the mapping library and the examples, if the render-time mapping
    reads this tile set (else None: tiles.json's ``mapping`` is null)."""
    try:
        values = table(manifest.lookup())
    except CausticsError:
        return None
    missing = [n for n in tiles_format.EXAMPLE_NAMES if not (EXAMPLES_DIR / n).is_file()]
    if missing:
        raise CausticsError(f"{', '.join(missing)} missing from {EXAMPLES_DIR}: reinstall caustics")
    examples = {name: (EXAMPLES_DIR / name).read_bytes() for name in tiles_format.EXAMPLE_NAMES}
    library = sources.standalone(LIBRARY).encode()
    return tiles_format.write_mapping(out, values, library, examples, ports.shipped())


def _atlas(caustic: Grid, encoding: str, peak: float, bits: int) -> CausticAtlas:
    """tiles.json's ``atlas``: the layout, the encoding and how to decode it."""
    if encoding == "unorm16":
        decode = (f"irradiance = value / {unorm16.UNORM16} * the frame's scales[variant] "
                  "(16-bit PNG, linear within each slot; the scale is the map's largest value)")
        exr, scale = None, None
    else:
        levels = tiles_format.png_levels(bits)
        decode = "irradiance = the half float (atlas .f16) or float32 (atlas_exr) value"
        exr = "float32 irradiance, the maps' values"
        scale = PngScale(bits, peak, levels, f"irradiance = value / {levels} * scale (linear, "
                         "scale = the largest irradiance of the whole loop)")
    return CausticAtlas(caustic.slot, caustic.columns, caustic.rows, caustic.size, GUTTER_PX,
                        SLOT_ALIGN, tiles_format.SLOT_WHY, encoding, decode, peak, exr, scale)


def _variants(bake: Bake, records: Sequence[MapRecord], caustic: Grid,
              water: Grid) -> tuple[TilesVariant, ...]:
    """tiles.json's ``variants``: each one's slots in the atlases, offset and margin."""
    order = [r.variant for r in records]
    return tuple(lookup_variant(bake, r, caustic, order, TilesVariant,
                                water_slot_px=water.origin(k), margin_px=r.margin_px,
                                rect=r.rect)
                 for k, r in enumerate(records))


def _manifest(bake: Bake, records: Sequence[MapRecord], plan: _Plan,
              entries: list[TilesFrame]) -> TilesManifest:
    """tiles.json's body: conventions, sizes, layouts, variants, frames, the bake (the
    mapping's files are added once written)."""
    params = bake.params
    caustic, water = plan.caustic, plan.water
    lookup = lookup_body(bake, records, caustic, [r.variant for r in records])
    pixels = "half" if plan.atlas.encoding == "unorm16" else "float"
    return TilesManifest(
        conventions=tiles_format.CONVENTIONS,
        tile_size=params.surface.tile_size, pixel_size=params.pixel_size,
        tile_res=params.surface.tile_res,
        atlas=plan.atlas,
        water=WaterAtlas(water.slot, water.columns, water.rows, water.size,
                         "channel height: metres above the still water",
                         "channels X, Y, Z: the unit normal, world frame", pixels),
        tile_pixels=lookup.tile_pixels, channels=lookup.channels,
        reach_cells=lookup.reach_cells, corner_scheme=lookup.corner_scheme,
        corner_keys=lookup.corner_keys, variants=plan.variants,
        loop_frames=bake.frames, loop_seconds=params.surface.water.loop_seconds,
        frames=tuple(entries), bake=bake.describe(), mapping=None)
