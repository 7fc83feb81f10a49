"""caustics_table: the render-time mapping's lookup table, as the GLSL library
(``glsl/library/caustics_mapping.glsl``) reads it, and what it is made from.

A :class:`Lookup` is a tiles.json's fields (:meth:`caustics.formats.tiles.TilesManifest.lookup`)
or a pool's own atlas; :func:`table` lays it out in the rows that
:mod:`caustics.core.shared` names (corner ids by star code, the sorted variant codes, each
variant's slot, offset and map size, and a header).  The tiles folder writes it as
``table.i32`` and checks it against tiles.json when read (:mod:`caustics.formats.tiles`).
"""

from __future__ import annotations

from dataclasses import dataclass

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
    TRANSFERS,
    VARIANT_BASE,
)

INT32_MAX = 2**31 - 1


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
    (:func:`caustics.formats.lookup.table`): a tiles.json's fields, or a pool's
    own atlas."""

    tile_pixels: int                 # a cell's side in map pixels
    channels: tuple[str, ...]
    reach_cells: int                 # cells beyond its own any map reaches
    corner_scheme: str
    corner_keys: tuple[tuple[int, ...], ...]  # corner id -> its key
    variants: tuple[LookupVariant, ...]
    transfer: str = TRANSFERS[0]     # how a texel's value is decoded (core.shared.TRANSFERS)

    def check(self) -> None:
        if self.transfer not in TRANSFERS:
            raise ValueError(f"transfer {self.transfer!r} is not one of {list(TRANSFERS)}")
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
        # Every number goes into the int32 table the shaders read.
        numbers = [self.tile_pixels, self.reach_cells,
                   *(n for v in self.variants for n in (*v.slot_px, *v.map_px, *v.offset_px))]
        if any(abs(n) > INT32_MAX for n in numbers):
            raise ValueError(f"a size or offset is beyond the {INT32_MAX} the int32 table holds")


def table(lookup: Lookup, corners: bool = True) -> np.ndarray:
    """caustics_table, ``(TABLE_ROWS, TABLE_WIDTH, 4)`` int32, from a tiles.json's
    fields (:meth:`caustics.formats.tiles.TilesManifest.lookup`) or a pool's atlas:
    corner ids by star code, the sorted variant codes, each variant's slot, offset
    and map size, the maps' reach beyond their cells and the atlas's transfer curve
    (the layout is :mod:`caustics.core.shared`'s).  Without ``corners`` the corner
    and code rows stay 0: for a host that gives every cell's variant in the variant cache, so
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
    out[TABLE_ROW_HEADER, 2, 0] = TRANSFERS.index(lookup.transfer)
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
