"""Stam's noise partition and the generic seamless-tile builder."""

import numpy as np
import pytest

from caustics.core.errors import CausticsError
from caustics.tiling import ammann as tiling
from caustics.tiling.ammann import EAST, NORTH, SOUTH, WEST
from caustics.tiling.variants import variant_set
from caustics.water.noise import NoisePartition, TileBuilder, assemble, build_tiles

N, K, L = 12, 2, 3  # L noise layers


def local_op(noise):
    """A non-linear (2K+1)^2 operator whose per-point arithmetic is the same for
    any array size, so tile-vs-global results must agree exactly."""
    rows, cols = noise.shape[1] - 2 * K, noise.shape[2] - 2 * K
    acc = np.zeros((noise.shape[0], rows, cols))
    peak = np.full_like(acc, -np.inf)
    for a in range(2 * K + 1):
        for b in range(2 * K + 1):
            window = noise[:, a: a + rows, b: b + cols]
            acc += (a + 2 * b + 1) * window**2
            peak = np.maximum(peak, window)
    return {"acc": acc, "peak": peak}


@pytest.fixture(scope="module", params=["shared", "star"])
def part(request):
    return NoisePartition(N, K, L, seed=7, variants=variant_set(request.param))


def variant_tiling(part, width, height, seed):
    """A tiling of the partition's variant ids, from an aperiodic window with margin."""
    return part.variants.assign(tiling.aperiodic(width + 2, height + 2, seed=seed))


def test_tile_noise_is_made_of_its_blocks(part):
    w, v = 2 * K + 1, part.n_tiles // 2
    noise = part.tile_noise(v)
    west, north, east, south = part.variants.edge_keys(v)
    nw, ne, se, sw = part.variants.corner_table[v]
    assert noise.shape == (L, N + 2 * K + 1, N + 2 * K + 1)
    for rows, cols, corner in ((slice(0, w), slice(0, w), nw), (slice(0, w), slice(N, N + w), ne),
                               (slice(N, N + w), slice(N, N + w), se),
                               (slice(N, N + w), slice(0, w), sw)):
        assert np.array_equal(noise[:, rows, cols], part.corner(corner))
    assert np.array_equal(noise[:, w:N, :w], part.edge(west))
    assert np.array_equal(noise[:, w:N, N:], part.edge(east))
    assert np.array_equal(noise[:, :w, w:N], part.edge(north))
    assert np.array_equal(noise[:, N:, w:N], part.edge(south))
    assert np.array_equal(noise[:, w:N, w:N], part.centre(v))


def test_blocks_are_independent_and_deterministic(part):
    again = NoisePartition(N, K, L, seed=7, variants=part.variants)
    other = NoisePartition(N, K, L, seed=8, variants=part.variants)
    assert np.array_equal(part.tile_noise(3), again.tile_noise(3))
    assert not np.array_equal(part.tile_noise(3), other.tile_noise(3))
    # Vertical and horizontal blocks of one colour are different noise, not a transpose.
    vertical = next(e for e in part.variants.edges if e[0] == "vertical" and e[1] == 2)
    horizontal = next(e for e in part.variants.edges if e[0] == "horizontal" and e[1] == 2)
    assert not np.allclose(part.edge(vertical), part.edge(horizontal).transpose(0, 2, 1))
    first, other = 0, int(np.argmax(part.variants.tile_table != part.variants.tile_table[0]))
    assert not np.array_equal(part.centre(first)[:, :3], part.centre(other)[:, :3])


def test_the_paper_scheme_has_one_corner_and_the_variants_many():
    shared = NoisePartition(N, K, L, seed=7)
    star = NoisePartition(N, K, L, seed=7, variants=variant_set("star"))
    assert len(shared.variants.corners) == 1
    blocks = [star.corner(c) for c in range(len(star.variants.corners))]
    assert len({b.tobytes() for b in blocks}) == len(blocks) > 30
    # Variants of one Ammann tile share its centre, and only differ near their border.
    same_tile = np.flatnonzero(star.variants.tile_table == 3)
    assert len(same_tile) > 1
    a, b = (star.tile_noise(int(v)) for v in same_tile[:2])
    w = 2 * K + 1
    assert np.array_equal(a[:, w:N, w:N], b[:, w:N, w:N]) and not np.array_equal(a, b)


def test_global_noise_overlaps_agree_and_contain_every_tile(part):
    tiles = variant_tiling(part, 4, 3, seed=2)
    noise = part.global_noise(tiles)  # raises if any overlap disagreed
    size = part.size
    assert noise.shape == (L, 3 * N + 2 * K + 1, 4 * N + 2 * K + 1)
    for r in range(3):
        for c in range(4):
            view = noise[:, r * N: r * N + size, c * N: c * N + size]
            assert np.array_equal(view, part.tile_noise(int(tiles[r, c])))


def test_global_noise_refuses_an_inconsistent_tiling(part):
    # Two variants whose shared edge differs: the first's east is not the second's west.
    east = {v: part.variants.edge_keys(v)[2] for v in range(part.n_tiles)}
    a, b = next((a, b) for a in range(part.n_tiles) for b in range(part.n_tiles)
                if part.variants.edge_keys(b)[0][1:2] != east[a][1:2])
    with pytest.raises(CausticsError, match="not consistent"):
        part.global_noise(np.array([[a, b]]))


def test_generic_builder_matching_edges_are_identical(part):
    tiles = build_tiles(local_op, part)
    keys = [part.variants.edge_keys(v) for v in range(part.n_tiles)]
    pairs = 0
    for a in range(part.n_tiles):
        for b in range(part.n_tiles):
            for name in ("acc", "peak"):
                if keys[a][EAST] == keys[b][WEST]:
                    assert np.array_equal(tiles[a][name][:, :, N], tiles[b][name][:, :, 0])
                    pairs += 1
                if keys[a][SOUTH] == keys[b][NORTH]:
                    assert np.array_equal(tiles[a][name][:, N, :], tiles[b][name][:, 0, :])
                    pairs += 1
    assert pairs > 50


def test_generic_builder_assembly_equals_global_operator(part):
    tiles = variant_tiling(part, 5, 4, seed=3)
    built = build_tiles(local_op, part)
    whole = local_op(part.global_noise(tiles))
    for name in ("acc", "peak"):
        laid = assemble([t[name] for t in built], tiles, N)
        assert np.array_equal(laid, whole[name])


def test_a_tile_built_alone_is_the_operator_on_its_noise(part):
    """Streaming: one tile needs no other tile, and away from its border lines
    (which come from the shared strips) it is the operator on its own noise."""
    alone = TileBuilder(local_op, part).tile(9)
    direct = local_op(part.tile_noise(9))
    for name in ("acc", "peak"):
        assert np.array_equal(alone[name][:, 1:-1, 1:-1], direct[name][:, 1:-1, 1:-1])
        assert not np.array_equal(alone[name], TileBuilder(local_op, part).tile(8)[name])


@pytest.mark.parametrize("n, k, match", [(12, 0, "too small"), (12, 6, "too large"),
                                         (5, 2, "too large")])
def test_bad_partition_sizes(n, k, match):
    with pytest.raises(CausticsError, match=match):
        NoisePartition(n, k, 4)


def test_bad_tile_index(part):
    with pytest.raises(CausticsError, match="out of range"):
        part.tile_noise(part.n_tiles)
