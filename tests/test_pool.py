"""The pool: compositing baked maps along a tiling, its exports, and bad bakes."""

from __future__ import annotations

import errno
import json
import shutil
import signal
import struct
import subprocess
import sys
import threading
import time
import zlib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from benchmarks.fixtures import FRAMES, TILE_PX, TILE_RES, small_params
from caustics import cli, formats
from caustics.bake.run import bake
from caustics.core.errors import CausticsError, RunFailure
from caustics.core.frames import parse_frames
from caustics.formats import pool as pool_format
from caustics.formats.bake import BAKE, load_bake, map_name
from caustics.formats.pool import POOL
from caustics.io import atomic, exr, tone
from caustics.io.atomic import staging_path
from caustics.model.params import BakeParams
from caustics.model.reference import overlap_add
from caustics.pool.floor import MappedFloor
from caustics.pool.make import PoolOptions, chunks, lay_cells, lay_tiles, make_pool
from caustics.pool.pipeline import Lanes, Prefetch
from caustics.tiling import ammann as tiling
from caustics.tiling.variants import variant_set
from caustics.water.surface import SurfaceSynthesizer

pytestmark = pytest.mark.slow



@pytest.fixture(scope="module")
def baked(shared_bake) -> Path:
    return shared_bake(small_params())


@pytest.fixture(scope="module")
def pools(gl, baked, tmp_path_factory):
    """Pools made once for several tests: name -> (folder, manifest)."""
    root = tmp_path_factory.mktemp("pools")
    source = load_bake(baked)
    quick = {"preview": False, "surface": False, "walls": False}
    made = {}
    for name, options in {
        "composite": PoolOptions(size=(4, 3), seed=1, **quick),
        "direct": PoolOptions(size=(4, 3), seed=1, direct=True, **quick),
        "aperiodic": PoolOptions(size=(6, 6), **quick),
        "periodic": PoolOptions(size=(6, 6), periodic=True, **quick),
    }.items():
        made[name] = (root / name, make_pool(gl, source, root / name, options))
    return made


def floor(folder: Path, frame: int) -> np.ndarray:
    return exr.read_exr(folder / pool_format.floor_name(frame, "exr"))[0]["Y"].astype(np.float64)


def write_evidence(folder: Path, **images: np.ndarray) -> list[str]:
    """EXRs of the compared images, for a person to look at after a failure."""
    folder.mkdir(parents=True, exist_ok=True)
    return [str(exr.write_exr(folder / f"{name}.exr", {"Y": image.astype(np.float32)}))
            for name, image in images.items()]


def cpu_composite(source, tiles: np.ndarray, frame: int) -> tuple[np.ndarray, float]:
    """Independent numpy sum of the placed maps: (floor, light outside the floor)."""
    pad, used = 4 * TILE_PX, [int(t) for t in np.unique(tiles)]
    canvas = overlap_add(tiles, {t: source.read(t, frame) for t in used},
                         {t: source.records[t, frame].offset_px for t in used}, TILE_PX, pad)
    inner = canvas[pad:-pad, pad:-pad]
    p2 = source.params.pixel_size ** 2
    return inner, (canvas.sum() - inner.sum()) * p2


# --- correctness ------------------------------------------------------------------


def test_composite_equals_direct_render(pools, tmp_path):
    """Summing the oversized tile maps equals refracting the whole pool surface at
    once, on the same pixel grid (so the light thrown across borders is right).

    Both run the same float32 exact-coverage pass on the same tile-relative
    coordinates (the shaders keep positions as exact lattice pixels + small ray
    shifts), so only the order of the float32 additions differs: the bound is
    the issue's 1e-3 of the mean per pixel, and 1e-5 in L1.
    """
    (comp, _), (direct, _) = pools["composite"], pools["direct"]
    for frame in range(FRAMES):
        actual, expected = floor(comp, frame), floor(direct, frame)
        diff = np.abs(actual - expected)
        worst, l1 = diff.max() / expected.mean(), diff.sum() / expected.sum()
        if worst > 1e-3 or l1 > 1e-5:
            paths = write_evidence(tmp_path / f"frame{frame}", actual=actual,
                                   expected=expected, diff=diff)
            print("composite vs direct:", *paths)
        assert worst <= 1e-3 and l1 <= 1e-5, (frame, worst, l1)


