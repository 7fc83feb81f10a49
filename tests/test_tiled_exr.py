"""Floors of any size: tiled, mip-mapped EXRs written a block at a time, and a pool
of 200 x 200 tiles made in chunks (the 64-tile limit gone)."""

from __future__ import annotations

import errno
import hashlib
import random
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from caustics import formats
from caustics.cli import main
from caustics.core.errors import RunFailure
from caustics.core.shared import MAX_REACH
from caustics.formats import pool as pool_format
from caustics.formats.bake import load_bake
from caustics.formats.pool import POOL
from caustics.io import exr, tiled_exr, tone
from caustics.model.reference import overlap_add

pytestmark = pytest.mark.slow

OIIOTOOL = Path(sys.executable).with_name("oiiotool")  # OpenImageIO's wheel ships it


def _pyramid(image: np.ndarray) -> list[np.ndarray]:
    """Every MIP level by numpy alone: 2 x 2 means, odd last rows/columns dropped."""
    levels = [image.astype(np.float64)]
    while max(levels[-1].shape[:2]) > 1:
        a = levels[-1]
        h, w = max(1, a.shape[0] // 2), max(1, a.shape[1] // 2)
        fy, fx = (2 if a.shape[0] > 1 else 1), (2 if a.shape[1] > 1 else 1)
        levels.append(a[:h * fy, :w * fx].reshape(h, fy, w, fx, -1).mean(axis=(1, 3)))
    return levels


def _write(path: Path, image: np.ndarray, side: int, order_seed: int) -> Path:
    writer = tiled_exr.TiledExrWriter(path, image.shape[1], image.shape[0], ("R", "G", "B"),
                                      {"caustics:frame": 7})
    blocks = list(tiled_exr.blocks(image.shape[1], image.shape[0], side))
    random.Random(order_seed).shuffle(blocks)  # any order: tiles go out as they come
    for x, y, w, h in blocks:
        writer.add(x, y, image[y:y + h, x:x + w])
    writer.close()
    return path


def test_levels_are_the_box_pyramid_whatever_the_block_order(tmp_path):
    """Each MIP level equals numpy's 2 x 2 mean pyramid (float32 rounding of the means:
    rtol 1e-6) whatever the blocks' size and order; the same blocks in the same
    order give the same bytes; and no scratch file is left beside the files."""
    image = np.random.default_rng(0).random((600, 1002, 3), dtype=np.float32)
    a = _write(tmp_path / "a.exr", image, 256, order_seed=1)
    b = _write(tmp_path / "b.exr", image, 256, order_seed=1)
    c = _write(tmp_path / "c.exr", image, 128, order_seed=2)
    assert hashlib.sha256(a.read_bytes()).digest() == hashlib.sha256(b.read_bytes()).digest()
    expected = _pyramid(image)
    assert [e.shape[1::-1] for e in expected] == tiled_exr.level_sizes(1002, 600)
    for level, want in enumerate(expected):
        for path in (a, c):
            np.testing.assert_allclose(tiled_exr.read_level(path, level), want, rtol=1e-6,
                                       atol=1e-7)
    np.testing.assert_array_equal(tiled_exr.read_level(a, 0, (128, 256)), image[128:256])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.exr", "b.exr", "c.exr"]
    # OpenEXR's own bindings read level 0, as every other reader of the package does
    channels, header = exr.read_exr(a)
    np.testing.assert_array_equal(channels["G"], image[..., 1])
    assert header["caustics:frame"] == 7


def test_oiiotool_reads_the_levels_and_tiles(tmp_path):
    image = np.ones((300, 200, 3), np.float32)
    info = subprocess.run([str(OIIOTOOL), "--info", "-v", str(_write(tmp_path / "f.exr",
                          image, 128, 0))], capture_output=True, text=True, check=True).stdout
    assert "200 x  300, 3 channel, float openexr" in info
    assert "MIP-map levels: 200x300 100x150 50x75 25x37" in info
    assert "tile size: 64 x 64" in info
    assert "DateTime" not in info  # no time stamp: deterministic files


# --- a full disk ---------------------------------------------------------------------


@pytest.fixture
def full_scratch(monkeypatch):
    """Scratch files whose writes fail as a full disk does (ENOSPC) from the
    ``writable``-th file made on (0: all of them); yields every scratch file made."""
    made, state = [], {"writable": 0}
    real_init = tiled_exr._Scratch.__init__

    def init(self, *args):
        real_init(self, *args)
        made.append(self)

    def write(self, x, y, block):
        if made.index(self) >= state["writable"]:
            raise OSError(errno.ENOSPC, "No space left on device")
        real_write(self, x, y, block)

    real_write = tiled_exr._Scratch.write
    monkeypatch.setattr(tiled_exr._Scratch, "__init__", init)
    monkeypatch.setattr(tiled_exr._Scratch, "write", write)
    return made, state


@pytest.mark.parametrize("writable,when", [(0, "add"), (1, "close")])
def test_a_full_disk_in_a_scratch_file_is_one_line_and_frees_it(tmp_path, full_scratch,
                                                                writable, when):
    """ENOSPC while level 0 is filtered into level 1's scratch file (in add), or level 1
    into level 2's (in close): one RunFailure line (exit 1) naming the file being
    written, and every scratch file closed, so its space is free at once (they are
    unlinked: closing one removes it)."""
    made, state = full_scratch
    state["writable"] = writable
    writer = tiled_exr.TiledExrWriter(tmp_path / "f.exr", 256, 256, ("Y",), {})
    with pytest.raises(RunFailure) as error:
        writer.add(0, 0, np.ones((256, 256), np.float32))
        writer.close()
    message = str(error.value)
    assert error.value.exit_code == 1 and "\n" not in message
    assert message == f"disk full writing {tmp_path / 'f.exr'}: free space or choose another --out"
    assert len(made) == 1 + writable and all(scratch.file.closed for scratch in made)
    writer.abort()  # what the caller does next: harmless again
    assert sorted(p.name for p in tmp_path.iterdir()) == ["f.exr"]  # the caller removes it


def test_pool_on_a_full_disk_is_one_line_and_keeps_the_old_pool(tmp_path, full_scratch,
                                                                capsys):
    """``caustics pool`` whose floor's scratch file meets a full disk: exit 1, one line,
    the earlier pool byte for byte, and no staging folder or temporary file left."""
    made, state = full_scratch
    state["writable"] = 10**6
    small = ["--tile-res", "8", "--frames", "3", "--min-wavelength", "0.3",
             "--loop-seconds", "0.5", "--quiet", "--map-res", "8"]
    assert main(["bake", *small, "--out", str(tmp_path / "bake")]) == 0
    pool = ["pool", "--bake", str(tmp_path / "bake"), "--out", str(tmp_path / "pool"),
            "--size", "4x4", "--frames", "0", "--quiet"]
    assert main(pool) == 0
    before = {p.relative_to(tmp_path): p.read_bytes()
              for p in (tmp_path / "pool").rglob("*") if p.is_file()}
    capsys.readouterr()
    state["writable"], made[:] = 0, []
    assert main(pool) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith("caustics pool: error: disk full writing ") and "free space" in err
    assert made and all(scratch.file.closed for scratch in made)
    after = {p.relative_to(tmp_path): p.read_bytes()
             for p in (tmp_path / "pool").rglob("*") if p.is_file()}
    assert after == before
    left = [p.name for p in tmp_path.rglob("*") if ".partial" in p.name or ".tmp-" in p.name]
    assert not left, left


# --- a pool of 200 x 200 tiles ------------------------------------------------------

@pytest.fixture(scope="module")
def big_pool(tmp_path_factory):
    """A 200 x 200-tile pool of 8-pixel tiles (a 1600 x 1600 floor), floor only, and
    its bake, made in chunks of 50 x 50 cells (CHUNK_PX 2048 would make it one)."""
    root = tmp_path_factory.mktemp("big")
    small = ["--tile-res", "8", "--frames", "3", "--min-wavelength", "0.3",
             "--loop-seconds", "0.5", "--quiet", "--map-res", "8"]
    assert main(["bake", *small, "--out", str(root / "bake")]) == 0
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr("caustics.pool.make.CHUNK_PX", 400)
        assert main(["pool", "--bake", str(root / "bake"), "--out", str(root / "pool"),
                     "--size", "200x200", "--seed", "5", "--frames", "0", "--no-walls",
                     "--no-surface", "--quiet"]) == 0
    return root


def test_a_200_by_200_tile_floor_is_a_tiled_exr_oiiotool_reads(big_pool):
    floor = big_pool / "pool" / pool_format.floor_name(0, "exr")
    info = subprocess.run([str(OIIOTOOL), "--info", "-v", str(floor)], capture_output=True,
                          text=True, check=True).stdout
    assert "1600 x 1600, 1 channel, float openexr" in info
    assert "MIP-map levels: 1600x1600 800x800 400x400" in info and "1x1" in info


def test_the_chunked_floor_is_the_overlap_add(big_pool):
    """Windows far inside and at the corner of the chunked floor (chunks of 50 cells:
    their seams cross the windows) equal numpy's overlap-add of the same maps at the
    manifest's variants to 1e-5 of the mean (float32 order of additions)."""
    pool, bake = big_pool / "pool", load_bake(big_pool / "bake")
    manifest = formats.read_typed(pool, POOL)
    cells, res = np.array(manifest.variants), bake.params.map_res
    floor = exr.read_exr(pool / pool_format.floor_name(0, "exr"))[0]["Y"]
    used = [int(v) for v in np.unique(cells)]
    maps = {v: bake.read(v, 0) for v in used}
    offsets = {v: bake.records[v, 0].offset_px for v in used}
    pad = (MAX_REACH + 1) * res
    for r, c in [(48, 47), (0, 0), (196, 196)]:
        r0, c0 = max(r - MAX_REACH, 0), max(c - MAX_REACH, 0)
        r1, c1 = min(r + 4 + MAX_REACH, 200), min(c + 4 + MAX_REACH, 200)
        window = overlap_add(cells[r0:r1, c0:c1], maps, offsets, res, pad)
        y, x = pad + (r - r0) * res, pad + (c - c0) * res
        expected = window[y:y + 4 * res, x:x + 4 * res]
        actual = floor[r * res:(r + 4) * res, c * res:(c + 4) * res]
        assert np.abs(actual - expected).max() <= 1e-5 * floor.mean(), (r, c)


def test_the_png_is_the_first_level_that_fits(big_pool, monkeypatch, tmp_path):
    """A floor wider than PNG_MAX_SIDE gets the PNG of its first MIP level that fits,
    tone-mapped from that level (here 1600 -> 400 with the limit at 500)."""
    monkeypatch.setattr(pool_format, "PNG_MAX_SIDE", 500)
    assert pool_format.png_level((1600, 1600)) == 2
    source = big_pool / "pool" / pool_format.floor_name(0, "exr")
    writer = pool_format.FloorWriter(tmp_path, 0, (1600, 1600), ("Y",), "hash")
    writer.add(0, 0, tiled_exr.read_level(source, 0)[..., 0])
    names = writer.close(exposure=2.0, bits=8)
    picture = np.asarray(Image.open(tmp_path / names["floor_png"]))
    level = tiled_exr.read_level(source, 2)[..., 0]
    assert picture.shape == (400, 400)
    np.testing.assert_array_equal(picture, tone.to_png_array(tone.tonemap(level, 2.0)))


def test_a_small_file_is_complete_when_close_returns(tmp_path):
    """OpenImageIO writes a file's last bytes when its writer is destroyed; close()
    must do that, so a reader right after it (the PNG, a test) sees the whole file."""
    writer = tiled_exr.TiledExrWriter(tmp_path / "c.exr", 64, 64, ("Y",), {})
    writer.add(0, 0, np.full((64, 64), 0.98, np.float32))
    writer.close()
    np.testing.assert_array_equal(tiled_exr.read_level(tmp_path / "c.exr", 0), np.float32(0.98))


def test_a_floor_wider_than_openimageios_default_limit_reads_back(tmp_path):
    """OpenImageIO refuses images over 1,048,576 px a side as 'possibly corrupt' unless
    told otherwise (a pool --size 4100x1 of 256-pixel maps ended in its two lines of
    text); caustics' floors may be wider, so it reads them."""
    width = 2**20 + 4
    image = np.zeros((2, width, 3), np.float32)
    image[0, -1, 1] = 3.0
    path = _write(tmp_path / "wide.exr", image, 4096, order_seed=0)
    np.testing.assert_array_equal(tiled_exr.read_level(path, 0), image)
