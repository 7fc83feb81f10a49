"""Aperiodic Wang tilings from Ammann's 16 tiles and their substitution rules.

The tile set comes from ``ammann16.json`` (Grunbaum & Shephard ch. 11, as used by
Stam 1997).  Edge colours are listed per tile as [west, north, east, south];
tilings are ``int`` arrays ``tiles[row, col]`` with row 0 at the top (north).

One extra tile, :data:`PERIODIC_TILE` (index 16), has its own two colours with
west == east and north == south, so it tiles the plane periodically on its own:
it is the "one tile repeated" of the paper's Figure 5 comparison.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from .errors import CausticsError
from .limits import check_memory, check_seed

WEST, NORTH, EAST, SOUTH = range(4)
MAX_SIDE = 100_000  # tiles per side; the area is bounded by memory (memory_estimate)
PERIODIC_TILE = 16
_DATA = Path(__file__).with_name("ammann16.json")


@dataclass(frozen=True)
class TileSet:
    """Wang tiles: ``edges[t] = [west, north, east, south]`` colours, and the
    substitution ``children[t]`` (a 2x2 table of child tiles, -1 where absent)
    with the block shape ``shape[t] = (rows, cols)``."""

    edges: np.ndarray       # (17, 4) int: 16 Ammann tiles + the periodic tile
    colours: tuple[str, ...]
    children: np.ndarray    # (16, 2, 2) int, -1 padded
    shape: np.ndarray       # (16, 2) int: rows, cols of each substitution block

    @property
    def count(self) -> int:
        """Number of Ammann tiles (the periodic tile is extra)."""
        return len(self.children)


@lru_cache(maxsize=1)
def ammann() -> TileSet:
    """The Ammann set, read once from the packaged ``ammann16.json``."""
    data = json.loads(_DATA.read_text())
    n_col = len(data["colours"])
    periodic = [n_col, n_col + 1, n_col, n_col + 1]
    edges = np.array(data["tiles"] + [periodic], dtype=np.int64)
    children = np.full((len(data["tiles"]), 2, 2), -1, dtype=np.int64)
    shape = np.zeros((len(data["tiles"]), 2), dtype=np.int64)
    for t, block in enumerate(data["substitution"]):
        rows = np.array(block)
        children[t, : rows.shape[0], : rows.shape[1]] = rows
        shape[t] = rows.shape
    colours = tuple(data["colours"]) + ("periodic-vertical", "periodic-horizontal")
    return TileSet(edges, colours, children, shape)


def substitute(tiles: np.ndarray, tileset: TileSet | None = None) -> np.ndarray:
    """One substitution step: every tile replaced by its block of children.

    All tiles of a parent column share a block width and all tiles of a parent
    row a block height (the Fibonacci structure), so the blocks fit together.
    """
    ts = tileset or ammann()
    heights = ts.shape[tiles[:, 0], 0]
    widths = ts.shape[tiles[0, :], 1]
    if not (np.all(ts.shape[tiles, 0] == heights[:, None])
            and np.all(ts.shape[tiles, 1] == widths[None, :])):
        raise ValueError("patch is not a substitution patch: block sizes disagree")
    rows, sub_r = _children(heights)
    cols, sub_c = _children(widths)
    return ts.children[tiles[rows][:, cols], sub_r[:, None], sub_c[None, :]]


def _children(sizes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For blocks of ``sizes`` laid in a line: each child's parent and its place in the block."""
    parent = np.repeat(np.arange(len(sizes)), sizes)
    first = np.cumsum(sizes) - sizes
    return parent, np.arange(len(parent)) - first[parent]