def test_composite_sums_the_placed_maps_and_accounts_for_lost_light(pools, baked):
    """The GL sum equals an independent numpy placement of the maps, and the floor's
    light = light of the used maps - light outside the floor (the recorded loss)."""
    folder, manifest = pools["composite"]
    source, tiles = load_bake(baked), np.array(manifest.variants)
    p2 = source.params.pixel_size ** 2
    for record in manifest.files:
        frame = record.frame
        expected, outside = cpu_composite(source, tiles, frame)
        actual = floor(folder, frame)
        np.testing.assert_allclose(actual, expected, rtol=1e-5, atol=1e-6 * expected.max())
        used = sum(source.records[int(t), frame].flux for t in tiles.ravel())
        assert record.flux_in == pytest.approx(used, rel=1e-12)
        assert outside > 1e-3 * used, "the test pool must lose light over its edge"
        assert record.flux_lost == pytest.approx(outside, rel=1e-4)
        assert actual.sum() * p2 == pytest.approx(used - record.flux_lost, rel=1e-5)
        assert record.flux_total == pytest.approx(actual.sum() * p2, rel=1e-6)


def test_direct_loses_the_same_light(pools):
    """The direct render also crops at the floor's edge: same totals per frame."""
    comp, direct = pools["composite"][1].files, pools["direct"][1].files
    for a, b in zip(comp, direct, strict=True):
        assert b.flux_total == pytest.approx(a.flux_total, rel=1e-5)
        assert b.flux_lost == pytest.approx(a.flux_lost, rel=1e-3)


def border_statistics(folder: Path) -> tuple[list[float], list[float]]:
    """Per axis (x, y): mean |step| between the two pixels straddling internal tile
    borders / mean |step| between pixels inside tiles; and mean brightness of the
    pixel lines next to internal borders / the mean, away from the floor's edge."""
    images = [floor(folder, f) for f in range(FRAMES)]
    steps, brightness = [], []
    for axis in (0, 1):
        views = [im if axis == 0 else im.T for im in images]
        diffs = [np.abs(np.diff(v, axis=1)) for v in views]
        border = np.zeros(diffs[0].shape[1], bool)
        border[TILE_PX - 1:: TILE_PX] = True
        steps.append(np.mean([d[:, border] for d in diffs]) / np.mean([d[:, ~border]
                                                                       for d in diffs]))
        # The outer ring of tiles gets no light from beyond the pool; leave it out.
        inner = [v[TILE_PX:-TILE_PX, TILE_PX:-TILE_PX] for v in views]
        near = np.isin(np.arange(inner[0].shape[1]) % TILE_PX, (0, TILE_PX - 1))
        brightness.append(np.mean([v[:, near].mean() / v.mean() for v in inner]))
    return steps, brightness


def test_tile_borders_are_seamless(pools):
    """No step and no brightness change at tile borders.

    Bounds: every border of one edge colour carries the same noise strip and the
    Ammann set has only 6 colours, so border statistics sample few independent
    strips and scatter with the bake's noise seed (seeds 0-5 of this bake: step
    ratio 0.87 to 1.11, brightness 0.97 to 1.06); this bake gives 0.87 and 1.04
    (steps), 0.99 and 1.01 (brightness).  Seams go outside the bounds: maps
    flipped north-south give a step ratio of 1.26, every other tile one pixel
    east 1.34 (south 1.87), maps cropped to their tile (no light thrown onto
    the neighbours) brightness 0.77.
    """
    steps, brightness = border_statistics(pools["aperiodic"][0])
    assert all(0.8 <= s <= 1.15 for s in steps), steps
    assert all(0.93 <= b <= 1.07 for b in brightness), brightness


def test_aperiodic_pool_repeats_far_less_than_periodic(pools, capsys):
    aperiodic = pools["aperiodic"][1].repetition.value
    periodic = pools["periodic"][1].repetition.value
    assert periodic > 0.95, periodic          # one tile repeated: the floor repeats
    assert aperiodic < 0.5 * periodic, (aperiodic, periodic)


def test_sequence_loops_smoothly(pools):
    """Last frame -> first frame changes no more than any other consecutive pair."""
    folder = pools["aperiodic"][0]
    images = [floor(folder, f) for f in range(FRAMES)]
    steps = [np.abs(images[(f + 1) % FRAMES] - images[f]).mean() for f in range(FRAMES)]
    # This gives 1.05; frames two or more apart differ 1.23x to 1.56x more than
    # neighbours, so a loop that skips or repeats a frame fails.
    assert 0.85 * np.median(steps[:-1]) <= steps[-1] <= 1.15 * np.median(steps[:-1]), steps


