"""Tile variants: an Ammann tile together with the configurations at its corners.

Stam's noise partition gives every tile the same corner noise block, so the
water is identical near every vertex of a tiling.  Here each tiling *vertex*
gets a corner block chosen by its configuration, each *edge* a block chosen by
its colour, orientation and the configurations at its two ends, and a tile
becomes a *variant*: its tile index plus the corner ids at its four corners.
This module derives, from the substitution rules alone, every variant that can
occur in a legal tiling, and assigns variants to the cells of a tiling.  It
knows nothing about noise, GL or files.

Conventions (as in :mod:`caustics.tiling`): tilings are ``tiles[row, col]``
with row 0 north; a tile's edge colours are ``[west, north, east, south]``.
A tiling vertex is named by the 2x2 tiles around it, listed clockwise from the
north-west: ``(nw, ne, se, sw)``; a tile's corners are listed in the same order
``(nw, ne, se, sw)`` and its edges as ``(west, north, east, south)``.

Corner schemes (the ``scheme`` argument):

* ``"shared"``: the paper's partition; every vertex, the periodic comparison
  tile's included, has the key ``()``, so there is one corner block.  The
  comparison tile repeats one tile, so its four corners are equal anyway, and
  sharing the one block keeps ``--corners shared`` the bake it always was
  (variant id == tile index, one block per edge colour and orientation).
* ``"config"``: the key is the four tiles around the vertex, ``(nw, ne, se, sw)``.
* ``"star"``: the key is the four edge colours meeting at the vertex, clockwise
  from north: ``(north, east, south, west)``, where *north* is the vertical edge
  between the nw and ne tiles (nw's east edge), *east* the horizontal edge
  between ne and se (ne's south edge), *south* the vertical edge between sw and
  se (sw's east edge) and *west* the horizontal edge between nw and sw (nw's
  south edge).

In ``"config"`` and ``"star"`` the periodic tile (:data:`tiling.PERIODIC_TILE`,
which tiles only with itself) has its own corner key, ``(16, 16, 16, 16)`` or
``(6, 7, 6, 7)``, so it never shares a block with an Ammann vertex.

Edges are keyed ``(orientation, colour, first, second)``: ``orientation`` is
:data:`VERTICAL` (a west/east edge) or :data:`HORIZONTAL` (north/south), and
``first``/``second`` are the corner ids at its ends: north then south for a
vertical edge, west then east for a horizontal one.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache, cached_property

import numpy as np

from caustics.core.errors import CausticsError
from caustics.tiling import ammann as tiling
from caustics.tiling.ammann import EAST, NORTH, SOUTH, WEST

SCHEMES = ("shared", "star", "config")
VERTICAL, HORIZONTAL = "vertical", "horizontal"
MAX_K = 4  # largest patch side offered: corners need 2, variants 3
_BASE = 64  # > every tile index (16) and colour (7): packs a key into one int

CornerKey = tuple[int, ...]
EdgeKey = tuple[str, int, int, int]
Variant = tuple[int, int, int, int, int]  # (tile, nw, ne, se, sw) corner ids


def check_scheme(scheme: object) -> str:
    """``scheme`` if it is one of :data:`SCHEMES`, else a CausticsError."""
    if scheme not in SCHEMES:
        raise CausticsError(f"corner scheme {scheme!r} is unknown: use one of "
                            f"{', '.join(SCHEMES)}")
    return str(scheme)

# --- legal patches --------------------------------------------------------------------


def windows(tiles: np.ndarray, k: int) -> np.ndarray:
    """Every k x k window of ``tiles`` (R, C), as an ((R-k+1)*(C-k+1), k, k) array,
    row-major by the window's north-west tile."""
    view = np.lib.stride_tricks.sliding_window_view(np.asarray(tiles), (k, k))
    return view.reshape(-1, k, k)


def _start_patch(tile: int, k: int) -> np.ndarray:
    """sigma^n(tile) for the smallest n whose sides are both at least k."""
    tiles = tiling.patch(tile, 0)
    while min(tiles.shape) < k:
        tiles = tiling.substitute(tiles)
    return tiles


