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
    assert cli("export", "tiles", "--bake", bake, "--encoding", "unorm16", "--quiet", "--out",
               tiles)[0] == 0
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



@pytest.mark.parametrize("args,status,words", [
    (["bake", "--frames", "\u0668"], 2, ["'\u0668' is not a whole number"]),  # Arabic 8
    (["pool", "--bake", "b", "--size", "\uff13x\uff12"], 2, ["is not a size"]),  # wide 3x2
    (["bake", "--depth", "\uff12"], 2, ["is not a number"]),
    (["bake", "--sun", "45,1e308"], 2, ["more than ten turns"]),
    (["bake", "--wind-dir", "1e300"], 2, ["more than ten turns"]),
    (["bake", "--amplitude", "1e-30"], 2, ["below a nanometre"]),
    (["bake", "--ior", "1.0000001"], 2, ["ior 1.0000001 is out of range"]),
    (["bake", "--scheduler", "inproc://x"], 2, ["which no other process reaches"]),
    (["bake", "--scheduler", "tcp://256.256.256.256:99999"], 2, ["no port 1 to 65535"]),
    (["bake", "--scheduler", "tcp://256.256.256.256:8786"], 2, ["is no IPv4 address"]),
    (["pool", "--bake", "/dev/null"], 2, ["is a file, not a folder"]),
    (["pool", "--bake", "."], 2, ["no manifest.json"]),
])
def test_nonsense_and_misleading_cases_are_one_clear_line(tmp_path, args, status, words):
    """The reported accepted nonsense (another script's digits, an azimuth of 1e308) and
    misleading messages ('invalid path value' for '.', a Python unpacking error, an ior
    shown as 1): each is one line naming the value and the fix."""
    here = os.getcwd()
    os.chdir(tmp_path)
    try:
        code, err = cli(*args, "--out", tmp_path / "out", "--quiet")
    finally:
        os.chdir(here)
    _one_line(code, err, status, *words)
    assert "unpack" not in err and "invalid path value" not in err
    assert not (tmp_path / "out").exists()


def test_help_shows_sizes_as_the_options_take_them():
    """The reported help: defaults shown as 640,360 and 60,60, a form both refuse."""
    import contextlib
    import io

    from caustics.cli import build_parser

    for what, default in (("pool", "640x360"), ("ocean", "60x60")):
        out = io.StringIO()
        with contextlib.redirect_stdout(out), pytest.raises(SystemExit):
            build_parser().parse_args(["render", what, "--help"])
        assert f"(default: {default})" in " ".join(out.getvalue().split())


@pytest.mark.slow   # a float export: 11 s
def test_a_nan_texel_in_a_float_atlas_is_refused(small_pool, tmp_path):
    """The reported silent picture: one NaN texel in a float atlas made 297 of 1,728
    render values NaN (every filtered lookup touching it)."""
    from caustics import formats
    from caustics.formats.tiles import TILES, read_atlas
    from caustics.io import exr

    tiles = tmp_path / "tiles"
    bake = small_pool.parent / "bake"
    assert cli("export", "tiles", "--bake", bake, "--encoding", "float", "--quiet", "--out",
               tiles)[0] == 0
    manifest = formats.read_typed(tiles, TILES)
    entry = manifest.frames[0]
    planes, attributes = exr.read_exr(tiles / entry.atlas_exr)
    planes = {name: plane.copy() for name, plane in planes.items()}
    next(iter(planes.values()))[3, 5] = float("nan")
    exr.write_exr(tiles / entry.atlas_exr, planes,
                  attributes={k: v for k, v in attributes.items() if k.startswith("caustics:")})
    with pytest.raises(formats.CausticsError, match=r"1 NaN, infinite or negative .* row 3, "
                                                    r"column 5"):
        read_atlas(tiles, manifest, entry)


@pytest.mark.parametrize("values,words", [
    (-0.2, "holds -0.2 to"), (1e30, r"to 1e\+30"), (None, "is truncated or corrupt")])
def test_an_albedo_outside_0_to_1_or_cut_short_is_refused(tmp_path, values, words):
    """The reported silent clamping: albedo values below 0 or of 1e30 were clamped
    without a word; a user's truncated EXR was told to "delete it and export it again"."""
    import numpy as np

    from caustics import formats
    from caustics.io import exr
    from caustics.scenes.albedo import load_albedo

    path = tmp_path / "albedo.exr"
    image = np.random.default_rng(0).random((64, 64), np.float32)  # pixels past the header
    if values is not None:
        image[1, 2] = values
    exr.write_exr(path, {"R": image, "G": image, "B": image})
    if values is None:
        path.write_bytes(path.read_bytes()[:-40])   # the header whole, the pixels cut
    with pytest.raises(formats.CausticsError, match=words) as exc:
        load_albedo(path)
    assert "export it again" not in str(exc.value) and "\n" not in str(exc.value)


def test_a_field_of_view_of_1e_30_degrees_is_refused():
    from caustics import formats
    from caustics.scenes.camera import Camera

    with pytest.raises(formats.CausticsError, match="use 0.1 to 170 degrees"):
        Camera((0.0, 0.0, 5.0), (1.0, 1.0, 0.0), 1e-30)


def test_a_view_figure_7_cannot_hold_names_the_callers_own_fix(small_pool, monkeypatch):
    """render pool is told to give --camera; export web and blender, which take no
    --camera, are told what they can change."""
    from caustics import formats
    from caustics.scenes import pool_scene

    geometry = pool_scene.read_pool(small_pool).geometry
    monkeypatch.setattr(pool_scene, "FIG7_FIT", 1e-9)  # no distance fits it
    with pytest.raises(formats.CausticsError, match="give --camera$"):
        pool_scene.preset_camera(geometry, "fig7")
    with pytest.raises(formats.CausticsError, match="this export takes no --camera"):
        pool_scene.preset_camera(geometry, "fig7", pool_scene.NO_CAMERA)
