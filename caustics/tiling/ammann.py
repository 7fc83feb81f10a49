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

from caustics.core.errors import CausticsError
from caustics.core.limits import check_memory, check_seed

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
    its descent's temporaries (five int64 arrays of its size at most) and each row's
    and column's path down the levels."""
    return 40 * width * height + 8 * (width + height) * (_levels() + 8) + 2**20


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

# --- one infinite tiling per seed, by random access ------------------------------
#
# A seed's tiling covers the cells (row, col) with -DOMAIN <= row, col < DOMAIN.  It
# is a window of one fixed quarter-plane Ammann tiling Q, grown from tile ROOT: two
# substitutions put ROOT back at the north-west corner of its block, so the patches
# of an even number of steps nest and define Q.  The seed picks where the window
# starts (:func:`origin`): a hashed place, moved at most two columns east so that
# cell (0, 0) holds a square tile (block 1x1 or 2x2) for an even seed and an oblong
# one (2x1 or 1x2) for an odd seed, and seeds s and s + 1 always differ there.  The
# tile of a cell is found by descending Q's
# substitution hierarchy from the root, O(levels) per cell and no stored index:
# all blocks of a row share their height and all blocks of a column their width,
# so which child row a cell falls in at each level depends on its row alone (the
# tiles of Q's west column say how tall each row's expansion is), and which child
# column on its column alone.  glsl/library/caustics_mapping.glsl does the same descent.


DOMAIN = 1 << 24      # cells each way from the origin (rows and columns in [-DOMAIN, DOMAIN))
MAX_TILING_SEED = 2**32 - 1  # a shader's uint
ROOT = 2
OFFSET_BITS = 24     # a seed's window starts up to 2^24 rows and columns into Q
ORIGIN_STEPS = 2     # columns an origin moves east at most for its class (origin)
_EXTENT = (1 << OFFSET_BITS) + ORIGIN_STEPS + 2 * DOMAIN  # rows and columns the windows use


@lru_cache(maxsize=1)
def expansion() -> tuple[np.ndarray, np.ndarray]:
    """``(rows, cols)``, each ``(16, levels + 1)`` int64: how many rows (columns) of
    the finest level a row (column) whose first tile is t expands into after k
    substitutions, for k = 0..levels."""
    ts = ammann()
    rows = [np.ones(ts.count, dtype=np.int64)]
    cols = [np.ones(ts.count, dtype=np.int64)]
    while len(rows) % 2 == 0 or min(rows[-1][ROOT], cols[-1][ROOT]) < _EXTENT:
        rows.append(np.array([rows[-1][ts.children[t, :ts.shape[t, 0], 0]].sum()
                              for t in range(ts.count)]))
        cols.append(np.array([cols[-1][ts.children[t, 0, :ts.shape[t, 1]]].sum()
                              for t in range(ts.count)]))
    return np.stack(rows, 1), np.stack(cols, 1)


def _levels() -> int:
    """Substitution levels from Q's root down to its tiles (even)."""
    return expansion()[0].shape[1] - 1


def _mix32(x: np.ndarray) -> np.ndarray:
    """A 32-bit integer hash (xor-shift-multiply), as in glsl/library/caustics_mapping.glsl,
    of uint64 values below 2^32 (uint64 products wrap, so the mask keeps them exact)."""
    for shift, key in ((16, 0x7FEB352D), (15, 0x846CA68B)):
        x = ((x ^ (x >> shift)) * key) & 0xFFFFFFFF
    return x ^ (x >> 16)


def check_tiling_seed(seed: object) -> int:
    """``seed`` as a tiling seed: a whole number 0 to :data:`MAX_TILING_SEED`."""
    seed = check_seed("tiling seed", seed)
    if seed > MAX_TILING_SEED:
        raise CausticsError(f"tiling seed {seed} is out of range: use 0 to {MAX_TILING_SEED} "
                            "(a 32-bit unsigned integer, as the mapping shader takes it)")
    return seed


def square(tiles: np.ndarray | int) -> np.ndarray:
    """Whether each tile's substitution block is square (1x1 or 2x2: tiles 0 to 7)
    rather than oblong (2x1 or 1x2: tiles 8 to 15): the two classes a seed's parity
    picks at cell (0, 0), 53 % and 47 % of an Ammann tiling's tiles."""
    shape = ammann().shape[np.asarray(tiles)]
    return shape[..., 0] == shape[..., 1]


def origin(seed: int) -> tuple[int, int]:
    """Where cell (0, 0) of the seed's tiling lies in Q, (row, col), beyond DOMAIN."""
    return _origin(check_tiling_seed(seed))


@lru_cache(maxsize=4096)  # three descents of 38 levels in numpy: ~3 ms, once a seed
def _origin(seed: int) -> tuple[int, int]:
    rows, cols = origins(np.array([seed]))
    return int(rows[0]), int(cols[0])


