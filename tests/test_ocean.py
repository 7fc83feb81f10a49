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

from caustics.bake.run import bake
from caustics.core.errors import CausticsError
from caustics.formats import render as render_format
from caustics.formats.bake import load_bake
from caustics.gl.context import create_context
from caustics.io import exr
from caustics.io.atomic import staging_path
from caustics.io.video import read_mp4
from caustics.light.optics import fresnel_transmittance
from caustics.model.params import BakeParams
from caustics.scenes import ocean
from caustics.scenes.camera import Camera
from caustics.scenes.ocean import (
    DRAW_CALLS,
    OceanOptions,
    OceanRenderer,
    render_ocean,
    sea_uniforms,
)
from caustics.water.surface import SurfaceParams
from caustics.water.waves import WaterParams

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
# The haze is as thick for these 12 m as the default's 80 m are for 60 tiles.
GOLDEN_OPTIONS = OceanOptions(size=(96, 54), tiles=(12, 12), seed=3, frames=[3], video=False,
                              haze_m=16.0)
# Glints are thousands of sky radiances: clipped at 5 skies (0.05 each) the comparison
# weighs the sky, the sea and the haze, and a glint counts by its pixels.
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
    """A small ocean (frame 3, 12x12 tiles, the default camera and light) against the
    stored picture.  Tolerance: relative L1 0.2 % of the picture's light (llvmpipe
    repeats it exactly, a GPU's rounding moves less, and 10 % more or less haze six
    times as much); no limit on single pixels, whose glints may flip between GL
    drivers."""
    manifest = render_ocean(gl, tiny_bake, tmp_path / "ocean", GOLDEN_OPTIONS)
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


def draw(gl, monkeypatch, tiles: int, n: int = 8, variants: int = 17):
    """One frame of a tiles x tiles sea: what it allocated, drew and rasterised."""
    with monkeypatch.context() as patch:
        recorder = Recorder(gl.ctx, patch)
        cells = np.arange(tiles * tiles).reshape(tiles, tiles) % variants
        sea = OceanRenderer(gl, cells, n, 1.0, variants, (64, 36))
        camera = Camera((tiles / 2, -1.0, 1.5), (tiles / 2, tiles, 0.0), 40.0)
        query = gl.ctx.query(primitives=True)
        with query:
            sea.render(flat_layers(variants, n), camera, sea_uniforms(OceanOptions(), 1.333))
        sea.release()
    return recorder, query.primitives


def test_memory_and_draws_do_not_grow_with_tiles(gl, monkeypatch):
    """3600 tiles hold the same GL buffers and textures as 36, but for the cells
    texture (4 bytes a cell), and draw the same calls: every tile is an instance."""
    small, small_primitives = draw(gl, monkeypatch, 6)
    large, large_primitives = draw(gl, monkeypatch, 60)
    small.made.remove(("texture", 4 * 6 * 6))  # the cells: one int32 a tile
    large.made.remove(("texture", 4 * 60 * 60))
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
    body = render_format.read_render_manifest(out)
    assert body == manifest and (body.ocean.instances, body.ocean.tiles) == (64, (8, 8))
    assert body.ocean.draw_calls == DRAW_CALLS
    assert [f.frame for f in body.files] == list(range(FRAMES))


@pytest.mark.parametrize("change", [
    {"size": (640, 0)}, {"size": "640x360"}, {"tiles": (0, 60)}, {"tiles": (2000, 2)},
    {"seed": -1}, {"frames": [-1]}, {"frames": "0"}, {"video": 1},
    {"camera": Camera((0.0, 0.0, -1.0), (0.0, 1.0, -1.0), 40.0)}, {"camera": "0,0,1"},
    {"sun": (0.0, 0.0)}, {"sun": (12.0,)}, {"haze_m": 0.0}, {"haze_m": float("nan")},
    {"deep_water": (0.1, 0.1)}, {"deep_water": (-0.1, 0.0, 0.0)},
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
    (128, (200, 1), "at most 128 columns"),      # one row is one draw at least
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


def test_draw_bands_are_whole_rows_within_the_budget():
    for tiles, n in [((60, 60), 128), ((1024, 1024), 8), ((7, 5), 8), ((128, 256), 128)]:
        bands = ocean.draw_bands(tiles, n)
        assert [b[0] for b in bands] == [0, *(b[1] for b in bands[:-1])]
        assert bands[-1][1] == tiles[1]
        assert all((end - first) * tiles[0] * 2 * n * n <= ocean.MAX_DRAW_TRIANGLES
                   for first, end in bands)
    assert ocean.draw_bands((60, 60), 128) == [(r, r + 2) for r in range(0, 60, 2)]
    assert ocean.draw_bands((60, 60), 8) == [(0, 60)]


def test_a_sea_drawn_in_bands_is_the_sea_drawn_at_once(gl, monkeypatch):
    """Split into bands of two rows the sea is the same picture, bit for bit (the
    vertices are computed the same way), in one draw a band."""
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
            sea = OceanRenderer(gl, cells, n, 1.0, variants, (96, 64))
            pictures.append(sea.render(layers, camera, look))
            draws.append((sorted(recorder.draws), sea.draw_calls))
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
    """A SIGTERM while the largest sea draws (a frame of about 12 s here, bands of
    about 0.6 s) ends the run within seconds, as Ctrl-C would: exit 143, one line, no
    render folder left.  One draw of the whole frame held it until the frame was done."""
    out = tmp_path / "ocean"
    args = [sys.executable, "-m", "caustics", "render", "ocean", "--quiet", "--bake",
            str(tiny_bake.path), "--out", str(out), "--tiles", "1024x1024", "--frames", "0",
            "--size", "64x36", "--no-video"]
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
