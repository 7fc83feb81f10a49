"""``caustics export web``: the pool's shaders as GLSL ES 3.00 (glslangValidator), the
folder and its manifest, the refusals, and the page in headless Chromium against
``render pool --tiles`` of the same pool."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from caustics import formats
from caustics.core.errors import CausticsError
from caustics.exports.tiles import EXAMPLES_DIR, export_tiles
from caustics.exports.web import (
    HEADLESS_CHROMIUM,
    PAGE_DIR,
    RESOLVE,
    export_web,
    folder_bytes,
    uniform_types,
)
from caustics.formats import ktx2
from caustics.formats import tiles as tiles_format
from caustics.formats import web as web_format
from caustics.formats.bake import load_bake
from caustics.formats.tiles import COMMON_JS
from caustics.formats.web import WEB
from caustics.gl import sources
from caustics.pool.make import PoolOptions, make_pool
from caustics.scenes import pool as scene
from caustics.scenes import pool_draw as draw
from caustics.scenes import pool_scene

from .conftest import REPO, cli
from .test_pool import small_params

# The page against render pool, on the 8-bit PNGs: both draw the same shader files,
# uniforms and buffers; the page's textures are half floats of 16-bit PNGs (2^-11
# relative) where render pool's are float32, its GPU (SwiftShader) rounds and filters
# otherwise than llvmpipe, and the tone curve runs in float32 instead of float64.
# Measured 2026-12-24 on this test's 3x2 m pool: 50.2 dB (fig7, 640x360), 51.6 (fig8,
# 640x360), 48.7 (fig7, 480x270), 49.5 (fig8, 480x270).  A wrong uniform, texture
# binding, frame, matrix or mesh costs far more (a texture bound to the wrong unit:
# 14 dB; the lookup's time off by a frame moves every caustic line).
PAGE_PSNR_DB = 45.0
# The page's EAC R11 blocks against render pool's BC4 ones (two encoders' errors; a
# wrong layer or decode costs tens of dB).
EAC_PSNR_DB = 40.0
BROWSER_TIMEOUT_S = 600   # SwiftShader draws the lookup at 1280 x 720 rays in ~1 min here
# Chromium's own performance notes (a readback of the canvas for the screenshot), not
# errors of the page.
BENIGN = re.compile(r"GL Driver Message \(OpenGL, Performance,")


def _stages() -> list[tuple[str, dict[str, int]]]:
    """Every shader file of the pool's passes (floor lookup on and off) and the page's."""
    files = {}
    for lookup in (True, False):
        for p in draw.pool_passes(lookup):
            files[(p.vertex, tuple(p.defines.items()))] = p.defines
            files[(p.fragment, tuple(p.defines.items()))] = p.defines
    files.update({(name, ()): {} for name in RESOLVE})
    return [(name, defines) for (name, _), defines in files.items()]


@pytest.mark.parametrize("name, defines", _stages(), ids=lambda v: str(v) if v else "")
def test_every_pool_shader_compiles_as_glsl_es_300(name, defines):
    """glslangValidator (the Khronos reference front end) compiles each stage as GLSL ES
    3.00 from es_source: no implicit int -> float, no desktop-only feature, every
    sampler's precision given, #line directives it accepts."""
    validator = shutil.which("glslangValidator")
    assert validator, "glslangValidator is missing: apt-get install -y glslang-tools"
    text = sources.es_source(name, defines)
    assert text.startswith("#version 300 es\n")
    done = subprocess.run([validator, "--stdin", "-S", name.rsplit(".", 1)[1]],
                          input=text, capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stdout + done.stderr


def test_es_source_numbers_lines_by_file_and_names_them():
    """An error's line in a browser's log names file and line: file n's line k is
    n * LINES + k, n counted in the text itself (the same text whatever was loaded
    before), and the comment says which file n is."""
    text = sources.es_source("scenes/sky_background.frag")
    lines = text.split("\n")
    names = re.search(r"^// #line files: (.*)$", text, re.M).group(1)
    assert names == "1 glsl/scenes/sky_background.frag, 2 glsl/scenes/sky.glsl"
    # Following the directives, each line of the text is the file's line they claim.
    files = {1: sources.glsl_dir() / "scenes/sky_background.frag",
             2: sources.glsl_dir() / "scenes/sky.glsl"}
    number = row = None
    checked = 0
    for line in lines:
        directive = re.match(r"^#line (\d+) (\d+)$", line)
        if directive:
            number, row = int(directive.group(2)), int(directive.group(1)) % sources.LINES
            continue
        if line.startswith("// BEGIN GENERATED"):   # Python's text, up to the next #line
            number = None
        if number is not None:
            source = files[number].read_text().split("\n")
            if not source[row - 1].startswith("#"):   # an #include is the included text
                assert source[row - 1] == line, (number, row)
                checked += 1
            row += 1
    assert checked > 20
    with pytest.raises(CausticsError, match="not #version 330"):
        sources.es_source("scenes/sky.glsl")


def test_uniform_types_reads_declarations():
    text = "uniform highp sampler2DArray a;\nuniform vec3 b[4];  // x\n  uniform uint c;\n"
    assert uniform_types(text) == {"a": "sampler2DArray", "b": "vec3", "c": "uint"}


def test_the_page_ships_the_tiles_pages_png_decoder():
    """pool.js's KIND, VERSION, VIEW and RAYS are a generated block (tests/test_generated.py);
    its 16-bit PNG decoder is common.js, the tiles example page's one file, loaded first."""
    assert web_format.PAGE_NAMES == ("index.html", "pool.js", COMMON_JS)
    page = (PAGE_DIR / "index.html").read_text()
    assert page.index(f'<script src="{COMMON_JS}"') < page.index('<script src="pool.js"')
    assert (EXAMPLES_DIR / COMMON_JS).is_file() and not (PAGE_DIR / COMMON_JS).exists()


# --- the folder ----------------------------------------------------------------------


@pytest.fixture(scope="module")
def exported(gl, shared_bake, tmp_path_factory) -> Path:
    """A 3 x 2 m pool (seed 1, every frame of a 4-frame loop) of a small star bake,
    its tiles export and its web export."""
    root = tmp_path_factory.mktemp("web")
    (root / "bake").symlink_to(shared_bake(small_params(frames=4)))
    make_pool(gl, load_bake(root / "bake"), root / "pool",
              PoolOptions(size=(3, 2), seed=1, preview=False))
    export_tiles(load_bake(root / "bake"), root / "tiles", encoding="unorm16")
    export_web(root / "pool", root / "tiles", root / "web")
    return root




@pytest.mark.slow
def test_the_folder_holds_the_scenes_draw(exported):
    """The manifest reads back typed, names only its own files, and holds what the
    scene's functions give: the passes in order with their shaders as es_source
    writes them, the buffers byte for byte, the loop's frames, the atlases copied."""
    folder = exported / "web"
    manifest = formats.read_typed(folder, WEB)
    pool = pool_scene.read_pool(exported / "pool", floor=False)
    passes = draw.pool_passes(True)
    assert [p.name for p in manifest.passes] == [*(p.name for p in passes), "resolve"]
    for ours, theirs in zip(manifest.passes, passes, strict=False):
        assert (folder / ours.fragment).read_text() == sources.es_source(theirs.fragment,
                                                                          theirs.defines)
        assert ours.depth_test == theirs.depth_test
        assert ours.samplers == draw.pool_samplers(True)[theirs.name]
    buffers = draw.pool_buffers(pool.geometry)
    dry = np.fromfile(folder / manifest.passes[1].draw.vertices, "<f4").reshape(-1, 9)
    np.testing.assert_array_equal(dry, buffers["dry"].vertices)
    water = np.fromfile(folder / manifest.passes[2].draw.indices, "<u4")
    np.testing.assert_array_equal(water, buffers["water"].indices.ravel())
    assert manifest.passes[0].view == {"u_inverse_view_projection": "inverse_view_projection",
                                       "u_viewport": "viewport"}
    assert manifest.passes[2].view == {"u_view_projection": "view_projection", "u_eye": "eye"}
    assert [f.frame for f in manifest.frames] == list(range(4))
    assert set(manifest.frames[1].uniforms["water"]) == {"u_floor_exitance", "u_time"}
    tiles = exported / "tiles"
    for f in manifest.textures["caustics_atlas"].files:
        assert (folder / f.file).read_bytes() == (tiles / f.file).read_bytes()
    assert (folder / COMMON_JS).read_bytes() == (tiles / COMMON_JS).read_bytes()
    assert manifest.supersample == draw.SUPERSAMPLE and manifest.exposure == pool_scene.EXPOSURE
    on_disk = {p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file()}
    assert on_disk - set(manifest.names()) == {".caustics-kind", "manifest.json"}


@pytest.mark.slow
def test_the_pool_maps_decode_to_the_pools_files(exported):
    """Each 16-bit PNG decodes (sample / 65535 * scale + offset) to the pool's EXR
    within half a level of its range (the heights to 1e-6 m here), the heights at the
    water mesh's samples (the only ones the page's vertex shader fetches)."""
    from caustics.formats import pool as pool_format
    from caustics.formats import unorm16

    folder = exported / "web"
    manifest = formats.read_typed(folder, WEB)
    pool = pool_scene.read_pool(exported / "pool", floor=False)
    entry = pool.manifest.frame(2)
    water = pool_format.read_surface(pool.path, pool.manifest, entry)
    walls = pool_format.read_walls(pool.path, pool.manifest, entry)
    step = draw.mesh_step(pool.geometry.vertices)
    mesh = (slice(None, None, step), slice(None, None, step))
    for name, exact, where in (("height", water["height"], mesh), ("normal", water["normal"], ()),
                               ("wall_light:east", walls["east"], ())):
        texture = manifest.textures[name]
        file = texture.files[2]
        samples = unorm16.decode_png((folder / file.file).read_bytes(), *texture.size,
                                     texture.channels)
        values = samples[..., 0] if texture.channels == 1 else samples
        decoded = values / 65535 * file.scale + file.offset
        error = np.abs(decoded - np.squeeze(exact))[where]
        assert error.max() <= 0.5 * file.scale / 65535 + 1e-7, name


@pytest.mark.slow
def test_a_second_export_gives_the_same_bytes(exported, tmp_path):
    export_web(exported / "pool", exported / "tiles", tmp_path / "web")
    first, second = exported / "web", tmp_path / "web"
    names = sorted(p.relative_to(first) for p in first.rglob("*") if p.is_file())
    assert names == sorted(p.relative_to(second) for p in second.rglob("*") if p.is_file())
    for name in names:
        if name.name != "manifest.json":   # it names the input folders, which are the same
            assert (first / name).read_bytes() == (second / name).read_bytes(), name
    assert folder_bytes(first) < 2_000_000   # this small pool's folder


@pytest.mark.slow
@pytest.mark.parametrize("case, words", [
    ("out in pool", "is inside the input folder"),
    ("out is tiles", "is the input folder"),
    ("tiles of another bake", "are of bake"),
    ("float tiles", "the page reads a compressed set or 16-bit PNGs"),
    ("no tiles", "no tiles.json"),
])
def test_refusals_are_one_line_and_write_nothing(exported, gl, shared_bake, tmp_path, case,
                                                 words):
    pool, tiles, out = exported / "pool", exported / "tiles", tmp_path / "out"
    if case == "out in pool":
        out = pool / "web"
    elif case == "out is tiles":
        out = tiles
    elif case == "tiles of another bake":
        other = shared_bake(small_params(rgb=True, frames=4))
        export_tiles(load_bake(other), tmp_path / "other")
        tiles = tmp_path / "other"
    elif case == "float tiles":
        export_tiles(load_bake(exported / "bake"), tmp_path / "float", encoding="float")
        tiles = tmp_path / "float"
    else:
        tiles = tmp_path / "nothing"
        tiles.mkdir()
    before = sorted(p.name for p in pool.iterdir())
    code, err = cli("export", "web", "--pool", pool, "--tiles", tiles, "--out", out, "--quiet")
    assert code == 2, err
    assert words in err and len(err.strip().splitlines()) == 1, err
    assert sorted(p.name for p in pool.iterdir()) == before
    assert case == "out is tiles" or not out.exists()


# --- the page in headless Chromium ----------------------------------------------------


def _chromium(url: str, *args: str) -> subprocess.CompletedProcess:
    """Headless Chromium as tests/test_example.py runs it (WebGL 2 on SwiftShader, files
    beside the page readable), its console on stderr."""
    browser = shutil.which("chromium")
    assert browser, "chromium is missing: run ./scripts/test.sh (apt-get install -y chromium)"
    return subprocess.run([browser, *HEADLESS_CHROMIUM, *args, url], capture_output=True,
                          text=True, timeout=BROWSER_TIMEOUT_S)


def _console(log: str) -> list[str]:
    """The page's console messages in Chromium's log (its driver's benign notes left out)."""
    found = re.findall(r':CONSOLE[^\]]*\] "(.*)", source:', log)
    return [m for m in found if not BENIGN.search(m)]


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    mse = np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)
    return float("inf") if mse == 0 else 10 * np.log10(255.0**2 / mse)