@cache
def legal_patches(k: int) -> np.ndarray:
    """Every k x k patch of a legal Ammann tiling: a read-only (n, k, k) int64
    array, sorted lexicographically by the row-major tile indices.

    *Legal* means the substitution's language: a patch is legal when it occurs
    in some sigma^n(t) (the patches :func:`tiling.aperiodic` cuts windows from).

    The set is the fixed point of a closure.  Start: every k x k window of
    sigma^n_t(t) for each tile t, with n_t the first step whose patch has both
    sides >= k; these are legal by definition.  Step: substitute every known
    patch P and add every k x k window of sigma(P); sigma(P) is a patch of
    sigma^{n+1}(t) wherever P is one of sigma^n(t), so nothing illegal enters.

    Completeness.  (1) A k x k window W of sigma^{n+1}(t) is covered by the
    blocks of at most k x k parent tiles (blocks are 1 or 2 tiles per side, so
    k consecutive rows or columns meet at most k parent blocks).  When
    sigma^n(t) has both sides >= k those parents extend to a k x k window P of
    sigma^n(t), and W is a window of sigma(P).  By induction on n >= n_t every
    window of sigma^n(t) is in the fixed point.  (2) The substitution is
    primitive (every tile occurs in sigma^m(u) for every u and every m >= 5),
    so a window of sigma^n(t) is also a window of sigma^{n+m}(u) for every u
    and every large m: every legal window is found.  Windows of sigma(P) exist
    because a window of a legal tiling is a substitution patch (block sizes
    agree along its rows and columns), which :func:`tiling.substitute` checks.

    The edge rules alone are weaker: they admit 87 2x2 windows, of which only
    these 51 are legal (3x3: 286 and 102), so a window that merely matches
    edges may hold a vertex no substitution tiling has.  Tilings in no
    substitution hull (e.g. with a fault line of infinite supertiles) are not
    covered.
    """
    if isinstance(k, bool) or not isinstance(k, int) or not 1 <= k <= MAX_K:
        raise CausticsError(f"patch side {k!r} is out of range: use 1 to {MAX_K}")
    known: dict[bytes, np.ndarray] = {}
    todo = [w for t in range(tiling.ammann().count) for w in windows(_start_patch(t, k), k)]
    while todo:
        patch = todo.pop()
        if patch.tobytes() in known:
            continue
        known[patch.tobytes()] = patch
        todo.extend(w for w in windows(tiling.substitute(patch), k)
                    if w.tobytes() not in known)
    flat = np.array([p.ravel() for p in known.values()], dtype=np.int64)
    flat = flat[np.lexsort(flat.T[::-1])]
    out = flat.reshape(-1, k, k)
    out.flags.writeable = False
    return out

# --- corner keys ----------------------------------------------------------------------


def vertex_keys(tiles: np.ndarray, scheme: str) -> np.ndarray:
    """The corner key of every interior vertex of ``tiles`` (R, C) >= 2 x 2:
    an (R-1, C-1, m) int array, ``[i, j]`` the vertex between rows i, i+1 and
    columns j, j+1; m = 4 for "config" and "star", 0 for "shared"."""
    t = np.asarray(tiles, dtype=np.int64)
    nw, ne, se, sw = t[:-1, :-1], t[:-1, 1:], t[1:, 1:], t[1:, :-1]
    scheme = check_scheme(scheme)
    if scheme == "shared":
        return np.zeros(nw.shape + (0,), dtype=np.int64)
    if scheme == "config":
        return np.stack([nw, ne, se, sw], axis=-1)
    e = tiling.ammann().edges
    return np.stack([e[nw, EAST], e[ne, SOUTH], e[sw, EAST], e[nw, SOUTH]], axis=-1)


def corner_key(window: np.ndarray, scheme: str) -> CornerKey:
    """The corner key of the vertex at the centre of a 2x2 ``window``."""
    window = np.asarray(window)
    if window.shape != (2, 2):
        raise CausticsError(f"a corner key needs a 2x2 window of tiles, not {window.shape}")
    return tuple(int(c) for c in vertex_keys(window, scheme)[0, 0])


def _pack(keys: np.ndarray) -> np.ndarray:
    """(..., m) keys -> (...) ints, one per distinct key, in the keys' lexicographic
    order (first component most significant)."""
    return keys @ (_BASE ** np.arange(keys.shape[-1] - 1, -1, -1, dtype=np.int64))


