"""The examples beside a tiles export: the raw files they read, the moderngl script
against caustics.mapping.lookup.FloorMapper, and the WebGL 2 page in headless Chromium
against the script."""

from __future__ import annotations

import io
import json
import re
import shutil
import struct
import subprocess
import sys
import zlib
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from caustics import formats
from caustics.exports.tiles import EXAMPLES_DIR, _write_mapping, export_tiles
from caustics.exports.web import HEADLESS_CHROMIUM
from caustics.formats import tiles as tiles_format
from caustics.formats.bake import load_bake
from caustics.formats.shipped import EXPOSURE_PEAKS
from caustics.formats.tiles import LIBRARY, LIBRARY_NAME, TILES, TilesManifest
from caustics.gl import sources
from caustics.mapping.lookup import FloorMapper, table

from .test_pool import small_params

pytestmark = pytest.mark.slow

# The page against the script, in 8-bit levels: both sum the same 16-bit samples times
# the same scales, the page's rounded to half floats (2^-11 relative, under 0.2 of a
# level), so they differ only by that and a rasteriser's rounding (measured: equal).
# A wrong tile, variant, offset or frame moves whole map regions by tens of
# levels (the floor's mean is ~90 of 255, its caustic lines 255).
PAGE_LEVELS = 2


@pytest.fixture(scope="module")
def exported(shared_bake, tmp_path_factory) -> Path:
    """A small star-scheme bake (73 variants, 4 frames), its unorm16 tiles export and
    its float export."""
    root = tmp_path_factory.mktemp("example")
    (root / "bake").symlink_to(shared_bake(small_params(frames=4)))
    export_tiles(load_bake(root / "bake"), root / "tiles", encoding="unorm16")
    export_tiles(load_bake(root / "bake"), root / "float", encoding="float")
    return root


def _example(folder: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(folder / "example_floor.py"), *args],
                          capture_output=True, text=True, timeout=120)


def _gray(irradiance: np.ndarray, manifest: TilesManifest) -> np.ndarray:
    """The examples' tone mapping of float irradiance, as 8-bit levels."""
    exposure = EXPOSURE_PEAKS / manifest.atlas.peak
    return np.round(np.clip(irradiance * exposure, 0, 1) * 255).astype(np.int64)


def _png(path: Path) -> np.ndarray:
    with Image.open(path) as image:
        return np.asarray(image.convert("L")).astype(np.int64)


def test_the_export_ships_raw_data_the_library_and_the_examples(exported):
    folder = exported / "tiles"
    manifest = formats.read_typed(folder, TILES)
    mapping = manifest.mapping
    assert (mapping.table_i32, mapping.library, *mapping.examples) == (
        "table.i32", "caustics_mapping.glsl", "example_floor.py", "example_floor.frag",
        "index.html", "example.js", "common.js", "three.html", "three_floor.js")
    np.testing.assert_array_equal(tiles_format.read_table(folder, manifest),
                                  table(manifest.lookup()))
    # The library as a host takes it: glsl/'s text, its generated blocks current.
    assert (folder / LIBRARY_NAME).read_bytes() == (sources.glsl_dir() / LIBRARY).read_bytes()
    for name in tiles_format.EXAMPLE_NAMES:
        assert (folder / name).read_bytes() == (EXAMPLES_DIR / name).read_bytes(), name
    assert manifest.atlas.encoding == "unorm16"
    floats = formats.read_typed(exported / "float", TILES)
    for entry, other in zip(manifest.frames, floats.frames, strict=True):
        assert entry.atlas == f"atlas.{entry.frame:04d}.png"
        exact = tiles_format.read_atlas(exported / "float", floats, other)
        half = tiles_format.read_atlas_f16(exported / "float", floats, other)
        assert half.shape == exact.shape and exact.max() > 0
        np.testing.assert_array_equal(half, exact.astype(np.float16))  # rounded, no more
        samples = tiles_format.read_atlas_unorm16(folder, manifest, entry)
        assert samples.shape == exact.shape and samples.max() == 65535


