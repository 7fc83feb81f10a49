"""Stam's noise partition and the generic builder of seamless Wang texture tiles.

A texture tile is computed by a local *operator*: the value at a lattice point
depends only on the (2K+1) x (2K+1) noise samples centred on it (Stam 1997, §3).
Tiles and noise share one lattice: tile (row r, col c) of a tiling has an
(N+1) x (N+1) vertex grid whose vertex (i, j) is global lattice point
(r*N + i, c*N + j), so a border line of vertices belongs to both neighbours.
Its input noise covers lattice points -K .. N+K on both axes: an array
``(L, N+2K+1, N+2K+1)`` of L independent noise layers (what a layer means is
the operator's business: :mod:`caustics.water` draws two per kept temporal
harmonic, the real and imaginary parts of the noise's spectrum there).

Each axis of that array splits into three ranges::

    [0, 2K]        2K+1 samples  strip straddling the west (north) border
    [2K+1, N-1]    N-2K-1        middle
    [N, N+2K]      2K+1          strip straddling the east (south) border

giving Stam's Figure 4 blocks (sizes grow by one over the paper's because
our tiles are vertex grids, so border vertices are shared, not adjacent):

* one corner block ``(L, 2K+1, 2K+1)``, used at all four corners of every tile
  (every tile corner meets three arbitrary other tiles);
* one edge block per (colour, orientation): vertical edges (west/east) use
  ``V[colour]`` of shape ``(L, N-2K-1, 2K+1)``, horizontal edges (north/south)
  ``Hz[colour]`` of shape ``(L, 2K+1, N-2K-1)``.  Stam transposes one block
  for both orientations; a horizontal and a vertical edge never meet, so
  separate blocks cost nothing and avoid a visible mirrored repeat of the
  same noise turned by 90 degrees wherever a colour appears both ways;
* one centre block per tile ``(L, N-2K-1, N-2K-1)``.

Every block comes from its own generator,
``default_rng(SeedSequence(seed, spawn_key=(kind, index)))``, so any block can
be drawn on its own and one seed always gives the same noise.

Seamlessness bit for bit: a tile's border line depends only on the strip
corner + edge + corner of noise, so :class:`TileBuilder` evaluates the operator
once per (orientation, colour) on that thin strip, once on the corner block for
the corner vertex, and overwrites every tile's border with those shared
arrays.  Matching edges are then identical by construction, for any operator;
the interior still equals the operator on the tile's noise, and an assembled
tiling equals the operator applied to the global noise up to float rounding.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from .errors import CausticsError
from .tiling import EAST, NORTH, SOUTH, WEST, ammann

# Block kinds, the first element of each block's RNG spawn key.
CORNER, VERTICAL, HORIZONTAL, CENTRE = 0, 1, 2, 3

Operator = Callable[[np.ndarray], dict[str, np.ndarray]]
"""noise ``(L, R+2K, C+2K)`` -> named outputs ``(..., R, C)`` (a valid local operator)."""


def ammann_edges() -> tuple[tuple[int, int, int, int], ...]:
    """Edge colours [west, north, east, south] of the 16 Ammann tiles and the
    periodic comparison tile (index 16, west == east and north == south)."""
    return tuple(tuple(int(c) for c in row) for row in ammann().edges)


@dataclass(frozen=True)
class NoisePartition:
    """The shared noise blocks of a Wang tile set (sizes in lattice samples).

    ``tile_res`` N (tile edge in lattice steps), ``half_width`` K (operator
    half-width), ``layers`` L (noise samples per lattice point), ``seed``, and
    ``edges[t] = (west, north, east, south)`` colours of tile t.
    """

    tile_res: int
    half_width: int
    layers: int
    seed: int = 0
    edges: tuple[tuple[int, int, int, int], ...] = ammann_edges()

    def __post_init__(self) -> None:
        n, k = self.tile_res, self.half_width
        if k < 1:
            raise CausticsError(f"kernel half-width {k} is too small: use K >= 1")
        if 2 * k + 1 >= n:
            raise CausticsError(f"kernel half-width {k} is too large for tile_res {n}: "
                                f"need 2K+1 < N, i.e. K <= {(n - 2) // 2} (or raise tile_res)")
        if self.layers < 1:
            raise CausticsError(f"layers {self.layers} must be at least 1")
        if not self.edges or any(len(e) != 4 or min(e) < 0 for e in self.edges):
            raise CausticsError("tile edges must list 4 non-negative colours per tile")

    @property
    def size(self) -> int:
        """Side of one tile's noise array, N + 2K + 1."""
        return self.tile_res + 2 * self.half_width + 1

    @property
    def n_tiles(self) -> int:
        """Number of tiles in the set."""
        return len(self.edges)

    def _draw(self, kind: int, index: int, rows: int, cols: int) -> np.ndarray:
        seq = np.random.SeedSequence(self.seed, spawn_key=(kind, index))
        return np.random.default_rng(seq).standard_normal((self.layers, rows, cols))

    def corner(self) -> np.ndarray:
        """The corner block, ``(L, 2K+1, 2K+1)``."""
        w = 2 * self.half_width + 1
        return self._draw(CORNER, 0, w, w)

    def vertical(self, colour: int) -> np.ndarray:
        """West/east edge block of ``colour``, ``(L, N-2K-1, 2K+1)``."""
        k = self.half_width
        return self._draw(VERTICAL, colour, self.tile_res - 2 * k - 1, 2 * k + 1)

    def horizontal(self, colour: int) -> np.ndarray:
        """North/south edge block of ``colour``, ``(L, 2K+1, N-2K-1)``."""
        k = self.half_width
        return self._draw(HORIZONTAL, colour, 2 * k + 1, self.tile_res - 2 * k - 1)

    def centre(self, tile: int) -> np.ndarray:
        """The centre block of ``tile``, ``(L, N-2K-1, N-2K-1)``."""
        m = self.tile_res - 2 * self.half_width - 1
        return self._draw(CENTRE, tile, m, m)

    def vertical_strip(self, colour: int) -> np.ndarray:
        """Noise under a west/east border line: corner, edge, corner stacked north to south."""
        c = self.corner()
        return np.concatenate([c, self.vertical(colour), c], axis=1)

    def horizontal_strip(self, colour: int) -> np.ndarray:
        """Noise under a north/south border line: corner, edge, corner west to east."""
        c = self.corner()
        return np.concatenate([c, self.horizontal(colour), c], axis=2)

    def tile_noise(self, tile: int) -> np.ndarray:
        """A tile's input noise over lattice points -K..N+K: ``(L, N+2K+1, N+2K+1)``."""
        if not 0 <= tile < self.n_tiles:
            raise CausticsError(f"tile index {tile} out of range: use 0..{self.n_tiles - 1}")
        n, w = self.tile_res, 2 * self.half_width + 1
        west, north, east, south = self.edges[tile]
        noise = np.empty((self.layers, self.size, self.size))
        lo, mid, hi = slice(0, w), slice(w, n), slice(n, n + w)
        corner = self.corner()
        for rows in (lo, hi):
            for cols in (lo, hi):
                noise[:, rows, cols] = corner
        noise[:, mid, lo] = self.vertical(west)
        noise[:, mid, hi] = self.vertical(east)
        noise[:, lo, mid] = self.horizontal(north)
        noise[:, hi, mid] = self.horizontal(south)
        noise[:, mid, mid] = self.centre(tile)
        return noise

    def global_noise(self, tiling: np.ndarray) -> np.ndarray:
        """Noise of a whole tiling ``tiles[row, col]``: ``(L, H*N+2K+1, W*N+2K+1)``.

        Neighbouring tiles' noise overlaps on 2K+1 lattice lines; it agrees there
        for an edge-valid tiling (a CausticsError names the first mismatch).
        """
        tiling = np.asarray(tiling)
        n, size = self.tile_res, self.size
        rows, cols = tiling.shape
        out = np.full((self.layers, rows * n + 2 * self.half_width + 1,
                       cols * n + 2 * self.half_width + 1), np.nan)
        for r in range(rows):
            for c in range(cols):
                block = self.tile_noise(int(tiling[r, c]))
                view = out[:, r * n: r * n + size, c * n: c * n + size]
                placed = ~np.isnan(view)
                if not np.array_equal(view[placed], block[placed]):
                    raise CausticsError(f"tiling is not edge-valid at tile ({r}, {c}): "
                                        "neighbouring edge colours must match")
                view[...] = block
        return out


