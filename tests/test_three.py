"""three.html, the three.js example of a tiles export (three_floor.js, three 0.187.0 from
npm), in headless Chromium over HTTP: its check view against
caustics.mapping.lookup.FloorMapper's exact lookup, each codec the browser offers, and
the files it refuses."""

from __future__ import annotations

import functools
import http.server
import json
import re
import shutil
import threading
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from caustics import formats
from caustics.core import shared
from caustics.exports.tiles import EXAMPLES_DIR, export_tiles
from caustics.formats import ktx2
from caustics.formats import tiles as tiles_format
from caustics.formats.bake import load_bake
from caustics.formats.shipped import EXPOSURE_PEAKS
from caustics.formats.tiles import TILES, TilesManifest
from caustics.mapping.lookup import FloorMapper
from caustics.tiling.ammann import DOMAIN

# test_example's Chromium (HEADLESS_CHROMIUM: SwiftShader, virtual time): each run's
# URLs here are new (the session's folders, a new port), so no cache serves an earlier file.
from .test_example import _chromium, _title
from .test_pool import small_params

pytestmark = pytest.mark.slow

THREE_VERSION = "0.187.0"
# scripts/test.sh installs three there (npm install --prefix .venv/three three@0.187.0).
THREE_MODULES = Path(__file__).resolve().parent.parent / ".venv" / "three" / "node_modules"

# The check view (6 x 4 cells, one pixel a map pixel, the exact lookup) against
# FloorMapper's of the same codec, both as 8-bit round(clip(irradiance * exposure, 0, 1)
# * 255), in dB of PSNR.  Measured (SwiftShader, Chromium 156; FloorMapper on Mesa):
# BC4 50.9 dB (max 4 levels: the two decoders round BC4's interpolated values
# differently, and the square of the decoded value magnifies it), EAC R11 58.8 dB (max
# 1 level).  The thresholds, a few dB below, protect the view itself: a quarter frame
# of time off is 21 dB, the lit cells wrong (the whole tiling lit) 36 dB, another seed
# 12 dB, a one-pixel shift 13 dB, the rows flipped 11 dB.  MAX_LEVELS bounds a local
# error (one wrong variant or neighbour) that the mean would hide.
PSNR_DB = {"bc4": 47.0, "eac_r11": 55.0}
MAX_LEVELS = 8
CELLS = (6, 4)      # cols, rows
SEED = 3


@pytest.fixture(scope="module")
def exported(shared_bake, tmp_path_factory) -> Path:
    """A small star-scheme bake (73 variants, 4 frames) and its tiles export (compressed,
    the default) with three's node_modules linked in, as the page's header asks."""
    if not (THREE_MODULES / "three" / "package.json").is_file():
        pytest.fail(f"three is missing at {THREE_MODULES}: run ./scripts/test.sh "
                    f"(npm install --prefix .venv/three three@{THREE_VERSION})")
    root = tmp_path_factory.mktemp("three")
    (root / "bake").symlink_to(shared_bake(small_params(frames=4)))
    export_tiles(load_bake(root / "bake"), root / "tiles")
    (root / "tiles" / "node_modules").symlink_to(THREE_MODULES)
    return root


class _Quiet(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args: object) -> None:
        pass


@pytest.fixture(scope="module")
def served(tmp_path_factory) -> Iterator[Callable[[Path], str]]:
    """``url(path)``: the http:// address of a file under the session's temporary folder
    (Chromium runs ES modules only from HTTP), served by a thread of this process."""
    base = tmp_path_factory.getbasetemp().resolve()
    server = http.server.ThreadingHTTPServer(
        ("127.0.0.1", 0), functools.partial(_Quiet, directory=str(base)))
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    port = server.server_address[1]
    yield lambda path: f"http://127.0.0.1:{port}/{path.resolve().relative_to(base).as_posix()}"
    server.shutdown()
    server.server_close()
    thread.join(timeout=10)


def _page(served, folder: Path, query: str, *args: str) -> str:
    """three.html?query's title once Chromium's virtual time has run out."""
    done = _chromium(served(folder / "three.html") + "?" + query, "--dump-dom", *args)
    return _title(done.stdout) or f"(no title) {done.stdout[-500:]} {done.stderr[-2000:]}"


def _copy(exported: Path, tmp_path: Path) -> Path:
    folder = tmp_path / "tiles"
    shutil.copytree(exported / "tiles", folder, symlinks=True)
    return folder


def _gray(irradiance: np.ndarray, manifest: TilesManifest) -> np.ndarray:
    """The page's shading of float irradiance, as 8-bit levels."""
    exposure = EXPOSURE_PEAKS / manifest.atlas.peak
    return np.round(np.clip(irradiance * exposure, 0, 1) * 255).astype(np.int64)


