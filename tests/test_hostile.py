"""Probes of a careless or hostile user (issue #33) that once ended in a traceback or a
hang: each is one line now, exit 2 for bad input and 1 for a failed run."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from .conftest import cli


def _one_line(code: object, err: str, status: int, *words: str) -> None:
    assert code == status, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    for word in words:
        assert word in err, (word, err)


def test_a_full_device_as_the_json_file_is_one_line(tmp_path):
    code, err = cli("tiling", "4x3", "--json", "/dev/full")
    _one_line(code, err, 1, "disk full writing /dev/full")


@pytest.mark.subprocess
def test_a_full_standard_output_is_one_line():
    with open("/dev/full", "w") as full:
        done = subprocess.run([sys.executable, "-m", "caustics", "tiling", "4x3"],
                              stdout=full, stderr=subprocess.PIPE, text=True, timeout=120)
    _one_line(done.returncode, done.stderr, 1, "cannot write to standard output")


def test_a_named_pipe_without_a_reader_is_refused_at_once(tmp_path):
    """The reported hang: ``mkfifo f; caustics tiling 4x3 --json f`` waited for a reader."""
    fifo = tmp_path / "f"
    os.mkfifo(fifo)
    code, err = cli("tiling", "4x3", "--json", fifo)
    _one_line(code, err, 2, "named pipe that no program reads")


def test_a_deleted_working_folder_is_one_line(tmp_path):
    """The reported traceback: the default --out in a folder deleted under the shell
    raised FileNotFoundError."""
    here = os.getcwd()
    gone = tmp_path / "gone"
    gone.mkdir()
    os.chdir(gone)
    try:
        gone.rmdir()
        code, err = cli("bake", "--quiet")
    finally:
        os.chdir(here)
    _one_line(code, err, 2, "the current folder no longer exists")


BAKE = ["--tile-res", "8", "--frames", "3", "--min-wavelength", "0.3", "--loop-seconds",
        "0.5", "--quiet"]


@pytest.fixture(scope="module")
def small_pool(tmp_path_factory):
    root = tmp_path_factory.mktemp("hostile")
    assert cli("bake", *BAKE, "--out", root / "bake")[0] == 0
    assert cli("pool", "--bake", root / "bake", "--size", "3x2", "--quiet", "--out",
               root / "pool")[0] == 0
    return root / "pool"


@pytest.mark.parametrize("field,value", [
    ("variants", 999), ("variants", -1), ("variants", "another"), ("tiling", "another")])
def test_an_edited_cell_of_a_pool_is_refused(small_pool, tmp_path, field, value):
    """The reported traceback and silent pictures: a cell's variant of 999 raised
    IndexError in render pool --tiles and export web, -1 wrapped to the last variant,
    and another variant id or tile changed the picture.  The cells must be the ones
    the pool's seed lays at its origin."""
    import json
    import shutil

    from caustics import formats
    from caustics.formats.pool import POOL
    from caustics.tiling.variants import variant_set

    pool = tmp_path / "pool"
    shutil.copytree(small_pool, pool)
    doc = json.loads((pool / "manifest.json").read_text())
    cells = doc[field]
    if value == "another":
        count = 16 if field == "tiling" else len(variant_set(doc["corner_scheme"]).variants)
        value = (cells[0][0] + 1) % count
    cells[0][0] = value
    (pool / "manifest.json").write_text(json.dumps(doc))
    with pytest.raises(formats.CausticsError, match=f"{field} (is|are) not") as exc:
        formats.read_typed(pool, POOL)
    assert "\n" not in str(exc.value)
    code, err = cli("render", "pool", "--pool", pool, "--size", "32x18", "--no-video",
                    "--quiet", "--out", tmp_path / "render")
    _one_line(code, err, 2, "manifest.json is corrupt")


def test_an_edited_scale_of_a_tiles_export_is_refused(small_pool, tmp_path):
    """The reported silent picture: ``scales[0] = 1e6`` in tiles.json raised a render's
    mean from 0.157 to 326.  Each atlas's checksum covers its frame's scales."""
    import json

    from caustics import formats
    from caustics.formats.tiles import TILES, read_atlas_unorm16

    tiles = tmp_path / "tiles"
    bake = small_pool.parent / "bake"
    assert cli("export", "tiles", "--bake", bake, "--quiet", "--out", tiles)[0] == 0
    doc = json.loads((tiles / "tiles.json").read_text())
    doc["frames"][0]["scales"][0] *= 1e6
    (tiles / "tiles.json").write_text(json.dumps(doc))
    manifest = formats.read_typed(tiles, TILES)   # the manifest alone is well formed
    with pytest.raises(formats.CausticsError, match="and its scales are not the atlas"):
        read_atlas_unorm16(tiles, manifest, manifest.frames[0])
    code, err = cli("render", "pool", "--pool", small_pool, "--tiles", tiles, "--size",
                    "32x18", "--frames", "0", "--no-video", "--quiet", "--out",
                    tmp_path / "render")
    _one_line(code, err, 2, "checksum differs")



@pytest.mark.parametrize("copied,over", [
    ("surface_height.0002.exr", "surface_height.0000.exr"),
    ("surface_normal.0001.exr", "surface_normal.0000.exr"),
    ("wall_south.0000.exr", "wall_north.0000.exr"),
    ("wall_west.0000.exr", "wall_east.0000.exr")])
def test_a_pool_file_of_another_frame_or_wall_is_refused(small_pool, tmp_path, copied, over):
    """The reported silent pictures: a surface file of another frame, or another wall's
    image of the same size, copied in place was drawn by render, glTF, web and
    Blender.  Every caustic and surface EXR names its bake and frame, each wall its
    wall, and the readers check them."""
    import shutil

    pool = tmp_path / "pool"
    shutil.copytree(small_pool, pool)
    shutil.copyfile(pool / copied, pool / over)
    for args in (["render", "pool", "--pool", pool, "--size", "32x18", "--frames", "0",
                  "--no-video"], ["export", "gltf", "--pool", pool]):
        code, err = cli(*args, "--quiet", "--out", tmp_path / f"out_{args[0]}")
        _one_line(code, err, 2, over, "a file of another pool or frame")



@pytest.mark.parametrize("edit", ["freeboard", "a moved wall"])
def test_an_edited_freeboard_or_wall_of_a_pool_is_refused(small_pool, tmp_path, edit):
    """The reported silent pictures: a pool's freeboard or a wall's place edited in its
    manifest changed the render.  The walls' places must be the ones the pool's size
    gives, and each wall's EXR names the freeboard that shaded it."""
    import json
    import shutil

    pool = tmp_path / "pool"
    shutil.copytree(small_pool, pool)
    doc = json.loads((pool / "manifest.json").read_text())
    if edit == "freeboard":
        doc["freeboard"] = 0.5
        words = "caustics:freeboard"
    else:
        doc["walls"]["north"]["left"][1] += 0.25
        words = "walls are not where"
    (pool / "manifest.json").write_text(json.dumps(doc))
    code, err = cli("render", "pool", "--pool", pool, "--size", "32x18", "--frames", "0",
                    "--no-video", "--quiet", "--out", tmp_path / "render")
    _one_line(code, err, 2, words)
