"""Tile variants: the derived patch sets are complete and legal, corner and edge
ids agree between neighbours, the shared scheme is the paper's, errors are one line."""

from __future__ import annotations

import numpy as np
import pytest

from caustics.core.errors import CausticsError
from caustics.tiling import ammann as tiling
from caustics.tiling import variants

NW, NE, SE, SW = range(4)
W_, N_, E_, S_ = range(4)
SIZES = [(5, 3), (40, 30), (200, 200)]


def codes(patches: np.ndarray) -> np.ndarray:
    """One int per (n, k, k) patch, base 17 (k <= 3 fits easily)."""
    flat = patches.reshape(len(patches), -1).astype(np.int64)
    return flat @ (17 ** np.arange(flat.shape[1], dtype=np.int64))


def window_codes(tiles: np.ndarray, k: int) -> np.ndarray:
    return np.unique(codes(variants.windows(tiles, k)))


@pytest.mark.parametrize("k, count", [(2, 51), (3, 102)])
def test_patch_sets_are_sorted_unique_edge_valid(k, count):
    patches = variants.legal_patches(k)
    assert patches.shape == (count, k, k) and not patches.flags.writeable
    assert variants.legal_patches(k) is patches  # cached
    flat = [tuple(p.ravel()) for p in patches]
    assert flat == sorted(set(flat))
    assert all(tiling.mismatches(p) == [] for p in patches)


@pytest.mark.parametrize("k", [2, 3])
def test_closure_is_a_fixed_point(k):
    known = set(codes(variants.legal_patches(k)))
    for p in variants.legal_patches(k):
        assert set(codes(variants.windows(tiling.substitute(p), k))) <= known


def test_substitution_is_primitive():
    # the completeness argument of legal_patches relies on this
    assert np.all(np.linalg.matrix_power(tiling.substitution_matrix(), 5) > 0)


@pytest.mark.parametrize("k", [2, 3])
def test_every_window_of_many_tilings_is_derived(k):
    known = codes(variants.legal_patches(k))
    for seed in range(20):
        for w, h in SIZES:
            found = window_codes(tiling.aperiodic(w, h, seed), k)
            assert np.isin(found, known).all(), (seed, w, h)


@pytest.mark.parametrize("k", [2, 3])
def test_every_derived_patch_occurs_in_a_large_tiling(k):
    known = codes(variants.legal_patches(k))
    assert np.isin(known, window_codes(tiling.patch(0, 12), k)).all()  # 233 x 233
    seen = np.concatenate([window_codes(tiling.aperiodic(300, 300, s), k) for s in (0, 1)])
    assert np.isin(known, seen).all()


def test_edge_rules_alone_allow_more_than_the_substitution():
    # 87 edge-valid 2x2 windows, only 51 legal: the set is not just edge matching
    legal = {p.tobytes() for p in variants.legal_patches(2)}
    window = np.array([[0, 12], [8, 6]])
    assert tiling.mismatches(window) == [] and window.tobytes() not in legal


def test_corner_keys_follow_the_stated_conventions():
    e = tiling.ammann().edges
    window = variants.legal_patches(2)[7]
    nw, ne, sw, se = window.ravel()
    assert variants.corner_key(window, "config") == (nw, ne, se, sw)
    assert variants.corner_key(window, "star") == (e[nw, tiling.EAST], e[ne, tiling.SOUTH],
                                                   e[sw, tiling.EAST], e[nw, tiling.SOUTH])
    assert variants.corner_key(window, "star") == (e[ne, tiling.WEST], e[se, tiling.NORTH],
                                                   e[se, tiling.WEST], e[sw, tiling.NORTH])
    assert variants.corner_key(window, "shared") == ()
    t = tiling.aperiodic(9, 7, 3)
    keys = variants.vertex_keys(t, "config")
    assert keys.shape == (6, 8, 4)
    assert tuple(keys[2, 5]) == variants.corner_key(t[2:4, 5:7], "config")


@pytest.mark.parametrize("scheme, corners, edges, n_variants", [
    ("shared", 1, 14, 17), ("star", 32, 98, 73), ("config", 52, 150, 103)])
