"""``caustics export tiles``: a bake's tile set as atlases for a renderer.

A renderer that holds the atlases and ``tiles.json`` (the folder format is
:mod:`caustics.formats.tiles`') looks up each floor cell's tile variant at
render time and overlap-adds the maps of the cell and its neighbours, so the
export depends on the bake alone (variants x frames), never on a floor's size.
No GL is needed.

The default encoding, compressed, fits the loop in a GPU-memory budget
(:mod:`caustics.exports.budget`, 64 MiB by default): the maps at the largest
resolution that fits, one scale per slot and frame, the square root of
irradiance over it in BC4 and EAC R11 blocks (:mod:`caustics.formats.blocks`)
with 4 mip levels, every frame a layer of one KTX2 file per codec (and the BC4
set as DDS); it predicts its error on frame 0 and tiles.json records the
choice.  ``--budget full`` writes the bake's own set, unorm16: each frame's
caustic atlas as one 16-bit PNG, linear with one scale per slot (0.012 %
relative L1 against the float32 maps on the default bake), and the water
atlases as half floats: a fifth of the float form's bytes, which
``encoding="float"`` (``--encoding float``) still writes (float32 EXR, preview
PNG and raw half floats of the atlas; float32 water).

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
from caustics.exports import budget as budgets
from caustics.exports import ports
from caustics.formats import blocks, dds, ktx2, tiles_sets, unorm16
from caustics.formats import tiles as tiles_format
from caustics.formats.bake import Bake, MapRecord, check_maps
from caustics.formats.lookup import Lookup, table
from caustics.formats.tiles import (
    LIBRARY,
    TILES,
    AtlasSet,
    Budget,
    CausticAtlas,
    MappingFiles,
    PngScale,
    TilesFrame,
    TilesManifest,
    TilesVariant,
    WaterAtlas,
)
from caustics.gl import sources
from caustics.mapping import resample
from caustics.mapping.atlas import (
    GUTTER_PX,
    SLOT_ALIGN,
    Grid,
    layout,
    lookup_body,
    lookup_variant,
    means,
    placements,
    slot_side,
)
from caustics.model.params import water_spectra
from caustics.water.kernel import FieldSpectrum
from caustics.water.waves import FIRST_ORDER, harmonics_bound

EXAMPLES_DIR = Path(__file__).resolve().parent / "examples"
ZSTD_LEVEL = 9   # KTX2 supercompression: within 2 % of level 19's bytes, many times faster


def memory_estimate(bake: Bake, caustic: Grid, water: Grid | None,
                    choice: budgets.Choice | None = None) -> int:
    """Peak bytes of one frame of the export: the caustic atlas with its PNG
    quantisation and encoding (about 40 bytes a pixel and channel), the water
    atlases and normals (about 150 bytes a sample), and every variant's spectra;
    a compressed export holds its two codecs' blocks of the loop (twice, while the
    files are made) and no water."""
    width, height = caustic.size
    if choice is not None:
        return 40 * width * height + 4 * choice.gpu_bytes
    surface = bake.params.rendered_surface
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
    """What every frame of an export shares (``water`` and ``spectra`` None for the
    compressed encoding, ``choice`` its budget's)."""

    caustic: Grid
    water: Grid | None
    spectra: list[FieldSpectrum] | None
    atlas: CausticAtlas
    variants: tuple[TilesVariant, ...]
    lookup: Lookup                   # the atlas as the mapping reads it
    choice: budgets.Choice | None = None


def _frame_means(plan: _Plan, atlas: np.ndarray) -> tuple[tuple[float, ...], ...]:
    """tiles.json's ``means`` of a frame's float atlas: each variant's light over its
    own cell (by id; one value a channel)."""
    channels = len(plan.lookup.channels)
    return tuple(tuple(float(x) for x in row[:channels])
                 for row in means(plan.lookup, [atlas])[0])


def _write_frame(out: Path, bake: Bake, frame: int, plan: _Plan) -> TilesFrame:
    """One frame's caustic and water atlases (unorm16 or float); its tiles.json entry."""
    maps = [bake.read(v, frame) for v in bake.params.tiles]
    atlas = plan.caustic.place(maps, np.float32)
    names = tiles_format.write_atlas(out, frame, atlas, plan.atlas, plan.variants,
                                     bake.channels, bake.params_hash)
    water = [s.frame(frame) for s in plan.spectra]
    atlases = {q: plan.water.place([w[q] for w in water], np.float64) for q in FIRST_ORDER}
    names.update(tiles_format.write_water(out, frame, atlases,
                                          half=plan.atlas.encoding == "unorm16"))
    loop = bake.params.surface.water.loop_seconds
    return TilesFrame(frame=frame, time_s=frame * loop / bake.frames,
                      means=_frame_means(plan, atlas), **names)


def export_tiles(bake: Bake, out: str | Path, frames: list[int] | None = None,
                 png_bits: int | None = None, progress: ProgressFn | None = None,
                 encoding: str | None = None, force: bool = False,
                 budget: str | None = None) -> TilesManifest:
    """Write the tiles folder of ``bake`` for ``frames`` (None = all) into ``out`` in
    ``encoding`` ("compressed", "unorm16" or "float"; None: compressed, or unorm16
    with ``budget`` "full" or for an RGB bake) within ``budget`` (the compressed encoding's, as
    :func:`caustics.exports.budget.parse_budget` reads it; None: 64 MiB; "full":
    the bake's resolution); ``png_bits``, 8 or 16 (default), is the float form's
    preview PNGs'.

    Everything is checked before the first file is written (the selection, the
    folder, every map's header and checksum, the atlas sizes, the budget, the
    memory); the folder is built beside ``out`` and switched in whole,
    ``tiles.json`` last; ``force`` moves what a user added to an earlier ``out``
    aside.  Returns the manifest (also written).
    """
    with formats.reading(bake.path):  # an input rebuilt meanwhile is refused
        return _export_tiles(bake, out, frames, png_bits, progress, encoding, force, budget)


def _encoding(encoding: str | None, budget: str | None, mono: bool) -> tuple[str, int | None]:
    """The encoding and the budget's bytes (None: the bake's resolution); an RGB bake
    given neither is exported unorm16 (the compressed sets hold one channel)."""
    size = budgets.parse_budget(budget if budget is not None else budgets.DEFAULT_BUDGET)
    if encoding is None:
        compressed = size is not None and (mono or budget is not None)
        encoding = tiles_format.ENCODINGS[0] if compressed else "unorm16"
    if encoding not in tiles_format.ENCODINGS:
        raise CausticsError(f"encoding {encoding!r} must be one of "
                            f"{', '.join(tiles_format.ENCODINGS)}")
    if encoding != "compressed" and budget is not None and size is not None:
        raise CausticsError(f"a budget sizes the compressed encoding, not {encoding}: leave "
                            f"--budget out, or give --budget full, with --encoding {encoding}")
    return encoding, size


def _export_tiles(bake: Bake, out: str | Path, frames: list[int] | None,
                  png_bits: int | None, progress: ProgressFn | None,
                  encoding: str | None, force: bool, budget: str | None) -> TilesManifest:
    frames = select_frames(frames, bake.frames)
    encoding, size = _encoding(encoding, budget, bake.channels == ("Y",))
    if png_bits is not None and encoding != "float" and (encoding, png_bits) != ("unorm16", 16):
        raise CausticsError("PNG bits set the float encoding's preview PNGs (unorm16's are "
                            "always 16-bit): add --encoding float, or leave --png-bits out")
    png_bits = 16 if png_bits is None else png_bits
    if png_bits not in (8, 16) or isinstance(png_bits, bool):
        raise CausticsError(f"PNG bits {png_bits!r} must be 8 or 16")
    if encoding == "compressed" and bake.channels != ("Y",):
        raise CausticsError(f"the compressed encoding holds one channel (Y), and this bake "
                            f"has {', '.join(bake.channels)}: give --encoding unorm16")
    out = formats.check_out(out, TILES, bake.path, force=force)
    check_maps(bake, bake.params.tiles, list(range(bake.frames)))
    plan = _plan(bake, encoding, size, len(frames), png_bits, progress)
    with formats.building(out, TILES, (bake.path,), force=force) as staging:
        if plan.choice is not None:
            entries, sets, predicted = _write_compressed(staging, bake, frames, plan, progress)
        else:
            entries, sets, predicted = [], (), {}
            for k, frame in enumerate(frames):
                entries.append(_write_frame(staging, bake, frame, plan))
                if progress:
                    progress(k + 1, len(frames), "tiles: frames")
        manifest = _manifest(bake, plan, entries, sets, _budget(bake, plan, size, predicted))
        manifest = replace(manifest, mapping=_write_mapping(staging, manifest))
        formats.write_typed(staging, TILES, manifest)
    return manifest


def _plan(bake: Bake, encoding: str, size: int | None, frames: int, png_bits: int,
          progress: ProgressFn | None) -> _Plan:
    """The layouts, the budget's choice and the atlas entry, checked against the
    memory before anything is written."""
    records = placements(bake)
    map_res = bake.params.map_res
    if encoding == "compressed":
        choice = (budgets.choose(records, map_res, frames, size) if size is not None
                  else budgets.at_resolution(records, map_res, frames, map_res))
        caustic, water, placed = choice.caustic, None, choice.records
    else:
        choice, placed = None, records
        caustic = layout(len(records), slot_side(records), "caustic",
                         "bake with a lower --map-res, or fewer tile variants (--corners)")
        water = layout(len(records), bake.params.surface.tile_res + 1, "water",
                       "bake with a lower --tile-res")
    limits.check_memory(f"a tile export of {caustic.size[0]}x{caustic.size[1]} atlas pixels",
                        memory_estimate(bake, caustic, water, choice),
                        "bake with a lower --map-res or --tile-res, or give a smaller --budget")
    peak = loop_peak(bake, progress)
    atlas = _atlas(caustic, encoding, peak, png_bits, choice)
    variants = _variants(bake, placed, caustic, water)
    lookup = lookup_body(bake, placed, caustic, [r.variant for r in placed],
                         choice.tile_pixels if choice else map_res, atlas.transfer)
    spectra = water_spectra(bake.params, progress) if water is not None else None
    return _Plan(caustic, water, spectra, atlas, variants, lookup, choice)


def _write_compressed(out: Path, bake: Bake, frames: list[int], plan: _Plan,
                      progress: ProgressFn | None
                      ) -> tuple[list[TilesFrame], tuple[AtlasSet, ...], dict[str, float]]:
    """Every frame's atlas resampled, scaled per slot, mip-mapped and block-compressed
    in both codecs; the KTX2 and DDS files; the frames' entries and the error
    predicted on the first frame by codec."""
    choice, map_res = plan.choice, bake.params.map_res
    width, height = plan.caustic.size
    coded = {c: [bytearray() for _ in range(choice.levels)] for c in blocks.CODECS}
    entries, error = [], {c: [0.0, 0.0] for c in blocks.CODECS}
    full = {r.variant: r for r in placements(bake)}
    loop = bake.params.surface.water.loop_seconds
    for k, frame in enumerate(frames):
        atlas = np.zeros((height, width))
        scales, maps = {}, {}
        for slot, small in enumerate(choice.records):
            record = full[small.variant]
            maps[small.variant] = np.asarray(bake.read(small.variant, frame)).reshape(
                record.pixels[1], record.pixels[0])
            image, _ = resample.shrink(maps[small.variant], record.offset_px, map_res,
                                       choice.tile_pixels)
            peak = float(image.max()) if image.size else 0.0
            scales[small.variant] = peak if peak > 0 else 1.0
            x, y = plan.caustic.origin(slot)
            atlas[y:y + image.shape[0], x:x + image.shape[1]] = image / scales[small.variant]
        by_id = tuple(scales[v] for v in sorted(scales))
        mean = _frame_means(plan, _scaled(atlas, plan, by_id)[..., None])
        level = atlas
        for index in range(choice.levels):
            stored = blocks.encode_values(level)
            for codec in blocks.CODECS:
                coded[codec][index] += blocks.encode(codec, stored)
            level = _half(level)
        if k == 0:
            for codec in blocks.CODECS:
                _predict(error[codec], codec, bytes(coded[codec][0]), plan, maps, full,
                         map_res, by_id)
        entries.append(TilesFrame(frame=frame, time_s=frame * loop / bake.frames, atlas=None,
                                  atlas_checksum=None, scales=by_id, means=mean, height=None,
                                  normal=None))
        if progress:
            progress(k + 1, len(frames), "tiles: frames")
    scales = [e.scales for e in entries]
    sets = []
    for codec in blocks.CODECS:
        texture = ktx2.Texture(codec, width, height, len(frames),
                               tuple(bytes(b) for b in coded[codec]))
        containers = {"ktx2": ktx2.encode_ktx2(texture, ktx2_metadata(bake.params_hash),
                                               ZSTD_LEVEL)}
        if codec == "bc4":
            containers["dds"] = dds.encode_dds(texture)
        for container, data in containers.items():
            entry = tiles_sets.set_entry(codec, container, data, scales, choice.gpu_bytes)
            tiles_sets.write_set(out, entry, data)
            sets.append(entry)
    return entries, tuple(sets), {c: e[0] / max(e[1], 1e-30) for c, e in error.items()}


def ktx2_metadata(params_hash: str) -> dict[str, str]:
    """The key/value data a compressed set's KTX2 files carry beside KTX2's own, for
    the bake of ``params_hash``."""
    return {"caustics.bake": params_hash,
            "caustics.decode": "irradiance = value^2 * tiles.json frames[layer].scales[variant]"}


def _half(level: np.ndarray) -> np.ndarray:
    """The next mip level: the mean of each 2x2 texels (sides are even to level 3)."""
    h, w = level.shape
    return level[:h - h % 2, :w - w % 2].reshape(h // 2, 2, w // 2, 2).mean(axis=(1, 3))


def _scaled(atlas: np.ndarray, plan: _Plan, scales: tuple[float, ...]) -> np.ndarray:
    """An atlas of values over their slots' scales as irradiance (scales by id)."""
    out = np.zeros_like(atlas)
    for v in plan.variants:
        (x, y), (w, h) = v.slot_px, v.map_px
        out[y:y + h, x:x + w] = atlas[y:y + h, x:x + w] * scales[v.id]
    return out


def _blur(image: np.ndarray) -> np.ndarray:
    """A 1-pixel blur (the 3x3 binomial kernel, zeros beyond the map)."""
    padded = np.pad(image, 1)
    rows = padded[:-2] + 2 * padded[1:-1] + padded[2:]
    return (rows[:, :-2] + 2 * rows[:, 1:-1] + rows[:, 2:]) / 16


def _predict(total: list[float], codec: str, data: bytes, plan: _Plan,
             maps: dict[int, np.ndarray], full: dict[int, MapRecord], map_res: int,
             scales: tuple[float, ...]) -> None:
    """Add one frame's blurred |decoded - baked| and |baked| sums to ``total``: the
    decoded level 0 magnified back to the bake's pixels, as a renderer samples it."""
    width, height = plan.caustic.size
    decoded = blocks.decode_values(blocks.decode(codec, data[:blocks.blocks_bytes(width, height)],
                                                 width, height))
    for v in plan.variants:
        (x, y), (w, h) = v.slot_px, v.map_px
        record = full[v.id]
        back = resample.magnify(decoded[y:y + h, x:x + w] * scales[v.id], record.offset_px,
                                record.pixels, map_res, plan.choice.tile_pixels)
        ref = _blur(maps[v.id].astype(np.float64))
        total[0] += float(np.abs(_blur(back) - ref).sum())
        total[1] += float(np.abs(ref).sum())


def _budget(bake: Bake, plan: _Plan, size: int | None,
            predicted: dict[str, float]) -> Budget | None:
    """tiles.json's ``budget`` (None unless compressed)."""
    if plan.choice is None:
        return None
    return Budget(size, plan.choice.tile_pixels, bake.params.map_res, plan.choice.gpu_bytes,
                  predicted, "the caustic atlas's block-compressed mip levels (every frame a "
                  "layer), caustics_table (RGBA32I), caustics_scales (R32F) and "
                  "caustics_means (RGB32F) of one codec's set")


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


def _atlas(caustic: Grid, encoding: str, peak: float, bits: int,
           choice: budgets.Choice | None) -> CausticAtlas:
    """tiles.json's ``atlas``: the layout, the encoding and how to decode it."""
    mips, transfer = (choice.levels, "sqrt") if choice is not None else (1, "linear")
    if encoding == "compressed":
        decode = ("irradiance = value^2 * the frame's scales[variant] (BC4 or EAC R11 "
                  "blocks of the square root of irradiance over the scale, the slot's largest "
                  "value in that frame; square each texel, then filter)")
        exr, scale = None, None
    elif encoding == "unorm16":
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
                        SLOT_ALIGN, tiles_format.SLOT_WHY, encoding, decode, peak, exr, scale,
                        mips, transfer)


def _variants(bake: Bake, records: Sequence[MapRecord], caustic: Grid,
              water: Grid | None) -> tuple[TilesVariant, ...]:
    """tiles.json's ``variants``: each one's slots in the atlases, offset and margin
    (water slot (0, 0) where there is no water)."""
    order = [r.variant for r in records]
    return tuple(lookup_variant(bake, r, caustic, order, TilesVariant,
                                water_slot_px=water.origin(k) if water else (0, 0),
                                margin_px=r.margin_px, rect=r.rect)
                 for k, r in enumerate(records))


def _manifest(bake: Bake, plan: _Plan, entries: list[TilesFrame],
              sets: tuple[AtlasSet, ...], budget: Budget | None) -> TilesManifest:
    """tiles.json's body: conventions, sizes, layouts, variants, frames, the bake (the
    mapping's files are added once written)."""
    params = bake.params
    water, lookup = plan.water, plan.lookup
    pixels = "half" if plan.atlas.encoding == "unorm16" else "float"
    return TilesManifest(
        conventions=tiles_format.CONVENTIONS,
        tile_size=params.surface.tile_size,
        pixel_size=tiles_format.pixel_size(params, lookup.tile_pixels),
        tile_res=params.surface.tile_res,
        atlas=plan.atlas,
        water=None if water is None else WaterAtlas(
            water.slot, water.columns, water.rows, water.size,
            "channel height: metres above the still water",
            "channels X, Y, Z: the unit normal, world frame", pixels),
        tile_pixels=lookup.tile_pixels, channels=lookup.channels,
        reach_cells=lookup.reach_cells, corner_scheme=lookup.corner_scheme,
        corner_keys=lookup.corner_keys, variants=plan.variants,
        loop_frames=bake.frames, loop_seconds=params.surface.water.loop_seconds,
        frames=tuple(entries), bake=bake.describe(), mapping=None, sets=sets, budget=budget)
