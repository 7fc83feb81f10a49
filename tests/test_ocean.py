"""``caustics render ocean``: Fig. 9's open sea of instanced water tiles.

Regenerate the golden picture (only after a deliberate change of the shading):
.venv/bin/python -m tests.test_ocean
"""

from __future__ import annotations

import dataclasses
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import moderngl
import numpy as np
import pytest

from caustics import formats
from caustics.bake.run import bake
from caustics.core.errors import CausticsError
from caustics.formats import render as render_format
from caustics.formats.bake import load_bake
from caustics.formats.render import RENDER
from caustics.gl import shaders
from caustics.gl.context import create_context
from caustics.io import exr, tone
from caustics.io.atomic import staging_path
from caustics.io.video import read_mp4
from caustics.light.optics import fresnel_transmittance
from caustics.mapping import atlas
from caustics.mapping.lookup import MAX_REACH
from caustics.model.params import BakeParams, water_spectra
from caustics.scenes import ocean
from caustics.scenes import sea as ocean_sea
from caustics.scenes.camera import Camera
from caustics.scenes.ocean import (
    DRAW_CALLS,
    OceanOptions,
    OceanRenderer,
    render_ocean,
    sea_uniforms,
)
from caustics.scenes.sea import (
    SAND_ALBEDO,
    ShallowFloor,
    exposure_for,
    floor_uniforms,
    slope_variance,
    sun_path,
)
from caustics.water.surface import SurfaceParams
from caustics.water.waves import WaterParams

from .conftest import cli
from .golden import GOLDEN, compare

FRAMES = 8
LOOP_SECONDS = 0.5
# A bake small enough to make in a second: the render reads only its water.
TINY = BakeParams(
    surface=SurfaceParams(tile_res=8, kernel_half_width=2, frames=FRAMES, seed=4, depth=1.0,
                          corners="shared",
                          water=WaterParams(amplitude=0.004, min_wavelength=0.3,
                                            max_wavelength=0.9, loop_seconds=LOOP_SECONDS)),
    map_res=8)
GOLDEN_OCEAN = GOLDEN / "ocean_small.0003.exr"
# The haze is as thick for these 12 m as the default's 80 m are for 60 tiles.  The
# picture is the full mesh's (--lod off).
GOLDEN_OPTIONS = OceanOptions(size=(96, 54), tiles=(12, 12), seed=3, frames=[3], video=False,
                              haze_m=16.0, lod=False)
# Glints are tens to thousands of times the sky's radiance (about 0.1 near the
# horizon): clipped at 0.25 the comparison weighs the sky, the sea and the haze, and a
# glint counts by its pixels.
GLINT_CLIP = 0.25


@pytest.fixture(scope="module")
def tiny_bake(gl, tmp_path_factory):
    out = tmp_path_factory.mktemp("bake")
    bake(gl, TINY, out)
    return load_bake(out)


def side_by_side(picture: np.ndarray) -> np.ndarray:
    """R, G and B side by side, clipped: the one-channel image tests.golden compares."""
    clipped = np.minimum(picture, GLINT_CLIP)
    return np.concatenate([clipped[..., c] for c in range(3)], axis=1)


def test_golden_picture(gl, tiny_bake, tmp_path):
    """A small ocean (frame 3, 12x12 tiles, the default camera and light) with every
    tile the full mesh (--lod off) against the picture stored with Preetham's sky and
    the glint of the slopes' lobe (issue #23; the tests above check its parts against
    independent references: the sky's numpy twin, Fresnel, the glint's energy).
    Tolerance: relative L1 0.2 % of the picture's light (llvmpipe repeats it exactly,
    a GPU's rounding moves less, and 10 % more or less haze six times as much); no
    limit on single pixels, whose glints may flip between GL drivers."""
    manifest = render_ocean(gl, tiny_bake, tmp_path / "ocean", GOLDEN_OPTIONS)
    assert manifest.ocean.lod == render_format.OceanLod("off", None, (1,), (12 * 12 * 2 * 8**2,))
    planes, _ = exr.read_exr(tmp_path / "ocean" / manifest.files[0].exr)
    picture = np.stack([planes[c] for c in "RGB"], axis=-1)
    compare(side_by_side(picture), GOLDEN_OCEAN, rel_l1=2e-3, rel_max=1.0)


class Recorder:
    """Every buffer and texture made on a context, with its bytes, and every draw."""

    def __init__(self, ctx: moderngl.Context, monkeypatch) -> None:
        self.made: list[tuple[str, int]] = []
        self.draws: list[int] = []
        for name in ("buffer", "texture", "texture_array", "renderbuffer",
                     "depth_renderbuffer"):
            monkeypatch.setattr(ctx, name, self._recording(name, getattr(ctx, name)))
        render = moderngl.VertexArray.render

        def counted(vao, *args, **kwargs):
            self.draws.append(kwargs.get("instances", 1))
            return render(vao, *args, **kwargs)
        monkeypatch.setattr(moderngl.VertexArray, "render", counted)

    def _recording(self, name: str, make):
        def made(*args, **kwargs):
            obj = make(*args, **kwargs)
            self.made.append((name, _bytes(obj)))
            return obj
        return made


def _bytes(obj) -> int:
    if isinstance(obj, moderngl.Buffer):
        return obj.size
    layers = obj.size[2] if len(obj.size) == 3 else 1
    return obj.width * obj.height * layers * obj.components * int(obj.dtype[1])


def flat_layers(variants: int, n: int) -> np.ndarray:
    """Still water: every vertex's normal straight up, height 0."""
    layers = np.zeros((variants, n + 1, n + 1, 4), np.float32)
    layers[..., 2] = 1.0
    return layers


