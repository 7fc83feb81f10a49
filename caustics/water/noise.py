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

* a corner block ``(L, 2K+1, 2K+1)`` at each tile corner, chosen by the
  tiling vertex there: one block for all (Stam's scheme, "shared"), or one
  per vertex configuration (:mod:`caustics.tiling.variants`), so the water at the
  vertices of a tiling stops being identical;
* an edge block per edge key: vertical edges (west/east) ``(L, N-2K-1, 2K+1)``,
  horizontal edges (north/south) ``(L, 2K+1, N-2K-1)``, chosen by colour,
  orientation and the corner blocks at the edge's two ends (both tiles that
  share the edge know both).  Stam transposes one block for both
  orientations; a horizontal and a vertical edge never meet, so separate
  blocks cost nothing and avoid a mirrored repeat turned by 90 degrees;
* one centre block per Ammann tile ``(L, N-2K-1, N-2K-1)``, shared by its variants.

Every block comes from its own generator,
``default_rng(SeedSequence(seed, spawn_key=(kind, *key)))``, so any block can
be drawn on its own and one seed always gives the same noise; a block's key is
what chooses it (a corner's configuration, an edge's colour and end corners),
not its index in a list.

Seamlessness bit for bit: a tile's border line depends only on the strip
corner + edge + corner of noise, so :class:`TileBuilder` evaluates the operator
once per edge key on that thin strip, once per corner block for the corner
vertex, and overwrites every tile's border with those shared
arrays.  Matching edges are then identical by construction, for any operator;
the interior still equals the operator on the tile's noise, and an assembled
tiling equals the operator applied to the global noise up to float rounding.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from caustics.core.errors import CausticsError
from caustics.tiling import variants
from caustics.tiling.variants import EdgeKey, VariantSet, variant_set

# Block kinds, the first element of each block's RNG spawn key.
CORNER, VERTICAL, HORIZONTAL, CENTRE = 0, 1, 2, 3

Operator = Callable[[np.ndarray], dict[str, np.ndarray]]
"""noise ``(L, R+2K, C+2K)`` -> named outputs ``(..., R, C)`` (a valid local operator)."""


