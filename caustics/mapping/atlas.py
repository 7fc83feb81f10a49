"""Atlas packing: where each tile variant's map lies in a square atlas of equal
slots (each map at its slot's top-left, zero gutters after it, sides aligned to
:data:`SLOT_ALIGN`), how far the maps reach into neighbouring cells, and the part
of ``tiles.json`` the lookup reads.  The tiles export and the pool's per-frame
atlas both pack this way.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from caustics.core import limits
from caustics.core.errors import CausticsError
from caustics.formats.bake import Bake, MapRecord
from caustics.formats.lookup import Lookup, LookupVariant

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


def lookup_body(bake: Bake, records: Sequence[MapRecord], caustic: Grid,
                packed: Sequence[int], tile_pixels: int | None = None,
                transfer: str = "linear") -> Lookup:
    """What :func:`caustics.formats.lookup.table` reads, for an atlas of the
    ``packed`` variants (slot k holds ``packed[k]``'s map; every other variant of
    ``records`` has no map, size 0), whose maps have ``tile_pixels`` pixels a tile
    (None: the bake's) and store values by ``transfer``."""
    px = bake.params.map_res if tile_pixels is None else tile_pixels
    return Lookup(px, tuple(bake.channels), reach_cells(records, px),
                  bake.params.surface.corners,
                  bake.manifest.corners, tuple(lookup_variant(bake, r, caustic, packed)
                                               for r in records), transfer)


def lookup_variant(bake: Bake, record: MapRecord, caustic: Grid, packed: Sequence[int],
                   cls: type[LookupVariant] = LookupVariant, **more: object) -> LookupVariant:
    """The ``cls`` entry of ``record``'s variant in an atlas of the ``packed`` ones
    (``more``: the fields ``cls`` adds)."""
    v = record.variant
    tile, *corners = bake.variants.variants[v]
    placed = v in packed
    return cls(v, tile, tuple(corners), caustic.origin(packed.index(v)) if placed else (0, 0),
               record.pixels if placed else (0, 0), record.offset_px, **more)


def packed_tiles(bake: Bake, used: Sequence[int]) -> tuple[Grid, list[int], Lookup]:
    """The atlas layout of the ``used`` variants' maps alone, the variant of each
    slot, and the atlas's :func:`lookup_body` (the pool's per-frame atlas)."""
    records = placements(bake)
    chosen = [r for r in records if r.variant in set(used)]
    caustic = layout(len(chosen), slot_side(chosen), "caustic", "use a smaller --size, "
                     "or bake with a lower --map-res")
    packed = [r.variant for r in chosen]
    return caustic, packed, lookup_body(bake, records, caustic, packed)


def means(lookup: Lookup, layers: list[np.ndarray]) -> np.ndarray:
    """caustics_means, ``(frames, variants, 3)`` float32: each variant's map's light
    spread over its own cell (the sum of its pixels / pixels per cell), per frame
    (mono in the first component)."""
    px = lookup.tile_pixels
    out = np.zeros((len(layers), len(lookup.variants), 3), dtype=np.float32)
    for f, atlas in enumerate(layers):
        for v in lookup.variants:
            (x, y), (w, h) = v.slot_px, v.map_px
            total = atlas[y:y + h, x:x + w].reshape(h * w, -1).sum(0, dtype=np.float64)
            out[f, v.id, :total.size] = total / px**2
    return out