def _centre_corner_keys(patch: np.ndarray, scheme: str) -> tuple[CornerKey, ...]:
    """Keys of the centre tile's (nw, ne, se, sw) corners in a 3x3 patch."""
    keys = vertex_keys(patch, scheme)  # (2, 2, m): [0,0] is the centre's nw corner
    return tuple(tuple(int(c) for c in keys[i, j]) for i, j in ((0, 0), (0, 1), (1, 1), (1, 0)))


def _periodic_patch() -> np.ndarray:
    return np.full((3, 3), tiling.PERIODIC_TILE, dtype=np.int64)

# --- the variant set ------------------------------------------------------------------


@dataclass(frozen=True)
class VariantSet:
    """Every corner, edge and tile variant of one corner ``scheme``.

    ``corners[i]`` is the key of corner block i; ``edges[i]`` the key
    ``(orientation, colour, first, second)`` of edge block i; ``variants[i]``
    the ``(tile, nw, ne, se, sw)`` corner ids of variant i.  All three are
    sorted, so ids are stable.  The periodic comparison tile is included.
    """

    scheme: str
    corners: tuple[CornerKey, ...]
    edges: tuple[EdgeKey, ...]
    variants: tuple[Variant, ...]

    @cached_property
    def _corner_codes(self) -> np.ndarray:  # increasing, since corners are sorted
        keys = np.array(self.corners, dtype=np.int64)
        return _pack(keys.reshape(len(self.corners), len(self.corners[0])))

    @cached_property
    def _variant_codes(self) -> np.ndarray:
        return self._variant_code(*np.array(self.variants, dtype=np.int64).T)

    @cached_property
    def _edge_index(self) -> dict[EdgeKey, int]:
        return {key: i for i, key in enumerate(self.edges)}

    @cached_property
    def _variant_index(self) -> dict[Variant, int]:
        return {key: i for i, key in enumerate(self.variants)}

    def _variant_code(self, tile: np.ndarray, *corners: np.ndarray) -> np.ndarray:
        n = len(self.corners)
        return np.ravel_multi_index((tile, *corners), (tiling.PERIODIC_TILE + 1,) + (n,) * 4)

    def corner_id(self, key: CornerKey) -> int:
        """The id of a corner key; CausticsError if it never occurs."""
        try:
            return self.corners.index(tuple(key))
        except ValueError:
            raise CausticsError(f"corner {key} never occurs in a legal tiling "
                                f"(scheme {self.scheme!r})") from None

    def variant_of(self, tile: int, nw: int, ne: int, se: int, sw: int) -> int:
        """The id of the variant of ``tile`` with these corner ids."""
        key = (int(tile), int(nw), int(ne), int(se), int(sw))
        if key in self._variant_index:
            return self._variant_index[key]
        raise CausticsError(f"tile {tile} with corners {key[1:]} never occurs in a legal "
                            f"tiling (scheme {self.scheme!r})")

    def edge_keys(self, variant: int) -> tuple[EdgeKey, EdgeKey, EdgeKey, EdgeKey]:
        """Keys of a variant's (west, north, east, south) edges."""
        return _edges_of(*self.variants[variant])

    def edge_ids(self, variant: int) -> tuple[int, int, int, int]:
        """Edge block ids of a variant's (west, north, east, south) edges."""
        w, n, e, s = (self._edge_index[k] for k in self.edge_keys(variant))
        return w, n, e, s

    @cached_property
    def corner_table(self) -> np.ndarray:
        """(variants, 4) int: the (nw, ne, se, sw) corner ids of every variant."""
        return np.array([v[1:] for v in self.variants], dtype=np.int64).reshape(-1, 4)

    @cached_property
    def edge_table(self) -> np.ndarray:
        """(variants, 4) int: the (west, north, east, south) edge ids of every variant."""
        return np.array([self.edge_ids(v) for v in range(len(self.variants))],
                        dtype=np.int64).reshape(-1, 4)

    @cached_property
    def tile_table(self) -> np.ndarray:
        """(variants,) int: the tile of every variant."""
        return np.array([v[0] for v in self.variants], dtype=np.int64)

    def corner_ids(self, tiles: np.ndarray) -> np.ndarray:
        """Corner id of every interior vertex of an edge-valid ``tiles`` (R, C):
        (R-1, C-1); CausticsError naming the first vertex that never occurs."""
        ids, missing = _lookup(self._corner_codes, _pack(vertex_keys(tiles, self.scheme)))
        if missing is not None:
            r, c = missing
            raise CausticsError(
                f"the tiles {np.asarray(tiles)[r:r + 2, c:c + 2].tolist()} around the vertex "
                f"south-east of tile ({r}, {c}) never meet in a legal Ammann tiling "
                f"(corner scheme {self.scheme!r}): use a tiling from caustics.tiling")
        return ids

    def assign(self, tiles_with_margin: np.ndarray) -> np.ndarray:
        """Variant ids ``(H, W)`` of the inner cells of an (H+2) x (W+2) tiling
        window; the one-tile margin supplies the neighbours that decide the
        corners on the border.  CausticsError if the window is too small, not
        tiles, not edge-valid, or holds a vertex or variant that never occurs."""
        t = _checked_window(tiles_with_margin)
        ids = self.corner_ids(t)
        inner = t[1:-1, 1:-1]
        codes = self._variant_code(inner, ids[:-1, :-1], ids[:-1, 1:], ids[1:, 1:],
                                   ids[1:, :-1])
        out, missing = _lookup(self._variant_codes, codes)
        if missing is not None:
            r, c = missing
            raise CausticsError(
                f"the 3x3 tiles {t[r:r + 3, c:c + 3].tolist()} around inner cell ({r}, {c}) "
                f"never occur in a legal Ammann tiling (corner scheme {self.scheme!r}): "
                "use a tiling from caustics.tiling")
        return out