@pytest.mark.slow
@pytest.mark.browser
@pytest.mark.parametrize("view, frame, size", [("fig7", 0, (640, 360)), ("fig8", 2, (640, 360)),
                                               ("fig7", 1, (480, 270)), ("fig8", 0, (480, 270))])
def test_the_page_draws_render_pools_picture(exported, gl, tmp_path, view, frame, size):
    """index.html?view=fig7&frame=0&size=640x360 in headless Chromium draws frame 0 as
    `caustics render pool --pool P --tiles T --frames 0` does (PAGE_PSNR_DB on the
    PNGs), says it is ready, and logs no error; so do Figure 8's view, other frames
    and another size."""
    width, height = size
    render = tmp_path / "render"
    scene.render_pool(gl, exported / "pool", render, pool_scene.PoolRenderOptions(
        size=size, frames=[frame], preset=view, video=False, tiles=exported / "tiles"))
    url = ((exported / "web" / "index.html").as_uri()
           + f"?view={view}&frame={frame}&size={width}x{height}")
    shot = tmp_path / "page.png"
    done = _chromium(url, f"--screenshot={shot}", f"--window-size={width},{height}")
    assert _console(done.stderr) == ["caustics: ready"], done.stderr[-4000:]
    with Image.open(shot) as image:
        page = np.asarray(image.convert("RGB"))
    with Image.open(render / f"frame.{frame:04d}.png") as image:
        expected = np.asarray(image.convert("RGB"))
    assert page.shape == expected.shape == (height, width, 3)
    measured = psnr(page, expected)
    print(f"page against render pool, {view} frame {frame} at {width}x{height}: "
          f"{measured:.1f} dB")
    assert measured >= PAGE_PSNR_DB
    assert expected.std() > 20, "a picture with a pool in it, not a flat one"