def _side_lengths(start: int, steps: int) -> tuple[int, int]:
    """Rows and columns of ``patch(start, steps)``, counted without building it."""
    ts = ammann()
    column, row = np.zeros(ts.count, dtype=object), np.zeros(ts.count, dtype=object)
    column[start] = row[start] = 1  # how many of each tile the west column / north row holds
    down = np.zeros((ts.count, ts.count), dtype=object)
    across = np.zeros((ts.count, ts.count), dtype=object)
    for t in range(ts.count):
        for child in ts.children[t, : ts.shape[t, 0], 0]:
            down[t, child] += 1
        for child in ts.children[t, 0, : ts.shape[t, 1]]:
            across[t, child] += 1
    for _ in range(steps):
        column, row = column @ down, row @ across
    return int(column.sum()), int(row.sum())


def patch(start: int, steps: int) -> np.ndarray:
    """The patch grown from one tile by ``steps`` substitutions."""
    if isinstance(start, bool) or not isinstance(start, (int, np.integer)) \
            or not 0 <= start < ammann().count:
        raise CausticsError(f"start tile {start!r} is invalid: use 0 to {ammann().count - 1}")
    if isinstance(steps, bool) or not isinstance(steps, (int, np.integer)) \
            or not 0 <= steps <= 60:
        raise CausticsError(f"substitution steps {steps!r} are invalid: use 0 to 60")
    rows, cols = _side_lengths(int(start), int(steps))
    check_memory(f"a patch of {rows}x{cols} tiles", 40 * rows * cols,
                 "use fewer substitution steps")
    tiles = np.array([[start]], dtype=np.int64)
    for _ in range(steps):
        tiles = substitute(tiles)
    return tiles


def memory_estimate(width: int, height: int) -> int:
    """Peak bytes of :func:`aperiodic` for ``width`` x ``height`` tiles: the tiling and
    the last substitution's int64 temporaries (five arrays of its size at most), the
    west column and north row of every substitution level, and the seed's window search."""
    return 40 * width * height + 200 * (width + height + _SPAN) + 2**25


