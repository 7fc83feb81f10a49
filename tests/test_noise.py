"""Stam's noise partition and the generic seamless-tile builder."""

import numpy as np
import pytest

from caustics import tiling
from caustics.errors import CausticsError
from caustics.noise import NoisePartition, TileBuilder, assemble, build_tiles
from caustics.tiling import EAST, NORTH, SOUTH, WEST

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


@pytest.fixture(scope="module")
def part():
    return NoisePartition(N, K, L, seed=7)


def test_tile_noise_is_made_of_shared_blocks(part):
    w = 2 * K + 1
    noise = part.tile_noise(5)
    west, north, east, south = part.edges[5]
    assert noise.shape == (L, N + 2 * K + 1, N + 2 * K + 1)
    for rows in (slice(0, w), slice(N, N + w)):
        for cols in (slice(0, w), slice(N, N + w)):
            assert np.array_equal(noise[:, rows, cols], part.corner())
    assert np.array_equal(noise[:, w:N, :w], part.vertical(west))
    assert np.array_equal(noise[:, w:N, N:], part.vertical(east))
    assert np.array_equal(noise[:, :w, w:N], part.horizontal(north))
    assert np.array_equal(noise[:, N:, w:N], part.horizontal(south))
    assert np.array_equal(noise[:, w:N, w:N], part.centre(5))


def test_blocks_are_independent_and_deterministic(part):
    again = NoisePartition(N, K, L, seed=7)
    other = NoisePartition(N, K, L, seed=8)
    assert np.array_equal(part.tile_noise(3), again.tile_noise(3))
    assert not np.array_equal(part.tile_noise(3), other.tile_noise(3))
    # Vertical and horizontal blocks of one colour are different noise, not a transpose.
    assert not np.allclose(part.vertical(2), part.horizontal(2).transpose(0, 2, 1))
    assert not np.array_equal(part.centre(0)[:, :3], part.centre(1)[:, :3])


def test_global_noise_overlaps_agree_and_contain_every_tile(part):
    tiles = tiling.aperiodic(4, 3, seed=2)
    noise = part.global_noise(tiles)  # raises if any overlap disagreed
    size = part.size
    assert noise.shape == (L, 3 * N + 2 * K + 1, 4 * N + 2 * K + 1)
    for r in range(3):
        for c in range(4):
            view = noise[:, r * N: r * N + size, c * N: c * N + size]
            assert np.array_equal(view, part.tile_noise(int(tiles[r, c])))


def test_global_noise_refuses_an_invalid_tiling(part):
    bad = np.array([[0, 0]])  # tile 0 east (1) != tile 0 west (0)
    with pytest.raises(CausticsError, match="edge-valid"):
        part.global_noise(bad)


def test_generic_builder_matching_edges_are_identical(part):
    tiles = build_tiles(local_op, part)
    edges = np.array(part.edges)
    pairs = 0
    for a in range(part.n_tiles):
        for b in range(part.n_tiles):
            for name in ("acc", "peak"):
                if edges[a, EAST] == edges[b, WEST]:
                    assert np.array_equal(tiles[a][name][:, :, N], tiles[b][name][:, :, 0])
                    pairs += 1
                if edges[a, SOUTH] == edges[b, NORTH]:
                    assert np.array_equal(tiles[a][name][:, N, :], tiles[b][name][:, 0, :])
                    pairs += 1
    assert pairs > 50


def test_generic_builder_assembly_equals_global_operator(part):
    tiles = tiling.aperiodic(5, 4, seed=3)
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
        part.tile_noise(17)