def draw(gl, monkeypatch, tiles: int, n: int = 8, variants: int = 17, lod: bool = False,
         layers: np.ndarray | None = None):
    """One frame of a tiles x tiles sea (still water unless ``layers``) seen from the
    middle of its south edge: what it allocated, drew and rasterised."""
    with monkeypatch.context() as patch:
        recorder = Recorder(gl.ctx, patch)
        cells = np.arange(tiles * tiles).reshape(tiles, tiles) % variants
        sea = OceanRenderer(gl, cells, n, 1.0, variants, (64, 36), lod)
        camera = Camera((tiles / 2, -1.0, 1.5), (tiles / 2, tiles, 0.0), 40.0)
        query = gl.ctx.query(primitives=True)
        with query:
            sea.render(flat_layers(variants, n) if layers is None else layers, camera,
                       sea_uniforms(OceanOptions(), 1.333))
        sea.release()
    return recorder, query.primitives


def test_memory_and_draws_do_not_grow_with_tiles(gl, monkeypatch):
    """3600 tiles hold the same GL buffers and textures as 36, but for the cells'
    textures (variant and grid step, 4 bytes a cell each, and the draw order, 4 bytes
    a cell in rows of ORDER_WIDTH), and with the full mesh draw the same calls:
    every tile is an instance."""
    small, small_primitives = draw(gl, monkeypatch, 6)
    large, large_primitives = draw(gl, monkeypatch, 60)
    for recorder, cells in ((small, 36), (large, 3600)):
        for _ in range(2):
            recorder.made.remove(("texture", 4 * cells))
        recorder.made.remove(("texture", 4 * ocean.ORDER_WIDTH * -(-cells // ocean.ORDER_WIDTH)))
    assert sorted(small.made) == sorted(large.made)
    assert len(small.draws) == len(large.draws) == DRAW_CALLS
    assert sorted(small.draws) == [1, 36] and sorted(large.draws) == [1, 3600]
    # The one instanced draw really rasterised every tile's 2 N^2 triangles (plus the
    # background's one).
    assert (small_primitives, large_primitives) == (2 * 64 * 36 + 1, 2 * 64 * 3600 + 1)


def test_flat_water_reflects_the_sky_by_fresnel(gl):
    """Still water seen from a camera looking level: the sea at a pixel is
    R x (the sky the pixel mirrored in the horizon sees) + (1 - R) x deep water, R the
    Fresnel reflectance (caustics.light.optics) at the pixel's view angle, over the tiles
    and over the sea beyond them.  Tolerance 1e-4 relative: float32 shading."""
    width, height, variants, n = 64, 48, 17, 8
    deep = (0.001, 0.002, 0.003)
    options = OceanOptions(sun=(30.0, 180.0), haze_m=None, deep_water=deep)  # sun behind
    camera = Camera((3.0, 0.5, 1.0), (3.0, 10.0, 1.0), 40.0)
    sea = OceanRenderer(gl, np.zeros((6, 6), int), n, 1.0, variants, (width, height))
    picture = sea.render(flat_layers(variants, n), camera, sea_uniforms(options, 1.333))
    assert 0 < sea.drawn[1] <= 2 * 36  # level of detail: still water, 2 triangles a tile
    sea.release()
    y, x = np.mgrid[height // 2:height, 0:width]
    _, rays = camera.ray(x, y, width, height)
    reflectance = (1.0 - fresnel_transmittance(-rays[..., 2], 1.333))[..., None]
    expected = reflectance * picture[height // 2 - 1::-1] + (1 - reflectance) * np.array(deep)
    np.testing.assert_allclose(picture[height // 2:], expected, rtol=1e-4)


def test_each_instance_shows_its_cells_variant(gl):
    """Seen from straight above, each cell shows the water of the variant the cells
    array gives it, at its place (row 0 north, column 0 west): here variant v is
    still water tilted by 0.35 + 0.02 v radians east, which reflects a brighter sky the more it is
    tilted, so the cells' centres rank as their variants.  Only cells the border's
    fade (2 m here) does not reach are compared."""
    n, variants, side, px = 8, 20, 8, 16
    rng = np.random.default_rng(5)
    cells = rng.integers(variants, size=(side, side))
    cells[2:-2, 2:-2] = rng.permutation(variants)[:16].reshape(4, 4)
    layers = flat_layers(variants, n)
    tilt = 0.35 + 0.02 * np.arange(variants)
    layers[..., 0] = (np.sin(tilt) / np.cos(tilt))[:, None, None]
    layers[..., :3] /= np.linalg.norm(layers[..., :3], axis=-1, keepdims=True)
    eye_height = 1000.0  # so the view's own tilt across the picture is a fraction of a step
    fov = 2 * np.degrees(np.arctan(side / 2 / eye_height))
    camera = Camera((side / 2, side / 2, eye_height), (side / 2, side / 2, 0.0), fov)
    sea = OceanRenderer(gl, cells, n, 1.0, variants, (side * px, side * px))
    options = OceanOptions(sun=(20.0, 180.0), haze_m=None, deep_water=(0.0, 0.0, 0.0))
    picture = sea.render(layers, camera, sea_uniforms(options, 1.333))
    sea.release()
    centres = picture[px // 2::px, px // 2::px, 1][2:-2, 2:-2]
    inner = cells[2:-2, 2:-2]
    assert (np.argsort(centres, axis=None) == np.argsort(inner, axis=None)).all()


def test_video_loops(gl, tiny_bake, tmp_path):
    """The whole loop as a video: every frame, at loop frames / loop seconds, and the
    last frame leads into the first no more abruptly than frames follow each other."""
    out = tmp_path / "ocean"
    manifest = render_ocean(gl, tiny_bake, out, OceanOptions(size=(64, 36), tiles=(8, 8)))
    frames, fps = read_mp4(out / manifest.video.mp4)
    assert frames.shape == (FRAMES, 36, 64, 3)
    assert fps == pytest.approx(FRAMES / LOOP_SECONDS, abs=0.01)
    steps = [np.abs(frames[(k + 1) % FRAMES].astype(float) - frames[k]).mean()
             for k in range(FRAMES)]
    assert steps[-1] <= 1.5 * np.median(steps[:-1])
    assert min(steps) > 0  # the water moves
    body = formats.read_typed(out, RENDER)
    assert body == manifest and (body.ocean.instances, body.ocean.tiles) == (64, (8, 8))
    lod = body.ocean.lod
    assert (lod.mode, lod.error_px, lod.steps) == ("on", ocean.LOD_ERROR_PX, (1, 2, 4, 8))
    assert len(lod.triangles) == FRAMES and 0 < max(lod.triangles) < 64 * 2 * 8 * 8
    assert body.ocean.draw_calls >= DRAW_CALLS
    assert [f.frame for f in body.files] == list(range(FRAMES))


@pytest.mark.parametrize("change", [
    {"size": (640, 0)}, {"size": "640x360"}, {"tiles": (0, 60)}, {"tiles": (2000, 2)},
    {"seed": -1}, {"frames": [-1]}, {"frames": "0"}, {"video": 1},
    {"camera": Camera((0.0, 0.0, -1.0), (0.0, 1.0, -1.0), 40.0)}, {"camera": "0,0,1"},
    {"sun": (0.0, 0.0)}, {"sun": (12.0,)}, {"haze_m": 0.0}, {"haze_m": float("nan")},
    {"deep_water": (0.1, 0.1)}, {"deep_water": (-0.1, 0.0, 0.0)}, {"lod": "off"},
    {"shallow": 1},
])
def test_bad_options_are_one_line(change):
    with pytest.raises(CausticsError) as err:
        OceanOptions(**change)
    assert "\n" not in str(err.value)


def test_odd_video_size_is_refused_before_writing(gl, tiny_bake, tmp_path):
    with pytest.raises(CausticsError, match="even"):
        render_ocean(gl, tiny_bake, tmp_path / "ocean", OceanOptions(size=(65, 36)))
    assert not (tmp_path / "ocean").exists()


# --- the work budget: --tiles by triangles a draw and a frame (issue #21) -------------


def with_tile_res(baked, tile_res: int):
    """``baked`` as if its tiles had ``tile_res`` N (the budget reads only parameters)."""
    surface = dataclasses.replace(baked.params.surface, tile_res=tile_res,
                                  kernel_half_width=None)   # the default N / 4
    return dataclasses.replace(baked, params=dataclasses.replace(baked.params, surface=surface))


@pytest.mark.parametrize("tile_res,tiles,words", [
    (128, (1000, 1000), "e.g. --tiles 64x64"),   # the sea on a default bake
    (128, (65, 64), "at most 4096 tiles in all"),
    (128, (200, 1), None),                       # a row may be more than one draw
    (8, (1024, 1024), None),                     # the largest sea of N = 8: 2^27
    (128, (64, 64), None),                       # the largest of a default bake
    (128, (60, 60), None),                       # Figure 9's, the command's default
])
def test_tiles_are_bounded_by_the_triangles_of_a_draw_and_a_frame(tiny_bake, tile_res,
                                                                  tiles, words):
    options = OceanOptions(size=(64, 36), tiles=tiles, video=False)
    if words is None:
        ocean.check_budget(with_tile_res(tiny_bake, tile_res), options)
        return
    with pytest.raises(CausticsError) as err:
        ocean.check_budget(with_tile_res(tiny_bake, tile_res), options)
    message = str(err.value)
    assert "\n" not in message and words in message and "--tile-res" in message, message


def test_a_tile_is_one_draw_at_least(tiny_bake, monkeypatch):
    monkeypatch.setattr(ocean, "MAX_DRAW_TRIANGLES", 2**14)   # a tile of N = 90
    options = OceanOptions(size=(64, 36), tiles=(2, 2), video=False)
    ocean.check_budget(with_tile_res(tiny_bake, 90), options)
    with pytest.raises(CausticsError) as err:
        ocean.check_budget(with_tile_res(tiny_bake, 91), options)
    message = str(err.value)
    assert "\n" not in message and "use a bake with --tile-res 90 or lower" in message, message


def test_a_refused_sea_makes_no_gl_context(tiny_bake, tmp_path, monkeypatch, capsys):
    """The command checks --tiles before it makes a context or reads any water: exit 2,
    one line naming the limit, nothing written."""
    from caustics import cli
    from caustics.commands import render as render_command

    def no_context(*args):
        raise AssertionError("a GL context was made for a refused sea")
    monkeypatch.setattr(render_command, "create_context", no_context)
    monkeypatch.setattr(ocean, "MAX_FRAME_TRIANGLES", 2**20)   # 8192 tiles of N = 8
    out = tmp_path / "ocean"
    status = cli.main(["render", "ocean", "--quiet", "--bake", str(tiny_bake.path),
                       "--out", str(out), "--tiles", "1000x1000", "--no-video"])
    err = capsys.readouterr().err.strip()
    assert status == 2 and len(err.splitlines()) == 1, err
    assert "triangles a frame" in err and str(2**20) in err and "--tiles" in err, err
    assert not out.exists()


def test_draws_are_whole_tiles_within_the_budget():
    for count, n in [(3600, 128), (2**20, 8), (35, 8), (128 * 256, 128), (7, 1024)]:
        chunks = ocean.draw_chunks(count, 2 * n * n)
        assert [c[0] for c in chunks] == [0, *(c[1] for c in chunks[:-1])]
        assert chunks[-1][1] == count
        assert all((end - first) * 2 * n * n <= ocean.MAX_DRAW_TRIANGLES
                   for first, end in chunks)
    assert ocean.draw_chunks(3600, 2 * 128**2) == [(k, min(k + 128, 3600))
                                                  for k in range(0, 3600, 128)]
    assert ocean.draw_chunks(3600, 2 * 8**2) == [(0, 3600)]
    assert ocean.draw_chunks(0, 2) == []


def test_a_sea_drawn_in_bands_is_the_sea_drawn_at_once(gl, monkeypatch):
    """Split into draws of two rows the full mesh's sea is the same picture, bit for
    bit (the vertices are computed the same way)."""
    n, variants, side = 8, 17, 6
    rng = np.random.default_rng(2)
    cells = rng.integers(variants, size=(side, side))
    layers = flat_layers(variants, n)
    layers[..., 3] = rng.uniform(-0.05, 0.05, layers.shape[:-1])  # heights: waves occlude
    layers[..., 0] = rng.uniform(-0.2, 0.2, layers.shape[:-1])
    layers[..., :3] /= np.linalg.norm(layers[..., :3], axis=-1, keepdims=True)
    camera = Camera((3.0, -1.0, 1.0), (3.0, 6.0, 0.0), 50.0)
    look = sea_uniforms(OceanOptions(), 1.333)
    pictures, draws = [], []
    for budget in (ocean.MAX_DRAW_TRIANGLES, 2 * side * 2 * n * n):
        with monkeypatch.context() as patch:
            patch.setattr(ocean, "MAX_DRAW_TRIANGLES", budget)
            recorder = Recorder(gl.ctx, patch)
            sea = OceanRenderer(gl, cells, n, 1.0, variants, (96, 64), lod=False)
            pictures.append(sea.render(layers, camera, look))
            draws.append((sorted(recorder.draws), sea.drawn[0]))
            sea.release()
    assert draws == [([1, 36], DRAW_CALLS), ([1, 12, 12, 12], DRAW_CALLS + 2)]
    assert pictures[0].std() > 0 and np.array_equal(pictures[0], pictures[1])


@pytest.mark.slow
def test_the_largest_sea_still_renders(gl, tiny_bake, monkeypatch):
    """1024 x 1024 tiles of N = 8, 2^27 triangles, the most a frame may have, pass the
    budget and are drawn whole, in 32 draws of 32 rows (about 12 s here)."""
    assert tiny_bake.params.surface.tile_res == 8
    ocean.check_budget(tiny_bake, OceanOptions(tiles=(1024, 1024)))
    recorder, primitives = draw(gl, monkeypatch, 1024)
    assert sorted(recorder.draws) == [1] + [32 * 1024] * 32
    assert primitives == ocean.MAX_FRAME_TRIANGLES + 1   # and the background's one


@pytest.mark.slow
@pytest.mark.subprocess
def test_sigterm_is_honoured_between_draws(tiny_bake, tmp_path):
    """A SIGTERM while the largest sea draws its full meshes (a frame of about 12 s
    here, draws of about 0.6 s) ends the run within seconds, as Ctrl-C would: exit
    143, one line, no render folder left.  One draw of the whole frame held it until
    the frame was done."""
    out = tmp_path / "ocean"
    args = [sys.executable, "-m", "caustics", "render", "ocean", "--quiet", "--bake",
            str(tiny_bake.path), "--out", str(out), "--tiles", "1024x1024", "--frames", "0",
            "--size", "64x36", "--no-video", "--lod", "off"]
    proc = subprocess.Popen(args, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while not staging_path(out).exists() and proc.poll() is None \
                and time.monotonic() < deadline:
            time.sleep(0.05)   # the staging folder appears just before the first frame
        time.sleep(1.0)        # into the frame's draws
        assert proc.poll() is None, proc.stderr.read()
        sent = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)
        waited = time.monotonic() - sent
    finally:
        proc.kill()
    assert proc.returncode == 143, err
    assert "terminated" in err and len(err.strip().splitlines()) == 1, err
    assert waited < 6.0, f"SIGTERM took {waited:.1f} s to end the run"
    assert not out.exists() and not staging_path(out).exists()


# --- level of detail (issue #22) ----------------------------------------------------


def wave_layers(n: int, variants: int, amplitude: float, seed: int, kmax: float,
                roughness: float = 0.0) -> np.ndarray:
    """Water of every variant (as :func:`ocean.water_layers`) on tiles of side 1 m:
    the same periodic waves, 1 to ``kmax`` waves a tile with amplitude falling as
    1/k^2, of ``amplitude`` m in all, with exact normals; plus each variant's own random bumps
    of ``roughness`` m, which vanish on the tile's edges (so every tile's edges meet
    every neighbour's whatever its variant)."""
    rng = np.random.default_rng(seed)
    i, j = np.mgrid[0:n + 1, 0:n + 1]
    x, y = j / n, -i / n                       # m: east and north (row 0 north)
    height, dx, dy = (np.zeros((n + 1, n + 1)) for _ in range(3))
    waves = [(kx, ky) for kx in range(-n, n + 1) for ky in range(-n, n + 1)
             if 1 <= np.hypot(kx, ky) <= kmax]
    for kx, ky in waves:
        a, phase = amplitude / np.hypot(kx, ky) ** 2, rng.uniform(0, 2 * np.pi)
        arg = 2 * np.pi * (kx * x + ky * y) + phase
        height += a * np.cos(arg)
        dx -= a * 2 * np.pi * kx * np.sin(arg)
        dy -= a * 2 * np.pi * ky * np.sin(arg)
    scale = amplitude / np.abs(height).max()
    layers = np.zeros((variants, n + 1, n + 1, 4), np.float32)
    normals = np.stack([-dx * scale, -dy * scale, np.ones_like(dx)], -1)
    layers[..., :3] = normals / np.linalg.norm(normals, axis=-1, keepdims=True)
    window = np.sin(np.pi * i / n) * np.sin(np.pi * j / n)   # 0 on the edges
    layers[..., 3] = height * scale + roughness * window * rng.uniform(
        -1, 1, (variants, n + 1, n + 1))
    return layers


def test_level_errors_are_the_coarse_meshes_errors():
    """level_errors against the coarse mesh itself: each fine vertex's height against
    the coarse grid_triangles triangle it lies in (barycentric), brute force."""
    n, rng = 8, np.random.default_rng(7)
    heights = rng.normal(size=(2, n + 1, n + 1)).astype(np.float32)
    steps = ocean.lod_steps(n)
    assert steps == [1, 2, 4, 8] and ocean.lod_steps(12) == [1, 2, 4] \
        and ocean.lod_steps(9) == [1]
    expected = [0.0]
    for step in steps[1:]:
        m = n // step
        worst = 0.0
        for i in range(n + 1):
            for j in range(n + 1):
                ci, cj = min(i // step, m - 1), min(j // step, m - 1)
                v, u = i / step - ci, j / step - cj
                corner = heights[:, ci * step:, cj * step:][:, ::step, ::step]
                if u + v <= 1:   # (i, j), (i+1, j), (i, j+1)
                    h = (1 - u - v) * corner[:, 0, 0] + v * corner[:, 1, 0] + u * corner[:, 0, 1]
                else:            # (i+1, j), (i+1, j+1), (i, j+1)
                    h = ((1 - u) * corner[:, 1, 0] + (u + v - 1) * corner[:, 1, 1]
                         + (1 - v) * corner[:, 0, 1])
                worst = max(worst, float(np.abs(heights[:, i, j] - h).max()))
        expected.append(worst)
    np.testing.assert_allclose(ocean.level_errors(heights, steps), expected, atol=1e-5)


def test_lod_matches_the_full_mesh(gl):
    """A sea of 24 x 24 tiles of N = 32, centimetre waves down to 5 cells long (as
    a default bake's shortest, 0.04 m of 128 cells a metre), seen as the default
    camera sees its sea: with level of detail its picture (sRGB, at
    the render's exposure) is within 35 dB PSNR of the full mesh's (the issue's
    bound), drawn with at least 3 levels and under a tenth of the triangles."""
    n, side, size = 32, 24, (320, 180)
    layers = wave_layers(n, 1, 0.01, 3, n / 5)
    camera = ocean.default_camera((side, side), 1.0)
    look = sea_uniforms(OceanOptions(), 1.333)
    pictures, drawn = [], []
    for lod in (False, True):
        sea = OceanRenderer(gl, np.zeros((side, side), int), n, 1.0, 1, size, lod)
        pictures.append(sea.render(layers, camera, look))
        drawn.append(sea.drawn)
        sea.release()
    level = exposure_for(OceanOptions().sun[0], slope_variance(layers), 1.333)
    full, lod = (tone.to_png_array(tone.tonemap(p, level), 8).astype(float) for p in pictures)
    psnr = 10 * np.log10(255.0**2 / np.mean((lod - full) ** 2))
    assert psnr >= 35.0, psnr
    assert drawn[0] == (DRAW_CALLS, side * side * 2 * n * n)
    assert drawn[1][0] >= 1 + 3 and drawn[1][1] < drawn[0][1] / 10, drawn


def test_lod_of_no_error_is_the_full_mesh(gl, monkeypatch):
    """With an error budget of 0 pixels every tile in view is drawn with the full
    grid, near ones first, and those wholly outside the view not at all: the same
    picture as the full mesh's, bit for bit (so the culling drops no visible tile),
    from fewer triangles."""
    monkeypatch.setattr(ocean, "LOD_ERROR_PX", 0.0)
    n, side = 16, 12
    layers = wave_layers(n, 1, 0.01, 3, n / 5)
    camera = Camera((4.0, 2.0, 1.0), (9.0, 8.0, 0.0), 50.0)   # looking north-east
    look = sea_uniforms(OceanOptions(), 1.333)
    pictures, drawn = [], []
    for lod in (False, True):
        sea = OceanRenderer(gl, np.zeros((side, side), int), n, 1.0, 1, (96, 64), lod)
        pictures.append(sea.render(layers, camera, look))
        drawn.append(sea.drawn)
        sea.release()
    assert pictures[0].std() > 0 and np.array_equal(pictures[0], pictures[1])
    assert drawn[1][0] == DRAW_CALLS and drawn[1][1] < 0.6 * drawn[0][1], drawn


def depth(sea: OceanRenderer) -> np.ndarray:
    """The depth buffer of the last picture, (height, width), row 0 at the bottom:
    1 where no tile was drawn (the background writes none)."""
    width, height = sea.size
    data = sea.target._fbo.read(components=1, attachment=-1, dtype="f4")
    return np.frombuffer(data, np.float32).reshape(height, width)


def test_lod_seams_are_closed(gl, monkeypatch):
    """Tiles of different levels meet without cracks: 16 x 16 tiles of four variants,
    rough water (centimetre waves and bumps) and an error budget of 3 pixels, so that
    at least 3 levels meet and a fine tile's edge vertices stand up to centimetres
    off its coarse neighbour's edge: seen from a low eye whose every
    pixel looks at the tiles, every pixel is a tile's (its depth was written).  With
    the edges not moved onto the coarser grid (ocean.vert) background shows through
    the cracks."""
    monkeypatch.setattr(ocean, "LOD_ERROR_PX", 3.0)
    n, side, variants = 16, 16, 4
    cells = np.random.default_rng(4).integers(variants, size=(side, side))
    layers = wave_layers(n, variants, 0.03, 5, n / 2, roughness=0.03)
    camera = Camera((8.0, 1.0, 2.0), (8.0, 5.0, 0.0), 30.0)
    sea = OceanRenderer(gl, cells, n, 1.0, variants, (256, 192))
    sea.render(layers, camera, sea_uniforms(OceanOptions(), 1.333))
    covered, drawn = depth(sea) < 1.0, sea.drawn
    sea.release()
    assert drawn[0] >= 1 + 3, drawn   # at least 3 levels drawn
    assert covered.all(), f"{(~covered).sum()} pixels show the background between tiles"


def test_lod_work_does_not_grow_with_tiles(gl):
    """With level of detail a far tile costs 2 triangles and one outside the view none:
    seen from the same eye, 120 x 120 tiles draw at most 2 triangles more a tile than
    30 x 30, and under a hundredth of their full meshes' triangles."""
    n = 32
    layers = wave_layers(n, 1, 0.01, 3, n / 5)
    camera = Camera((15.0, -1.0, 1.5), (15.0, 30.0, 0.0), 40.0)
    look = sea_uniforms(OceanOptions(), 1.333)
    triangles = {}
    for side in (30, 120):
        sea = OceanRenderer(gl, np.zeros((side, side), int), n, 1.0, 1, (64, 36))
        query = gl.ctx.query(primitives=True)
        with query:
            sea.render(layers, camera, look)
        triangles[side] = sea.drawn[1]
        assert query.primitives == sea.drawn[1] + 1   # and the background's one
        sea.release()
    assert triangles[120] - triangles[30] <= 2 * (120**2 - 30**2), triangles
    assert triangles[120] < 120**2 * 2 * n * n / 100, triangles


def test_lod_from_the_command_line(tiny_bake, tmp_path):
    """--lod on (the default) and off reach the render and its manifest."""
    modes = {}
    for extra in ([], ["--lod", "off"]):
        out = tmp_path / f"ocean{len(extra)}"
        status, err = cli("render", "ocean", "--quiet", "--bake", tiny_bake.path, "--out", out,
                          "--tiles", "4x4", "--size", "32x18", "--frames", "0", "--no-video",
                          *extra)
        assert status == 0, err
        modes[len(extra)] = formats.read_typed(out, RENDER).ocean.lod.mode
    assert modes == {0: "on", 2: "off"}


def test_bad_lod_is_one_line(tiny_bake, tmp_path):
    status, err = cli("render", "ocean", "--quiet", "--bake", tiny_bake.path, "--out",
                      tmp_path / "ocean", "--lod", "maybe")
    assert status == 2 and len(err.strip().splitlines()) == 1, err
    assert "--lod" in err and "'on', 'off'" in err, err
    assert not (tmp_path / "ocean").exists()


def regenerate() -> None:
    """Store the golden picture of :data:`GOLDEN_OPTIONS`."""
    gl = create_context()
    with tempfile.TemporaryDirectory() as tmp:
        bake(gl, TINY, Path(tmp) / "bake")
        manifest = render_ocean(gl, load_bake(Path(tmp) / "bake"), Path(tmp) / "ocean",
                                GOLDEN_OPTIONS)
        planes, _ = exr.read_exr(Path(tmp) / "ocean" / manifest.files[0].exr)
    picture = np.stack([planes[c] for c in "RGB"], axis=-1)
    print(exr.write_exr(GOLDEN_OCEAN, {"Y": side_by_side(picture)}))


if __name__ == "__main__":
    regenerate()
    sys.exit(0)


# --- the shallow sea (issue #23) ------------------------------------------------------


def floor_light(baked, cells: np.ndarray, frame: int) -> np.ndarray:
    """The floor's irradiance under ``cells`` in numpy, from the bake's maps alone: each
    cell's variant's map added at its place (the cell's pixel plus the map's offset),
    only the window's cells throwing light; float64 (rows, cols) map pixels, from
    MAX_REACH cells north-west of the window (row 0 north)."""
    px, reach = baked.params.map_res, MAX_REACH
    rows, columns = cells.shape
    light = np.zeros(((rows + 2 * reach) * px, (columns + 2 * reach) * px))
    for (row, col), variant in np.ndenumerate(cells):
        record = baked.records[int(variant), frame]
        image = baked.read(int(variant), frame)
        image = image if image.ndim == 2 else image[..., 0]
        y, x = (row + reach) * px + record.offset_px[1], (col + reach) * px + record.offset_px[0]
        light[y:y + image.shape[0], x:x + image.shape[1]] += image
    return light


def bilinear(image: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``image`` at (x, y) pixels (texel centres at + 0.5), linearly interpolated, 0 outside."""
    padded = np.pad(image, 1)
    u, v = x - 0.5 + 1, y - 0.5 + 1
    i, j = np.floor(v).astype(int), np.floor(u).astype(int)
    fu, fv = u - j, v - i
    return ((1 - fv) * ((1 - fu) * padded[i, j] + fu * padded[i, j + 1])
            + fv * ((1 - fu) * padded[i + 1, j] + fu * padded[i + 1, j + 1]))


def test_shallow_floor_follows_the_caustics_lookup(gl, tiny_bake):
    """Still water seen from straight above a 6x6 sea: between frames 0 and 4 only the
    floor's caustics change (the sky, its reflection and the glint do not), so the
    pictures' difference is the lookup's light difference, seen through the surface:
    (1 - R) albedo / pi (E_0 - E_4) exp(-a s) / n^2 at the floor point each pixel's
    refracted ray meets (Snell in numpy), E from the bake's maps added in numpy.
    Tolerance: 0.5 % of the largest difference (measured 0.11 %: the GPU's bilinear
    weights are 8-bit fractions); a floor lit by another cell's variant, or shifted
    by a pixel, is off by tens of percent."""
    n, side, size = tiny_bake.params.surface.tile_res, 6, 96
    cells = ocean.lay_cells((side, side), 0, tiny_bake)
    floor = ShallowFloor(gl, tiny_bake, cells)
    sea_view = OceanRenderer(gl, cells, n, 1.0, len(tiny_bake.params.tiles), (size, size),
                             floor=floor)
    options = OceanOptions(sun=(90.0, 0.0), haze_m=None, shallow=True)
    look = {**sea_uniforms(options, tiny_bake.params.viewing_ior),
            **floor_uniforms(tiny_bake)}
    eye_height, half = 50.0, 1.0   # looking down at the 2 x 2 middle cells
    fov = 2 * np.degrees(np.arctan(half / eye_height))
    camera = Camera((3.0, 3.0, eye_height), (3.0, 3.0 + 1e-4, 0.0), fov)
    pictures = []
    for frame in (0, 4):
        floor.frame(frame)
        pictures.append(sea_view.render(flat_layers(len(tiny_bake.params.tiles), n), camera,
                                        look))
    sea_view.release()
    floor.release()
    ior, depth = tiny_bake.params.viewing_ior, tiny_bake.params.depth
    y, x = np.mgrid[0:size, 0:size]
    eye, rays = camera.ray(x, y, size, size)
    surface = eye + rays * (-eye[2] / rays[..., 2:])
    cos_i = -rays[..., 2]
    cos_t = np.sqrt(1 - (1 - cos_i**2) / ior**2)
    down = np.concatenate([rays[..., :2] / ior, -cos_t[..., None]], -1)
    path = depth / cos_t
    hit = surface + down * path[..., None]
    px = tiny_bake.params.map_res
    at_x, at_y = (hit[..., 0] + MAX_REACH) * px, (side - hit[..., 1] + MAX_REACH) * px
    light = [bilinear(floor_light(tiny_bake, cells, f), at_x, at_y) for f in (0, 4)]
    absorption = np.array(tiny_bake.params.viewing_absorption)
    transmit = fresnel_transmittance(cos_i, ior)[..., None] * np.exp(-absorption * path[..., None])
    expected = (transmit * np.array(SAND_ALBEDO) / np.pi * np.array(sun_path(tiny_bake))
                * (light[0] - light[1])[..., None] / ior**2)
    got = pictures[0] - pictures[1]
    scale = np.abs(expected).max()
    assert scale > 0
    np.testing.assert_allclose(got, expected, atol=0.005 * scale)


# --- the glint (issue #23): a lobe of the slopes' variance that holds the sun's light --

GLINT_PROBE = """#version 330
#include "scenes/sky.glsl"
#include "scenes/underwater.glsl"
#include "scenes/ocean_sea.glsl"
uniform vec2 u_grid;        // (azimuths, zenith angles) of the view directions
uniform vec2 u_variance;
out vec4 out_value;
void main() {
    float phi = 2.0 * PI * gl_FragCoord.x / u_grid.x;
    float theta = 0.5 * PI * gl_FragCoord.y / u_grid.y;
    vec3 to_eye = vec3(sin(theta) * cos(phi), sin(theta) * sin(phi), cos(theta));
    out_value = vec4(sun_glint(to_eye, vec3(0.0, 0.0, 1.0), u_variance), 0.0, 0.0, 0.0);
}
"""


def test_the_glint_is_the_suns_light_spread_by_the_slopes(gl, tmp_path):
    """ocean_sea.glsl's sun_glint over every view direction (a 1024 x 512 grid of the
    hemisphere) for still-on-average water of slope variances (0.004, 0.0015): its
    integral of L cos theta_v is the sun's cosine (every facet's light goes
    somewhere: the lobe is the sun's light, not a slab of any height), and the
    facets it shows have the water's slope variance, plus the sun disc's
    (a physically sized lobe).  Tolerance 1 %: the grid's midpoint rule and
    Smith's masking at the lobe's edge (the sun is 45 degrees up)."""
    width, height, variance = 1024, 512, (0.004, 0.0015)
    probe = tmp_path / "glint_probe.frag"
    probe.write_text(GLINT_PROBE)
    to_sun = (0.0, np.cos(np.radians(45.0)), np.sin(np.radians(45.0)))
    prog = shaders.program(gl.ctx, "common/fullscreen.vert", probe)
    vao = gl.ctx.vertex_array(prog, [])
    texture = gl.ctx.texture((width, height), 4, dtype="f4")
    fbo = gl.ctx.framebuffer(color_attachments=[texture])
    try:
        fbo.use()
        gl.ctx.viewport = (0, 0, width, height)
        shaders.set_uniforms(prog, {"u_to_sun": to_sun, "u_grid": (width, height),
                                    "u_variance": variance})
        vao.render(moderngl.TRIANGLES, vertices=3)
        glint = np.frombuffer(fbo.read(components=4, dtype="f4"), "f4").reshape(
            height, width, 4)[..., 0].astype(np.float64)
    finally:
        for obj in (fbo, texture, vao, prog):
            obj.release()
    theta = 0.5 * np.pi * (np.arange(height) + 0.5) / height
    phi = 2 * np.pi * (np.arange(width) + 0.5) / width
    theta, phi = np.meshgrid(theta, phi, indexing="ij")
    weight = glint * np.cos(theta) * np.sin(theta) * (0.5 * np.pi / height) * (2 * np.pi / width)
    assert weight.sum() == pytest.approx(to_sun[2], rel=0.01)
    to_eye = np.stack([np.sin(theta) * np.cos(phi), np.sin(theta) * np.sin(phi),
                       np.cos(theta)], -1)
    half = to_eye + to_sun
    slopes = -half[..., :2] / half[..., 2:]
    mean = (weight[..., None] * slopes).sum((0, 1)) / weight.sum()
    spread = (weight[..., None] * (slopes - mean) ** 2).sum((0, 1)) / weight.sum()
    disc = ocean_sea.SUN_SOLID_ANGLE / (8 * np.pi)
    np.testing.assert_allclose(spread, np.array(variance) + disc, rtol=0.01)


def test_the_far_seas_glint_peaks_as_the_slopes_say(gl):
    """The sea beyond the tiles, seen where it mirrors a 30-degree sun, shines with the
    glint_peak of the tiles' own slope variance (slope_variance of their water): the
    lobe drawn is the tiles' (a wider lobe would peak lower, a narrower higher), and
    its peak is the sun's light spread over it.  The view is far from the tiles, so
    only the plane beyond them is seen; tolerance 3 % for the sky's reflection and
    the deep water (about 1 %) and the lobe's peak lying slightly off the mirror point
    (measured 1.2 % below)."""
    n, variants = 16, 2
    layers = wave_layers(n, variants, 0.01, 3, n / 4, roughness=0.002)
    slopes = slope_variance(layers)
    height = 2.0
    camera = Camera((500.0, 0.0, height), (500.0, height / np.tan(np.radians(30.0)), 0.0), 20.0)
    options = OceanOptions(sun=(30.0, 0.0), haze_m=None)
    water = OceanRenderer(gl, np.zeros((2, 2), int), n, 1.0, variants, (96, 96))
    picture = water.render(layers, camera, sea_uniforms(options, 1.333))
    water.release()
    assert 0.5 * slopes[0] < slopes[1] < 2 * slopes[0], slopes   # both axes matter
    peak = float(picture[48:].max())   # the water (below the horizon, which lies far up)
    assert peak == pytest.approx(ocean_sea.glint_peak(30.0, slopes, 1.333), rel=0.03)


@pytest.mark.slow
def test_the_readme_ocean_clips_little_and_its_glint_shows(gl):
    """The README's frame: the default camera, sun, haze and 60 x 60 tiles at half its
    size (320 x 180, the same view), of the default water (the spectrum, wind and
    amplitude of a default bake) synthesised at N = 64 instead of 128, which resolves
    the whole spectrum (its shortest waves, 4 cm, are 2.6 cells), so the slopes, and
    with them the glint, are the default bake's.  At the ocean's exposure
    (exposure_for) at most 0.5 % of the PNG's pixels are clipped (any channel 255),
    while the glint stands out: the water's peak is at least 4 times its median in
    linear light.  Measured: 0.10 % clipped, a peak 159 times the median; under the
    scenes' exposure alone (pi) the glitter path clips 2.4 %."""
    params = BakeParams(surface=SurfaceParams(tile_res=64))
    spectra = water_spectra(params)
    layers = ocean.water_layers(spectra, 0)
    options = OceanOptions(size=(320, 180))
    cells = np.random.default_rng(0).integers(len(spectra), size=(60, 60))
    water = OceanRenderer(gl, cells, 64, 1.0, len(spectra), options.size)
    camera = ocean.default_camera(options.tiles, 1.0)
    picture = water.render(layers, camera, sea_uniforms(options, params.viewing_ior))
    water.release()
    level = exposure_for(options.sun[0], slope_variance(layers), params.viewing_ior)
    clipped = {e: (tone.to_png_array(tone.tonemap(picture, e), 8) == 255).any(-1).mean()
               for e in (level, tone.SCENE_EXPOSURE)}
    assert clipped[level] <= 0.005, clipped
    assert clipped[tone.SCENE_EXPOSURE] > 0.005, clipped
    y, x = np.mgrid[0:180, 0:320]
    below = camera.ray(x, y, 320, 180)[1][..., 2] < 0
    light = picture.max(-1)[below]
    assert light.max() >= 4 * np.median(light), (light.max(), np.median(light))


# --- render ocean --shallow (issue #23) ----------------------------------------------

SHALLOW = dataclasses.replace(TINY, surface=dataclasses.replace(TINY.surface, frames=16))


@pytest.mark.slow
def test_shallow_frames_differ_on_the_floor(gl, shared_bake, tmp_path):
    """``--shallow`` frames 0 and 8 (half the loop) seen looking down at the floor: the
    floor's caustics move, so the pictures differ by far more than the deep sea's do
    (whose only change is the surface's reflection): their mean difference was 9.9
    times the deep sea's (at least 3 asked), and 29 % of the pixels changed by more
    than 10 % (at least 20 % asked)."""
    baked = load_bake(shared_bake(SHALLOW))
    camera = Camera((3.0, 0.0, 3.0), (3.0, 4.0, 0.0), 40.0)   # the sun's glint out of view
    changes = {}
    for shallow in (True, False):
        options = OceanOptions(size=(64, 64), tiles=(6, 6), frames=[0, 8], camera=camera,
                               video=False, haze_m=None, shallow=shallow,
                               sun=(90.0, 0.0))
        out = tmp_path / f"ocean{shallow}"
        manifest = render_ocean(gl, baked, out, options)
        pictures = [np.stack([exr.read_exr(out / f.exr)[0][c] for c in "RGB"], -1)
                    for f in manifest.files]
        changes[shallow] = (np.abs(pictures[0] - pictures[1]).mean(), pictures)
    assert changes[True][0] >= 3 * changes[False][0], changes
    first, second = changes[True][1]
    relative = np.abs(first - second).max(-1) / first.max(-1)
    assert (relative > 0.1).mean() > 0.2, (relative > 0.1).mean()


@pytest.mark.slow
def test_shallow_from_the_command_line(shared_bake, tmp_path):
    """--shallow takes the bake's sun and is recorded in the manifest, with --lod off
    too; a --sun other than the bake's is refused with one line, nothing written."""
    baked = shared_bake(SHALLOW)
    for lod in ("on", "off"):
        out = tmp_path / f"ocean-{lod}"
        status, err = cli("render", "ocean", "--quiet", "--bake", baked, "--out", out,
                          "--tiles", "4x4", "--size", "32x18", "--frames", "0", "--no-video",
                          "--shallow", "--lod", lod)
        assert status == 0, err
        view = formats.read_typed(out, RENDER).ocean
        assert view.shallow is not None and view.shallow.depth_m == SHALLOW.depth
        assert (view.sun.elevation_deg, view.lod.mode) == (SHALLOW.sun_elevation, lod)
    status, err = cli("render", "ocean", "--quiet", "--bake", baked, "--out",
                      tmp_path / "refused", "--shallow", "--sun", "40")
    assert status == 2 and len(err.strip().splitlines()) == 1, err
    assert "--sun" in err and "bake" in err, err
    assert not (tmp_path / "refused").exists()


def test_a_shallow_sea_counts_its_floor_and_needs_the_bakes_sun(tiny_bake):
    """The budget counts the floor's atlas (16 bytes a pixel of every variant's slot);
    a shallow sea under another sun than the bake's is refused with one line."""
    deep, shallow = (ocean.memory_estimate(tiny_bake, OceanOptions(shallow=s))
                     for s in (False, True))
    side = atlas.slot_side(atlas.placements(tiny_bake))
    assert shallow - deep == 16 * len(tiny_bake.params.tiles) * side * side
    ocean_sea.check_shallow_sun(tiny_bake, (90.0, 0.0))
    with pytest.raises(CausticsError) as err:
        ocean_sea.check_shallow_sun(tiny_bake, (12.0, 0.0))
    assert "\n" not in str(err.value) and "--sun" in str(err.value)