def test_a_tile_set_the_mapping_cannot_read_gets_no_table(exported, tmp_path):
    manifest = formats.read_typed(exported / "tiles", TILES)
    assert _write_mapping(tmp_path, replace(manifest, corner_scheme="config")) is None
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("seed, row0, col0, frame, form", [
    (0, 0, 0, 0.0, "tiles"), (3, -7, 10**6, 1.5, "tiles"), (3, -7, 10**6, 1.5, "float")])
def test_the_script_draws_the_floor_mappers_view(gl, exported, tmp_path, seed, row0, col0,
                                                  frame, form):
    """The exact view (3 x 4 cells, one pixel a map pixel) equals FloorMapper's floor
    tone mapped the same way to 1 level: of a unorm16 export both upload the same
    16-bit samples and scales; of a float export the script reads the half floats,
    FloorMapper the EXR's float32 (a relative 2^-11, under half a level)."""
    folder = exported / form
    manifest = formats.read_typed(folder, TILES)
    time = frame * manifest.loop_seconds / manifest.loop_frames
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
    manifest = formats.read_typed(folder, TILES)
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
    return subprocess.run([browser, *HEADLESS_CHROMIUM, *args, url], capture_output=True,
                          text=True, timeout=120)


def _title(dom: str) -> str:
    found = re.search(r"<title>(.*?)</title>", dom, re.S)
    return found.group(1) if found else ""


@pytest.mark.browser
def test_the_page_draws_the_scripts_floor_in_chromium(exported, tmp_path):
    """index.html?seed=3&row0=-7&col0=5&time=... in headless Chromium (WebGL 2 on
    SwiftShader) compiles the exported library, reports "ready", and its screenshot
    is the script's PNG to PAGE_LEVELS levels."""
    folder = exported / "tiles"
    manifest = formats.read_typed(folder, TILES)
    time = 2.5 * manifest.loop_seconds / manifest.loop_frames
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


# --- the examples trust nothing in the folder (issue #21) ----------------------------


_DROP = object()


def _field(path: str, value: object = _DROP) -> Callable[[Path], list[str]]:
    """A damage: tiles.json's field at ``path`` ("atlas.peak", "variants.3.id")
    set to ``value``, or dropped."""
    def damage(folder: Path) -> list[str]:
        doc = json.loads((folder / "tiles.json").read_text())
        *parents, last = path.split(".")
        node = doc
        for key in parents:
            node = node[int(key) if isinstance(node, list) else key]
        key = int(last) if isinstance(node, list) else last
        if value is _DROP:
            del node[key]
        else:
            node[key] = value
        (folder / "tiles.json").write_text(json.dumps(doc))
        return []
    return damage


def _table(row: int, texel: int, component: int, delta: int) -> Callable[[Path], list[str]]:
    """A damage: one value of table.i32 moved by ``delta``."""
    def damage(folder: Path) -> list[str]:
        values = np.fromfile(folder / "table.i32", dtype="<i4").reshape(20, 256, 4)
        values[row, texel, component] += delta
        values.tofile(folder / "table.i32")
        return []
    return damage


def _bytes(name: str, change: Callable[[bytes], bytes | None]) -> Callable[[Path], list[str]]:
    """A damage: file ``name`` rewritten as ``change(its bytes)``, or removed (None)."""
    def damage(folder: Path) -> list[str]:
        data = change((folder / name).read_bytes())
        (folder / name).unlink()
        if data is not None:
            (folder / name).write_bytes(data)
        return []
    return damage


def _args(*args: str) -> Callable[[Path], list[str]]:
    """Not a damage: the command line's arguments (OUT: a folder beside the tiles;
    GONE: a file in a folder that does not exist)."""
    def damage(folder: Path) -> list[str]:
        (folder.parent / "outdir").mkdir()
        return [{"OUT": str(folder.parent / "outdir"),
                 "GONE": str(folder.parent / "gone" / "x.png")}.get(a, a) for a in args]
    return damage


def _link_outside(folder: Path) -> list[str]:
    outside = folder.parent / "outside.png"
    (folder / "atlas.0001.png").rename(outside)
    (folder / "atlas.0001.png").symlink_to(outside)
    return []


