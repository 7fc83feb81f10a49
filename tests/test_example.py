"""The examples beside a tiles export: the raw files they read, the moderngl script
against caustics.mapping.lookup.FloorMapper, and the WebGL 2 page in headless Chromium
against the script."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from caustics.bake.run import bake
from caustics.exports.tiles import EXAMPLES_DIR, _write_mapping, export_tiles
from caustics.formats import tiles as tiles_format
from caustics.formats.bake import load_bake
from caustics.formats.tiles import LIBRARY_NAME
from caustics.gl import shaders
from caustics.mapping.lookup import LIBRARY, FloorMapper, table

from .test_pool import small_params

pytestmark = pytest.mark.slow

EXPOSURE_PEAKS = 4.0   # the examples' tone mapping: exposure = 4 / the loop's peak
# The page against the script, in 8-bit levels: both compute the same float sums of
# the same half floats, so they differ only by a rasteriser's rounding (measured:
# equal).  A wrong tile, variant, offset or frame moves whole map regions by tens of
# levels (the floor's mean is ~90 of 255, its caustic lines 255).
PAGE_LEVELS = 2


@pytest.fixture(scope="module")
def exported(gl, tmp_path_factory) -> Path:
    """A small star-scheme bake (73 variants, 4 frames) and its tiles export."""
    root = tmp_path_factory.mktemp("example")
    bake(gl, small_params(frames=4), root / "bake")
    export_tiles(load_bake(root / "bake"), root / "tiles")
    return root


def _example(folder: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(folder / "example_floor.py"), *args],
                          capture_output=True, text=True, timeout=120)


def _gray(irradiance: np.ndarray, manifest: dict) -> np.ndarray:
    """The examples' tone mapping of float irradiance, as 8-bit levels."""
    exposure = EXPOSURE_PEAKS / manifest["atlas"]["png"]["scale"]
    return np.round(np.clip(irradiance * exposure, 0, 1) * 255).astype(np.int64)


def _png(path: Path) -> np.ndarray:
    with Image.open(path) as image:
        return np.asarray(image.convert("L")).astype(np.int64)


def test_the_export_ships_raw_data_the_library_and_the_examples(exported):
    folder = exported / "tiles"
    manifest = tiles_format.read_tiles_manifest(folder)
    assert tiles_format.mapping_files(manifest) == [
        "table.i32", "caustics_mapping.glsl", "example_floor.py", "example_floor.frag",
        "index.html", "example.js"]
    np.testing.assert_array_equal(tiles_format.read_table(folder, manifest), table(manifest))
    assert (folder / LIBRARY_NAME).read_bytes() == (shaders.glsl_dir() / LIBRARY).read_bytes()
    for name in tiles_format.EXAMPLE_NAMES:
        assert (folder / name).read_bytes() == (EXAMPLES_DIR / name).read_bytes(), name
    names = tuple(manifest["channels"])
    for entry in manifest["frames"]:
        exact = tiles_format.read_atlas(folder, entry, names)
        half = tiles_format.read_atlas_f16(folder, manifest, entry)
        assert half.shape == exact.shape and exact.max() > 0
        np.testing.assert_array_equal(half, exact.astype(np.float16))  # rounded, no more


def test_a_tile_set_the_mapping_cannot_read_gets_no_table(exported, tmp_path):
    manifest = tiles_format.read_tiles_manifest(exported / "tiles")
    assert _write_mapping(tmp_path, {**manifest, "corner_scheme": "config"}) is None
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("seed, row0, col0, frame", [(0, 0, 0, 0.0), (3, -7, 10**6, 1.5)])
def test_the_script_draws_the_floor_mappers_view(gl, exported, tmp_path, seed, row0, col0,
                                                  frame):
    """The exact view (3 x 4 cells, one pixel a map pixel) equals FloorMapper's floor
    tone mapped the same way to 1 level: the script reads half floats, FloorMapper
    the EXR's float32 (a relative 2^-11, under half a level at full scale)."""
    folder = exported / "tiles"
    manifest = tiles_format.read_tiles_manifest(folder)
    time = frame * manifest["loop_seconds"] / manifest["loop_frames"]
    out = tmp_path / "floor.png"
    done = _example(folder, str(folder), "--seed", str(seed), "--row0", str(row0),
                    "--col0", str(col0), "--time", repr(time), "--out", str(out))
    assert done.returncode == 0, done.stderr
    mapper = FloorMapper(gl, folder, seed)
    try:
        expected = _gray(mapper.render(row0, col0, 3, 4, time), manifest)
    finally:
        mapper.release()
    ours = _png(out)
    assert ours.shape == expected.shape == (3 * 32, 4 * 32)
    assert np.abs(ours - expected).max() <= 1
    assert expected.std() > 20, "a floor with caustics, not a flat image"


