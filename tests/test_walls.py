"""The pool's side walls: energy, the box ray caster, flat water, corners, loop, files."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from PIL import Image

from caustics import cli, formats
from caustics.bake.run import bake
from caustics.core.shared import WALLS
from caustics.formats import pool as pool_format
from caustics.formats.bake import load_bake
from caustics.formats.pool import POOL
from caustics.io import exr
from caustics.light import optics
from caustics.light.optics import map_flux
from caustics.model.params import BakeParams
from caustics.model.reference_box import cast_walls
from caustics.pool.make import PoolOptions, lay_cells, make_pool
from caustics.tiling.variants import variant_set
from caustics.transport.walls import WallRenderer, pool_walls
from caustics.water.surface import SurfaceParams, TiledSurface
from caustics.water.waves import WaterParams

pytestmark = pytest.mark.slow

TILE_RES, TILE_PX, DEPTH = 16, 32, 0.75
QUICK = {"preview": False, "surface": False}


def params(sun: tuple[float, float] = (90.0, 0.0), rgb: bool = False, frames: int = 4,
           amplitude: float = 0.008, absorption: tuple[float, ...] = (0.0,),
           min_wavelength: float = 0.15) -> BakeParams:
    """A small bake with the paper's 17 tiles (walls do not depend on the variants)."""
    water = WaterParams(amplitude=amplitude, loop_seconds=frames / 16,
                        min_wavelength=min_wavelength, max_wavelength=0.6)
    surface = SurfaceParams(tile_size=1.0, tile_res=TILE_RES, kernel_half_width=4,
                            frames=frames, depth=DEPTH, water=water, corners="shared")
    return BakeParams(surface=surface, map_res=TILE_PX, rgb=rgb, absorption=absorption,
                      sun_elevation=sun[0], sun_azimuth=sun[1])


def pool_water(p: BakeParams, size: tuple[int, int]) -> TiledSurface:
    _, cells = lay_cells(PoolOptions(size=size), variant_set(p.surface.corners))
    return TiledSurface(p.rendered_surface, cells)