def _library_is_a_folder(folder: Path) -> list[str]:
    (folder / "sub").mkdir()
    return _field("mapping.library", "sub")(folder)


def _flip(data: bytes) -> bytes:
    """One bit of the middle of the PNG changed (its chunk's CRC no longer holds)."""
    middle = len(data) // 2
    return data[:middle] + bytes([data[middle] ^ 1]) + data[middle + 1:]


def _unfiltered(data: bytes) -> bytes:
    """The PNG of the same samples with every row's filter Sub (1), CRCs right."""
    (width, height), rows = struct.unpack(">II", data[16:24]), []
    samples = _png16(data, width, height)
    raw = samples.astype(">u2").view(np.uint8).reshape(height, -1)
    sub = np.hstack([raw[:, :2], raw[:, 2:] - raw[:, :-2]])  # uint8 wraps, as Sub requires
    rows = np.hstack([np.ones((height, 1), np.uint8), sub]).tobytes()
    ihdr = data[8:33]
    return data[:8] + ihdr + _chunk(b"IDAT", zlib.compress(rows)) + _chunk(b"IEND", b"")


def _chunk(kind: bytes, body: bytes) -> bytes:
    return struct.pack(">I", len(body)) + kind + body + struct.pack(">I", zlib.crc32(kind + body))


def _png16(data: bytes, width: int, height: int) -> np.ndarray:
    with Image.open(io.BytesIO(data)) as image:
        assert image.mode == "I;16" and image.size == (width, height)
        return np.asarray(image).astype(np.uint16)


_DAMAGES = [
    (_field("frames"), "frames is missing"),
    (_field("atlas.peak", 0), "atlas.peak is 0, not a positive number"),
    (_field("atlas.encoding", "bc7"), "atlas.encoding is \"bc7\", not one of"),
    (_field("frames.1.scales.2", -1.0), "frames[1].scales[2] is -1.0, not a positive number"),
    (_field("frames.1.scales", [1.0]), "frames[1].scales is [1.0], not a list of 73 numbers"),
    (_field("variants.3.map_px", [10**9, 40]), "variants[3]'s map (1000000000x40 at"),
    (_field("channels", []), "channels is []"),
    (_field("tile_pixels", 0), "tile_pixels is 0, not an integer from 1"),
    (_field("version", 99), f"is version 99, and this example_floor.py reads version "
                            f"{TILES.version}"),
    (_field("loop_frames", 0), "loop_frames is 0, not an integer from 1"),
    (_field("loop_seconds", "fast"), "loop_seconds is \"fast\", not a positive number"),
    (_field("kind", "caustics-pool"), "is not a tiles export"),
    (_field("frames.3"), "lists 3 of the loop's 4 frames"),
    (_field("frames.3.frame", 2), "frames[3] repeats frame 2"),
    (_field("variants.5.id", 4), "variants' ids are not 0 to their count - 1"),
    (_field("mapping.table_shape", [20, 128, 4]), "mapping.table_shape is [20, 128, 4]"),
    (_field("frames.0.atlas", "/etc/passwd"), "not a file name inside the folder"),
    (_field("mapping.table_i32", "../tiles/table.i32"), "not a file name inside the folder"),
    (_field("atlas.size_px", [504, 1008]),
     "atlas.0000.png is not a 504x1008 16-bit PNG of 1 channels (its header is ("),
    (_link_outside, "atlas.0001.png leads outside"),
    (_library_is_a_folder, "sub is not a regular file"),
    (_bytes("tiles.json", lambda d: d[:100]), "has no readable tiles.json"),
    (_bytes("table.i32", lambda d: d[:-4]), "table.i32 is 81916 bytes, not the 81920"),
    (_bytes("table.i32", lambda d: d + d[:16]), "table.i32 is 81936 bytes, not the 81920"),
    (_bytes("table.i32", lambda d: None), "table.i32 is missing"),
    (_table(19, 0, 0, -1), "header (row 19, texel 0) is [72, 32, 1, 1]"),
    (_table(19, 0, 1, 8), "header (row 19, texel 0) is [73, 40, 1, 1]"),
    (_table(17, 5, 0, 8), "row 17, texel 5 is"),
    (_table(18, 7, 1, -1), "row 18, texel 7 is"),
    (_table(18, 200, 0, 8), "row 18, texel 200 is [8, 0, 0, 0]"),
    (_bytes("atlas.0002.png", lambda d: d[:-20]),
     "16-bit PNG of 1 channels (its IDAT chunk is cut short or damaged): export"),
    (_bytes("atlas.0002.png", _flip), "(its IDAT chunk is cut short or damaged): export"),
    (_bytes("atlas.0002.png", _unfiltered), "(a row is filtered other than Up): export"),
    (_bytes(LIBRARY_NAME, lambda d: None), f"{LIBRARY_NAME} is missing"),
    (_bytes(LIBRARY_NAME, lambda d: bytes(range(256)) * 8), f"{LIBRARY_NAME} is not UTF-8"),
    (_bytes(LIBRARY_NAME, lambda d: d.replace(b"caustics_irradiance", b"caustics_x")),
     f"{LIBRARY_NAME} has no caustics_irradiance"),
    (_bytes(LIBRARY_NAME, lambda d: d.replace(b"int caustics_tile(", b"int caustics_tile((")),
     f"{LIBRARY_NAME} with example_floor.frag does not compile (0:"),
    (_bytes("example_floor.frag", lambda d: None), "example_floor.frag is missing"),
    (_args("--time", "nan"), "--time nan must be a finite number"),
    (_args("--exposure", "inf"), "--exposure inf must be a positive finite number"),
    (_args("--exposure", "0"), "--exposure 0.0 must be a positive finite number"),
    (_args("--out", "OUT"), "outdir is a folder: name the image"),
    (_args("--out", "GONE"), "gone does not exist"),
]


