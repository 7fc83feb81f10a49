"""``caustics export blender``: a pool's loop as pool.blend, opened and rendered with bpy
(Blender 5 as a Python module, the extra caustics[blender]).

The pool is the shared 32-frame small bake's (frames 0 and 16 both exist), 3x2 m.
The tests that need bpy are skipped where it is not installed; CI installs it
(docs/testing.md)."""

from __future__ import annotations

import contextlib
import importlib.util
import math
import os
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from caustics import cli, formats
from caustics.core.shared import WALLS
from caustics.formats import blender as blender_format
from caustics.formats import pool as pool_format
from caustics.formats.bake import load_bake
from caustics.formats.blender import BLENDER
from caustics.formats.pool import POOL
from caustics.io import exr, tone
from caustics.light import optics
from caustics.pool.make import PoolOptions, make_pool

from .test_pool import small_params

SIZE = (3, 2)        # tiles of 1 m: a floor of 96 x 64 pixels
OBJECTS = {"floor", *(f"wall_{w}" for w in WALLS), "coping", "deck", "lawn", "water", "camera",
           "sun"}
# Skipped without bpy, but never in CI (scripts/test.sh installs it): there a missing
# bpy fails the tests.
needs_bpy = pytest.mark.skipif(importlib.util.find_spec("bpy") is None
                               and not os.environ.get("CI"),
                               reason="bpy is not installed (pip install 'caustics[blender]')")