def check_size(width: object, height: object) -> tuple[int, int]:
    """Validate a tiling size (tiles across, tiles down); CausticsError if impossible."""
    out = []
    for name, value in (("width", width), ("height", height)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise CausticsError(f"tiling {name} {value!r} is not an integer: give a whole "
                                "number of tiles, e.g. 34x21")
        if not 1 <= value <= MAX_SIDE:
            raise CausticsError(f"tiling {name} {value} is out of range: sizes must be "
                                f"positive, 1 to {MAX_SIDE} tiles per side")
        out.append(int(value))
    check_memory(f"a tiling of {out[0]}x{out[1]} tiles", memory_estimate(*out),
                 "use a smaller size")
    return out[0], out[1]


# The seed's window.  Every tiling is a window of one fixed quarter-plane tiling,
# grown from tile _ROOT: two substitutions put _ROOT back at the north-west corner of
# its block, so the patches of an even number of steps nest and define it.
_ROOT = 2
_CORNER = 64          # seeds are told apart by the window's first _CORNER rows and columns
_SPAN = 1 << 16       # large seeds pick a window anywhere in the first _SPAN^2 tiles
_MARGIN = 1           # windows start a tile in, so each has neighbours on every side


def _lines(rows: int, cols: int) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """The west column and the north row of the quarter-plane tiling's patch at every
    substitution level, to an even level that holds ``rows`` x ``cols`` tiles."""
    ts = ammann()
    west, north = [np.array([_ROOT])], [np.array([_ROOT])]
    while len(west[-1]) < rows or len(north[-1]) < cols or len(west) % 2 == 0:
        column, row = west[-1], north[-1]
        parent, place = _children(ts.shape[column, 0])
        west.append(ts.children[column[parent], place, 0])
        parent, place = _children(ts.shape[row, 1])
        north.append(ts.children[row[parent], 0, place])
    return west, north


def _window(row: int, col: int, height: int, width: int) -> np.ndarray:
    """Rows row..row+height-1 and columns col..col+width-1 of the quarter-plane tiling.

    Only what the window descends from is substituted: going up the levels, each
    span of rows (columns) shrinks to the parent rows (columns) it comes from,
    because all blocks of a row share their height (of a column, their width);
    going down, the parent span is substituted and cropped.  Memory follows the
    window's area, not its longer side squared.
    """
    ts = ammann()
    west, north = _lines(row + height, col + width)
    spans = [(row, row + height, col, col + width)]
    firsts = []
    for level in range(len(west) - 2, -1, -1):
        top, bottom, left, right = spans[-1]
        first_row = np.cumsum(ts.shape[west[level], 0]) - ts.shape[west[level], 0]
        first_col = np.cumsum(ts.shape[north[level], 1]) - ts.shape[north[level], 1]
        firsts.append((first_row, first_col))
        spans.append((int(np.searchsorted(first_row, top, "right")) - 1,
                      int(np.searchsorted(first_row, bottom - 1, "right")),
                      int(np.searchsorted(first_col, left, "right")) - 1,
                      int(np.searchsorted(first_col, right - 1, "right"))))
    tiles = np.array([[_ROOT]], dtype=np.int64)
    for (top, _, left, _), (first_row, first_col), (a, b, c, d) in zip(
            spans[:0:-1], firsts[::-1], spans[-2::-1], strict=True):
        r0, c0 = int(first_row[top]), int(first_col[left])
        tiles = substitute(tiles, ts)[a - r0: b - r0, c - c0: d - c0]
    return np.ascontiguousarray(tiles)


_HASH = (0x9E3779B97F4A7C15, 0xC2B2AE3D27D4EB4F)  # odd, so invertible modulo 2^64


def _powers(base: int, count: int) -> np.ndarray:
    out = np.full(count, base, dtype=np.uint64)
    out[0] = 1
    return np.cumprod(out)  # wraps modulo 2^64, as the hash wants


def _first_windows(region: np.ndarray, height: int, width: int) -> tuple[np.ndarray, int]:
    """Offsets (flat, row-major over the offset grid, and that grid's width) of the first
    occurrence of each distinct ``height`` x ``width`` window of ``region``, in scan order.

    Windows are compared by a polynomial hash modulo 2^64 (prefix sums, so every offset
    costs the same).  Equal windows hash equally, so the windows kept are pairwise
    different even if two different ones ever hash alike (one would merely be dropped).
    """
    rows, cols = region.shape
    a, b = _powers(_HASH[0], rows), _powers(_HASH[1], cols)
    sums = np.zeros((rows + 1, cols + 1), dtype=np.uint64)
    sums[1:, 1:] = (region.astype(np.uint64) + np.uint64(1)) * a[:, None] * b[None, :]
    sums = np.cumsum(np.cumsum(sums, axis=0), axis=1)
    hashes = (sums[height:, width:] - sums[:-height, width:] - sums[height:, :-width]
              + sums[:-height, :-width])
    inverse = [pow(h, -1, 2**64) for h in _HASH]  # move every window to the origin
    hashes *= (_powers(inverse[0], hashes.shape[0])[:, None]
               * _powers(inverse[1], hashes.shape[1])[None, :])
    _, first = np.unique(hashes.ravel(), return_index=True)
    return np.sort(first), hashes.shape[1]


@lru_cache(maxsize=64)
def _distinct(width: int, height: int) -> tuple[np.ndarray, int, tuple[int, int]]:
    """The distinct corners of windows near the origin: flat offsets, offset-grid width
    and the corner's (rows, cols)."""
    corner = (min(height, _CORNER), min(width, _CORNER))
    # Every window of a size up to 64 occurs among these offsets (measured: all 16
    # single tiles, 438 8x5 and 7350 34x21 windows, as in whole patches).
    offsets = 8 * max(corner) + 32
    region = _window(_MARGIN, _MARGIN, offsets + corner[0] - 1, offsets + corner[1] - 1)
    first, grid = _first_windows(region, *corner)
    first.setflags(write=False)
    return first, grid, corner


def variety(width: int, height: int) -> int:
    """How many seeds give pairwise different ``width`` x ``height`` tilings: seeds 0 to
    ``variety - 1`` do.  For sizes up to 64 x 64 it is the number of different windows of
    that size in any Ammann tiling (16 for 1x1, 438 for 8x5, 7350 for 34x21), so no
    choice of seeds could give more; larger sizes are told apart by their 64 x 64 corner."""
    width, height = check_size(width, height)
    return len(_distinct(width, height)[0])


def _permute(index: int, count: int) -> int:
    """A fixed bijection of 0..count-1 that sends neighbouring indices far apart
    (odd multiplications and xor-shifts modulo a power of two, walked back into range)."""
    bits = max(2, (count - 1).bit_length())
    mask = (1 << bits) - 1
    x = index
    while True:
        for key in (0x2545F4914F6CDD1D, 0x9E3779B97F4A7C15, 0xBF58476D1CE4E5B9):
            x = (x * key + 1) & mask
            x ^= x >> (bits // 2)
        if x < count:
            return x


def aperiodic(width: int, height: int, seed: int = 0, margin: int = 0) -> np.ndarray:
    """A ``height`` x ``width`` edge-valid aperiodic tiling, ``tiles[row, col]``, with
    ``margin`` (0 or 1) more tiles of the same tiling on every side: the neighbours
    that decide the tile variants on its border (:mod:`caustics.variants`).

    Every tiling is a window of one quarter-plane Ammann tiling; the seed picks the
    window.  The same seed always gives the same tiling, and seeds 0 to
    ``variety(width, height) - 1`` give pairwise different ones: seed k takes, through
    a fixed bijection that scatters neighbouring seeds, the k-th distinct window
    near the origin.  That is as far as the tiling allows for sizes up to 64 x 64
    (438 different 8x5 windows exist, so 439 seeds cannot all differ); larger
    sizes are told apart by their north-west 64 x 64 corner.  Seeds from ``variety``
    on take a window anywhere in the first 65536 x 65536 tiles, and may repeat a
    tiling.  Memory follows the area of the tiling (:func:`memory_estimate`).
    """
    width, height = check_size(width, height)
    seed = check_seed("tiling seed", seed)
    if margin not in range(_MARGIN + 1):
        raise CausticsError(f"tiling margin {margin!r} must be 0 or {_MARGIN}")
    first, grid, _ = _distinct(width, height)
    if seed < len(first):
        row, col = divmod(int(first[_permute(seed, len(first))]), grid)
    else:
        row, col = divmod(_permute((seed - len(first)) % _SPAN**2, _SPAN**2), _SPAN)
    return _window(row + _MARGIN - margin, col + _MARGIN - margin, height + 2 * margin,
                   width + 2 * margin)


def periodic(width: int, height: int, margin: int = 0) -> np.ndarray:
    """The periodic comparison tiling: :data:`PERIODIC_TILE` repeated, with ``margin``
    more tiles on every side (as :func:`aperiodic`)."""
    width, height = check_size(width, height)
    return np.full((height + 2 * margin, width + 2 * margin), PERIODIC_TILE, dtype=np.int64)


@dataclass(frozen=True)
class Mismatch:
    """An edge where two neighbouring tiles disagree."""

    row: int
    col: int
    side: str          # "east" (with (row, col+1)) or "south" (with (row+1, col))
    colours: tuple[int, int]


def mismatches(tiles: np.ndarray, tileset: TileSet | None = None) -> list[Mismatch]:
    """Every edge mismatch of a tiling (empty for a valid one)."""
    edges = (tileset or ammann()).edges.astype(np.int16)[np.asarray(tiles)]  # 8 B a tile
    found = []
    east, west = edges[:, :-1, EAST], edges[:, 1:, WEST]
    for r, c in zip(*np.nonzero(east != west), strict=True):
        found.append(Mismatch(int(r), int(c), "east", (int(east[r, c]), int(west[r, c]))))
    south, north = edges[:-1, :, SOUTH], edges[1:, :, NORTH]
    for r, c in zip(*np.nonzero(south != north), strict=True):
        found.append(Mismatch(int(r), int(c), "south", (int(south[r, c]), int(north[r, c]))))
    return found


def substitution_matrix(tileset: TileSet | None = None) -> np.ndarray:
    """``M[t, u]`` = how many tiles u the substitution of tile t produces."""
    ts = tileset or ammann()
    m = np.zeros((ts.count, ts.count), dtype=np.int64)
    for t in range(ts.count):
        kids = ts.children[t][ts.children[t] >= 0]
        np.add.at(m[t], kids, 1)
    return m


def frequencies(tileset: TileSet | None = None) -> np.ndarray:
    """Limit tile frequencies: the Perron-Frobenius eigenvector of the substitution."""
    values, vectors = np.linalg.eig(substitution_matrix(tileset).T.astype(float))
    v = np.abs(np.real(vectors[:, np.argmax(np.real(values))]))
    return v / v.sum()


# Display colours (sRGB 8-bit) for the 6 Ammann colours and the periodic tile's 2.
PALETTE = np.array([[214, 39, 40], [255, 221, 51], [31, 119, 180], [44, 160, 44],
                    [148, 103, 189], [240, 240, 240], [127, 127, 127], [90, 90, 90]],
                   dtype=np.uint8)


MIN_TILE_PIXELS, MAX_TILE_PIXELS = 5, 256


def image_bytes(width: int, height: int, pixels_per_tile: int) -> int:
    """Peak bytes of :func:`image` and its PNG encoding: about 8 bytes per pixel
    for the picture (colour index, RGB, its transposed copy) and 16 for the
    encoder's filtered rows, tags and compressed stream."""
    return 24 * width * height * pixels_per_tile**2


def image(tiles: np.ndarray, pixels_per_tile: int = 24) -> np.ndarray:
    """An RGB picture of a tiling, (H*p, W*p, 3) uint8: each tile drawn as four
    triangles in its edge colours (the usual Wang-tile figure), outlined in black.

    ``pixels_per_tile`` is 5 to 256 (fewer cannot show all four colours); the image
    must fit the memory budget (:func:`image_bytes`)."""
    p = pixels_per_tile
    if isinstance(p, bool) or not isinstance(p, (int, np.integer)) \
            or not MIN_TILE_PIXELS <= p <= MAX_TILE_PIXELS:
        raise CausticsError(f"tile pixels {p!r} is out of range: use {MIN_TILE_PIXELS} "
                            f"to {MAX_TILE_PIXELS} (fewer cannot show a tile's four colours)")
    tiles = np.asarray(tiles)
    check_memory(f"a picture of {tiles.shape[1] * p}x{tiles.shape[0] * p} pixels",
                 image_bytes(tiles.shape[1], tiles.shape[0], p),
                 "use a smaller --tile-pixels or a smaller tiling")
    v, u = np.mgrid[0:p, 0:p] + 0.5  # v down (south), u right (east)
    side = np.where(u < v, np.where(u + v < p, WEST, SOUTH), np.where(u + v < p, NORTH, EAST))
    edges = ammann().edges.astype(np.uint8)[tiles]            # (H, W, 4)
    colours = np.take_along_axis(edges[:, :, None, None, :],
                                 side[None, None, :, :, None], axis=-1)[..., 0]
    rgb = PALETTE[colours]                                    # (H, W, p, p, 3)
    rgb[:, :, [0, -1], :] = 0
    rgb[:, :, :, [0, -1]] = 0
    h, w = edges.shape[:2]
    return rgb.transpose(0, 2, 1, 3, 4).reshape(h * p, w * p, 3)
