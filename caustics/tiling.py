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

WEST, NORTH, EAST, SOUTH = range(4)
MAX_SIDE = 100_000  # tiles per side; a 100k x 100k tiling is 10 GB already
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
    rows = np.repeat(np.arange(len(heights)), heights)
    sub_r = np.concatenate([np.arange(h) for h in heights])
    cols = np.repeat(np.arange(len(widths)), widths)
    sub_c = np.concatenate([np.arange(w) for w in widths])
    return ts.children[tiles[rows][:, cols], sub_r[:, None], sub_c[None, :]]


def patch(start: int, steps: int) -> np.ndarray:
    """The patch grown from one tile by ``steps`` substitutions."""
    tiles = np.array([[start]], dtype=np.int64)
    for _ in range(steps):
        tiles = substitute(tiles)
    return tiles


def check_size(width: object, height: object) -> tuple[int, int]:
    """Validate a tiling size (tiles across, tiles down); CausticsError if impossible."""
    out = []
    for name, value in (("width", width), ("height", height)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
            raise CausticsError(f"tiling {name} {value!r} is not an integer: give a whole "
                                "number of tiles, e.g. 34x21")
        if not 1 <= value <= MAX_SIDE:
            raise CausticsError(f"tiling {name} {value} is out of range: use 1 to {MAX_SIDE} "
                                "tiles per side")
        out.append(int(value))
    return out[0], out[1]


def aperiodic(width: int, height: int, seed: int = 0) -> np.ndarray:
    """A ``height`` x ``width`` edge-valid aperiodic tiling, ``tiles[row, col]``.

    The seed picks the start tile and an offset into a patch at least twice the
    requested size, so different seeds give different tilings and the same seed
    always the same one.
    """
    width, height = check_size(width, height)
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(0x711E,)))
    start = int(rng.integers(ammann().count))
    tiles = patch(start, 0)
    # Twice the size (plus a little for 1x1 requests) leaves room for the offset.
    while min(tiles.shape) < 2 * max(width, height) + 8:
        tiles = substitute(tiles)
    r0 = int(rng.integers(tiles.shape[0] - height + 1))
    c0 = int(rng.integers(tiles.shape[1] - width + 1))
    return np.ascontiguousarray(tiles[r0: r0 + height, c0: c0 + width])


def periodic(width: int, height: int) -> np.ndarray:
    """The periodic comparison tiling: :data:`PERIODIC_TILE` repeated."""
    width, height = check_size(width, height)
    return np.full((height, width), PERIODIC_TILE, dtype=np.int64)


@dataclass(frozen=True)
class Mismatch:
    """An edge where two neighbouring tiles disagree."""

    row: int
    col: int
    side: str          # "east" (with (row, col+1)) or "south" (with (row+1, col))
    colours: tuple[int, int]


def mismatches(tiles: np.ndarray, tileset: TileSet | None = None) -> list[Mismatch]:
    """Every edge mismatch of a tiling (empty for a valid one)."""
    edges = (tileset or ammann()).edges[np.asarray(tiles)]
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


def image(tiles: np.ndarray, pixels_per_tile: int = 24) -> np.ndarray:
    """An RGB picture of a tiling, (H*p, W*p, 3) uint8: each tile drawn as four
    triangles in its edge colours (the usual Wang-tile figure), outlined in black."""
    p = pixels_per_tile
    v, u = np.mgrid[0:p, 0:p] + 0.5  # v down (south), u right (east)
    side = np.where(u < v, np.where(u + v < p, WEST, SOUTH), np.where(u + v < p, NORTH, EAST))
    edges = ammann().edges[np.asarray(tiles)]                 # (H, W, 4)
    colours = np.take_along_axis(edges[:, :, None, None, :],
                                 side[None, None, :, :, None], axis=-1)[..., 0]
    rgb = PALETTE[colours]                                    # (H, W, p, p, 3)
    rgb[:, :, [0, -1], :] = 0
    rgb[:, :, :, [0, -1]] = 0
    h, w = edges.shape[:2]
    return rgb.transpose(0, 2, 1, 3, 4).reshape(h * p, w * p, 3)
