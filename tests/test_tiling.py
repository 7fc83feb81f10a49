"""Aperiodic Wang tilings: validity, exact sizes, determinism, frequencies, bad sizes."""

from __future__ import annotations

import numpy as np
import pytest

from caustics.core.errors import CausticsError
from caustics.formats import tiling as tiling_format
from caustics.tiling import ammann as tiling

from .conftest import cli, run_caustics


def test_tileset_matches_shared_facts():
    ts = tiling.ammann()
    assert ts.count == 16 and ts.edges.shape == (17, 4)
    counts = np.bincount(tiling.patch(0, 9).ravel(), minlength=16)
    # ammann16.json "facts_checked": nine steps from tile 0
    assert tiling.patch(0, 9).shape == (55, 55)
    assert counts.tolist() == [441, 273, 295, 252, 90, 78, 90, 78, 231, 210, 153, 120, 210,
                               231, 120, 153]


@pytest.mark.parametrize("start", range(16))
def test_patches_from_every_tile_are_edge_valid(start):
    for steps in range(1, 10):
        assert tiling.mismatches(tiling.patch(start, steps)) == []


@pytest.mark.parametrize("size", [(1, 1), (1, 7), (7, 1), (2, 3), (8, 5), (34, 21), (55, 89),
                                  (100, 13), (233, 144)])
@pytest.mark.parametrize("seed", [0, 1, 5, 12345])
def test_aperiodic_tilings_are_valid_and_exact(size, seed):
    w, h = size
    tiles = tiling.aperiodic(w, h, seed)
    assert tiles.shape == (h, w)
    assert tiles.min() >= 0 and tiles.max() < 16
    assert tiling.mismatches(tiles) == []


def test_large_tiling():
    tiles = tiling.aperiodic(1000, 1000, 7)
    assert tiles.shape == (1000, 1000)
    assert tiling.mismatches(tiles) == []


def test_seed_determinism_and_variety():
    a = tiling.aperiodic(30, 20, 3)
    np.testing.assert_array_equal(a, tiling.aperiodic(30, 20, 3))
    others = [tiling.aperiodic(30, 20, s) for s in range(4, 10)]
    assert all(not np.array_equal(a, o) for o in others)


def test_a_seed_is_one_infinite_tiling():
    """Windows of one seed agree where they overlap, whatever their sizes and
    places, negative cells included; other seeds give other tilings."""
    big = tiling.window(-150, -150, 300, 300, seed=5)
    np.testing.assert_array_equal(tiling.aperiodic(3, 3, 5), big[150:153, 150:153])
    np.testing.assert_array_equal(tiling.aperiodic(300, 150, 5, at=(-150, -150)),
                                  big[:150])
    np.testing.assert_array_equal(tiling.aperiodic(4, 2, 5, margin=1), big[149:153, 149:155])
    assert tiling.mismatches(big) == []
    assert len({tiling.aperiodic(64, 64, s).tobytes() for s in range(200)}) == 200
    # Only 438 different 8x5 windows exist (and 7350 of 34x21), so the windows at the
    # origin of two seeds may agree when small: 152 of 200 seeds differ at 8x5.
    assert len({tiling.aperiodic(8, 5, s).tobytes() for s in range(200)}) > 120