def test_rgb_bake_composites_every_channel(gl, tmp_path):
    out = tmp_path / "bake"
    bake(gl, small_params(rgb=True, frames=4), out)
    source = load_bake(out)
    manifest = make_pool(gl, source, tmp_path / "pool", PoolOptions(size=(3, 2), frames=[1],
                                                                    preview=False))
    planes = exr.read_exr(tmp_path / "pool" / pool_format.floor_name(1, "exr"),
                          expect=("R", "G", "B"))[0]
    tiles = np.array(manifest.variants)
    for k, name in enumerate("RGB"):
        pad = 4 * TILE_PX
        canvas = np.zeros((2 * TILE_PX + 2 * pad, 3 * TILE_PX + 2 * pad))
        for (r, c), t in np.ndenumerate(tiles):
            image, record = source.read(int(t), 1)[..., k], source.records[int(t), 1]
            y, x = pad + r * TILE_PX + record.offset_px[1], pad + c * TILE_PX + record.offset_px[0]
            canvas[y: y + image.shape[0], x: x + image.shape[1]] += image
        np.testing.assert_allclose(planes[name], canvas[pad:-pad, pad:-pad], rtol=1e-5,
                                   atol=1e-6)
    assert not np.allclose(planes["R"], planes["B"], rtol=1e-3)


# --- the command and its exports ---------------------------------------------------


