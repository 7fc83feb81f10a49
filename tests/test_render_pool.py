"""``caustics render pool``: refraction (Snell) and reflection (Fresnel) checked in numpy,
the sky's light, a golden picture, the looping video, and one-line errors.

Regenerate the golden picture (only after a deliberate change of the shading,
and say why):  .venv/bin/python -m tests.test_render_pool
"""

from __future__ import annotations

import math
import shutil
import subprocess
import tempfile
from pathlib import Path
from types import SimpleNamespace

import moderngl
import numpy as np
import pytest
from PIL import Image

from caustics import cli, formats
from caustics.bake.run import bake
from caustics.core import limits
from caustics.core.errors import CausticsError, RunFailure
from caustics.exports.tiles import export_tiles
from caustics.formats.bake import load_bake
from caustics.formats.render import RENDER
from caustics.gl import target
from caustics.gl.context import create_context
from caustics.io import exr, png, tone
from caustics.io.video import read_mp4
from caustics.light import optics
from caustics.light.sky import clear_sky
from caustics.pool.make import PoolOptions, make_pool
from caustics.scenes.albedo import GROUT_ALBEDO, GROUT_M, TILE_ALBEDO, TILE_M, pool_tiles
from caustics.scenes.camera import Camera
from caustics.scenes.pool import render_pool
from caustics.scenes.pool_draw import (
    COPING_ALBEDO,
    COPING_RISE,
    COPING_WIDTH,
    DECK_ALBEDO,
    DECK_WIDTH,
    LAWN_ALBEDO,
    SUPERSAMPLE,
)
from caustics.scenes.pool_scene import PoolRenderOptions
from tests.golden import GOLDEN, compare
from tests.test_walls import DEPTH, params

POOL_SIZE = (2, 2)   # tiles of 1 m
GOLDEN_FRAME = 1
GOLDEN_PATH = GOLDEN / f"render_pool_fig7.{GOLDEN_FRAME:04d}.exr"
# The test pools' sun is overhead: glsl/scenes/sky.glsl's sky for it, in numpy
# (caustics.light.sky, which tests/test_sky.py checks against the GLSL).
OVERHEAD_SKY = clear_sky((0.0, 0.0, 1.0))


def make_test_pool(gl, folder: Path, amplitude: float, rgb: bool = False, frames: int = 3,
                   sun: tuple[float, float] = (90.0, 0.0)) -> Path:
    """A 2 x 2 m pool from a small bake (test_walls' tiles); RGB ones absorb."""
    p = params(sun, amplitude=amplitude, rgb=rgb, frames=frames,
               absorption=(0.3, 0.08, 0.04) if rgb else (0.0,))
    bake(gl, p, folder / "bake")
    make_pool(gl, load_bake(folder / "bake"), folder / "pool",
              PoolOptions(size=POOL_SIZE, preview=False))
    return folder / "pool"


@pytest.fixture(scope="module")
def flat_pool(gl, tmp_path_factory) -> Path:
    return make_test_pool(gl, tmp_path_factory.mktemp("flat"), 1e-6)  # flat to 1e-6 m


@pytest.fixture(scope="module")
def wavy_render(gl, tmp_path_factory) -> tuple[Path, dict]:
    """All four frames of a wavy RGB pool with absorption, default view, and its video."""
    folder = tmp_path_factory.mktemp("wavy")
    pool = make_test_pool(gl, folder, 0.008, rgb=True, frames=4)
    return folder / "render", render_pool(gl, pool, folder / "render",
                                          PoolRenderOptions(size=(96, 54)))


def frame_picture(folder: Path, manifest: dict, index: int = 0) -> np.ndarray:
    planes, _ = exr.read_exr(folder / manifest.files[index].exr)
    return np.stack([planes[c] for c in "RGB"], axis=-1)


# --- Snell: where the floor and walls are seen through flat water --------------------