@pytest.mark.parametrize("steps", [0, 2, 4, 10, 14])
def test_descent_equals_substitution(steps):
    """The random-access descent gives the quarter-plane tiling's patches exactly
    (tile 2, even steps), at every cell and for windows anywhere in them."""
    p = tiling.patch(2, steps)
    rows, cols = p.shape
    for r, c, h, w in [(0, 0, rows, cols), (rows // 3, cols // 4, max(1, rows // 2), 1),
                       (rows - 1, 0, 1, cols), (rows // 2, cols // 2, rows - rows // 2, 1)]:
        np.testing.assert_array_equal(tiling._q_window(r, c, h, w), p[r:r + h, c:c + w])


@pytest.mark.parametrize("row, col", [(-2**24, -2**24), (2**24 - 40, 2**24 - 40),
                                      (10**6, -10**6), (-7, 3 * 10**6)])
def test_the_tiling_is_valid_across_its_domain(row, col):
    for seed in (0, 1, 2**32 - 1):
        tiles = tiling.window(row, col, 40, 40, seed)
        assert tiles.shape == (40, 40) and tiling.mismatches(tiles) == []


@pytest.mark.parametrize("row, col", [(-2**24 - 1, 0), (0, 2**24 - 39)])
def test_windows_beyond_the_domain_are_one_clear_error(row, col):
    with pytest.raises(CausticsError, match="domain of -16777216 to 16777215"):
        tiling.window(row, col, 40, 40)


@pytest.mark.parametrize("seed", [437, 438, 10**6, 2**32 - 1])
def test_large_seeds_are_valid_and_repeatable(seed):
    tiles = tiling.aperiodic(8, 5, seed)
    assert tiles.shape == (5, 8) and tiling.mismatches(tiles) == []
    np.testing.assert_array_equal(tiles, tiling.aperiodic(8, 5, seed))


def test_long_strips_cost_their_area():
    tiles = tiling.aperiodic(100000, 1, 3)
    assert tiles.shape == (1, 100000) and tiling.mismatches(tiles) == []
    assert tiling.memory_estimate(100000, 1) < 2**27


@pytest.mark.parametrize("seed", [-1, 2**32, 2**63, 1.5, "3", True])
def test_bad_seeds_are_clear_errors(seed):
    with pytest.raises(CausticsError, match="tiling seed"):
        tiling.aperiodic(3, 2, seed)


def test_frequencies_approach_perron_frobenius():
    pf = tiling.frequencies()
    assert pf.sum() == pytest.approx(1.0)
    errors = []
    for side in (20, 80, 320):
        counts = np.bincount(tiling.aperiodic(side, side, 2).ravel(), minlength=16)
        errors.append(np.abs(counts / counts.sum() - pf).max())
    assert errors[2] < errors[0]
    assert errors[2] < 0.005


def test_pf_vector_is_a_fixed_point_of_the_substitution():
    m = tiling.substitution_matrix().astype(float)
    pf = tiling.frequencies()
    grown = pf @ m
    np.testing.assert_allclose(grown / grown.sum(), pf, atol=1e-12)


def test_validator_reports_every_mismatch():
    tiles = tiling.aperiodic(6, 4, 0)
    assert tiling.mismatches(tiles) == []
    broken = tiles.copy()
    # A replacement that differs on all four sides breaks all four of its edges.
    t = int(broken[1, 2])
    edges = tiling.ammann().edges
    repl = next(u for u in range(16) if np.all(edges[u] != edges[t]))
    broken[1, 2] = repl
    found = tiling.mismatches(broken)
    sides = {(m.row, m.col, m.side) for m in found}
    assert sides == {(1, 1, "east"), (1, 2, "east"), (0, 2, "south"), (1, 2, "south")}


def test_periodic_tiling_is_valid_and_uniform():
    tiles = tiling.periodic(5, 3)
    assert tiles.shape == (3, 5) and np.all(tiles == tiling.PERIODIC_TILE)
    assert tiling.mismatches(tiles) == []
    # an Ammann tile repeated is not a valid tiling: the validator says so
    assert len(tiling.mismatches(np.zeros((2, 2), dtype=int))) == 4


@pytest.mark.parametrize("w,h", [(0, 3), (3, 0), (-1, 2), (2.5, 2), ("3", 3), (True, 2),
                                 (10**9, 2)])
def test_invalid_sizes_are_clear_errors(w, h):
    with pytest.raises(CausticsError, match="tiling (width|height)"):
        tiling.aperiodic(w, h)


@pytest.mark.subprocess
def test_cli_writes_edge_valid_json(tmp_path):
    out = tmp_path / "t.json"
    png = tmp_path / "t.png"
    done = run_caustics("tiling", "34x21", "--seed", "5", "--json", str(out), "--png", str(png))
    assert done.returncode == 0, done.stderr
    doc = tiling_format.read(out)
    tiles = np.array(doc.tiles)
    assert (doc.width, doc.height) == (34, 21) and tiles.shape == (21, 34)
    assert tiling.mismatches(tiles) == []
    np.testing.assert_array_equal(tiles, tiling.aperiodic(34, 21, 5))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(tmp_path.iterdir()) == sorted([out, png])  # no temporary files left


@pytest.mark.slow
@pytest.mark.subprocess
def test_cli_origin_moves_the_window_in_the_seeds_tiling():
    done = run_caustics("tiling", "5x4", "--seed", "9", "--origin", "-3,1000000")
    assert done.returncode == 0, done.stderr
    doc = tiling_format.loads(done.stdout)
    assert doc.origin == (-3, 1000000) and doc.seed == 9
    np.testing.assert_array_equal(np.array(doc.tiles),
                                  tiling.window(-3, 10**6, 4, 5, seed=9))
    edge = run_caustics("tiling", "2x2", "--origin", "-16777215,16777213")
    assert edge.returncode == 0, edge.stderr
    for bad, words in (("1,2,3", "not a cell"), ("0,16777215", "domain of -16777215"),
                       ("-16777216,0", "rows -16777216 to -16777213"), ("x", "not a cell")):
        done = run_caustics("tiling", "5x4", "--origin", bad)
        assert done.returncode == 2 and words in done.stderr, done.stderr
    done = run_caustics("tiling", "5x4", "--seed", str(2**32))
    assert done.returncode == 2 and "0 to 4294967295" in done.stderr


@pytest.mark.subprocess
def test_cli_prints_json_without_files():
    done = run_caustics("tiling", "3x2", "--seed", "1")
    assert done.returncode == 0
    assert np.array(tiling_format.loads(done.stdout).tiles).shape == (2, 3)


@pytest.mark.parametrize("arg,needle", [("0x3", "out of range"), ("3x-2", "out of range"),
                                        ("3.5x2", "not a size"), ("abc", "not a size"),
                                        ("999999999x2", "out of range"),
                                        ("-3x2", "sizes must be positive"),
                                        ("9" * 5000 + "x2", "out of range"),
                                        ("100000x100000", "GiB")])
def test_cli_bad_sizes(arg, needle):
    code, err = cli("tiling", arg)
    assert code == 2
    assert needle in err and len(err.strip().splitlines()) == 1, err


def test_cli_unknown_flag():
    code, err = cli("tiling", "3x3", "--colour", "red")
    assert code == 2
    assert "unrecognized arguments: --colour" in err
    assert len(err.strip().splitlines()) == 1


def test_tiling_image_shows_edge_colours():
    img = tiling.image(np.array([[0]]), 20)
    ts = tiling.ammann()
    west, north, east, south = ts.edges[0]
    assert tuple(img[10, 2]) == tuple(tiling.PALETTE[west])
    assert tuple(img[2, 10]) == tuple(tiling.PALETTE[north])
    assert tuple(img[10, 17]) == tuple(tiling.PALETTE[east])
    assert tuple(img[17, 10]) == tuple(tiling.PALETTE[south])


@pytest.mark.subprocess
def test_cli_reports_each_cells_variant(tmp_path):
    """The tiling command's variants are the pool's: the same cells for the same seed."""
    from caustics.pool.make import PoolOptions, lay_cells
    from caustics.tiling.variants import variant_set

    out = tmp_path / "t.json"
    done = run_caustics("tiling", "7x5", "--seed", "3", "--variants", "star", "--json",
                        str(out), "--png", str(tmp_path / "t.png"), "--tile-pixels", "32")
    assert done.returncode == 0, done.stderr
    doc = tiling_format.read(out)
    tiles, cells = lay_cells(PoolOptions(size=(7, 5), seed=3), variant_set("star"))
    assert np.array_equal(doc.tiles, tiles) and np.array_equal(doc.variants, cells)
    assert doc.corner_scheme == "star"
    assert [[int(variant_set("star").tile_table[v]) for v in row] for row in doc.variants] \
        == np.array(doc.tiles).tolist()


# --- what a seed promises (issue #21) ----------------------------------------------


@pytest.mark.slow
def test_neighbouring_seeds_differ_at_4x4_and_every_larger_size():
    """Seeds s and s + 1 differ at cell (0, 0): even seeds have a square tile there
    (block 1x1 or 2x2), odd seeds an oblong one.  Every window at the same origin
    holds that cell (a larger window's top-left 4x4 is the 4x4 window, with or
    without the margin), so they differ at every size."""
    tiles = [tiling.aperiodic(4, 4, s) for s in range(1002)]
    assert [bool(tiling.square(t[0, 0])) for t in tiles] == [s % 2 == 0 for s in range(1002)]
    assert all(not np.array_equal(a, b) for a, b in zip(tiles, tiles[1:], strict=False))
    for s in (0, 1, 2, 999, 1000):
        np.testing.assert_array_equal(tiling.aperiodic(34, 21, s)[:4, :4], tiles[s])
        np.testing.assert_array_equal(tiling.aperiodic(5, 4, s, margin=1)[1:5, 1:5], tiles[s])


def test_the_default_seed_keeps_its_tiling():
    """Seed 0's hashed place already has a square tile, so its origin did not move:
    the default pool is the one it was before neighbouring seeds had to differ."""
    assert tiling.origin(0) == (tiling.DOMAIN + (tiling._mix32(0) & 0xFFFFFF),
                                tiling.DOMAIN + (tiling._mix32(0x9E3779B9) & 0xFFFFFF))
    np.testing.assert_array_equal(tiling.aperiodic(8, 5, 0), [
        [0, 13, 15, 0, 13, 0, 12, 15], [10, 4, 2, 10, 2, 8, 1, 2], [9, 3, 6, 8, 7, 11, 3, 1],
        [0, 12, 15, 0, 12, 0, 14, 13], [8, 1, 2, 8, 1, 9, 5, 2]])


@pytest.mark.slow
def test_an_origin_moves_at_most_two_columns():
    """The origin's column search never runs out, for every seed: a 2-wide tile's
    children are 1 then 2 wide and a 1-wide tile's child is 2 wide, so no two 1-wide
    columns and no three 2-wide ones lie side by side in Q's north row (checked on
    10^6 columns here; on all 2^24 + 3 a seed's hashed column can reach when this
    was written).  Seeds 0 to 10^5 move 0 to 2 columns and get their class."""
    ts = tiling.ammann()
    width = ts.shape[:, 1]
    wide = width == 2
    assert np.all(width[ts.children[wide, 0, 0]] == 1)
    assert np.all(width[ts.children[wide, 0, 1]] == 2)
    assert np.all(width[ts.children[~wide, 0, 0]] == 2)
    columns = width[tiling._paths(np.arange(tiling.DOMAIN, tiling.DOMAIN + 10**6), 1)[1]]
    assert not np.any((columns[:-1] == 1) & (columns[1:] == 1))
    assert not np.any((columns[:-2] == 2) & (columns[1:-1] == 2) & (columns[2:] == 2))
    seeds = np.arange(10**5 + 1, dtype=np.uint64)
    rows, cols = tiling.origins(seeds)
    hashed = tiling.DOMAIN + (tiling._mix32(seeds ^ 0x9E3779B9) & 0xFFFFFF).astype(np.int64)
    steps = cols - hashed
    assert steps.min() == 0 and steps.max() == tiling.ORIGIN_STEPS
    assert np.bincount(steps).min() > 10**3   # every step count occurs
    down, across = tiling._paths(rows, 0)[0], tiling._paths(cols, 1)[0]
    tile = np.full(len(seeds), tiling.ROOT)   # each origin's tile, descended in full
    for level in range(down.shape[1]):
        tile = ts.children[tile, down[:, level], across[:, level]]
    np.testing.assert_array_equal(tiling.square(tile), seeds % 2 == 0)