@pytest.mark.parametrize("screen, scale", [("160x160", 4), ("40x40", 16)])
def test_a_large_floor_is_the_filtered_lookup(gl, exported, tmp_path, screen, scale):
    """--floor 20x20 fitted into the screen equals FloorMapper's filtered floor at the
    same scale, to 1 level: mipmapped maps at 4 map pixels a pixel, the cells'
    means at 16."""
    folder = exported / "tiles"
    manifest = tiles_format.read_tiles_manifest(folder)
    out = tmp_path / "large.png"
    done = _example(folder, str(folder), "--seed", "5", "--row0", "-3", "--col0", "8",
                    "--floor", "20x20", "--screen", screen, "--out", str(out))
    assert done.returncode == 0, done.stderr
    mapper = FloorMapper(gl, folder, 5)
    try:
        expected = _gray(mapper.render(-3, 8, 20, 20, 0.0, lit=(-3, 8, 20, 20), scale=scale,
                                       filtered=True), manifest)
    finally:
        mapper.release()
    ours = _png(out)
    assert ours.shape == expected.shape == (640 // scale, 640 // scale)
    assert np.abs(ours - expected).max() <= 1
    assert 50 < ours.mean() < 150


@pytest.mark.parametrize("args, message", [
    (["missing"], "is not a folder"), (["BAKE"], "no readable tiles.json"),
    (["TILES", "--floor", "0x5"], "must be at least 1x1"),
    (["TILES", "--floor", "big"], "must be WIDTHxHEIGHT"),
    (["TILES", "--rows", "0"], "must be 1 to 512"),
    (["TILES", "--screen", "99999x2", "--floor", "3x3"], "at most 16384"),
    (["TILES", "--seed", "-1"], "0 to 2^32-1"),
    (["TILES", "--row0", str(2**24)], "leaves the tiling's domain")])
def test_the_script_refuses_bad_input_in_one_line(exported, tmp_path, args, message):
    folder = exported / "tiles"
    args = [{"BAKE": str(exported / "bake"), "TILES": str(folder),
             "missing": str(tmp_path / "nothing")}.get(a, a) for a in args]
    done = _example(folder, *args, "--out", str(tmp_path / "x.png"))
    assert done.returncode == 2
    assert message in done.stderr and len(done.stderr.strip().splitlines()) == 1, done.stderr
    assert not (tmp_path / "x.png").exists()


# --- the WebGL 2 page in headless Chromium --------------------------------------------


def _chromium(url: str, *args: str) -> subprocess.CompletedProcess:
    browser = shutil.which("chromium")
    assert browser, "chromium is missing: run ./scripts/test.sh (apt-get install -y chromium)"
    return subprocess.run(
        [browser, "--headless", "--no-sandbox", "--disable-gpu", "--use-gl=swiftshader",
         "--enable-unsafe-swiftshader", "--allow-file-access-from-files",
         "--virtual-time-budget=20000", "--force-device-scale-factor=1",
         "--force-color-profile=srgb", "--hide-scrollbars", *args, url],
        capture_output=True, text=True, timeout=120)


def _title(dom: str) -> str:
    found = re.search(r"<title>(.*?)</title>", dom, re.S)
    return found.group(1) if found else ""


@pytest.mark.browser
def test_the_page_draws_the_scripts_floor_in_chromium(exported, tmp_path):
    """index.html?seed=3&row0=-7&col0=5&time=... in headless Chromium (WebGL 2 on
    SwiftShader) compiles the exported library, reports "ready", and its screenshot
    is the script's PNG to PAGE_LEVELS levels."""
    folder = exported / "tiles"
    manifest = tiles_format.read_tiles_manifest(folder)
    time = 2.5 * manifest["loop_seconds"] / manifest["loop_frames"]
    view = ["--seed", "3", "--row0", "-7", "--col0", "5", "--rows", "3", "--cols", "4",
            "--time", repr(time)]
    done = _example(folder, str(folder), *view, "--out", str(tmp_path / "script.png"))
    assert done.returncode == 0, done.stderr
    url = (folder / "index.html").as_uri() + f"?seed=3&row0=-7&col0=5&rows=3&cols=4&time={time!r}"
    dom = _chromium(url, "--dump-dom")
    assert _title(dom.stdout) == "ready", dom.stdout + dom.stderr
    shot = tmp_path / "page.png"
    done = _chromium(url, f"--screenshot={shot}", "--window-size=128,96")
    assert shot.is_file(), done.stderr
    page, script = _png(shot), _png(tmp_path / "script.png")
    assert page.shape == script.shape == (96, 128)
    assert np.abs(page - script).max() <= PAGE_LEVELS
    assert script.std() > 20


@pytest.mark.browser
def test_the_page_reports_a_shader_that_does_not_compile(exported, tmp_path):
    folder = tmp_path / "tiles"
    shutil.copytree(exported / "tiles", folder)
    library = folder / LIBRARY_NAME
    library.write_text(library.read_text().replace("int caustics_tile(", "int caustics_tile(("))
    dom = _chromium((folder / "index.html").as_uri(), "--dump-dom")
    assert _title(dom.stdout).startswith("error: caustics_mapping.glsl does not compile"), \
        dom.stdout
    assert "ERROR" in dom.stdout  # the compiler's log, in the page's <pre>