@pytest.fixture(scope="module")
def pool(gl, shared_bake, tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("blender-pool") / "pool"
    make_pool(gl, load_bake(shared_bake(small_params())), folder,
              PoolOptions(size=SIZE, preview=False))
    return folder


@pytest.fixture(scope="module")
def exported(pool, tmp_path_factory) -> Path:
    """The export, made by the command line as a user would."""
    out = tmp_path_factory.mktemp("blender-out") / "blender"
    assert cli.main(["export", "blender", "--pool", str(pool), "--out", str(out),
                     "--quiet"]) == 0
    return out


@pytest.fixture(scope="module")
def bpy():
    from caustics.exports.blender import load_bpy

    return load_bpy()


def open_blend(bpy, folder: Path):
    """The scene of ``folder``'s pool.blend, opened."""
    from caustics.exports.blender import native_output_silenced

    with native_output_silenced():
        bpy.ops.wm.open_mainfile(filepath=str(folder / blender_format.BLEND))
    return bpy.data.scenes[formats.read_typed(folder, BLENDER).scene]


# --- without bpy, and bad input --------------------------------------------------------


def test_without_bpy_the_command_says_how_to_install_it(monkeypatch, capsys, tmp_path):
    monkeypatch.setitem(sys.modules, "bpy", None)  # `import bpy` now fails as if absent
    assert cli.main(["export", "blender", "--pool", str(tmp_path), "--out",
                     str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.strip().splitlines() == ["caustics export blender: error: bpy is not "
                                        "installed: pip install 'caustics[blender]'"]
    assert not (tmp_path / "out").exists()


@pytest.mark.subprocess
def test_caustics_imports_no_bpy():
    """The command line, with every command, and the export's own modules load no bpy."""
    code = ("import sys; from caustics import cli; cli.build_parser(); "
            "import caustics.exports.blender, caustics.formats.blender; "
            "assert 'bpy' not in sys.modules, 'bpy was imported'")
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


@pytest.mark.slow
@needs_bpy
def test_bad_pool_folders_are_refused_in_one_line(gl, pool, shared_bake, capsys, tmp_path):
    """A missing folder, a bake instead of a pool, a pool with only some frames of its
    loop, and an --out inside the pool: exit 2, one line, nothing written."""
    part = tmp_path / "part"
    make_pool(gl, load_bake(shared_bake(small_params())), part,
              PoolOptions(size=(1, 1), preview=False, frames=[0, 1]))
    cases = {tmp_path / "missing": "not found",
             shared_bake(small_params()): "is not a caustics-pool",
             part: "lacks frame 2 of its 32-frame loop"}
    for folder, words in cases.items():
        assert cli.main(["export", "blender", "--pool", str(folder), "--out",
                         str(tmp_path / "out")]) == 2, folder
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and words in err[0], err
    assert cli.main(["export", "blender", "--pool", str(pool), "--out",
                     str(pool / "blender")]) == 2
    assert "is inside the input folder" in capsys.readouterr().err
    assert not (tmp_path / "out").exists() and not (pool / "blender").exists()


# --- the scene ------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.subprocess
@needs_bpy
def test_the_blend_is_a_main_file_that_opens_without_a_warning(exported):
    """The reported warning: every open of pool.blend said "Library file, loading empty
    scene", as bpy.data.libraries.write makes a library.  Saved as a main file, a fresh
    Blender opens it on the pool's scene, and says nothing of it."""
    code = ("import bpy, sys; bpy.ops.wm.open_mainfile(filepath=sys.argv[1]); "
            "print('scene:', bpy.context.scene.name, len(bpy.data.scenes))")
    done = subprocess.run([sys.executable, "-c", code, str(exported / blender_format.BLEND)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    out = done.stdout + done.stderr
    assert "Library file" not in out and "loading empty scene" not in out, out
    assert f"scene: {formats.read_typed(exported, BLENDER).scene} 1" in done.stdout


@pytest.mark.slow
@needs_bpy
def test_the_blend_holds_the_pool_scene(bpy, pool, exported):
    """The objects, Figure 7's camera, a sun along the bake's sun, the loop as the frame
    range, and every image a file of the export named by a path relative to the .blend."""
    manifest = formats.read_typed(exported, BLENDER)
    scene = open_blend(bpy, exported)
    assert {o.name for o in scene.objects} == OBJECTS == set(manifest.objects)
    assert scene.camera.name == "camera"
    np.testing.assert_allclose(scene.camera.location, manifest.camera.eye, atol=1e-6)
    sun = scene.objects["sun"]
    assert sun.data.type == "SUN" and sun.data.energy == pytest.approx(manifest.sun_strength)
    params = formats.read_typed(pool, POOL).bake.bake_params()
    along = -np.array(sun.matrix_world.to_3x3().col[2])  # a sun shines along its -z
    np.testing.assert_allclose(along, optics.sun_direction(params.sun_elevation,
                                                           params.sun_azimuth), atol=1e-6)
    assert (scene.frame_start, scene.frame_end) == (0, 31) and manifest.loop_frames == 32
    assert scene.render.fps / scene.render.fps_base == pytest.approx(16.0)
    sun.data.energy = 2 * math.pi   # the caustics' emission follows the sun's strength
    scene.frame_set(0)
    for name in blender_format.SURFACES:
        shader = scene.objects[name].active_material.node_tree.nodes["Principled BSDF"]
        assert shader.inputs["Emission Strength"].default_value == pytest.approx(2.0), name
    images = list(bpy.data.images)
    assert len(images) == 1 + 5 + 5 + 1   # normals, 5 caustic and 5 albedo images, heights
    for image in images:
        assert image.filepath.startswith("//"), image.filepath
        assert (exported / image.filepath[2:]).is_file(), image.filepath


@pytest.mark.slow
@needs_bpy
def test_a_freeboard_raises_the_deck_and_the_walls_go_on_to_it(bpy, gl, shared_bake, tmp_path):
    """With --freeboard 0.3 the deck lies 0.3 m above the water, the coping's lip
    above it and the lawn out to the render's reach, and each wall has a second, dry
    face from the water line up to it; an --albedo image becomes the tiles' colour."""
    from caustics.exports.blender import export_blender
    from caustics.scenes.pool_draw import COPING_RISE, DECK_REACH

    make_pool(gl, load_bake(shared_bake(small_params())), tmp_path / "pool",
              PoolOptions(size=(1, 1), preview=False, freeboard=0.3))
    Image.new("RGB", (4, 4), (255, 0, 0)).save(tmp_path / "red.png")
    manifest = export_blender(tmp_path / "pool", tmp_path / "blender", tmp_path / "red.png")
    scene = bpy.data.scenes[manifest.scene]
    assert manifest.albedo_source == str(tmp_path / "red.png")
    with Image.open(tmp_path / "blender" / manifest.albedo["floor"]) as floor:
        assert (np.asarray(floor.convert("RGB")) == (255, 0, 0)).all()

    def corners(name: str) -> np.ndarray:
        return np.array([v.co for v in scene.objects[name].data.vertices])

    np.testing.assert_allclose(corners("deck")[:, 2], 0.3, atol=1e-6)
    lawn = corners("lawn")
    np.testing.assert_allclose(lawn[:, 2], 0.3, atol=1e-6)
    np.testing.assert_allclose([lawn[:, :2].min(0), lawn[:, :2].max(0)],
                               [[-DECK_REACH] * 2, [1 + DECK_REACH] * 2], atol=1e-4)
    assert corners("coping")[:, 2].max() == pytest.approx(0.3 + COPING_RISE)
    for wall in WALLS:
        mesh = scene.objects[f"wall_{wall}"].data
        assert [mesh.materials[p.material_index].name for p in mesh.polygons] == \
            [f"wall_{wall}", "dry tiles"]
        assert corners(f"wall_{wall}")[:, 2].max() == pytest.approx(0.3)
    assert len(scene.objects["floor"].data.materials) == 1


@pytest.mark.slow
@needs_bpy
def test_the_water_takes_the_pools_heights_and_loops(bpy, pool, exported):
    """At frames 0 and 16 each water vertex stands at the pool's height EXR's sample
    (to float32 rounding of centimetres), and frame 32 is frame 0 again."""
    manifest = formats.read_typed(pool, POOL)
    scene = open_blend(bpy, exported)
    width, length = manifest.world_size
    heights = {}
    for frame in (0, 16, 32):
        scene.frame_set(frame)
        water = scene.objects["water"].evaluated_get(bpy.context.evaluated_depsgraph_get())
        mesh = water.to_mesh()
        points = np.empty(3 * len(mesh.vertices), np.float32)
        mesh.vertices.foreach_get("co", points)
        water.to_mesh_clear()
        points = points.reshape(-1, 3)
        heights[frame] = points[:, 2]
        np.testing.assert_allclose([points[:, :2].min(0), points[:, :2].max(0)],
                                   [[0, 0], [width, length]], atol=1e-6)
    for frame in (0, 16):
        expected = pool_format.read_surface(pool, manifest, manifest.frame(frame))["height"]
        np.testing.assert_allclose(heights[frame], expected.ravel(), atol=1e-7)
    assert np.abs(heights[16] - heights[0]).max() > 0.01   # m: the waves move
    np.testing.assert_array_equal(heights[32], heights[0])


@pytest.mark.slow
@needs_bpy
def test_the_scene_renders_as_shipped(bpy, exported, tmp_path):
    """Its own camera, through the water (64 x 36, 4 samples): a finite picture, the
    pool lit, the water's refraction and the sky's reflection included."""
    from caustics.exports.blender import native_output_silenced

    scene = open_blend(bpy, exported)
    scene.render.resolution_x, scene.render.resolution_y = 64, 36
    scene.cycles.samples = 4
    scene.render.image_settings.file_format = "OPEN_EXR"
    scene.render.filepath = str(tmp_path / "view.exr")
    with native_output_silenced():
        bpy.ops.render.render(write_still=True, scene=scene.name)
    planes, _ = exr.read_exr(tmp_path / "view.exr")
    picture = np.stack([planes[c] for c in "RGB"], axis=-1)
    assert np.isfinite(picture).all() and np.median(picture) > 0.05


def blur(image: np.ndarray, sigma: float = 1.0) -> np.ndarray:
    """A Gaussian blur of ``sigma`` pixels (edges extended), in numpy."""
    reach = math.ceil(3 * sigma)
    kernel = np.exp(-0.5 * (np.arange(-reach, reach + 1) / sigma) ** 2)
    kernel /= kernel.sum()
    padded = np.pad(image, reach, mode="edge")
    rows = sum(k * padded[i:i + image.shape[0]] for i, k in enumerate(kernel))
    return sum(k * rows[:, i:i + image.shape[1]] for i, k in enumerate(kernel))


def floor_png_irradiance(pool: Path, frame: int) -> np.ndarray:
    """floor.FFFF.png undone into irradiance: sRGB decoded, then the inverse of the
    tone curve of caustics.io.tone, over the pool's exposure."""
    manifest = formats.read_typed(pool, POOL)
    with Image.open(pool / pool_format.floor_name(frame, "png")) as picture:
        t = np.asarray(picture.convert("L"), np.float64) / 255
    t = np.where(t <= 0.04045, t / 12.92, ((t + 0.055) / 1.055) ** 2.4)
    return tone.neutral_grey_inverse(np.minimum(t, 1 - 1e-6)) / manifest.exposure


def correlation(a: np.ndarray, b: np.ndarray) -> float:
    a, b = a - a.mean(), b - b.mean()
    return float((a * b).sum() / math.sqrt((a * a).sum() * (b * b).sum()))


@contextlib.contextmanager
def moved_aside(folder: Path) -> Iterator[Path]:
    """``folder`` renamed to a hidden name beside it while the body runs (yielded), and
    back at its own name however the body ends."""
    hidden = folder.rename(folder.with_name(f".{folder.name}.hidden"))
    try:
        yield hidden
    finally:
        hidden.rename(folder)


@pytest.mark.parametrize("ending", ["returns", "fails", "is interrupted"])
def test_a_folder_moved_aside_comes_back_however_the_body_ends(tmp_path, ending):
    folder = tmp_path / "export"
    folder.mkdir()
    (folder / "pool.blend").write_bytes(b"blend")
    raised = {"returns": None, "fails": AssertionError, "is interrupted": KeyboardInterrupt}
    with contextlib.suppress(AssertionError, KeyboardInterrupt), moved_aside(folder) as hidden:
        assert not folder.exists() and (hidden / "pool.blend").is_file()
        if raised[ending]:
            raise raised[ending]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["export"]
    assert (folder / "pool.blend").read_bytes() == b"blend"


@pytest.fixture(scope="module")
def renders(bpy, pool, exported, tmp_path_factory) -> dict[int, np.ndarray]:
    """The export moved elsewhere, then frames 0 and 16 rendered with Cycles from
    straight above, orthographic, one pixel per floor pixel (96 x 64, 16 samples), the
    water hidden from the camera so that each pixel sees its own point of the floor.
    While they render the export itself is moved aside (the images must come from
    the moved copy), and put back however the renders end, for the tests after."""
    moved = tmp_path_factory.mktemp("moved") / "elsewhere"
    shutil.copytree(exported, moved)
    with moved_aside(exported):
        return _render_from_above(bpy, pool, moved)


def _render_from_above(bpy, pool: Path, moved: Path) -> dict[int, np.ndarray]:
    from caustics.exports.blender import native_output_silenced

    scene = open_blend(bpy, moved)
    for image in bpy.data.images:
        assert Path(bpy.path.abspath(image.filepath)).resolve().is_relative_to(moved.resolve())
    width, length = formats.read_typed(pool, POOL).world_size
    data = bpy.data.cameras.new("top")
    data.type, data.ortho_scale = "ORTHO", width
    top = bpy.data.objects.new("top", data)
    top.location = (width / 2, length / 2, 3.0)   # looking down, north up
    scene.collection.objects.link(top)
    scene.camera = top
    scene.objects["water"].visible_camera = False
    scene.render.resolution_x, scene.render.resolution_y = 96, 64
    scene.cycles.samples, scene.cycles.use_denoising = 16, False
    scene.cycles.seed = 1
    scene.render.image_settings.file_format = "OPEN_EXR"
    pictures = {}
    for frame in (0, 16):
        scene.frame_set(frame)
        scene.render.filepath = str(moved.parent / f"top.{frame}.exr")
        with native_output_silenced():
            bpy.ops.render.render(write_still=True, scene=scene.name)
        planes, _ = exr.read_exr(scene.render.filepath)
        pictures[frame] = planes["G"]
    return pictures


@pytest.mark.slow
@needs_bpy
def test_the_floors_light_follows_its_caustic_images(pool, renders):
    """After a 1-pixel blur, frame 0's render correlates with floor.0000.png (undone into
    irradiance) at 0.8 or more; frame 16's render differs from it, and follows
    floor.0016.png far better than floor.0000.png."""
    floor0, floor16 = (blur(floor_png_irradiance(pool, f)) for f in (0, 16))
    first, later = blur(renders[0]), blur(renders[16])
    assert correlation(first, floor0) >= 0.8
    assert np.abs(renders[16] - renders[0]).mean() > 0.2 * renders[0].mean()
    assert correlation(later, floor16) >= 0.8 > correlation(later, floor0) + 0.3


@pytest.mark.slow
@needs_bpy
def test_the_tiles_are_lit_as_diffuse_tiles_under_the_caustic_light(pool, renders):
    """The floor's radiance is its albedo x E x sun / pi: with the sun's strength pi,
    the render over albedo x E is 1 (median over the floor, within 15 %: the sky's light
    and the grout lines add a little, the render's noise averages out)."""
    from caustics.scenes.albedo import TILE_ALBEDO

    manifest = formats.read_typed(pool, POOL)
    irradiance = pool_format.read_floor(pool, manifest, manifest.frame(0))[..., 0]
    ratio = renders[0] / (TILE_ALBEDO[1] * irradiance + 1e-6)
    lit = irradiance > 0.5
    assert np.median(ratio[lit]) == pytest.approx(1.0, rel=0.15)


# --- the add-on --------------------------------------------------------------------------


@pytest.mark.slow
@needs_bpy
def test_the_addon_imports_a_pool_into_the_open_file(bpy, pool, tmp_path):
    """File > Import > Caustics pool folder: the operator runs the same export into an
    export folder and adds its scene to the open file; a bad folder is reported."""
    from caustics.exports import blender_addon

    bpy.ops.wm.read_factory_settings(use_empty=True)
    blender_addon.register()
    try:
        assert bpy.ops.import_scene.caustics_pool(directory=str(pool),
                                                  out=str(tmp_path / "b")) == {"FINISHED"}
        manifest = formats.read_typed(tmp_path / "b", BLENDER)
        assert {o.name for o in bpy.data.scenes[manifest.scene].objects} == OBJECTS
        for image in bpy.data.images:   # the open file reads the export folder's images
            assert Path(image.filepath).is_relative_to(tmp_path / "b"), image.filepath
            assert Path(image.filepath).is_file()
        with pytest.raises(RuntimeError, match="not found"):
            bpy.ops.import_scene.caustics_pool(directory=str(tmp_path / "missing"))
    finally:
        blender_addon.unregister()