@pytest.mark.slow
@pytest.mark.browser
@pytest.mark.slow
@pytest.mark.browser
@pytest.mark.parametrize("damage,words", [
    ("count", "draws 1000000000 vertices, but its buffers hold"),
    ("pool.js missing", "pool.js did not load"),
    ("pool.js cut short", "error: "),
    ("common.js missing", "common.js did not load")])
def test_a_broken_page_says_error_instead_of_loading_for_ever(exported, tmp_path, damage,
                                                               words):
    """The reported hangs: a manifest asking for 10^9 vertices never returned, and a
    page whose pool.js was missing or broken stayed at "loading"."""
    folder = tmp_path / "web"
    shutil.copytree(exported / "web", folder)
    if damage == "count":
        doc = json.loads((folder / "manifest.json").read_text())
        doc["passes"][1]["draw"]["count"] = 10**9
        (folder / "manifest.json").write_text(json.dumps(doc))
    elif damage.endswith("missing"):
        (folder / damage.split()[0]).unlink()
    else:
        text = (folder / "pool.js").read_text()
        (folder / "pool.js").write_text(text[: len(text) // 2])
    done = _chromium((folder / "index.html").as_uri() + "?view=fig7&frame=0&size=64x36",
                     "--dump-dom")
    title = re.search(r"<title>(.*?)</title>", done.stdout, re.S).group(1)
    assert title.startswith("error: ") and words in title, title


@pytest.mark.slow
@pytest.mark.browser
def test_the_page_plays_its_loop_without_an_error(exported):
    """An untouched page, left playing (no view or frame asked), is still ready after
    Chromium's virtual 20 s: its draws of every frame raise nothing.  (The reported
    first tick that asked for frame -1 is held in tests/test_pages_js.py.)"""
    done = _chromium((exported / "web" / "index.html").as_uri() + "?size=64x36",
                     "--dump-dom")
    title = re.search(r"<title>(.*?)</title>", done.stdout, re.S).group(1)
    assert title == "ready", (title, done.stderr[-2000:])


def test_the_page_reports_what_it_cannot_draw(exported, tmp_path):
    """A damaged folder (a uniform the shaders lack) and a bad query each end in
    document.title "error: ..." with the reason in the page and in the console."""
    folder = tmp_path / "web"
    shutil.copytree(exported / "web", folder)
    doc = json.loads((folder / "manifest.json").read_text())
    doc["passes"][1]["uniforms"]["u_missing"] = {"type": "float", "value": [1.0]}
    (folder / "manifest.json").write_text(json.dumps(doc))
    for query, words in (("?view=fig7&frame=0&size=64x36", "has no uniform u_missing"),
                         ("?view=fig9", "view=fig9 must be one of fig7, fig8")):
        done = _chromium((folder / "index.html").as_uri() + query, "--dump-dom")
        title = re.search(r"<title>(.*?)</title>", done.stdout, re.S).group(1)
        assert title.startswith("error: ") and words in title, title
        assert any(words in m for m in _console(done.stderr)), done.stderr[-2000:]


@pytest.mark.slow
@pytest.mark.browser
def test_a_cut_manifest_is_named_not_status_200(exported, tmp_path):
    """The reported message: a manifest.json cut short showed "status 200"."""
    folder = tmp_path / "web"
    shutil.copytree(exported / "web", folder)
    text = (folder / "manifest.json").read_text()
    (folder / "manifest.json").write_text(text[: len(text) // 2])
    done = _chromium((folder / "index.html").as_uri() + "?view=fig7&frame=0&size=64x36",
                     "--dump-dom")
    title = re.search(r"<title>(.*?)</title>", done.stdout, re.S).group(1)
    assert title.startswith("error: manifest.json is not valid JSON"), title


# --- the page on a compressed tiles set ------------------------------------------------


@pytest.fixture(scope="module")
def compressed_web(exported) -> Path:
    """The same pool's page from the bake's default (compressed) tiles export."""
    root = exported
    export_tiles(load_bake(root / "bake"), root / "ctiles")
    export_web(root / "pool", root / "ctiles", root / "cweb")
    return root


@pytest.mark.slow
def test_a_compressed_sets_page_holds_its_blocks_for_the_browser(compressed_web):
    """The page's atlas is the tiles set's own blocks, every level, in one KTX2 file a
    codec (BC4 first, then EAC R11), each level a ZLIB stream (which the browser
    inflates); no 16-bit PNG atlas."""
    folder = compressed_web / "cweb"
    manifest = formats.read_typed(folder, WEB)
    atlas = manifest.textures["caustics_atlas"]
    tiles = formats.read_typed(compressed_web / "ctiles", tiles_format.TILES)
    assert (atlas.encoding, atlas.codecs, atlas.levels, atlas.layers) == (
        "ktx2", ("bc4", "eac_r11"), tiles.atlas.levels, tiles.loop_frames)
    for codec, file in zip(atlas.codecs, atlas.files, strict=True):
        data = (folder / file.file).read_bytes()
        assert int.from_bytes(data[44:48], "little") == ktx2.SCHEME_ZLIB
        texture, _ = ktx2.decode_ktx2(data)
        assert texture == tiles_format.read_set(compressed_web / "ctiles", tiles, codec)
    assert not list(folder.glob("atlas.*.png"))


@pytest.mark.slow
@pytest.mark.browser
@pytest.mark.parametrize("codec", web_format.WEB_CODECS)
def test_a_compressed_sets_page_draws_render_pools_picture(compressed_web, gl, tmp_path,
                                                           codec):
    """The page from the compressed set, with each codec (?codec=), against render pool
    --tiles of that set, which draws its BC4 blocks: BC4 to PAGE_PSNR_DB (measured
    50.4 dB), EAC R11 to EAC_PSNR_DB (measured 44.7 dB: another encoder's errors in
    every block; 50.3 dB on a 3 x 2 m pool of a 9-frame 64-pixel bake)."""
    render = tmp_path / "render"
    scene.render_pool(gl, compressed_web / "pool", render, pool_scene.PoolRenderOptions(
        size=(640, 360), frames=[1], preset="fig7", video=False,
        tiles=compressed_web / "ctiles"))
    shot = tmp_path / "page.png"
    done = _chromium((compressed_web / "cweb" / "index.html").as_uri()
                     + f"?view=fig7&frame=1&size=640x360&codec={codec}",
                     f"--screenshot={shot}", "--window-size=640,360")
    assert _console(done.stderr) == ["caustics: ready"], done.stderr[-4000:]
    with Image.open(shot) as image:
        page = np.asarray(image.convert("RGB"))
    with Image.open(render / "frame.0001.png") as image:
        expected = np.asarray(image.convert("RGB"))
    measured = psnr(page, expected)
    assert measured >= (PAGE_PSNR_DB if codec == "bc4" else EAC_PSNR_DB)


@pytest.mark.slow
@pytest.mark.browser
@pytest.mark.parametrize("damage,words", [
    ("cut", "atlas.bc4.ktx2 is cut short: level 0 ends at byte"),
    ("scheme", "atlas.bc4.ktx2 is supercompressed with scheme 2, not ZLIB (3)"),
    ("garbled", "atlas.bc4.ktx2 has a level 0 that does not inflate"),
    ("codec", "codec=astc must be one of bc4, eac_r11")])
def test_a_damaged_compressed_atlas_is_named_on_the_page(compressed_web, tmp_path, damage,
                                                         words):
    """A KTX2 file cut short, of another scheme or garbled, and a codec the folder
    lacks, each end in document.title "error: ..." naming the file or the query."""
    folder = tmp_path / "web"
    shutil.copytree(compressed_web / "cweb", folder)
    path, query = folder / "atlas.bc4.ktx2", "?view=fig7&frame=0&size=64x36&codec=bc4"
    data = bytearray(path.read_bytes())
    offset, length, _ = ktx2.LEVEL.unpack_from(data, ktx2.LEVELS_AT)
    if damage == "cut":
        data = data[:offset + length // 2]
    elif damage == "scheme":
        data[44:48] = (2).to_bytes(4, "little")
    elif damage == "garbled":
        data[offset + 2:offset + length] = bytes(length - 2)
    else:
        query = query.replace("codec=bc4", "codec=astc")
    path.write_bytes(bytes(data))
    done = _chromium((folder / "index.html").as_uri() + query, "--dump-dom")
    title = re.search(r"<title>(.*?)</title>", done.stdout, re.S).group(1)
    assert title.startswith("error: ") and words in title, title


@pytest.mark.slow
@pytest.mark.browser
def test_the_readmes_page_gif_is_made_from_the_page(exported, tmp_path):
    """scripts/page_gif.py (scripts/pictures.sh's README GIF): one GIF frame a loop
    frame, each a picture of the pool swinging about its target, not a blank page."""
    out = tmp_path / "page.gif"
    done = subprocess.run([sys.executable, str(REPO / "scripts" / "page_gif.py"),
                           str(exported / "web"), "--out", str(out), "--size", "64x36",
                           "--quiet"], capture_output=True, text=True,
                          timeout=BROWSER_TIMEOUT_S)
    assert done.returncode == 0, done.stderr[-2000:]
    with Image.open(out) as gif:
        frames = []
        for k in range(gif.n_frames):
            gif.seek(k)
            frames.append(np.asarray(gif.convert("RGB"), np.float64))
    assert len(frames) == formats.read_typed(exported / "web", WEB).loop_frames
    assert all(f.shape == (36, 64, 3) and f.std() > 10 for f in frames)
    assert np.abs(frames[0] - frames[1]).mean() > 0.5   # it swings and the water moves