def origins(seeds: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`origin` of many seeds at once (whole numbers 0 to MAX_TILING_SEED,
    unchecked): their Q rows and columns, int64.

    Row and column are hashed from the seed (each within 2^OFFSET_BITS); then the
    column moves east, one at a time and at most :data:`ORIGIN_STEPS` times, until
    the tile at cell (0, 0) is square for an even seed and oblong for an odd one.
    So neighbouring seeds differ at cell (0, 0), and in every window holding it.
    A tile's block height is its row's and its width its column's (Q is a
    substitution patch), so the class needs only the row's tile in Q's west column
    and the column's in Q's north row, not the tile.  Two steps always suffice: a
    2-wide tile's children are 1 wide then 2 wide and a 1-wide tile's child is 2
    wide, so below the root a 1-wide column is always followed by a 2-wide one, and
    three 2-wide columns side by side would need two 1-wide parents side by side;
    any 3 neighbouring columns hold both widths (tests/test_tiling.py checks the
    children).  The mapping shader's caustics_origin does the same in 32-bit
    integers.
    """
    seeds = np.asarray(seeds, dtype=np.uint64)
    mask = (1 << OFFSET_BITS) - 1
    rows = DOMAIN + (_mix32(seeds) & mask).astype(np.int64)
    cols = DOMAIN + (_mix32(seeds ^ 0x9E3779B9) & mask).astype(np.int64)
    shape = ammann().shape
    tall = shape[_paths(rows, 0)[1], 0] == 2
    wide = tall == (seeds % 2 == 0)  # the width that makes the tile's class the seed's
    for _ in range(ORIGIN_STEPS):
        cols += (shape[_paths(cols, 1)[1], 1] == 2) != wide
    return rows, cols


def _paths(coords: np.ndarray, axis: int) -> tuple[np.ndarray, np.ndarray]:
    """Which child row (axis 0) or column (axis 1), 0 or 1, each coordinate of Q
    descends through at every level, ``(len(coords), levels)`` uint8, and the tile
    each ends at in Q's west column (axis 0) or north row (axis 1)."""
    ts, size = ammann(), expansion()[axis]
    levels = size.shape[1] - 1
    first = ts.children[:, 0, 0]
    second = ts.children[:, 1, 0] if axis == 0 else ts.children[:, 0, 1]
    line = np.full(len(coords), ROOT)      # Q's west-column (north-row) tile
    rest = np.asarray(coords, dtype=np.int64).copy()
    out = np.zeros((len(coords), levels), dtype=np.uint8)
    for level in range(levels):
        head = size[first[line], levels - level - 1]  # the first child's expansion
        down = (ts.shape[line, axis] == 2) & (rest >= head)
        rest -= np.where(down, head, 0)
        out[:, level] = down
        line = np.where(down, second[line], first[line])
    return out, line


def window(row: int, col: int, height: int, width: int, seed: int = 0) -> np.ndarray:
    """Rows row..row+height-1 and columns col..col+width-1 of the seed's tiling
    (coordinates may be negative: the tiling covers [-DOMAIN, DOMAIN) both ways)."""
    _check_domain(row, col, height, width)
    q_row, q_col = origin(seed)
    return _q_window(row + q_row, col + q_col, height, width)


def _check_domain(row: int, col: int, height: int, width: int, inset: int = 0) -> None:
    """CausticsError unless the window lies ``inset`` cells inside the domain (a
    margin's neighbours must fit too)."""
    why = " (one cell in, for the neighbours at the border)" if inset else ""
    for name, start, count in (("row", row, height), ("column", col, width)):
        if not (-DOMAIN + inset <= start and start + count <= DOMAIN - inset):
            raise CausticsError(f"tiling {name}s {start} to {start + count - 1} leave the "
                                f"tiling's domain of {-DOMAIN + inset} to "
                                f"{DOMAIN - 1 - inset}{why}: move the window nearer the "
                                "origin")


def _q_window(row: int, col: int, height: int, width: int) -> np.ndarray:
    """Rows row..row+height-1 and columns col..col+width-1 of Q, by descent."""
    across = _paths(np.arange(col, col + width), 1)[0]
    down = _paths(np.arange(row, row + height), 0)[0]
    children, tile = ammann().children, ROOT
    # Levels where every cell of the window shares its ancestor: one tile.
    differs = np.any(across != across[:1], 0) | np.any(down != down[:1], 0)
    common = int(np.argmax(differs)) if differs.any() else across.shape[1]
    for level in range(common):
        tile = children[tile, down[0, level], across[0, level]]
    tiles = np.full((height, width), tile, dtype=np.int64)
    for level in range(common, across.shape[1]):
        tiles = children[tiles, down[:, level, None], across[None, :, level]]
    return tiles


def aperiodic(width: int, height: int, seed: int = 0, margin: int = 0,
              at: tuple[int, int] = (0, 0)) -> np.ndarray:
    """The ``height`` x ``width`` window whose north-west cell is ``at`` = (row, col)
    of the seed's infinite aperiodic tiling, ``tiles[row, col]``, with ``margin``
    more tiles of the same tiling on every side: the neighbours that decide the
    tile variants on its border (:mod:`caustics.tiling.variants`).

    One seed is one tiling: pools of any size with the same seed agree where
    they overlap (:func:`window` gives any other part of it).  Seeds s and s + 1
    always differ at cell (0, 0) (:func:`origins`), so in any window holding it.
    Otherwise seeds pick the tiling through a hash, so two seeds that are not
    neighbours may share a small window (an Ammann tiling has only 438 different
    8x5 windows) but not, in practice, a large one, and neither may two windows
    away from cell (0, 0).
    """
    width, height = check_size(width, height)
    seed = check_tiling_seed(seed)
    if margin not in (0, 1):
        raise CausticsError(f"tiling margin {margin!r} must be 0 or 1")
    row, col = (int(v) for v in at)
    _check_domain(row, col, height, width, inset=margin)
    return window(row - margin, col - margin, height + 2 * margin, width + 2 * margin, seed)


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