def test_variant_set_sizes(scheme, corners, edges, n_variants):
    vs = variants.variant_set(scheme)
    assert (len(vs.corners), len(vs.edges), len(vs.variants)) == (corners, edges, n_variants)
    for seq in (vs.corners, vs.edges, vs.variants):
        assert list(seq) == sorted(set(seq))
    assert variants.variant_set(scheme) is vs
    stats = variants.scheme_stats(scheme)
    assert (stats.corners, stats.edges, stats.variants) == (corners, edges, n_variants)
    extra_corner = scheme != "shared"  # the periodic tile's own corner key
    assert (stats.ammann_corners, stats.ammann_edges, stats.ammann_variants) == (
        corners - extra_corner, edges - 2, n_variants - 1)


def test_shared_scheme_is_the_papers_partition():
    vs = variants.variant_set("shared")
    assert vs.corners == ((),)
    assert vs.variants == tuple((t, 0, 0, 0, 0) for t in range(tiling.PERIODIC_TILE + 1))
    assert all(key[2:] == (0, 0) for key in vs.edges)
    t = tiling.aperiodic(30, 20, 4)
    np.testing.assert_array_equal(vs.assign(t), t[1:-1, 1:-1])  # variant id == tile


@pytest.mark.parametrize("scheme", variants.SCHEMES)
def test_periodic_tiling_gets_its_own_variant(scheme):
    vs = variants.variant_set(scheme)
    ids = vs.assign(tiling.periodic(12, 9))
    assert ids.shape == (7, 10) and np.all(ids == ids[0, 0])
    tile, *corners = vs.variants[ids[0, 0]]
    assert tile == tiling.PERIODIC_TILE and len(set(corners)) == 1
    ammann_corners = {c for v in vs.variants if v[0] != tiling.PERIODIC_TILE for c in v[1:]}
    assert (corners[0] in ammann_corners) == (scheme == "shared")


def check_neighbours_agree(vs: variants.VariantSet, ids: np.ndarray) -> None:
    c = vs.corner_table[ids]                      # (H, W, 4): nw ne se sw
    e = vs.edge_table[ids]                        # (H, W, 4): west north east south
    np.testing.assert_array_equal(c[:, :-1, NE], c[:, 1:, NW])
    np.testing.assert_array_equal(c[:, :-1, SE], c[:, 1:, SW])
    np.testing.assert_array_equal(c[:-1, :, SW], c[1:, :, NW])
    np.testing.assert_array_equal(c[:-1, :, SE], c[1:, :, NE])
    np.testing.assert_array_equal(c[:-1, :-1, SE], c[1:, 1:, NW])
    np.testing.assert_array_equal(c[:-1, 1:, SW], c[1:, :-1, NE])
    np.testing.assert_array_equal(e[:, :-1, E_], e[:, 1:, W_])
    np.testing.assert_array_equal(e[:-1, :, S_], e[1:, :, N_])


@pytest.mark.parametrize("scheme", variants.SCHEMES)
@pytest.mark.parametrize("seed", [0, 1, 7])
def test_assign_agrees_between_neighbours(scheme, seed):
    vs = variants.variant_set(scheme)
    t = tiling.aperiodic(62, 42, seed)
    ids = vs.assign(t)
    assert ids.shape == (40, 60) and ids.dtype.kind == "i"
    np.testing.assert_array_equal(vs.tile_table[ids], t[1:-1, 1:-1])
    check_neighbours_agree(vs, ids)
    # a vertex's id is the id of its key, and an edge's key has the stated ends
    r, c = 5, 9
    nw, ne, se, sw = vs.corner_table[ids[r, c]]
    assert vs.corners[nw] == variants.corner_key(t[r:r + 2, c:c + 2], scheme)
    assert vs.corners[se] == variants.corner_key(t[r + 1:r + 3, c + 1:c + 3], scheme)
    west, north, east, south = vs.edge_keys(int(ids[r, c]))
    assert west[:2] == (variants.VERTICAL, tiling.ammann().edges[t[r + 1, c + 1], tiling.WEST])
    assert (west[2:], north[2:], east[2:], south[2:]) == ((nw, sw), (nw, ne), (ne, se), (sw, se))
    assert vs.edge_ids(int(ids[r, c])) == tuple(vs.edges.index(k) for k in (west, north, east,
                                                                            south))
    assert vs.variant_of(t[r + 1, c + 1], nw, ne, se, sw) == ids[r, c]