def walls_of(gl, p: BakeParams, size: tuple[int, int], water: dict) -> dict[str, np.ndarray]:
    width, height = size
    renderer = WallRenderer(gl, (height * TILE_RES, width * TILE_RES), 1.0 / TILE_RES,
                            TILE_PX // TILE_RES, reach=1.0)
    try:
        return renderer.render(water, p.optics())
    finally:
        renderer.release()


# --- energy ------------------------------------------------------------------------


@pytest.mark.parametrize("sun,rgb", [((90.0, 0.0), False), ((45.0, 135.0), False),
                                     ((45.0, 135.0), True), ((30.0, 10.0), False)])
def test_floor_and_walls_keep_all_the_light(gl, tmp_path, sun, rgb):
    """Per frame, floor + four walls = the light the placed maps carry (all of it
    that entered the water, as there is no absorption) to 1e-4: the closed pool
    loses nothing.  The walls must hold a real share, or the test proves little."""
    bake(gl, params(sun, rgb), tmp_path / "bake")
    manifest = make_pool(gl, load_bake(tmp_path / "bake"), tmp_path / "pool",
                         PoolOptions(size=(3, 2), seed=2, **QUICK))
    for record in manifest.files:
        walls = sum(record.flux_walls.values())
        assert walls > 5e-3 * record.flux_in, record
        assert record.flux_total + walls == pytest.approx(record.flux_in, rel=1e-4)
        assert abs(record.flux_lost) <= 1e-4 * record.flux_in, record
        for wall in WALLS:
            image = exr.read_exr(tmp_path / "pool" / record.wall(wall, "exr"))[0]
            planes = np.stack(list(image.values()), -1)
            assert map_flux(planes, 1 / TILE_PX) == pytest.approx(record.flux_walls[wall],
                                                                  rel=1e-5, abs=1e-9)


# --- the independent ray caster ------------------------------------------------------


def _blocks(image: np.ndarray, k: int) -> np.ndarray:
    rows, cols = (s // k * k for s in image.shape)
    return image[:rows, :cols].reshape(rows // k, k, cols // k, k).mean((1, 3))


def _relative_l1(a: dict, b: dict, k: int) -> float:
    return (sum(np.abs(_blocks(a[w], k) - _blocks(b[w], k)).sum() for w in WALLS)
            / sum(np.abs(_blocks(b[w], k)).sum() for w in WALLS))


@pytest.mark.parametrize("sun,rgb", [((45.0, 135.0), False), ((45.0, 135.0), True),
                                     ((60.0, 250.0), False), ((90.0, 0.0), False)])
def test_walls_agree_with_a_ray_caster_of_the_box(gl, sun, rgb):
    """GL walls against cast_walls (rays from 256 points per surface triangle, each
    refracted by its own interpolated normal and followed to the first face of the
    box), per channel, absorption included for RGB.

    Oblique sun: 8-pixel blocks agree to 2 % relative L1 (measured 0.6 to 0.8 %),
    which catches a wrong wall, a flipped or shifted axis, a wrong v scale, a
    missing cosine or attenuation; each wall's total to 1 % (measured <= 0.5 %).
    Overhead sun the wall light comes from near-vertical rays of the triangles
    touching the wall, whose crossing depth d_start / (d_start - d_end) the
    piecewise-linear model follows only at its vertices and edge midpoints: totals
    agree to 2.5 % (measured 1 %), the profile along the walls to 10 % (5.6 %) and
    8-pixel blocks to 15 % (10 %; 19 % before the midpoint split)."""
    p = params(sun, rgb, absorption=(1.0, 0.5, 0.2) if rgb else (0.0,))
    size = (3, 2)
    water = pool_water(p, size).frame(1)
    ours = walls_of(gl, p, size, water)
    light = p.optics()
    for c, (ior, absorption) in enumerate(zip(light.ior, light.absorption, strict=True)):
        ref = cast_walls(water["height"], water["grad_x"], water["grad_y"], size,
                         1 / TILE_PX, depth=DEPTH, ior=ior, sun=light.sun,
                         absorption=absorption, m=16)
        gl_c = {w: ours[w][..., c] if rgb else ours[w] for w in WALLS}
        lit = [w for w in WALLS if ref[w].sum() > 1e-3 * max(r.sum() for r in ref.values())]
        assert lit, "some wall must be lit"
        overhead = sun[0] == 90
        for w in WALLS:
            assert gl_c[w].sum() == pytest.approx(ref[w].sum(), rel=0.025 if overhead else 0.01,
                                                  abs=1e-9), w
        assert _relative_l1(gl_c, ref, 8) < (0.15 if overhead else 0.02)
        if overhead:
            along = {w: gl_c[w].mean(0, keepdims=True) for w in WALLS}
            assert _relative_l1(along, {w: ref[w].mean(0, keepdims=True) for w in WALLS},
                                1) < 0.10


# --- flat water, analytic ---------------------------------------------------------


def test_flat_water_lights_the_far_wall_and_shades_the_near_floor(gl, tmp_path):
    """Sun at 45 deg in the west, flat water: every ray bends to theta_t (Snell) and
    travels D tan(theta_t) east.  So the floor strip of that width along the west
    wall is dark and the rest gets T sin(e); the east wall is lit over its whole
    height D with T sin(e) tan(theta_t) (the beam's cosine on a vertical wall); the
    other walls get nothing.  Tolerances: 0.2 % of the irradiances and 1e-3 m of
    the widths, about a thirtieth of a pixel."""
    elevation = 45.0
    p = params((elevation, 270.0), amplitude=1e-9)  # flat to 1e-9 m
    bake(gl, p, tmp_path / "bake")
    manifest = make_pool(gl, load_bake(tmp_path / "bake"), tmp_path / "pool",
                         PoolOptions(size=(3, 2), frames=[0], **QUICK))
    e = math.radians(elevation)
    sin_t = math.cos(e) / optics.WATER_IOR
    tan_t = sin_t / math.sqrt(1 - sin_t**2)
    transmitted = float(optics.fresnel_transmittance(np.array(math.sin(e)), optics.WATER_IOR))
    floor_lit = transmitted * math.sin(e)
    record = manifest.files[0]
    floor = exr.read_exr(tmp_path / "pool" / record.floor_exr)[0]["Y"]
    columns = floor.mean(0)
    assert columns[-1] == pytest.approx(floor_lit, rel=2e-3)
    shade = float(np.sum(1 - columns / floor_lit)) / TILE_PX
    assert shade == pytest.approx(DEPTH * tan_t, abs=1e-3)
    walls = {w: exr.read_exr(tmp_path / "pool" / record.wall(w, "exr"))[0]["Y"]
             for w in WALLS}
    east = walls["east"]
    assert np.allclose(east[:-1], floor_lit * tan_t, rtol=2e-3)  # the last row is partial
    assert float(east.mean(1).sum() / (floor_lit * tan_t)) / TILE_PX == pytest.approx(
        DEPTH, abs=1e-3)
    for w in ("north", "south", "west"):
        assert walls[w].max() < 1e-5 * floor_lit, w


# --- corners and the loop -----------------------------------------------------------


def _corner_ends(series: list[dict]) -> dict[str, float]:
    """Mean irradiance (over depth and frames) of the two columns on each side of
    each vertical corner: "north>" is the north wall's right end, ">east" the east
    wall's left end, which meet at the north-east corner."""
    columns = {w: np.mean([s[w].mean(0) for s in series], 0) for w in WALLS}
    ends = {}
    for w, nxt in zip(WALLS, WALLS[1:] + WALLS[:1], strict=True):
        ends[f"{w}>"], ends[f">{nxt}"] = columns[w][-2:].mean(), columns[nxt][:2].mean()
    return ends


def test_walls_meet_at_corners_without_a_step_and_loop(gl):
    """Overhead sun, 16 frames of a 3x3 pool.  Each wall end next to a vertical
    corner matches the ray caster, which needs no sector rule because each of its
    rays simply meets the nearer wall, to 10 % (measured <= 5.5 %).  Averaged over
    the four corners, the ends on either side of a corner are within 15 % of the
    walls' middles (measured 4.5 %): a seam, a lost sector or light piled onto the
    corner would step there.  (Single corners differ by up to 2x on both sides in
    both implementations: that is the few waves near one corner, not a seam.)
    The loop closes on the walls: last -> first frame differs like consecutive
    frames do (within their range), and less than frames two apart do (a loop
    that skipped or repeated a frame would not)."""
    frames = 32
    p = params(frames=frames)
    water = pool_water(p, (3, 3))
    series = [walls_of(gl, p, (3, 3), water.frame(f)) for f in range(frames)]
    refs = [cast_walls(*(water.frame(f)[q] for q in ("height", "grad_x", "grad_y")), (3, 3),
                       1 / TILE_PX, depth=DEPTH, sun=p.optics().sun, m=8)
            for f in range(0, frames, 2)]
    ours, exact = _corner_ends(series[::2]), _corner_ends(refs)
    for side, value in ours.items():
        assert value == pytest.approx(exact[side], rel=0.10), side
    middle = np.mean([np.mean([s[w].mean(0)[10:-10] for s in series[::2]]) for w in WALLS])
    for before in (True, False):
        mean = np.mean([v for k, v in ours.items() if k.endswith(">") == before])
        assert mean == pytest.approx(middle, rel=0.15), (before, mean, middle)
    stacked = [np.concatenate([s[w].ravel() for w in WALLS]) for s in series]
    steps = [np.abs(stacked[(f + 1) % frames] - stacked[f]).mean() for f in range(frames)]
    skips = [np.abs(stacked[(f + 2) % frames] - stacked[f]).mean() for f in range(frames)]
    assert min(steps[:-1]) <= steps[-1] <= max(steps[:-1]), steps
    assert steps[-1] < 0.8 * min(skips), (steps[-1], skips)


# --- layout and files -----------------------------------------------------------------


def test_walls_are_placed_and_oriented_as_stated():
    """Seen from inside, left to right: each wall's right end is the next wall's
    left end (clockwise from above), and the manifest's geometry says so."""
    floor_px = (3 * TILE_PX, 2 * TILE_PX)
    worlds = [w.world(1 / TILE_PX, floor_px, DEPTH) for w in pool_walls(floor_px)]
    assert worlds[0]["left"] == [0.0, 2.0, 0.0] and worlds[0]["right"] == [3.0, 2.0, 0.0]
    for here, there in zip(worlds, worlds[1:] + worlds[:1], strict=True):
        assert np.allclose(here["right"], there["left"])
        u = np.subtract(here["right"], here["left"]) / here["length_m"]
        assert np.allclose(u, here["u"])
        assert np.cross(here["u"], [0, 0, 1]) @ here["normal"] == pytest.approx(1.0)


def test_unfolded_box_puts_each_wall_at_its_floor_edge():
    floor = np.zeros((4, 6))
    rows = 3
    walls = {w: np.zeros((rows, 6 if w in ("north", "south") else 4)) for w in WALLS}
    for image in walls.values():
        image[-1] = 1.0           # the floor line (bottom row of each wall)
        image[:, 0] += 2.0        # the wall's left end seen from inside
    box = pool_format.unfolded_box(floor, walls)
    assert box.shape == (4 + 2 * rows, 6 + 2 * rows)
    core = slice(rows, rows + 4), slice(rows, rows + 6)
    assert np.all(box[core] == 0)
    assert np.all(box[rows - 1, rows + 1:rows + 6] == 1)      # north floor line touches floor
    assert np.all(box[rows + 1:rows + 4, rows + 6] == 1)      # east
    assert np.all(box[rows + 4, rows:rows + 5] == 1)          # south
    assert np.all(box[rows:rows + 3, rows - 1] == 1)          # west
    # Left ends: north's at the west, east's at the north, south's at the east, west's south.
    assert box[0, rows] == 2 and box[rows, -1] == 2 and box[-1, rows + 5] == 2 \
        and box[rows + 3, 0] == 2


def test_cli_walls_and_no_walls(gl, tmp_path):
    bake(gl, params(), tmp_path / "bake")
    out = tmp_path / "pool"
    assert cli.main(["pool", "--bake", str(tmp_path / "bake"), "--size", "3x2", "--out",
                     str(out), "--frames", "0-1", "--quiet"]) == 0
    manifest = formats.read_typed(out, POOL)
    assert manifest.walls.order == WALLS and manifest.box == "box.png"
    with Image.open(out / "box.png") as box:
        side = math.ceil(DEPTH * TILE_PX)
        assert box.size == (3 * TILE_PX + 2 * side, 2 * TILE_PX + 2 * side)
    assert manifest.walls.east.pixels == (2 * TILE_PX, math.ceil(DEPTH * TILE_PX))
    for record in manifest.files:
        for w in WALLS:
            assert (out / record.wall(w, "exr")).is_file()
            assert (out / record.wall(w, "png")).is_file()
    bare = tmp_path / "bare"
    assert cli.main(["pool", "--bake", str(tmp_path / "bake"), "--size", "3x2", "--out",
                     str(bare), "--frames", "0", "--no-walls", "--quiet"]) == 0
    manifest = formats.read_typed(bare, POOL)
    assert manifest.walls is None and manifest.box is None
    assert not list(bare.glob("wall_*")) and not (bare / "box.png").exists()
    record = manifest.files[0]
    assert record.flux_walls is None and record.flux_lost > 0


def test_options_refuse_a_non_boolean_walls():
    with pytest.raises(Exception, match="walls"):
        PoolOptions(walls="yes")
    assert replace(PoolOptions(), walls=False).needs_water()  # the surface export still does


def test_freeboard_shades_the_water_by_its_height(gl, tmp_path):
    """Walls F above the water, sun at 45 deg in the west, flat water: the water
    within F / tan(e) of the west wall is in their shade, so the dark floor strip
    widens by that much (to 1e-3 m), the east wall is lit as before, and floor +
    walls still equal the light that entered (the maps' light less the blocked)."""
    elevation, freeboard = 45.0, 0.2
    p = params((elevation, 270.0), amplitude=1e-9)
    bake(gl, p, tmp_path / "bake")
    source = load_bake(tmp_path / "bake")
    e = math.radians(elevation)
    sin_t = math.cos(e) / optics.WATER_IOR
    strip = DEPTH * sin_t / math.sqrt(1 - sin_t**2)
    widths = {}
    for f in (0.0, freeboard):
        manifest = make_pool(gl, source, tmp_path / f"pool{f}",
                             PoolOptions(size=(3, 2), frames=[0], freeboard=f, **QUICK))
        record = manifest.files[0]
        floor = exr.read_exr(tmp_path / f"pool{f}" / record.floor_exr)[0]["Y"]
        columns = floor.mean(0)
        widths[f] = float(np.sum(1 - columns / columns[-1])) / TILE_PX
        walls = sum(record.flux_walls.values())
        assert record.flux_total + walls == pytest.approx(record.flux_in, rel=1e-4)
        assert (record.flux_blocked > 0) == (f > 0)
        east = exr.read_exr(tmp_path / f"pool{f}" / record.wall("east", "exr"))[0]["Y"]
        assert east[:-1].mean() == pytest.approx(
            columns[-1] * strip / DEPTH, rel=2e-3)
    assert widths[0.0] == pytest.approx(strip, abs=1e-3)
    assert widths[freeboard] == pytest.approx(strip + freeboard / math.tan(e), abs=1e-3)


def test_an_overhead_sun_clears_any_freeboard(gl, tmp_path):
    """Sunlight straight down passes every wall, however high: a freeboard blocks
    nothing and the floor and walls are those of a pool without one."""
    bake(gl, params(), tmp_path / "bake")
    source = load_bake(tmp_path / "bake")
    records = {}
    for f in (0.0, 0.2):
        manifest = make_pool(gl, source, tmp_path / f"pool{f}",
                             PoolOptions(size=(3, 2), frames=[1], freeboard=f, **QUICK))
        records[f] = manifest.files[0]
    assert records[0.2].flux_blocked == 0.0
    assert records[0.2].flux_total == pytest.approx(records[0.0].flux_total, rel=1e-7)
    for wall in WALLS:
        assert records[0.2].flux_walls[wall] == pytest.approx(
            records[0.0].flux_walls[wall], rel=1e-6)