def _constant(source: str, name: str) -> object:
    found = re.search(rf"^const {name} = (.+?);", source, re.M)
    assert found, name
    return json.loads(found.group(1))


def test_the_export_ships_the_three_page_and_it_reads_caustics_numbers(exported):
    """Both files are shipped byte for byte, three is the pinned version, and the page's
    constants are caustics' (it has no generated block to keep them current)."""
    folder = exported / "tiles"
    manifest = formats.read_typed(folder, TILES)
    assert manifest.atlas.encoding == "compressed"
    for name in ("three.html", "three_floor.js"):
        assert name in tiles_format.EXAMPLE_NAMES
        assert (folder / name).read_bytes() == (EXAMPLES_DIR / name).read_bytes(), name
    package = json.loads((THREE_MODULES / "three" / "package.json").read_text())
    assert package["version"] == THREE_VERSION
    page = (folder / "three.html").read_text()
    assert '"three": "./node_modules/three/build/three.module.js"' in page
    assert '"three/addons/": "./node_modules/three/examples/jsm/"' in page
    assert f"npm install three@{THREE_VERSION}" in page
    source = (folder / "three_floor.js").read_text()
    assert _constant(source, "KIND") == TILES.name
    assert _constant(source, "VERSION") == TILES.version
    assert _constant(source, "ENCODING") == tiles_format.ENCODINGS[0]
    assert _constant(source, "TRANSFER_SQRT") == shared.TRANSFERS.index("sqrt")
    assert _constant(source, "EXPOSURE_PEAKS") == EXPOSURE_PEAKS
    assert _constant(source, "DOMAIN") == DOMAIN
    assert _constant(source, "TABLE_SHAPE") == [shared.TABLE_ROWS, shared.TABLE_WIDTH, 4]
    assert (_constant(source, "ROW_SLOTS"), _constant(source, "ROW_SIZES"),
            _constant(source, "ROW_HEADER")) == (shared.TABLE_ROW_SLOTS,
                                                 shared.TABLE_ROW_SIZES,
                                                 shared.TABLE_ROW_HEADER)
    for codec in ("bc4", "eac_r11"):
        assert re.search(rf"{codec}: \{{name: .*?vkFormat: {ktx2.CODECS[codec].vk_format},",
                         source, re.S), codec


@pytest.mark.browser
@pytest.mark.parametrize("codec", ["bc4", "eac_r11"])
def test_the_check_view_is_the_floor_mappers(gl, exported, served, tmp_path, codec):
    """three.html?check=1&codec=... (KTX2Loader, ShaderMaterial, caustics_irradiance)
    reports "ready" for each codec the browser offers (SwiftShader offers both), and its
    screenshot is FloorMapper's exact lookup of the same cells, time, seed and codec to
    PSNR_DB[codec]."""
    folder = exported / "tiles"
    manifest = formats.read_typed(folder, TILES)
    cols, rows = CELLS
    time = 2.5 * manifest.loop_seconds / manifest.loop_frames   # between frames 2 and 3
    query = f"check=1&cells={cols}x{rows}&seed={SEED}&time={time!r}&codec={codec}"
    title = _page(served, folder, query)
    if title.startswith(f"error: codec={codec}: this browser does not offer"):
        pytest.skip(title)
    assert title == "ready", title
    px = manifest.tile_pixels
    shot = tmp_path / "three.png"
    done = _chromium(served(folder / "three.html") + "?" + query, f"--screenshot={shot}",
                     f"--window-size={cols * px},{rows * px}")
    assert shot.is_file(), done.stderr
    with Image.open(shot) as image:
        page = np.asarray(image.convert("RGB")).astype(np.int64)
    assert (page[..., 0] == page[..., 1]).all() and (page[..., 0] == page[..., 2]).all()
    mapper = FloorMapper(gl, folder, SEED, codec=codec)
    try:
        irradiance = mapper.render(0, 0, rows, cols, time, lit=(0, 0, rows, cols))
    finally:
        mapper.release()
    expected = _gray(irradiance, manifest)
    page = page[..., 0]
    assert page.shape == expected.shape == (rows * px, cols * px)
    assert expected.std() > 20, "a floor with caustics, not a flat image"
    error = np.mean((page - expected) ** 2)
    psnr = 10 * np.log10(255**2 / max(error, 1e-12))
    assert psnr >= PSNR_DB[codec], f"{psnr:.1f} dB"
    assert np.abs(page - expected).max() <= MAX_LEVELS