@dataclass(frozen=True)
class NoisePartition:
    """The shared noise blocks of a set of Wang tile variants (sizes in lattice samples).

    ``tile_res`` N (tile edge in lattice steps), ``half_width`` K (operator
    half-width), ``layers`` L (noise samples per lattice point), ``seed``, and
    the ``variants`` whose corners and edges choose the blocks (see
    :mod:`caustics.tiling.variants`; the default, scheme "shared", is Stam's partition).
    Tile index t below is variant id t.
    """

    tile_res: int
    half_width: int
    layers: int
    seed: int = 0
    variants: VariantSet = field(default_factory=lambda: variant_set("shared"))

    def __post_init__(self) -> None:
        n, k = self.tile_res, self.half_width
        if k < 1:
            raise CausticsError(f"kernel half-width {k} is too small: use K >= 1")
        if 2 * k + 1 >= n:
            raise CausticsError(f"kernel half-width {k} is too large for tile_res {n}: "
                                f"need 2K+1 < N, i.e. K <= {(n - 2) // 2} (or raise tile_res)")
        if self.layers < 1:
            raise CausticsError(f"layers {self.layers} must be at least 1")

    @property
    def size(self) -> int:
        """Side of one tile's noise array, N + 2K + 1."""
        return self.tile_res + 2 * self.half_width + 1

    @property
    def n_tiles(self) -> int:
        """Number of tile variants in the set."""
        return len(self.variants.variants)

    def _draw(self, key: tuple[int, ...], rows: int, cols: int) -> np.ndarray:
        seq = np.random.SeedSequence(self.seed, spawn_key=key)
        return np.random.default_rng(seq).standard_normal((self.layers, rows, cols))

    def corner(self, corner: int) -> np.ndarray:
        """Corner block ``corner`` (an id of the variant set), ``(L, 2K+1, 2K+1)``."""
        w = 2 * self.half_width + 1
        # (CORNER, 0) + key: the "shared" scheme's key () gives the paper's one block.
        return self._draw((CORNER, 0, *self.variants.corners[corner]), w, w)

    def edge(self, edge: EdgeKey) -> np.ndarray:
        """The block of an edge key: ``(L, N-2K-1, 2K+1)`` for a vertical (west/east)
        edge, ``(L, 2K+1, N-2K-1)`` for a horizontal one."""
        orientation, colour, first, second = edge
        k, corners = self.half_width, self.variants.corners
        key = (colour, *corners[first], *corners[second])
        if orientation == variants.VERTICAL:
            return self._draw((VERTICAL, *key), self.tile_res - 2 * k - 1, 2 * k + 1)
        return self._draw((HORIZONTAL, *key), 2 * k + 1, self.tile_res - 2 * k - 1)

    def centre(self, tile: int) -> np.ndarray:
        """The centre block of variant ``tile``: its Ammann tile's, ``(L, N-2K-1, N-2K-1)``."""
        m = self.tile_res - 2 * self.half_width - 1
        return self._draw((CENTRE, int(self.variants.tile_table[tile])), m, m)

    def strip(self, edge: EdgeKey) -> np.ndarray:
        """Noise under a border line: its first corner, the edge, its second corner,
        stacked north to south (vertical) or west to east (horizontal)."""
        axis = 1 if edge[0] == variants.VERTICAL else 2
        return np.concatenate([self.corner(edge[2]), self.edge(edge), self.corner(edge[3])],
                              axis=axis)

    def tile_noise(self, tile: int) -> np.ndarray:
        """A variant's input noise over lattice points -K..N+K: ``(L, N+2K+1, N+2K+1)``."""
        if not 0 <= tile < self.n_tiles:
            raise CausticsError(f"tile index {tile} out of range: use 0..{self.n_tiles - 1}")
        n, w = self.tile_res, 2 * self.half_width + 1
        west, north, east, south = self.variants.edge_keys(tile)
        nw, ne, se, sw = (int(c) for c in self.variants.corner_table[tile])
        noise = np.empty((self.layers, self.size, self.size))
        lo, mid, hi = slice(0, w), slice(w, n), slice(n, n + w)
        for rows, cols, corner in ((lo, lo, nw), (lo, hi, ne), (hi, hi, se), (hi, lo, sw)):
            noise[:, rows, cols] = self.corner(corner)
        noise[:, mid, lo] = self.edge(west)
        noise[:, mid, hi] = self.edge(east)
        noise[:, lo, mid] = self.edge(north)
        noise[:, hi, mid] = self.edge(south)
        noise[:, mid, mid] = self.centre(tile)
        return noise

    def global_noise(self, tiling: np.ndarray) -> np.ndarray:
        """Noise of a whole tiling of variant ids ``tiles[row, col]``:
        ``(L, H*N+2K+1, W*N+2K+1)``.

        Neighbouring tiles' noise overlaps on 2K+1 lattice lines; it agrees there
        for a consistent tiling (a CausticsError names the first mismatch).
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
                    raise CausticsError(f"tiling is not consistent at tile ({r}, {c}): "
                                        "neighbouring edges and corners must match")
                view[...] = block
        return out


class TileBuilder:
    """Builds tiles one at a time from an operator, sharing border profiles.

    Border profiles (per edge key) and corner values (per corner id) are
    computed lazily and cached, so streaming tiles one by one costs the same
    as building all of them at once.
    """

    def __init__(self, operator: Operator, partition: NoisePartition) -> None:
        self.operator = operator
        self.partition = partition
        self._profiles: dict[EdgeKey, dict[str, np.ndarray]] = {}
        self._corners: dict[int, dict[str, np.ndarray]] = {}

    def _profile(self, edge: EdgeKey) -> dict[str, np.ndarray]:
        if edge not in self._profiles:  # (..., N+1, 1) vertical, (..., 1, N+1) horizontal
            self._profiles[edge] = self.operator(self.partition.strip(edge))
        return self._profiles[edge]

    def _corner_value(self, corner: int) -> dict[str, np.ndarray]:
        if corner not in self._corners:  # (..., 1, 1)
            self._corners[corner] = self.operator(self.partition.corner(corner))
        return self._corners[corner]

    def tile(self, index: int) -> dict[str, np.ndarray]:
        """Operator outputs of one variant, each ``(..., N+1, N+1)``, borders shared."""
        n = self.partition.tile_res
        out = self.operator(self.partition.tile_noise(index))
        west, north, east, south = (self._profile(e)
                                    for e in self.partition.variants.edge_keys(index))
        nw, ne, se, sw = (self._corner_value(int(c))
                          for c in self.partition.variants.corner_table[index])
        for name, values in out.items():
            values[..., 0] = west[name][..., 0]
            values[..., n] = east[name][..., 0]
            values[..., 0, :] = north[name][..., 0, :]
            values[..., n, :] = south[name][..., 0, :]
            for (i, j), corner in (((0, 0), nw), ((0, n), ne), ((n, n), se), ((n, 0), sw)):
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
