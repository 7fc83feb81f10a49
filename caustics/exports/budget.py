"""The tile set within a GPU-memory budget: how many pixels a tile the compressed
atlases keep, and what a renderer uploads for the whole loop.

A budget counts every byte a renderer uploads to draw the loop from one codec's
set: the caustic atlas's block-compressed mip levels (:data:`LEVELS` of them,
every frame a layer), caustics_table (RGBA32I), caustics_scales (R32F) and
caustics_means (RGB32F).  The export keeps the bake's resolution when it fits,
else the largest number of pixels a tile that does (maps resampled by area,
:mod:`caustics.mapping.resample`), never fewer than :data:`MIN_TILE_PIXELS`.
Every frame of the loop is kept: a budget that cannot hold the loop at that
resolution is refused, naming the smallest budget that works.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass, replace

from caustics.core.errors import CausticsError
from caustics.core.shared import TABLE_ROWS, TABLE_WIDTH
from caustics.formats.bake import MapRecord
from caustics.formats.blocks import blocks_bytes
from caustics.mapping.atlas import GUTTER_PX, SLOT_ALIGN, Grid, layout
from caustics.mapping.resample import shrunk_size

DEFAULT_BUDGET = "64MiB"
LEVELS = 4               # mip levels 0-3: the filtered lookup's far field starts at 3
MIN_TILE_PIXELS = 16     # coarser maps lose the caustic network itself
_UNITS = {"": 1, "B": 1, "KB": 10**3, "MB": 10**6, "GB": 10**9,
          "KIB": 2**10, "MIB": 2**20, "GIB": 2**30}
_SIZE = re.compile(r"(\d+(?:\.\d+)?)\s*([A-Za-z]*)")


def parse_budget(text: str) -> int | None:
    """A budget as bytes (``16MiB``, ``0.5GiB``, ``40MB``, ``1048576``), or None for
    ``full`` (the bake's own set, unorm16); CausticsError naming the fix otherwise."""
    if text.strip().lower() == "full":
        return None
    match = _SIZE.fullmatch(text.strip())
    unit = match.group(2).upper() if match else ""
    if not match or unit not in _UNITS or not match.group(1).isascii():
        raise CausticsError(f"budget {text!r} is not a size: give one like 16MiB, 64MiB, "
                            "256MB or 1GiB, or full for the bake's own set")
    size = int(float(match.group(1)) * _UNITS[unit])
    if size < 1:
        raise CausticsError(f"budget {text!r} is not a size of at least one byte: give "
                            "one like 64MiB")
    return size


def mib(size: int) -> str:
    """``size`` bytes in MiB (KiB below one MiB), for messages (one decimal)."""
    return f"{size / 2**20:.1f} MiB" if size >= 2**20 else f"{size / 2**10:.1f} KiB"


def at_least(size: int) -> str:
    """A ``--budget`` that holds ``size`` bytes: whole MiB, or whole KiB below one MiB."""
    return f"{-(-size // 2**20)}MiB" if size >= 2**20 else f"{-(-size // 2**10)}KiB"


@dataclass(frozen=True)
class Choice:
    """What a budget keeps: ``tile_pixels`` a tile, the maps' places and sizes at
    that resolution, the atlas layout and the bytes a renderer uploads."""

    tile_pixels: int
    records: tuple[MapRecord, ...]   # frame 0's records, resampled
    caustic: Grid
    levels: int
    gpu_bytes: int


def atlas_bytes(caustic: Grid, frames: int, levels: int) -> int:
    """The block-compressed atlas of ``frames`` layers with ``levels`` mip levels."""
    width, height = caustic.size
    return frames * sum(blocks_bytes(max(1, width >> k), max(1, height >> k))
                        for k in range(levels))


def side_bytes(variants: int, frames: int) -> int:
    """caustics_table, caustics_scales and caustics_means."""
    return TABLE_ROWS * TABLE_WIDTH * 16 + variants * frames * (4 + 12)


def resampled(records: Sequence[MapRecord], map_res: int, tile_pixels: int
              ) -> tuple[MapRecord, ...]:
    """``records`` with the offsets, sizes and margins of maps at ``tile_pixels``
    pixels a tile instead of ``map_res`` (the same records at the bake's own)."""
    if tile_pixels == map_res:
        return tuple(records)
    out = []
    for r in records:
        offset, pixels = shrunk_size(r.offset_px, r.pixels, map_res, tile_pixels)
        out.append(replace(r, offset_px=offset, pixels=pixels,
                           margin_px=-(-r.margin_px * tile_pixels // map_res)))
    return tuple(out)


def choose(records: Sequence[MapRecord], map_res: int, frames: int,
           budget: int) -> Choice:
    """The largest resolution (at most the bake's) whose whole loop fits ``budget``
    bytes; CausticsError naming the smallest budget that works if none does."""
    smallest = None
    for tile_pixels in range(map_res, MIN_TILE_PIXELS - 1, -1):
        try:
            choice = at_resolution(records, map_res, frames, tile_pixels)
        except CausticsError:  # an atlas wider than a GPU takes: fewer pixels
            continue
        if choice.gpu_bytes <= budget:
            return choice
        smallest = choice
    if smallest is None:  # a bake coarser than MIN_TILE_PIXELS
        smallest = at_resolution(records, map_res, frames, map_res)
        if smallest.gpu_bytes <= budget:
            return smallest
    raise CausticsError(f"a budget of {mib(budget)} cannot hold the loop's {frames} frames: "
                        f"the smallest set ({smallest.tile_pixels} pixels a tile) needs "
                        f"{mib(smallest.gpu_bytes)}; give --budget "
                        f"{at_least(smallest.gpu_bytes)} or more")


def at_resolution(records: Sequence[MapRecord], map_res: int, frames: int,
                  tile_pixels: int) -> Choice:
    """The set at ``tile_pixels`` pixels a tile and its GPU bytes."""
    small = resampled(records, map_res, tile_pixels)
    side = max(max(r.pixels) for r in small)
    slot = -(-(side + GUTTER_PX) // SLOT_ALIGN) * SLOT_ALIGN
    caustic = layout(len(small), slot, "caustic", "give a smaller --budget")
    total = atlas_bytes(caustic, frames, LEVELS) + side_bytes(len(small), frames)
    return Choice(tile_pixels, small, caustic, LEVELS, total)