@pytest.mark.browser
def test_the_orbit_view_draws(exported, served, tmp_path):
    """The default view (12 x 8 cells, perspective, OrbitControls, the filtered lookup,
    animated) compiles and draws its first frame.  A small window: SwiftShader draws
    every animation frame of the virtual time budget, and a large one takes minutes."""
    assert _page(served, exported / "tiles", "seed=5", "--window-size=160,120") == "ready"


def _truncate(name: str) -> Callable[[Path], None]:
    def damage(folder: Path) -> None:
        data = (folder / name).read_bytes()
        (folder / name).write_bytes(data[:len(data) // 2])
    return damage


def _header(offset: int, value: int) -> Callable[[Path], None]:
    """Both KTX2 sets' uint32 header field at ``offset`` set to ``value``."""
    def damage(folder: Path) -> None:
        for name in ("atlas.bc4.ktx2", "atlas.eac_r11.ktx2"):
            data = bytearray((folder / name).read_bytes())
            data[offset:offset + 4] = value.to_bytes(4, "little")
            (folder / name).write_bytes(bytes(data))
    return damage


def _garble(folder: Path) -> None:
    for name in ("atlas.bc4.ktx2", "atlas.eac_r11.ktx2"):
        data = bytearray((folder / name).read_bytes())
        data[len(data) // 2] ^= 0x55
        (folder / name).write_bytes(bytes(data))


def _json(change: Callable[[dict], None]) -> Callable[[Path], None]:
    def damage(folder: Path) -> None:
        doc = json.loads((folder / "tiles.json").read_text())
        change(doc)
        (folder / "tiles.json").write_text(json.dumps(doc))
    return damage


def _set(doc: dict, path: str, value: object) -> None:
    *parents, last = path.split(".")
    for key in parents:
        doc = doc[key]
    doc[last] = value


_DAMAGES = [
    (_truncate("atlas.bc4.ktx2"), "codec=bc4", "error: atlas.bc4.ktx2 is cut short"),
    (_truncate("atlas.eac_r11.ktx2"), "codec=eac_r11", "error: atlas.eac_r11.ktx2 is cut short"),
    (_header(32, 3), "", "error: atlas.bc4.ktx2 has 3 layers, not one for each of"),
    (_header(40, 2), "", "error: atlas.bc4.ktx2 has 2 mip levels, not tiles.json's 4"),
    (_header(20, 256), "", "error: atlas.bc4.ktx2 is 256x"),
    (_header(12, 141), "", "error: atlas.bc4.ktx2 holds vkFormat 141, not 139 (BC4)"),
    (_garble, "codec=eac_r11", "error: atlas.eac_r11.ktx2 and its frames' scales are not"),
    (_json(lambda d: _set(d, "version", 4)), "", "error: tiles.json is version 4, and this"),
    (_json(lambda d: _set(d, "kind", "caustics-pool")), "", "error: tiles.json is not a tiles"),
    (_json(lambda d: _set(d, "atlas.encoding", "unorm16")), "",
     "error: tiles.json's atlas.encoding is \"unorm16\""),
    (_json(lambda d: _set(d, "atlas.levels", 3)), "", "error: atlas.bc4.ktx2 has 4 mip levels"),
    (_json(lambda d: _set(d, "sets", [])), "", "error: tiles.json's sets have no KTX2 BC4 set"),
    (lambda f: (f / "tiles.json").write_text((f / "tiles.json").read_text()[:100]), "",
     "error: tiles.json is not valid JSON"),
    (lambda f: (f / "table.i32").unlink(), "", "error: table.i32: status 404"),
    (lambda f: (f / "common.js").unlink(), "", "error: common.js did not load"),
    (lambda f: (f / "node_modules").unlink(), "", "error: three_floor.js or three cannot be"),
    (lambda f: None, "codec=astc", "error: codec=astc must be bc4 or eac_r11"),
    (lambda f: None, "cells=0x3", "error: cells=0x3 must be 1 to"),
]


@pytest.mark.browser
@pytest.mark.parametrize("damage, query, message", _DAMAGES, ids=[m for _, _, m in _DAMAGES])
def test_the_page_refuses_a_damaged_folder(exported, served, tmp_path, damage, query,
                                           message):
    """A KTX2 cut short or disagreeing with tiles.json, a tiles.json of another kind,
    version or encoding, a missing file or three not installed: the title is one line,
    "error: ...", naming it."""
    folder = _copy(exported, tmp_path)
    damage(folder)
    title = _page(served, folder, query + "&check=1&cells=2x2")  # the first cells= counts
    assert title.startswith(message), title