@pytest.mark.parametrize("damage, message", _DAMAGES, ids=[m for _, m in _DAMAGES])
def test_the_script_refuses_a_damaged_folder_in_one_line(exported, tmp_path, damage, message):
    """Every damage of the folder (or bad number, or --out) is refused before it is
    drawn: exit 2, one line on stderr naming it, and no file written anywhere (no
    image, no .NAME.partial)."""
    folder = tmp_path / "tiles"
    shutil.copytree(exported / "tiles", folder, symlinks=True)
    args = damage(folder)
    before = sorted(tmp_path.rglob("*"))
    done = _example(folder, str(folder), "--out", str(tmp_path / "x.png"), *args)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], done.stderr
    assert sorted(tmp_path.rglob("*")) == before  # nothing written, nothing left behind


@pytest.mark.browser
def test_the_page_refuses_a_tiles_json_of_another_version(exported, tmp_path):
    folder = tmp_path / "tiles"
    shutil.copytree(exported / "tiles", folder)
    _field("version", 99)(folder)
    dom = _chromium((folder / "index.html").as_uri(), "--dump-dom")
    assert _title(dom.stdout).startswith(
        f"error: tiles.json is version 99, and this page reads version {TILES.version}"
    ), dom.stdout


@pytest.fixture(scope="module")
def compressed_export(exported) -> Path:
    """The default export of the same bake: the compressed sets the examples leave to
    three.html."""
    export_tiles(load_bake(exported / "bake"), exported / "compressed")
    return exported / "compressed"


def test_the_script_sends_a_compressed_set_to_three_html_in_one_line(compressed_export,
                                                                     tmp_path):
    done = _example(compressed_export, "--out", str(tmp_path / "floor.png"))
    lines = done.stderr.strip().splitlines()
    assert done.returncode == 2 and len(lines) == 1 and "open three.html" in lines[0], \
        done.stderr
    assert not (tmp_path / "floor.png").exists()


@pytest.mark.browser
def test_the_page_sends_a_compressed_set_to_three_html(compressed_export):
    dom = _chromium((compressed_export / "index.html").as_uri(), "--dump-dom")
    assert _title(dom.stdout).startswith("error: this folder holds the compressed"), dom.stdout