def box_hits(camera: Camera, width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Per pixel, where its ray refracted at flat water (z = 0) leaves the 2 x 2 m box
    (m), and which face: 0 floor, 1 north, 2 east, 3 south, 4 west, -1 no water."""
    y, x = np.mgrid[0:height, 0:width]
    eye, d = camera.ray(x, y, width, height)
    surface = eye + d * (-eye[2] / np.minimum(d[..., 2:3], -1e-12))
    t = optics.refract(d, np.array([0.0, 0.0, 1.0]), optics.WATER_IOR)
    with np.errstate(divide="ignore", invalid="ignore"):
        sides = [np.where(t[..., k] > 0, (POOL_SIZE[k] - surface[..., k]) / t[..., k],
                          np.where(t[..., k] < 0, -surface[..., k] / t[..., k], np.inf))
                 for k in (0, 1)]
    reach = np.stack([(-DEPTH - surface[..., 2]) / t[..., 2], *sides], -1)
    exit_face = reach.argmin(-1)   # 0 floor, 1 an east/west wall, 2 a north/south wall
    face = np.select([exit_face == 0, exit_face == 2, exit_face == 1],
                     [0, np.where(t[..., 1] > 0, 1, 3), np.where(t[..., 0] > 0, 2, 4)])
    hit = surface + t * reach.min(-1)[..., None]
    on_water = ((surface[..., 0] > 0) & (surface[..., 0] < POOL_SIZE[0])
                & (surface[..., 1] > 0) & (surface[..., 1] < POOL_SIZE[1]) & (d[..., 2] < 0))
    return hit, np.where(on_water, face, -1)


NORTH_VIEW = Camera((1.0, -0.25, 0.6), (1.0, 1.2, -DEPTH), 40.0)


def test_grout_lines_are_where_snell_puts_them(gl, flat_pool, tmp_path):
    """Flat water: cast each pixel's ray in numpy (Camera.ray), refract it at z = 0
    (optics.refract) and follow it to z = -depth.  Along an image row that stays
    inside one tile row, the grout lines x = k TILE_M appear where the hits cross
    them; the render's dark bands must be centred there to half a pixel (the
    albedo texture's filtering keeps a band's centre, so this catches any error in
    the camera, the refraction or the box intersection)."""
    width, height = 320, 180
    manifest = render_pool(gl, flat_pool, tmp_path / "r", PoolRenderOptions(
        size=(width, height), camera=NORTH_VIEW, video=False))
    picture = frame_picture(tmp_path / "r", manifest).mean(-1)
    hits, face = box_hits(NORTH_VIEW, width, height)
    cols = np.arange(width)
    for row in range(height // 2, height, 4):
        hit = hits[row]
        mid_tile = np.abs((hit[:, 1] / TILE_M) % 1.0 - 0.5) < 0.25  # far from y grout lines
        if (face[row] == 0).all() and mid_tile.all():
            break
    else:
        pytest.fail("no image row sees the floor inside one row of tiles")
    # The grout lines are wider than a pixel's footprint: the render resolves them.
    assert GROUT_M > np.gradient(hit[:, 0]).max()
    lines = [k * TILE_M for k in range(1, round(POOL_SIZE[0] / TILE_M))
             if hit[0, 0] < k * TILE_M < hit[-1, 0]]
    assert len(lines) >= 3
    for x in lines:
        expected = float(np.interp(x, hit[:, 0], cols))
        window = cols[abs(cols - expected) <= 5]
        darkness = picture[row, window].max() - picture[row, window]
        seen = float((window * darkness).sum() / darkness.sum())
        assert seen == pytest.approx(expected, abs=0.5), x


def test_floor_and_wall_light_is_where_the_pool_put_it(gl, tmp_path):
    """Flat water, sun 45 deg in the south: the light travels north, so the floor strip
    of width D tan(theta_t) along the south wall is in shade and the north wall is lit
    (test_walls checks the pool's images).  Seen from the south through the water
    (white albedo), the render's dark-to-lit edge on the floor lies where the numpy
    rays cross y = D tan(theta_t), to one pixel (the floor image's 3 cm pixels blur
    it), and the north wall is brighter than the unlit east and west walls: a floor
    or wall image read flipped, or the wrong wall, fails both."""
    folder = tmp_path
    pool = make_test_pool(gl, folder, 1e-6, sun=(45.0, 180.0))
    white = folder / "white.png"
    png.write_png(white, np.full((2, 2, 3), 255, np.uint8), colour="srgb")
    camera, width, height = Camera((1.0, -0.5, 1.0), (1.0, 1.3, -DEPTH), 55.0), 160, 120
    manifest = render_pool(gl, pool, folder / "r", PoolRenderOptions(
        size=(width, height), camera=camera, albedo=white, video=False))
    picture = frame_picture(folder / "r", manifest).mean(-1)
    hit, face = box_hits(camera, width, height)
    sin_t = math.sin(math.radians(45.0)) / optics.WATER_IOR
    edge = DEPTH * sin_t / math.sqrt(1 - sin_t**2)
    column = width // 2
    rows = np.flatnonzero(face[:, column] == 0)
    floor_y, seen = hit[rows, column, 1], picture[rows, column]
    dark, lit = np.median(seen[floor_y < edge - 0.1]), np.median(seen[floor_y > edge + 0.1])
    assert lit > 3 * dark
    # Rows run north (up the picture) as the floor's y grows: interpolate both edges.
    order = np.argsort(floor_y)
    expected = float(np.interp(edge, floor_y[order], rows[order]))
    near = np.abs(rows - expected) < 6
    halfway = (dark + lit) / 2
    found = float(np.interp(halfway, seen[near][::-1], rows[near][::-1]))
    assert found == pytest.approx(expected, abs=1.0)
    north = np.median(picture[face == 1])
    assert (face == 1).sum() > 50 and ((face == 2) | (face == 4)).sum() > 50
    # The sun adds 0.43 (T sin e tan theta_t) to the 0.3 all walls get from the white
    # floor's light (and the sky's): about 2.3 x.
    assert north > 1.8 * np.median(picture[(face == 2) | (face == 4)])


# --- Fresnel: a black pool shows only the sky it reflects ----------------------------


@pytest.fixture(scope="module")
def black_render(gl, flat_pool, tmp_path_factory) -> tuple[np.ndarray, Camera]:
    folder = tmp_path_factory.mktemp("black")
    black = folder / "black.png"
    png.write_png(black, np.zeros((4, 4, 3), np.uint8), colour="srgb")
    width, height = 160, 90
    manifest = render_pool(gl, flat_pool, folder / "r", PoolRenderOptions(
        size=(width, height), albedo=black, video=False))  # the default view: deck and water
    view = manifest.camera
    return frame_picture(folder / "r", manifest), Camera(view.eye, view.target, view.fov_deg)


def _rays(camera: Camera, picture: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    height, width = picture.shape[:2]
    y, x = np.mgrid[0:height, 0:width]
    return camera.ray(x, y, width, height)


def test_flat_water_reflects_fresnel_times_the_sky(black_render):
    """Albedo 0: a water pixel's radiance is R(theta) x sky(mirrored ray), R the
    unpolarised Fresnel reflectance (1 - optics.fresnel_transmittance) at the view
    ray's angle and the sky glsl/scenes/sky.glsl's (its numpy twin, caustics.light.sky).  Tolerance
    1e-3 relative: the water is flat to 1e-6 m, whose slopes (~4e-5) tilt the
    mirrored rays enough to move the sky's radiance by up to 2.3e-4; Schlick's
    approximation instead of the exact formula, or an ior off by 0.01, is off
    by percents."""
    picture, camera = black_render
    eye, d = _rays(camera, picture)
    surface = eye + d * (-eye[2] / d[..., 2:3])
    margin = 0.1  # m: a pixel's 2 x 2 rays all land on the water, none on the deck
    inside = ((surface[..., 0] > margin) & (surface[..., 0] < POOL_SIZE[0] - margin)
              & (surface[..., 1] > margin) & (surface[..., 1] < POOL_SIZE[1] - margin))
    assert inside.sum() > 1000
    reflectance = 1.0 - optics.fresnel_transmittance(-d[..., 2], optics.WATER_IOR)
    mirrored = d * np.array([1.0, 1.0, -1.0])
    expected = reflectance[..., None] * OVERHEAD_SKY.radiance(mirrored)
    assert np.allclose(picture[inside], expected[inside], rtol=1e-3, atol=1e-7)
    # Grazing rays reflect more: the check spans a range of angles.
    assert np.ptp(reflectance[inside]) > 0.01


def test_the_deck_is_lit_by_the_sun_and_the_sky(black_render):
    """Deck pixels (the paving band between the coping and the lawn, z = freeboard,
    overhead sun): albedo / pi x (1 + the sky's irradiance), that irradiance
    integrated here numerically from the numpy sky (checks the sky's irradiance
    uniform); tolerance 1e-4 relative.  The coping and the lawn beyond are their own
    stones: their pixels show COPING_ALBEDO's and LAWN_ALBEDO's light."""
    picture, camera = black_render
    eye, d = _rays(camera, picture)
    mu = (np.arange(100000) + 0.5) / 100000
    dirs = np.stack([np.sqrt(1 - mu**2), 0 * mu, mu], -1)
    irradiance = 2 * np.pi * (OVERHEAD_SKY.radiance(dirs) * mu[:, None]).mean(0)
    margin = 0.05  # m: no ray of the pixel on another band

    def beyond(height: float) -> np.ndarray:
        """Where each ray meets z = height, its distance outside the pool's rectangle
        along x or y (m; the bands' Chebyshev distance)."""
        at = eye + d * ((height - eye[2]) / np.minimum(d[..., 2:3], -1e-9))
        return np.maximum(np.maximum(-at[..., 0], at[..., 0] - POOL_SIZE[0]),
                          np.maximum(-at[..., 1], at[..., 1] - POOL_SIZE[1]))

    # A ray that crosses the lip's height over the coping is stopped by it.
    over_coping = (beyond(COPING_RISE) > -margin) & (beyond(COPING_RISE) < COPING_WIDTH + margin)
    # The bands and the pixels each shows at least (the lawn is at the picture's top).
    for albedo, height, inner, outer, least in (
            (DECK_ALBEDO, 0.0, COPING_WIDTH, COPING_WIDTH + DECK_WIDTH, 1000),
            (COPING_ALBEDO, COPING_RISE, 0.0, COPING_WIDTH, 200),
            (LAWN_ALBEDO, 0.0, COPING_WIDTH + DECK_WIDTH, 50.0, 3)):
        out = beyond(height)
        band = (d[..., 2] < 0) & (out > inner + margin) & (out < outer - margin)
        if height == 0.0:
            band &= ~over_coping
        assert band.sum() >= least, albedo
        expected = np.array(albedo) / np.pi * (1.0 + irradiance)
        assert np.allclose(picture[band], expected, rtol=1e-4), albedo


# --- golden picture and the loop -----------------------------------------------------


def golden_plane(picture: np.ndarray) -> np.ndarray:
    """The R, G and B planes side by side: tests.golden compares one plane."""
    return np.hstack([picture[..., c] for c in range(3)])


def test_render_matches_the_golden_picture(wavy_render):
    """Frame 1 of the wavy pool, default (Figure 7) view, against the stored picture.
    Tolerances: relative L1 1e-3 and any pixel 2 % of the peak: float rounding of
    another GL (llvmpipe here) differs by ~1e-5, a change of the shading model or
    the camera by far more."""
    folder, manifest = wavy_render
    compare(golden_plane(frame_picture(folder, manifest, GOLDEN_FRAME)), GOLDEN_PATH,
            rel_l1=1e-3, rel_max=0.02)


def test_video_loops_at_the_loop_rate(wavy_render):
    """loop.mp4 decodes to every frame at loop frames / loop seconds (4 / 0.25 s), and
    its last frame leads into its first as smoothly as frames lead into the next
    (the wrap's difference at most 1.5 x the median step's)."""
    folder, manifest = wavy_render
    frames, fps = read_mp4(folder / manifest.video.mp4)
    assert manifest.video.mp4 == "loop.mp4"
    assert frames.shape == (4, 54, 96, 3)
    assert fps == pytest.approx(16.0, abs=0.01)
    assert manifest.fps == pytest.approx(16.0)
    video = frames.astype(float)
    steps = [np.abs(video[k + 1] - video[k]).mean() for k in range(len(video) - 1)]
    wrap = np.abs(video[0] - video[-1]).mean()
    assert min(steps) > 0  # the water moves
    assert wrap <= 1.5 * float(np.median(steps))


def test_manifest_names_the_camera_pool_and_files(wavy_render):
    folder, manifest = wavy_render
    on_disk = formats.read_typed(folder, RENDER)  # every file it names checked
    assert on_disk == manifest and on_disk.scene == "pool" and on_disk.ocean is None
    assert on_disk.camera.preset == "fig7" and on_disk.size == (96, 54)
    assert on_disk.frames == (0, 1, 2, 3) and on_disk.pool.absorption_source == "bake"


def test_same_inputs_give_the_same_bytes(gl, wavy_render, tmp_path):
    folder, manifest = wavy_render
    again = render_pool(gl, manifest.pool.pool, tmp_path / "again",
                        PoolRenderOptions(size=(96, 54), frames=[GOLDEN_FRAME], video=False))
    name = again.files[0].png
    assert (tmp_path / "again" / name).read_bytes() == (folder / name).read_bytes()


# --- bad input: one line, exit status 2, nothing written -----------------------------


@pytest.fixture(scope="module")
def stunted_pools(gl, flat_pool, tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("stunted")
    made = {}
    for option, values in (("--no-walls", {"walls": False}), ("--no-surface", {"surface": False})):
        made[option] = folder / option.strip("-")
        make_pool(gl, load_bake(flat_pool.parent / "bake"), made[option],
                  PoolOptions(size=POOL_SIZE, preview=False, frames=[0], **values))
    corrupt = folder / "corrupt"
    corrupt.mkdir()
    (corrupt / "manifest.json").write_text("{not json")
    made["corrupt"] = corrupt
    return made


@pytest.mark.parametrize("case,args,words", [
    ("no-walls", [], "--no-walls"),
    ("no-surface", [], "--no-surface"),
    ("missing", [], "no manifest.json"),
    ("corrupt", [], "corrupt"),
    ("flat", ["--size", "101x50"], "even"),
    ("flat", ["--camera", "nan,0,1", "0,0,0", "45"], "finite"),
    ("flat", ["--camera", "1,1,-5", "1,1,-6", "45"], "under the pool's floor"),
    ("flat", ["--camera", "1,1,0.5", "1,1,0.5", "45"], "is the eye"),
    ("flat", ["--camera", "1e30,0,5", "1,1,0", "45"], "where float32 no longer keeps"),
    ("flat", ["--camera", "3000,0,5", "1,1,0", "45"], "beyond the 1000 m the render draws"),
    ("flat", ["--frames", "7"], "out of range"),
    ("flat", ["--albedo", "nowhere.png"], "cannot be read"),
])
def test_bad_input_is_one_line_and_exit_2(flat_pool, stunted_pools, tmp_path, capsys,
                                          case, args, words):
    pools = {"flat": flat_pool, "missing": tmp_path / "nothing",
             "no-walls": stunted_pools["--no-walls"],
             "no-surface": stunted_pools["--no-surface"], "corrupt": stunted_pools["corrupt"]}
    out = tmp_path / "out"
    status = cli.main(["render", "pool", "--quiet", "--pool", str(pools[case]),
                       "--out", str(out), *args])
    err = capsys.readouterr().err.strip()
    assert status == 2
    assert len(err.splitlines()) == 1 and words in err, err
    assert not out.exists()


def test_out_may_not_hold_the_pool(flat_pool, capsys):
    assert cli.main(["render", "pool", "--pool", str(flat_pool), "--out",
                     str(flat_pool.parent)]) == 2
    assert "holds the input folder" in capsys.readouterr().err


def test_render_ocean_is_wired_to_the_ocean(tmp_path, capsys):
    """``render ocean`` parses its options and hands them to caustics.scenes.ocean, whose
    bad-input errors come back as one line with exit status 2."""
    status = cli.main(["render", "ocean", "--quiet", "--bake", str(tmp_path / "none"),
                       "--out", str(tmp_path / "out"), "--tiles", "4x4"])
    err = capsys.readouterr().err.strip()
    assert status == 2 and len(err.splitlines()) == 1 and "bake" in err, err


# --- the shared pieces: camera and albedo --------------------------------------------


def test_camera_rays_go_through_the_pixels_the_matrices_project_to():
    """A point along Camera.ray of pixel (x, y) projects (view, then projection) to
    that pixel's centre, row 0 at the top (NDC y = +1): the GL and numpy cameras agree."""
    camera = Camera((-1.0, -2.0, 3.0), (2.0, 1.5, -0.5), 50.0)
    width, height = 64, 36
    x, y = np.array([0, 63, 10, 40]), np.array([0, 35, 20, 5])
    eye, d = camera.ray(x, y, width, height)
    points = np.hstack([eye + 2.5 * d, np.ones((4, 1))])
    clip = points @ camera.view() @ camera.projection(width / height, 0.1, 100.0)
    ndc = clip[:, :2] / clip[:, 3:]
    assert np.allclose(ndc[:, 0], 2 * (x + 0.5) / width - 1, atol=1e-5)
    assert np.allclose(ndc[:, 1], 1 - 2 * (y + 0.5) / height, atol=1e-5)
    down = Camera((0.0, 0.0, 5.0), (0.0, 0.0, 0.0), 30.0)  # straight down: north is up
    assert down.ray(np.array([16]), np.array([0]), 32, 32)[1][0, 1] > 0


def test_pool_tiles_cover_the_grout_fraction():
    """Box-filtered grout: the mean tile share of a 2 x 1 m surface is exactly
    (1 - GROUT_M / TILE_M)^2 (whole tiles), at a resolution that splits grout lines."""
    albedo = pool_tiles(2.0, 1.0, 100)
    share = (albedo[..., 0] - GROUT_ALBEDO[0]) / (TILE_ALBEDO[0] - GROUT_ALBEDO[0])
    assert albedo.shape == (100, 200, 3)
    assert share.mean() == pytest.approx((1 - GROUT_M / TILE_M) ** 2, rel=1e-5)


# --- the GL target's limits (issue #21) --------------------------------------------


def test_a_picture_beyond_the_gl_target_is_refused_in_one_line(gl):
    """A picture whose supersampled target exceeds the context's limits (its reported
    sides, GL_MAX_IMAGE_BYTES of colour) is refused before anything is allocated,
    naming the size asked, the largest this GL allows at that supersampling and the
    fix; the largest allowed passes.  On llvmpipe 8192x8192 at 2x2 is a 16384x16384
    target: within every reported side, but 4 GiB of colour, which it cannot make."""
    side, pixels = target.largest_picture(gl.ctx, SUPERSAMPLE)
    info = gl.ctx.info
    assert side == min(info["GL_MAX_TEXTURE_SIZE"], info["GL_MAX_RENDERBUFFER_SIZE"],
                       *info["GL_MAX_VIEWPORT_DIMS"]) // SUPERSAMPLE
    assert pixels == limits.GL_MAX_IMAGE_BYTES // target.COLOUR_BYTES // SUPERSAMPLE**2
    target.check_picture(gl.ctx, (side, pixels // side), SUPERSAMPLE)
    for size in [(8192, 8192), (side + 1, 2), (side, pixels // side + 1)]:
        with pytest.raises(CausticsError) as err:
            target.check_picture(gl.ctx, size, SUPERSAMPLE)
        message = str(err.value)
        assert "\n" not in message and f"{size[0]}x{size[1]} pixels at 2x2" in message
        assert f"{side} pixels a side and {pixels} pixels in all" in message
        assert message.endswith("use a smaller --size"), message


def test_render_pool_beyond_the_gl_target_is_exit_2(flat_pool, tmp_path, capsys):
    """The issue's case: ``render pool --size 8192x8192`` is one line and exit 2 (not a
    traceback of an incomplete framebuffer), and nothing is written."""
    out = tmp_path / "render"
    status = cli.main(["render", "pool", "--quiet", "--pool", str(flat_pool), "--out",
                       str(out), "--size", "8192x8192", "--no-video"])
    err = capsys.readouterr().err.strip()
    assert status == 2 and len(err.splitlines()) == 1, err
    assert "more than this GL allows" in err and "--size" in err, err
    assert not out.exists()


class _Incomplete:
    """A context whose framebuffers are never complete, as a driver's that reports a
    size it then cannot make; it counts what it made and released."""

    def __init__(self, ctx: moderngl.Context) -> None:
        self.info, self.made, self.released = ctx.info, 0, 0

    def _part(self, *args, **kwargs):
        self.made += 1
        owner = self

        class Part:
            def release(self) -> None:
                owner.released += 1
        return Part()

    renderbuffer = depth_renderbuffer = _part

    def framebuffer(self, **kwargs):
        raise moderngl.Error("the framebuffer is not complete (INCOMPLETE_ATTACHMENT)")


def test_an_incomplete_target_is_a_run_failure(gl):
    """A target within every limit that the driver still cannot complete is a
    RunFailure (one line, exit 1) naming the target and the driver's reason, and
    what was made is released."""
    ctx = _Incomplete(gl.ctx)
    with pytest.raises(RunFailure) as err:
        target.SceneTarget(ctx, 64, 36)  # type: ignore[arg-type]
    message = str(err.value)
    assert err.value.exit_code == 1 and "\n" not in message
    assert "64x36" in message and "INCOMPLETE_ATTACHMENT" in message and "--size" in message
    assert ctx.made == ctx.released == 2


# --- the floor lit at render time from a tiles export (issue #23) ---------------------

TILED_ORIGIN = (2, 3)   # (row, col): the pool's cells off the tiling's origin, and not square
TILED_SIZE = (96, 54)


def tiled_params(amplitude: float = 0.008):
    """The wavy RGB pool's bake (test_walls' tiles), shared by the session."""
    return params((90.0, 0.0), amplitude=amplitude, rgb=True, frames=4,
                  absorption=(0.3, 0.08, 0.04))


@pytest.fixture(scope="module")
def tiled(gl, shared_bake, tmp_path_factory) -> dict[str, Path]:
    """A wavy RGB pool of seed 5 at TILED_ORIGIN, a tiles export of its bake, and its
    frame 1 rendered from the floor images ("by_images") and from the tiles ("by_tiles")."""
    folder = tmp_path_factory.mktemp("tiled")
    baked = load_bake(shared_bake(tiled_params()))
    make_pool(gl, baked, folder / "pool", PoolOptions(size=POOL_SIZE, seed=5,
                                                      origin=TILED_ORIGIN, preview=False))
    export_tiles(baked, folder / "tiles")
    made = {"pool": folder / "pool", "tiles": folder / "tiles", "folder": folder}
    for name, tiles in (("by_images", None), ("by_tiles", folder / "tiles")):
        render_pool(gl, folder / "pool", folder / name, PoolRenderOptions(
            size=TILED_SIZE, frames=[GOLDEN_FRAME], video=False, tiles=tiles))
        made[name] = folder / name
    return made


def rendered(folder: Path) -> np.ndarray:
    return frame_picture(folder, formats.read_typed(folder, RENDER))


@pytest.mark.slow
def test_tiles_render_reads_no_floor_file(gl, tiled, tmp_path):
    """The issue's done-when: with --tiles the render gives the same picture, to the
    bit (EXR pixels and PNG bytes), after the pool folder's floor EXRs and PNGs
    (and box.png, the floor unfolded with the walls) are deleted: it reads none."""
    pool = tmp_path / "pool"
    shutil.copytree(tiled["pool"], pool)
    gone = [*pool.glob("floor.*.exr"), *pool.glob("floor.*.png"), pool / "box.png"]
    assert len(gone) == 4 * 2 + 1   # 4 frames
    for path in gone:
        path.unlink()
    manifest = render_pool(gl, pool, tmp_path / "r", PoolRenderOptions(
        size=TILED_SIZE, frames=[GOLDEN_FRAME], video=False, tiles=tiled["tiles"]))
    assert np.array_equal(rendered(tmp_path / "r"), rendered(tiled["by_tiles"]))
    name = manifest.files[0].png
    assert (tmp_path / "r" / name).read_bytes() == (tiled["by_tiles"] / name).read_bytes()
    # Without --tiles the floor images are needed, and their absence is one line.
    with pytest.raises(CausticsError, match="floor.0000.exr is missing"):
        render_pool(gl, pool, tmp_path / "r2", PoolRenderOptions(size=TILED_SIZE, video=False))


# Measured 40.1 dB here (llvmpipe) at 96 x 54, frame 1 of the tiled pool (46.0 dB at
# 192 x 108 of another pool): the two routes sum the same maps (the floor image by
# the pool's overlap-add, the lookup per shaded point) and differ by the filtering,
# the image's bilinear texels (no mipmaps: they alias on the far floor, where the
# difference lies) against the atlas's footprint-filtered lookup, and by the walls'
# bounce light (the floor image's mean against the cells' means, which count the
# light leaving the floor).  The tiles' frame 2 instead of 1 measured 24.4 dB.
TILES_PSNR_DB = 37.0


@pytest.mark.slow
def test_tiles_and_floor_images_light_the_floor_alike(tiled):
    """The --tiles picture against the floor-image picture of the same frame: PSNR
    of the tone-mapped pictures at least TILES_PSNR_DB, and they are not the same
    picture (the lookup is used)."""
    images, tiles = rendered(tiled["by_images"]), rendered(tiled["by_tiles"])
    assert psnr(images, tiles) >= TILES_PSNR_DB
    assert not np.array_equal(images, tiles)


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    """dB between two pictures tone-mapped as their PNGs are (at the scenes' exposure)."""
    x, y = (tone.tonemap(p, tone.SCENE_EXPOSURE) for p in (a, b))
    return float(10 * np.log10(1.0 / np.mean((x - y) ** 2)))


@pytest.mark.slow
def test_a_mono_pool_lit_from_its_tiles(gl, flat_pool, tmp_path):
    """A mono bake (one channel, Y): the lookup's light in all three channels and the
    cells' means copied from the first, as the floor image is; the flat pool's two
    routes agree to the same bound (measured 55.1 dB: flat water, little to alias)."""
    export_tiles(load_bake(flat_pool.parent / "bake"), tmp_path / "tiles")
    for name, tiles in (("by_images", None), ("by_tiles", tmp_path / "tiles")):
        render_pool(gl, flat_pool, tmp_path / name, PoolRenderOptions(
            size=TILED_SIZE, frames=[0], video=False, tiles=tiles))
    assert psnr(rendered(tmp_path / "by_images"),
                rendered(tmp_path / "by_tiles")) >= TILES_PSNR_DB


@pytest.mark.slow
def test_a_wrong_frame_of_the_tiles_is_seen(gl, tiled, tmp_path):
    """The same comparison is sensitive: the tiles' frame 2 against the images' frame 1
    falls well below the bound (the floor's light follows the lookup's time)."""
    other = render_pool(gl, tiled["pool"], tmp_path / "r", PoolRenderOptions(
        size=TILED_SIZE, frames=[2], video=False, tiles=tiled["tiles"]))
    assert other.files[0].frame == 2
    assert psnr(rendered(tiled["by_images"]), rendered(tmp_path / "r")) < TILES_PSNR_DB - 5


# Two encodings of the same maps, where the floor's footprint varies across 2x2
# pixel quads: measured 118.0 dB with the library's constant-level fetches; 51.0 dB
# when each pixel fetched at its own trilinear level (llvmpipe read some pixels of
# a quad at a neighbour's level: isolated speckles, different for each format).
ENCODINGS_PSNR_DB = 80.0


@pytest.mark.slow
def test_a_float_tiles_export_lights_the_floor_as_the_unorm16_one(gl, shared_bake, tiled,
                                                                  tmp_path):
    """The float encoding (float32, scales 1) and unorm16 (16-bit samples x a scale per
    slot) are one light: Figure 7's view from each agrees to
    ENCODINGS_PSNR_DB (the encodings round the maps by about 1e-4 and 5e-4 of their
    peaks), so the filtered lookup reads every pixel's mip levels alike."""
    export_tiles(load_bake(shared_bake(tiled_params())), tmp_path / "tiles", encoding="float")
    render_pool(gl, tiled["pool"], tmp_path / "r", PoolRenderOptions(
        size=TILED_SIZE, frames=[GOLDEN_FRAME], video=False, tiles=tmp_path / "tiles"))
    assert psnr(rendered(tmp_path / "r"), rendered(tiled["by_tiles"])) >= ENCODINGS_PSNR_DB


@pytest.mark.slow
def test_the_presets_clip_at_most_half_a_percent(gl, tiled, tmp_path):
    """The issue's bound on the pool frames: at most 0.5 % of the PNG's pixels at 255
    in any channel, in Figure 7's and Figure 8's views lit from the tiles (the tone
    curve rolls the coping and the glints off; measured 0 % here)."""
    for preset in ("fig7", "fig8"):
        manifest = render_pool(gl, tiled["pool"], tmp_path / preset, PoolRenderOptions(
            size=(160, 90), frames=[0], video=False, tiles=tiled["tiles"], preset=preset))
        with Image.open(tmp_path / preset / manifest.files[0].png) as picture:
            clipped = (np.asarray(picture.convert("RGB")).max(axis=-1) == 255).mean()
        assert clipped <= 0.005, (preset, clipped)


@pytest.mark.slow
def test_the_render_manifest_names_the_tiles(tiled):
    assert formats.read_typed(tiled["by_tiles"], RENDER).pool.tiles == \
        str(tiled["tiles"].resolve())
    assert formats.read_typed(tiled["by_images"], RENDER).pool.tiles is None


@pytest.fixture(scope="module")
def wrong_tiles(gl, shared_bake, tiled) -> dict[str, Path]:
    """Tiles a render must refuse: another bake's, one missing frames; a periodic pool."""
    folder = tiled["folder"] / "wrong"
    export_tiles(load_bake(shared_bake(tiled_params(0.006))), folder / "other")
    export_tiles(load_bake(shared_bake(tiled_params())), folder / "partial", frames=[0, 1])
    make_pool(gl, load_bake(shared_bake(tiled_params())), folder / "periodic",
              PoolOptions(size=POOL_SIZE, periodic=True, preview=False, frames=[0]))
    return {"other": folder / "other", "partial": folder / "partial",
            "periodic": folder / "periodic"}


@pytest.mark.slow
@pytest.mark.parametrize("case,words", [
    ("other", "are of bake"),
    ("partial", "lack frame 2 of the 4-frame loop"),
    ("periodic", "is periodic"),
    ("missing", "tiles.json"),
    ("inside", "is inside the input folder"),
])
def test_wrong_tiles_are_one_line_and_exit_2(tiled, wrong_tiles, tmp_path, capsys, case,
                                             words):
    pool = wrong_tiles["periodic"] if case == "periodic" else tiled["pool"]
    tiles = {"missing": tmp_path / "none", "periodic": tiled["tiles"],
             "inside": tiled["tiles"]}.get(case, wrong_tiles.get(case))
    out = tiled["tiles"] / "render" if case == "inside" else tmp_path / "out"
    status = cli.main(["render", "pool", "--quiet", "--pool", str(pool), "--tiles", str(tiles),
                       "--out", str(out), "--frames", "0"])
    err = capsys.readouterr().err.strip()
    assert status == 2
    assert len(err.splitlines()) == 1 and words in err, err
    assert not out.exists()


# --- the draw's contract: what the web page of the pool reads -----------------------


@pytest.mark.parametrize("lookup", [False, True])
def test_the_contract_sets_every_uniform_of_every_pass(gl, flat_pool, lookup):
    """Each pass's program has exactly the uniforms scene_uniforms, view_uniforms and
    pool_samplers give it: one a shader gained and the contract lacks would keep its
    default (0) in a host that follows the contract (the web page), silently."""
    from caustics.gl.shaders import program
    from caustics.scenes import pool_draw as draw
    from caustics.scenes import pool_scene

    geometry = pool_scene.read_pool(flat_pool).geometry
    # scene_uniforms reads only tiles.json's loop and pixel size: a stand-in has them.
    stand_in = SimpleNamespace(loop_frames=4, loop_seconds=0.25, pixel_size=1 / 64)
    tiles = draw.PoolTiles(Path(), stand_in, 0, (0, 0, 2, 2), None,
                            np.zeros((6, 6), np.int32)) if lookup else None
    static = draw.scene_uniforms(geometry, tiles, (64, 36))
    views = draw.view_uniforms(geometry, pool_scene.preset_camera(geometry, "fig7"), (64, 36),
                                0.0, (0.1, 0.1, 0.1), lookup)
    samplers = draw.pool_samplers(lookup)
    assert [p.name for p in draw.pool_passes(lookup)] == ["sky", "dry", "water"]
    for p in draw.pool_passes(lookup):
        prog = program(gl.ctx, p.vertex, p.fragment, defines=p.defines)
        try:
            have = {name.split("[")[0] for name in prog
                    if isinstance(prog[name], moderngl.Uniform)}
        finally:
            prog.release()
        given = [*static[p.name], *views[p.name], *samplers[p.name]]
        assert len(given) == len(set(given)) and set(given) == have, p.name
        assert all(t in draw.TEXTURES for t in samplers[p.name].values())


ES_HEADER = ("#version 300 es", "precision highp float;", "precision highp int;",
             "precision highp sampler2DArray;", "precision highp isampler2D;")


def _es_errors(text: str, stage: str) -> str:
    """glslangValidator's complaints about ``text`` as a GLSL ES ``stage`` ('' if none)."""
    found = subprocess.run(["glslangValidator", "--stdin", "-S", stage], input=text,
                           capture_output=True, text=True, timeout=60)
    return "" if found.returncode == 0 else found.stdout + found.stderr


@pytest.mark.skipif(shutil.which("glslangValidator") is None,
                    reason="glslang-tools is not installed (scripts/setup.sh installs it)")
@pytest.mark.parametrize("lookup", [False, True])
def test_the_pool_shaders_are_glsl_es_300(lookup):
    """Every pass's stages, as the loader resolves them (includes, generated blocks,
    the pass's defines), compile as GLSL ES 3.00 (the web page's) with
    glslangValidator once #version 330 is replaced by the ES header; an int * float
    (legal in 3.30 with its implicit conversion) is refused the same way, so the
    check is ES's."""
    from caustics.gl.sources import source
    from caustics.scenes.pool_draw import pool_passes

    for p in pool_passes(lookup):
        for stage, name in (("vert", p.vertex), ("frag", p.fragment)):
            version, _, rest = source(name).partition("\n")
            assert version == "#version 330"
            defines = [f"#define {k} {v}" for k, v in p.defines.items()]
            assert _es_errors("\n".join([*ES_HEADER, *defines, rest]), stage) == "", name
    bad = "\n".join([*ES_HEADER, "out vec4 o;", "void main() { int k = 2; "
                      "o = vec4(k * 0.5); }"])
    assert "'*'" in _es_errors(bad, "frag")


@pytest.mark.parametrize("size", [(2.0, 2.0), (8.0, 5.0)])
def test_the_preset_views_show_the_pool(size):
    """Figures 7 and 8's views, around the deck and coping: fig7 sees the whole
    water (its four corners inside the picture) over at least 15 % of it, fig8
    fills at least half of its picture with water (rays cast in numpy)."""
    from caustics.scenes import pool_draw as draw
    from caustics.scenes import pool_scene

    geometry = draw.PoolGeometry(size, 2.0, 0.0, (3, 3), {}, 1.0, (0.0, 0.0, 1.0), 1.33,
                                  (0.0, 0.0, 0.0))
    width, height = 160, 90
    y, x = np.mgrid[0:height, 0:width]
    for preset, least in (("fig7", 0.15), ("fig8", 0.5)):
        camera = pool_scene.preset_camera(geometry, preset)
        eye, d = camera.ray(x, y, width, height)
        at = eye + d * (-eye[2] / np.minimum(d[..., 2:3], -1e-12))
        water = ((d[..., 2] < 0) & (at[..., 0] > 0) & (at[..., 0] < size[0])
                 & (at[..., 1] > 0) & (at[..., 1] < size[1]))
        assert water.mean() >= least, (preset, water.mean())
        if preset == "fig7":
            corners = np.array([[0, 0, 0, 1], [size[0], 0, 0, 1], [0, size[1], 0, 1],
                                [*size, 0, 1]])
            clip = corners @ draw.view_matrix(camera, (width, height))
            assert (np.abs(clip[:, :2] / clip[:, 3:]) < 1).all()


def test_the_coping_deck_and_lawn_surround_the_pool(flat_pool):
    """dry_surfaces' level bands, by albedo, cover the rings around the W x L pool
    (the coping COPING_WIDTH wide at the lip's height, the deck DECK_WIDTH beyond it
    and the lawn out to DECK_REACH, at the deck's), without gaps or overlaps (their
    areas are the rings'), and the coping's inner and outer faces rise from the
    deck to the lip all round."""
    from caustics.scenes import pool_draw as draw
    from caustics.scenes import pool_scene

    g = pool_scene.read_pool(flat_pool).geometry
    dry = draw.dry_surfaces(g).reshape(-1, 3, 9).astype(np.float64)
    w, length = g.size

    def ring(a: float, b: float) -> float:
        return (w + 2 * b) * (length + 2 * b) - (w + 2 * a) * (length + 2 * a)

    area = 0.5 * np.linalg.norm(np.cross(dry[:, 1, :3] - dry[:, 0, :3],
                                         dry[:, 2, :3] - dry[:, 0, :3]), axis=1)
    up = dry[:, 0, 5] > 0.5
    lip = g.freeboard + draw.COPING_RISE
    outer = draw.COPING_WIDTH + draw.DECK_WIDTH
    for albedo, z, a, b in ((draw.COPING_ALBEDO, lip, 0.0, draw.COPING_WIDTH),
                            (draw.DECK_ALBEDO, g.freeboard, draw.COPING_WIDTH, outer),
                            (draw.LAWN_ALBEDO, g.freeboard, outer, draw.DECK_REACH)):
        mine = up & np.all(np.isclose(dry[:, :, 6:], albedo, atol=1e-6), axis=(1, 2))
        assert np.allclose(dry[mine][:, :, 2], z, atol=1e-6)
        assert area[mine].sum() == pytest.approx(ring(a, b), rel=1e-5)
    faces = ~up & np.all(np.isclose(dry[:, :, 6:], draw.COPING_ALBEDO, atol=1e-6), axis=(1, 2))
    perimeter = 2 * (w + length) + 2 * (w + 2 * draw.COPING_WIDTH + length
                                        + 2 * draw.COPING_WIDTH)
    assert area[faces].sum() == pytest.approx(perimeter * draw.COPING_RISE, rel=1e-5)
    # The inner face looks into the pool, the outer one away from it.
    centre = np.array([w / 2, length / 2])
    outward = np.einsum("ij,ij->i", dry[faces][:, 0, 3:5], dry[faces][:, 0, :2] - centre)
    inner = np.abs(dry[faces][:, 0, :2] - centre).max(-1) < max(w, length) / 2 + 1e-6
    assert (outward[inner] < 0).all() and (outward[~inner] > 0).all()


def regenerate() -> None:
    """Render the golden picture again and store it."""
    gl = create_context()
    with tempfile.TemporaryDirectory() as tmp:
        pool = make_test_pool(gl, Path(tmp), 0.008, rgb=True, frames=4)
        manifest = render_pool(gl, pool, Path(tmp) / "render", PoolRenderOptions(
            size=(96, 54), frames=[GOLDEN_FRAME], video=False))
        picture = frame_picture(Path(tmp) / "render", manifest)
        exr.write_exr(GOLDEN_PATH, {"Y": golden_plane(picture)})
    print(GOLDEN_PATH, math.fsum(picture.ravel()))


if __name__ == "__main__":
    regenerate()