@pytest.mark.parametrize("scheme", variants.SCHEMES)
def test_assign_is_local(scheme):
    vs = variants.variant_set(scheme)
    t = tiling.aperiodic(30, 30, 11)
    ids = vs.assign(t)
    rng = np.random.default_rng(0)
    for r, c in rng.integers(0, 28, size=(20, 2)):
        assert vs.assign(t[r:r + 3, c:c + 3])[0, 0] == ids[r, c]
    np.testing.assert_array_equal(vs.assign(t[4:20, 3:25]), ids[4:18, 3:23])


@pytest.mark.parametrize("scheme", variants.SCHEMES)
def test_every_variant_occurs(scheme):
    vs = variants.variant_set(scheme)
    found = np.unique(vs.assign(tiling.patch(0, 12)))
    assert found.tolist() == [i for i, v in enumerate(vs.variants)
                              if v[0] != tiling.PERIODIC_TILE]


def one_line_error(fn, *args) -> str:
    with pytest.raises(CausticsError) as info:
        fn(*args)
    message = str(info.value)
    assert message and "\n" not in message
    return message


@pytest.mark.parametrize("window, words", [
    (np.zeros((2, 5), dtype=int), "too small"),
    (np.zeros(9, dtype=int), "too small"),
    (np.zeros((3, 3, 3), dtype=int), "too small"),
    (np.full((3, 3), 2.0), "tile indices"),
    (np.full((3, 3), 17), "0..16"),
    (np.full((3, 3), -1), "0..16"),
    (np.array([[0, 0, 0], [0, 1, 0], [0, 0, 0]]), "edge-valid"),
])
@pytest.mark.parametrize("scheme", variants.SCHEMES)
def test_bad_windows_are_one_clear_error(window, words, scheme):
    assert words in one_line_error(variants.variant_set(scheme).assign, window)


@pytest.mark.parametrize("scheme, window, words", [
    ("config", [[0, 13, 0], [10, 2, 10], [8, 6, 8]], "never meet"),     # an illegal vertex
    ("config", [[1, 2, 8], [13, 15, 0], [4, 2, 8]], "never occur"),     # legal vertices only
    ("star", [[0, 13, 0], [10, 2, 10], [8, 6, 8]], "never occur"),
])
def test_edge_valid_but_illegal_windows_are_refused(scheme, window, words):
    window = np.array(window)
    assert tiling.mismatches(window) == []
    assert words in one_line_error(variants.variant_set(scheme).assign, window)
    variants.variant_set("shared").assign(window)  # the paper's partition takes any


def test_other_bad_arguments_are_one_clear_error():
    assert "unknown" in one_line_error(variants.variant_set, "corners")
    assert "out of range" in one_line_error(variants.legal_patches, 0)
    assert "out of range" in one_line_error(variants.legal_patches, 9)
    assert "2x2" in one_line_error(variants.corner_key, np.zeros((3, 3), dtype=int), "star")
    vs = variants.variant_set("config")
    assert "never occurs" in one_line_error(vs.variant_of, 0, 0, 0, 0, 0)
    assert "never occurs" in one_line_error(vs.corner_id, (0, 0, 0, 0))


@pytest.mark.parametrize("k", [2, 3])
def test_patch_frequencies_are_consistent(k):
    f = variants.patch_frequencies(k)
    assert f.sum() == pytest.approx(1.0) and f.min() > 0
    by_tile = np.bincount(variants.legal_patches(k)[:, 0, 0], weights=f, minlength=16)
    np.testing.assert_allclose(by_tile, tiling.frequencies(), atol=1e-12)


@pytest.mark.parametrize("scheme", variants.SCHEMES)
def test_corner_frequencies_match_a_large_tiling(scheme):
    exact = variants.corner_frequencies(scheme)
    counted = variants.counted_frequencies(tiling.aperiodic(400, 400, 5), scheme)
    assert set(counted) <= set(exact) and sum(exact.values()) == pytest.approx(1.0)
    assert max(abs(exact[k] - counted.get(k, 0.0)) for k in exact) < 0.003
    assert variants.collision(counted) == pytest.approx(variants.collision(exact), abs=0.002)


def test_collisions_fall_as_schemes_refine():
    stats = [variants.scheme_stats(s) for s in ("shared", "star", "config")]
    assert stats[0].corner_collision == pytest.approx(1.0)
    assert stats[0].corner_collision > stats[1].corner_collision > stats[2].corner_collision
    assert stats[0].variant_collision > stats[1].variant_collision > stats[2].variant_collision
    assert stats[2].corner_collision > 1 / stats[2].ammann_corners  # not uniform