class TileBuilder:
    """Builds tiles one at a time from an operator, sharing border profiles.

    Border profiles are computed lazily and cached, so streaming tiles one by
    one costs the same as building all of them at once.
    """

    def __init__(self, operator: Operator, partition: NoisePartition) -> None:
        self.operator = operator
        self.partition = partition
        self._vertical: dict[int, dict[str, np.ndarray]] = {}
        self._horizontal: dict[int, dict[str, np.ndarray]] = {}
        self._corner: dict[str, np.ndarray] | None = None

    def _vertical_profile(self, colour: int) -> dict[str, np.ndarray]:
        if colour not in self._vertical:  # (..., N+1, 1)
            self._vertical[colour] = self.operator(self.partition.vertical_strip(colour))
        return self._vertical[colour]

    def _horizontal_profile(self, colour: int) -> dict[str, np.ndarray]:
        if colour not in self._horizontal:  # (..., 1, N+1)
            self._horizontal[colour] = self.operator(self.partition.horizontal_strip(colour))
        return self._horizontal[colour]

    def _corner_value(self) -> dict[str, np.ndarray]:
        if self._corner is None:  # (..., 1, 1)
            self._corner = self.operator(self.partition.corner())
        return self._corner

    def tile(self, index: int) -> dict[str, np.ndarray]:
        """Operator outputs of one tile, each ``(..., N+1, N+1)``, borders shared."""
        n = self.partition.tile_res
        out = self.operator(self.partition.tile_noise(index))
        edge = self.partition.edges[index]
        west, east = self._vertical_profile(edge[WEST]), self._vertical_profile(edge[EAST])
        north = self._horizontal_profile(edge[NORTH])
        south = self._horizontal_profile(edge[SOUTH])
        corner = self._corner_value()
        for name, values in out.items():
            values[..., 0] = west[name][..., 0]
            values[..., n] = east[name][..., 0]
            values[..., 0, :] = north[name][..., 0, :]
            values[..., n, :] = south[name][..., 0, :]
            for i in (0, n):
                for j in (0, n):
                    values[..., i, j] = corner[name][..., 0, 0]
        return out


def build_tiles(operator: Operator, partition: NoisePartition) -> list[dict[str, np.ndarray]]:
    """Every tile of the set: ``[tile] -> {name: (..., N+1, N+1)}``."""
    builder = TileBuilder(operator, partition)
    return [builder.tile(t) for t in range(partition.n_tiles)]


def assemble(tiles: Sequence[np.ndarray], tiling: np.ndarray, tile_res: int) -> np.ndarray:
    """Lay per-tile vertex grids ``tiles[t]`` of shape (..., N+1, N+1) as a tiling.

    Returns (..., H*N+1, W*N+1); shared border lines are written by both
    neighbours, which is harmless because they are identical.
    """
    tiling = np.asarray(tiling)
    n = tile_res
    rows, cols = tiling.shape
    lead = tiles[0].shape[:-2]
    out = np.empty(lead + (rows * n + 1, cols * n + 1), dtype=tiles[0].dtype)
    for r in range(rows):
        for c in range(cols):
            out[..., r * n: r * n + n + 1, c * n: c * n + n + 1] = tiles[int(tiling[r, c])]
    return out