def _lookup(table: np.ndarray, codes: np.ndarray
            ) -> tuple[np.ndarray, tuple[int, int] | None]:
    """Indices of ``codes`` in the sorted ``table``, and the (row, col) of the first
    code that is not in it (None if all are)."""
    ids = np.minimum(np.searchsorted(table, codes), len(table) - 1)
    bad = np.argwhere(table[ids] != codes)
    return ids, (None if len(bad) == 0 else (int(bad[0][0]), int(bad[0][1])))


def _checked_window(tiles: object) -> np.ndarray:
    """An (H+2, W+2) int64 tiling window with H, W >= 1, in-range and edge-valid."""
    t = np.asarray(tiles)
    if t.ndim != 2 or min(t.shape) < 3:
        raise CausticsError(f"a tiling window of shape {t.shape} is too small: give the "
                            "H x W cells plus a one-tile margin, at least 3 x 3 tiles")
    if not np.issubdtype(t.dtype, np.integer):
        raise CausticsError(f"a tiling window must hold tile indices, not {t.dtype} values")
    if t.min() < 0 or t.max() > tiling.PERIODIC_TILE:
        raise CausticsError(f"tile indices must be 0..{tiling.PERIODIC_TILE}, found "
                            f"{int(t.min())}..{int(t.max())}")
    t = t.astype(np.int64)
    bad = tiling.mismatches(t)
    if bad:
        m = bad[0]
        raise CausticsError(f"the tiling window is not edge-valid: tile ({m.row}, {m.col}) "
                            f"and its {m.side} neighbour disagree ({len(bad)} mismatches)")
    return t


def _edges_of(tile: int, nw: int, ne: int, se: int, sw: int
              ) -> tuple[EdgeKey, EdgeKey, EdgeKey, EdgeKey]:
    """Keys of the (west, north, east, south) edges of a variant."""
    c = [int(x) for x in tiling.ammann().edges[tile]]
    return ((VERTICAL, c[WEST], nw, sw), (HORIZONTAL, c[NORTH], nw, ne),
            (VERTICAL, c[EAST], ne, se), (HORIZONTAL, c[SOUTH], sw, se))


@cache
def variant_set(scheme: str) -> VariantSet:
    """The complete :class:`VariantSet` of a scheme, from :func:`legal_patches` (3)
    (a tile's four corners are decided by its 3x3 neighbourhood) and the
    periodic tile's 3x3 patch."""
    scheme = check_scheme(scheme)
    patches = list(legal_patches(3)) + [_periodic_patch()]
    corner_keys = [(int(p[1, 1]), _centre_corner_keys(p, scheme)) for p in patches]
    corners = tuple(sorted({k for _, keys in corner_keys for k in keys}))
    index = {k: i for i, k in enumerate(corners)}
    variants = tuple(sorted({(tile, *(index[k] for k in keys)) for tile, keys in corner_keys}))
    edges = tuple(sorted({e for v in variants for e in _edges_of(*v)}))
    return VariantSet(scheme, corners, edges, variants)