def test_cli_writes_floor_surface_preview_and_manifest(baked, tmp_path, capsys):
    out = tmp_path / "pool"
    assert cli.main(["pool", "--bake", str(baked), "--size", "3x2", "--out", str(out),
                     "--png-bits", "16", "--quiet"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert any(line.startswith("repetition ") for line in lines), lines
    manifest = formats.read_typed(out, POOL)  # every file it names checked
    assert manifest.frames == tuple(range(FRAMES)) and manifest.world_size == (3.0, 2.0)
    assert np.array(manifest.tiling).shape == (2, 3)
    assert tiling.mismatches(np.array(manifest.tiling)) == []
    variants = load_bake(baked).variants
    assert tuple(tuple(int(variants.tile_table[v]) for v in row) for row in manifest.variants) \
        == manifest.tiling, "each cell's variant is a variant of its Ammann tile"
    assert manifest.bake.params_hash == BakeParams.from_dict(manifest.bake.params).digest()
    for record in manifest.files:
        assert record.surface_height and record.wall("north", "exr") and record.wall("west", "png")
    # One exposure for the whole sequence, frame 0's: any frame's PNG is that frame
    # tone-mapped with it.
    assert manifest.exposure == pytest.approx(tone.auto_exposure(floor(out, 0)), rel=1e-6)
    last = manifest.files[-1]
    expected = tone.to_png_array(tone.tonemap(floor(out, last.frame), manifest.exposure), 16)
    with Image.open(out / last.floor_png) as image:
        assert image.size == (3 * TILE_PX, 2 * TILE_PX)
        np.testing.assert_array_equal(np.asarray(image).astype(np.uint16), expected)
    with Image.open(out / "floor_preview.gif") as gif:
        assert gif.n_frames == FRAMES and gif.info["loop"] == 0


def test_surface_export_is_the_pool_of_surface_tiles(gl, baked, tmp_path):
    source = load_bake(baked)
    manifest = make_pool(gl, source, tmp_path, PoolOptions(size=(3, 2), seed=4, frames=[2, 5],
                                                            preview=False))
    tiles, n = np.array(manifest.variants), TILE_RES
    synth = SurfaceSynthesizer(source.params.rendered_surface)
    for frame in (2, 5):
        names = pool_format.surface_names(frame)
        height = exr.read_exr(tmp_path / names["height"])[0]["height"]
        normal = exr.read_exr(tmp_path / names["normal"])[0]
        assert height.shape == (2 * n + 1, 3 * n + 1)
        for (r, c), t in np.ndenumerate(tiles):
            tile = synth.tile(int(t))
            np.testing.assert_array_equal(height[r * n: r * n + n + 1, c * n: c * n + n + 1],
                                          tile["height"][frame].astype(np.float32))
            nx = normal["X"][r * n: r * n + n + 1, c * n: c * n + n + 1]
            np.testing.assert_allclose(nx * np.sqrt(1 + tile["grad_x"][frame] ** 2
                                                    + tile["grad_y"][frame] ** 2),
                                       -tile["grad_x"][frame], atol=1e-6)
        length = np.sqrt(normal["X"] ** 2 + normal["Y"] ** 2 + normal["Z"] ** 2)
        np.testing.assert_allclose(length, 1.0, atol=1e-6)
    assert sorted(p.name for p in tmp_path.glob("floor.*.exr")) == [
        pool_format.floor_name(f, "exr") for f in (2, 5)]


def test_same_seed_gives_identical_bytes(gl, baked, tmp_path):
    source = load_bake(baked)
    runs = {}
    for name, seed in (("a", 7), ("b", 7), ("c", 8)):
        options = PoolOptions(size=(3, 3), seed=seed, frames=[0], preview=False, surface=False,
                              walls=False)
        runs[name] = make_pool(gl, source, tmp_path / name, options)
    same = [(tmp_path / name / pool_format.floor_name(0, "exr")).read_bytes() for name in "abc"]
    assert same[0] == same[1]
    assert runs["a"].tiling == runs["b"].tiling
    assert runs["a"].tiling != runs["c"].tiling and same[0] != same[2]


@pytest.mark.parametrize("text,frames", [("0", [0]), ("0-3", [0, 1, 2, 3]),
                                         ("0,4,6", [0, 4, 6]), ("5, 1-2", [1, 2, 5]),
                                         ("3-3,3", [3])])
def test_frame_selection(text, frames):
    assert parse_frames(text, FRAMES) == frames


@pytest.mark.parametrize("text,message", [(f"{FRAMES}", "out of range"),
                                          (f"2-{FRAMES + 5}", "out of range"),
                                          ("3-1", "backwards"), ("a", "malformed"),
                                          ("", "malformed"), ("-1", "malformed"),
                                          ("1,,2", "malformed")])
def test_bad_frame_selection(text, message):
    with pytest.raises(CausticsError, match=message):
        parse_frames(text, FRAMES)


# --- bad bakes ---------------------------------------------------------------------


def _manifest_edit(**changes):
    def edit(folder: Path) -> None:
        doc = json.loads((folder / "manifest.json").read_text())
        doc.update(changes)
        (folder / "manifest.json").write_text(json.dumps(doc))
    return edit


def _used_variant() -> int:
    """A tile variant the 4x3 pool of seed 0 uses (its north-west cell)."""
    _, cells = lay_cells(PoolOptions(size=(4, 3)), variant_set(small_params().surface.corners))
    return int(cells[0, 0])


def _rewrite_map(transform):
    """Replace a map of a tile the pool uses (4x3, seed 0, frame 0) with a transformed one."""
    def edit(folder: Path) -> None:
        name = map_name(_used_variant(), 0)
        planes, attrs = exr.read_exr(folder / name)
        channels, attributes = transform({"Y": planes["Y"]}, attrs)
        exr.write_exr(folder / name, channels, attributes=attributes)
    return edit


def _edit_record(folder: Path) -> None:
    """Move one used map by a pixel in the manifest only (its header keeps the truth)."""
    doc = json.loads((folder / "manifest.json").read_text())
    name = map_name(_used_variant(), 0)
    record = next(r for r in doc["maps"] if r["file"] == name)
    record["offset_px"][0] += 1
    (folder / "manifest.json").write_text(json.dumps(doc))


def _damage_pixels(ch, attrs):
    ch["Y"][3, 3] += 0.5   # a valid EXR whose pixels are not the ones baked
    return ch, attrs


BAD_BAKES = {
    "missing": (lambda folder: shutil.rmtree(folder), "not found"),
    "no manifest": (lambda folder: (folder / "manifest.json").unlink(), "no manifest.json"),
    "corrupt manifest": (lambda folder: (folder / "manifest.json").write_text("{\"fo"),
                         "corrupt"),
    "other tool": (_manifest_edit(kind="caustics-surface"), "not a caustics-bake"),
    "other version": (_manifest_edit(version=1), "version 1"),
    "previous format": (_manifest_edit(version=BAKE.version - 1),
                        f"format version {BAKE.version - 1}, but this caustics reads "
                        f"version {BAKE.version}"),
    "partial": (lambda folder: (folder / map_name(16, 3)).unlink(),
                "re-run caustics bake"),
    "other params": (_rewrite_map(lambda ch, a: (ch, {**a, "caustics:params": "0" * 16})),
                     "other parameters"),
    "other size": (_rewrite_map(lambda ch, a: ({"Y": ch["Y"][1:]}, a)), "manifest says"),
    "edited record": (_edit_record, "differs from the one in the map itself"),
    "damaged pixels": (_rewrite_map(_damage_pixels), "is damaged"),
}


@pytest.mark.parametrize("case", sorted(BAD_BAKES))
def test_bad_bake_is_one_clear_error_and_leaves_outputs_alone(baked, tmp_path, capsys, case):
    out = tmp_path / "pool"
    args = ["pool", "--size", "4x3", "--out", str(out), "--quiet", "--no-surface",
            "--preview", "none"]
    assert cli.main(args + ["--bake", str(baked), "--frames", "0,1"]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    broken = tmp_path / "bake"
    shutil.copytree(baked, broken)
    mutate, message = BAD_BAKES[case]
    mutate(broken)
    capsys.readouterr()
    assert cli.main(args + ["--bake", str(broken)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("caustics pool: error: ") and "\n" not in err, err
    assert message in err, err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_frames_out_of_range_through_the_cli(baked, tmp_path, capsys):
    out = tmp_path / "pool"
    assert cli.main(["pool", "--bake", str(baked), "--frames", f"0-{FRAMES}", "--out",
                     str(out), "--quiet"]) == 2
    assert f"the bake has {FRAMES} frames" in capsys.readouterr().err
    assert not out.exists()


# --- the corner problem ---------------------------------------------------------------


@pytest.fixture(scope="module")
def baked_shared(shared_bake) -> Path:
    params = small_params()
    return shared_bake(replace(params, surface=replace(params.surface, corners="shared")))


@pytest.mark.parametrize("seed", [0, 1])
def test_tile_variants_end_the_corner_lattice(gl, baked, baked_shared, tmp_path, seed):
    """With a corner block per vertex star, floor patches at tile corners and edge
    midpoints repeat no more than patches inside tiles (within 1.5x, the issue's
    bound); with the paper's one shared corner block the corners repeat (the measure
    is alive).  Repetition at a lag of one tile falls too."""
    options = PoolOptions(size=(16, 12), seed=seed, frames=[0, 8, 16], preview=False,
                          surface=False, walls=False)
    figures = {}
    for name, folder in (("star", baked), ("shared", baked_shared)):
        manifest = make_pool(gl, load_bake(folder), tmp_path / name, options)
        figures[name] = (manifest.corners.value, manifest.repetition.value)
    (star, star_rep), (shared, shared_rep) = figures["star"], figures["shared"]
    assert star["corners"] <= 1.5 * star["inside"], figures
    assert star["edges"] <= 1.5 * star["inside"], figures
    assert shared["corners"] > 3 * shared["inside"] and shared["corners"] > 0.5, figures
    assert star_rep < 0.5 * shared_rep, figures


def test_pools_of_one_seed_agree_where_they_overlap():
    """A seed is one infinite tiling: a 3x3 pool is the corner of a 30x20 one, and a
    pool can be laid anywhere in it (--origin), 10^6 tiles out included."""
    small = lay_tiles(PoolOptions(size=(3, 3), seed=4))
    np.testing.assert_array_equal(small, lay_tiles(PoolOptions(size=(30, 20), seed=4))[:3, :3])
    far = PoolOptions(size=(3, 2), seed=4, origin=(10**6, -10**6))
    np.testing.assert_array_equal(lay_tiles(far, margin=1),
                                  tiling.window(10**6 - 1, -10**6 - 1, 4, 5, 4))
    with pytest.raises(CausticsError, match="domain"):
        lay_tiles(PoolOptions(size=(3, 2), origin=(2**24, 0)))


# --- the pipeline: frames encoded on background threads while the next are drawn ------


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def _pipeline_threads() -> list[str]:
    return [t.name for t in threading.enumerate() if t.name.startswith("caustics-pool")]


def _leftovers(root: Path) -> list[str]:
    return [str(p) for p in root.rglob("*") if ".tmp-" in p.name or ".partial" in p.name]


def test_the_pipeline_writes_the_files_made_in_turn(gl, baked, tmp_path):
    """A floor of two chunks a frame (66 cells of 32 px; chunks are 64 cells), walls,
    surface, GIF and box: the pipeline's files and manifest are those of the same
    pool made in turn, and progress counts the frames in order."""
    assert len(chunks((2, 66), TILE_PX)) == 2
    source, options = load_bake(baked), PoolOptions(size=(66, 2), seed=3, frames=[5, 0, 6])
    made = {}
    for background in (True, False):
        steps: list[tuple] = []
        manifest = make_pool(gl, source, tmp_path / str(background), options,
                             lambda *step, seen=steps: seen.append(step),
                             background=background)
        made[background] = (manifest, _files(tmp_path / str(background)),
                            [step for step in steps if step[2] == "pool"])
    assert made[True][0].files == made[False][0].files
    assert made[True][1] == made[False][1]
    assert made[True][2] == made[False][2] == [(k, 3, "pool") for k in (1, 2, 3)]
    assert {"box.png", "floor_preview.gif", "wall_east.0006.png",
            "surface_normal.0005.exr"} <= set(made[True][1])
    assert _pipeline_threads() == []


def test_a_full_disk_in_a_background_write_is_one_line_and_keeps_the_old_pool(
        baked, tmp_path, monkeypatch, capsys):
    """ENOSPC while the walls lane writes a wall of frame 2 (frames 0 to 3): exit 1, the
    one line of a full disk naming that file, the old pool byte for byte, no staging
    folder or temporary file, no thread left."""
    out = tmp_path / "pool"
    pool = ["pool", "--bake", str(baked), "--size", "3x2", "--frames", "0-3", "--out",
            str(out), "--quiet"]
    assert cli.main(pool) == 0
    before = _files(out)
    capsys.readouterr()
    real_fsync = atomic._fsync

    def full(path: Path) -> None:
        if "wall_east.0002" in path.name:
            raise OSError(errno.ENOSPC, "No space left on device")
        real_fsync(path)

    monkeypatch.setattr(atomic, "_fsync", full)
    assert cli.main([*pool, "--seed", "9"]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith("caustics pool: error: disk full writing ") and \
        "wall_east.0002.exr" in err and err.endswith("free space or choose another --out")
    assert _files(out) == before and _leftovers(tmp_path) == []
    assert _pipeline_threads() == []


def test_ctrl_c_while_frames_are_written_stops_every_thread_and_keeps_the_old_pool(
        gl, baked, tmp_path, monkeypatch):
    """A KeyboardInterrupt on the drawing thread while earlier frames are still being
    written (each wall slowed down): it reaches the caller at once, the running writes
    stop at their next step and the queued ones are dropped, no thread is left, and
    the old pool is as it was."""
    source, out = load_bake(baked), tmp_path / "pool"
    options = PoolOptions(size=(3, 2), frames=[0, 1, 2, 3])
    make_pool(gl, source, out, options)
    before = _files(out)
    real_walls, real_window, windows = pool_format.write_walls, MappedFloor.window, []

    def slow_walls(*args, **kwargs):
        time.sleep(0.5)
        return real_walls(*args, **kwargs)

    def window(self, *args):
        windows.append(args)
        if len(windows) == 3:  # frame 2, while frames 0 and 1 wait for their walls
            raise KeyboardInterrupt
        return real_window(self, *args)

    monkeypatch.setattr(pool_format, "write_walls", slow_walls)
    monkeypatch.setattr(MappedFloor, "window", window)
    start = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        make_pool(gl, source, out, replace(options, seed=5))
    assert time.monotonic() - start < 10
    assert _files(out) == before and _leftovers(tmp_path) == []
    assert _pipeline_threads() == []


def test_ctrl_c_on_the_cli_stops_the_pipeline_promptly(baked, tmp_path):
    """A real SIGINT while ``caustics pool`` writes its frames: exit 130 within seconds,
    one line, no pool and no temporary file."""
    out = tmp_path / "pool"
    args = [sys.executable, "-m", "caustics", "pool", "--bake", str(baked), "--size", "6x4",
            "--out", str(out), "--quiet"]
    proc = subprocess.Popen(args, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    staging, deadline = staging_path(out), time.monotonic() + 120
    while not (staging / pool_format.floor_name(2, "png")).exists() and \
            proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    assert proc.poll() is None, "the pool finished before it could be interrupted"
    proc.send_signal(signal.SIGINT)
    sent = time.monotonic()
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, f"expected an interrupted pool, got {proc.returncode}: {err}"
    assert time.monotonic() - sent < 5, "Ctrl-C waited for the queued frames"
    assert "interrupted" in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists() and _leftovers(tmp_path) == []


def test_lanes_run_each_lane_in_order_beside_the_others():
    ran = []
    with Lanes({"a": 1, "b": 2}) as lanes:
        for k in range(6):
            for lane in "ab":
                lanes.put(lane, lambda lane=lane, k=k: ran.append(
                    (lane, k, threading.current_thread().name)))
    for lane in "ab":
        assert [k for name, k, _ in ran if name == lane] == list(range(6))
    assert len({thread for _, _, thread in ran}) == 2
    assert _pipeline_threads() == []


def test_a_failed_job_is_raised_again_with_its_type_and_nothing_after_it_runs():
    ran = []

    def fail() -> None:
        raise RunFailure("disk full writing x.exr: free space or choose another --out")

    with pytest.raises(RunFailure, match=r"^disk full writing x\.exr: free space"):
        with Lanes({"a": 2, "b": 1}) as lanes:
            lanes.put("a", fail)
            for k in range(5):
                lanes.put("a", lambda k=k: ran.append(k))
            lanes.close()
    assert ran == [] and _pipeline_threads() == []


def test_an_abort_stops_a_running_job_at_its_next_check_and_drops_the_queued():
    steps, started = [], threading.Event()
    lanes = Lanes({"a": 1})

    def job() -> None:
        started.set()
        for k in range(1000):
            lanes.check()
            steps.append(k)
            time.sleep(0.01)

    lanes.put("a", job)
    lanes.put("a", lambda: steps.append("queued"))
    assert started.wait(10)
    start = time.monotonic()
    lanes.abort()
    assert time.monotonic() - start < 1
    assert "queued" not in steps and len(steps) < 1000 and _pipeline_threads() == []


def test_a_job_waits_while_the_caller_goes_first():
    lanes, order = Lanes({"a": 1}), []
    with lanes.first():
        lanes.put("a", lambda: (lanes.check(), order.append("job")))
        time.sleep(0.2)
        order.append("caller")
    lanes.close()
    assert order == ["caller", "job"]


def test_prefetch_makes_each_frame_once_on_one_thread_ahead_of_its_use():
    calls, ahead = [], threading.Event()

    class Source:
        def frame(self, frame: int) -> int:
            calls.append((frame, threading.current_thread().name))
            if frame == 2:
                ahead.set()
            if frame == 7:
                raise CausticsError("frame 7 is broken")
            return 10 * frame

    with Prefetch(Source(), [3, 1, 2, 7]) as frames:
        assert [frames.frame(3), frames.frame(3), frames.frame(1)] == [30, 30, 10]
        assert ahead.wait(10), "frame 2 is made while frame 1 is used"
        assert frames.frame(2) == 20
        with pytest.raises(CausticsError, match="frame 7 is broken"):
            frames.frame(7)
    assert [frame for frame, _ in calls] == [3, 1, 2, 7]
    assert len({thread for _, thread in calls}) == 1
    assert calls[0][1] != threading.current_thread().name and _pipeline_threads() == []
    with Prefetch(Source(), [3, 1], background=False) as frames:
        assert frames.frame(1) == 10 and calls[-1][1] == threading.current_thread().name


def test_the_pool_pngs_use_the_chosen_zlib_level(gl, baked, tmp_path):
    """Floor, wall and box PNGs are deflated at PNG_LEVEL (the pixels do not depend on
    it): each file's IDAT data is what zlib gives at that level."""
    make_pool(gl, load_bake(baked), tmp_path, PoolOptions(size=(3, 2), frames=[1],
                                                           preview=False, surface=False))
    for name in ("floor.0001.png", "wall_north.0001.png", "box.png"):
        data = (tmp_path / name).read_bytes()
        idat, at = b"", 8
        while at < len(data):
            length, kind = struct.unpack(">I4s", data[at:at + 8])
            idat += data[at + 8:at + 8 + length] if kind == b"IDAT" else b""
            at += 12 + length
        raw = zlib.decompress(idat)
        assert zlib.compress(raw, pool_format.PNG_LEVEL) == idat, name