# --- statistics -----------------------------------------------------------------------


@cache
def patch_frequencies(k: int) -> np.ndarray:
    """Limit frequency of each :func:`legal_patches` (k) patch as the k x k window
    whose north-west tile is a random tile of a large Ammann tiling (read-only).

    The window at a child tile lies inside the substitution of the window at its
    parent, so windows substitute like tiles: ``M[P, Q]`` counts the children
    of P's north-west tile whose window in sigma(P) is Q, and the frequencies
    are M's left Perron-Frobenius vector (as :func:`tiling.frequencies`).
    """
    patches = legal_patches(k)
    index = {p.tobytes(): i for i, p in enumerate(patches)}
    m = np.zeros((len(patches), len(patches)))
    shape = tiling.ammann().shape
    for i, p in enumerate(patches):
        s = tiling.substitute(p)
        for a in range(shape[p[0, 0], 0]):
            for b in range(shape[p[0, 0], 1]):
                m[i, index[np.ascontiguousarray(s[a:a + k, b:b + k]).tobytes()]] += 1
    f = np.full(len(patches), 1.0 / len(patches))
    for _ in range(2000):
        g = f @ m
        g /= g.sum()
        done = np.abs(g - f).max() < 1e-15
        f = g
        if done:
            break
    f.flags.writeable = False
    return f


def corner_frequencies(scheme: str) -> dict[CornerKey, float]:
    """Limit frequency of each corner key over the vertices of an Ammann tiling
    (exact, from :func:`patch_frequencies` (2); the periodic tile is left out)."""
    out: dict[CornerKey, float] = {}
    for p, f in zip(legal_patches(2), patch_frequencies(2), strict=True):
        key = corner_key(p, scheme)
        out[key] = out.get(key, 0.0) + float(f)
    return out


def variant_frequencies(scheme: str) -> dict[Variant, float]:
    """Limit frequency of each variant over the tiles of an Ammann tiling (exact,
    from :func:`patch_frequencies` (3): a tile is the centre of one 3x3 window)."""
    vs = variant_set(scheme)
    out: dict[Variant, float] = {}
    for p, f in zip(legal_patches(3), patch_frequencies(3), strict=True):
        ids = (vs.corner_id(k) for k in _centre_corner_keys(p, scheme))
        v = vs.variants[vs.variant_of(int(p[1, 1]), *ids)]
        out[v] = out.get(v, 0.0) + float(f)
    return out


def counted_frequencies(tiles: np.ndarray, scheme: str) -> dict[CornerKey, float]:
    """Corner-key frequencies counted over the interior vertices of ``tiles``
    (an estimate of :func:`corner_frequencies` from one tiling)."""
    keys = vertex_keys(tiles, scheme)
    flat = keys.reshape(keys.shape[0] * keys.shape[1], keys.shape[2])
    uniq, counts = np.unique(flat, axis=0, return_counts=True)
    return {tuple(int(c) for c in u): n / len(flat) for u, n in zip(uniq, counts, strict=True)}


def collision(frequencies: dict) -> float:
    """sum p^2: the chance that two random vertices (tiles) share a block."""
    return float(sum(p * p for p in frequencies.values()))


@dataclass(frozen=True)
class SchemeStats:
    """Sizes and repetition of a scheme.  ``corners``/``edges``/``variants``
    count blocks including the periodic tile's; ``ammann_*`` count only what
    Ammann tilings use; ``*_collision`` are sum p^2 over Ammann vertices/tiles."""

    scheme: str
    corners: int
    edges: int
    variants: int
    ammann_corners: int
    ammann_edges: int
    ammann_variants: int
    corner_collision: float
    variant_collision: float


def scheme_stats(scheme: str) -> SchemeStats:
    """The :class:`SchemeStats` of one scheme (exact limit frequencies)."""
    vs = variant_set(scheme)
    ammann = [i for i, v in enumerate(vs.variants) if v[0] != tiling.PERIODIC_TILE]
    edges = {e for i in ammann for e in vs.edge_ids(i)}
    corners = {c for i in ammann for c in vs.variants[i][1:]}
    return SchemeStats(scheme, len(vs.corners), len(vs.edges), len(vs.variants),
                       len(corners), len(edges), len(ammann),
                       collision(corner_frequencies(scheme)),
                       collision(variant_frequencies(scheme)))
