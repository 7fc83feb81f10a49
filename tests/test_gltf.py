"""``caustics export gltf``: a pool frame as pool.glb, read back with trimesh (another
library than the pygltflib that wrote it), checked by the Khronos glTF-Validator, and
imported by Blender's glTF importer and rendered under a viewer's light (bpy; both
skipped where they are not installed, but not in CI)."""

from __future__ import annotations

import json
import math
import os
import struct
import subprocess
import sys
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pygltflib
import pytest
import trimesh
from PIL import Image
from pygltflib.validator import validate

from caustics import cli, formats
from caustics.bake.run import bake
from caustics.core.errors import CausticsError
from caustics.core.shared import WALLS
from caustics.exports import gltf
from caustics.formats import gltf as gltf_format
from caustics.formats import pool as pool_format
from caustics.formats.bake import load_bake
from caustics.formats.gltf import GLTF
from caustics.formats.pool import POOL
from caustics.io import exr, tone
from caustics.model.params import DEFAULT_ABSORPTION
from caustics.pool.make import PoolOptions, make_pool
from caustics.scenes.albedo import pool_tiles

from .test_blender import blur, correlation, needs_bpy
from .test_pool import small_params

DEPTH = 0.74   # m: not a whole number of 1/32 m pixels, so a wall's last row is partial
SIZE = (3, 2)  # tiles of 1 m
FLOAT32 = 1e-5  # m: positions are float32, whose rounding at a few metres is ~2e-7 m
# A viewer's neutral default light: a uniform grey sky and one white sun 60 degrees
# high, which show a white diffuse floor at 0.3 + 0.8 sin 60 = 0.99, as bright as
# white paper gets unclipped.
VIEWER_SKY = 0.3              # the world's radiance
VIEWER_SUN = 0.8 * math.pi    # W/m^2, Blender's sun strength
VIEWER_SUN_ELEVATION = 60.0   # degrees
# The Khronos glTF-Validator, npm's build, installed into the venv by scripts/test.sh;
# skipped where it is missing, but never in CI.
VALIDATOR = Path(sys.prefix) / "gltf-validator" / "node_modules" / "gltf-validator"
needs_validator = pytest.mark.skipif(not VALIDATOR.is_dir() and not os.environ.get("CI"),
                                     reason="the Khronos glTF validator is not installed "
                                            "(scripts/test.sh installs it)")


def world(points: np.ndarray) -> np.ndarray:
    """glTF points (y up) back in the world frame (z up): the inverse of gltf.AXES."""
    return np.stack([points[:, 0], -points[:, 2], points[:, 1]], axis=-1)


@pytest.fixture(scope="module")
def pools(gl, tmp_path_factory) -> dict[str, Path]:
    """A small oblique-sun bake's pools: a full one, and one each without walls and
    without surface."""
    root = tmp_path_factory.mktemp("gltf")
    params = small_params(frames=3)
    params = replace(params, sun_elevation=50.0, sun_azimuth=120.0,
                     surface=replace(params.surface, corners="shared", depth=DEPTH))
    bake(gl, params, root / "bake")
    source = load_bake(root / "bake")
    made = {}
    for name, options in {"full": {}, "no-walls": {"walls": False},
                          "no-surface": {"surface": False}}.items():
        make_pool(gl, source, root / name, PoolOptions(size=SIZE, preview=False, **options))
        made[name] = root / name
    return made


@pytest.fixture(scope="module")
def exported(pools, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("export") / "gltf"
    gltf.export_gltf(pools["full"], out)
    return out


def pool_manifest(pool: Path) -> pool_format.PoolManifest:
    return formats.read_typed(pool, POOL)


def scene(folder: Path) -> trimesh.Scene:
    return trimesh.load(folder / gltf_format.GLB, process=False)  # keep vertices as stored


# --- geometry ------------------------------------------------------------------------


def test_the_six_meshes_fill_the_pool_box(pools, exported):
    """Named nodes and meshes, the vertex counts, and each mesh's world bounds equal to
    the pool's box (floor at -depth, walls from -depth to 0 on the four sides, water
    near 0) to FLOAT32 after undoing the axis change."""
    doc = pool_manifest(pools["full"])
    cols, rows = doc.surface_vertices
    loaded = scene(exported)
    assert sorted(loaded.graph.nodes_geometry) == sorted(gltf.NODES)
    counts = {name: len(loaded.geometry[name].vertices) for name in gltf.NODES}
    assert counts == {**{name: 4 for name in gltf.NODES[:-1]}, "water": cols * rows}
    w, length = doc.world_size
    expected = {"floor": [[0, 0, -DEPTH], [w, length, -DEPTH]],
                "wall_north": [[0, length, -DEPTH], [w, length, 0]],
                "wall_east": [[w, 0, -DEPTH], [w, length, 0]],
                "wall_south": [[0, 0, -DEPTH], [w, 0, 0]],
                "wall_west": [[0, 0, -DEPTH], [0, length, 0]]}
    for name, box in expected.items():
        points = world(loaded.geometry[name].vertices)
        np.testing.assert_allclose([points.min(0), points.max(0)], box, atol=FLOAT32,
                                   err_msg=name)
    water = world(loaded.geometry["water"].vertices)
    np.testing.assert_allclose([water.min(0)[:2], water.max(0)[:2]], [[0, 0], [w, length]],
                               atol=FLOAT32)
    assert 0 < np.abs(water[:, 2]).max() < 0.1  # waves, centimetres high


def test_faces_point_into_the_pool(exported):
    """Counter-clockwise winding agrees with the stored normals, and they point into the
    pool (up for the floor and the water, towards the middle for each wall)."""
    loaded = scene(exported)
    middle = np.array([SIZE[0] / 2, SIZE[1] / 2, -DEPTH / 2])
    for name in gltf.NODES:
        mesh = loaded.geometry[name]
        faces = world(mesh.face_normals)
        stored = world(mesh.vertex_normals[mesh.faces].mean(axis=1))
        assert (np.einsum("ij,ij->i", faces, stored) > 0.9).all(), name
        if name == "water" or name == "floor":
            assert (faces[:, 2] > 0.9).all(), name
        else:
            inward = middle - world(mesh.vertices).mean(axis=0)
            assert (faces @ inward > 0).all(), name


def test_texture_coordinates_put_each_image_where_the_pool_put_it(pools, exported):
    """glTF v runs down from the image's top-left: v = 0 is the floor image's north
    edge and a wall image's water line, and a wall's floor edge is at its partial
    last row (DEPTH of 24 rows of 1/32 m); u runs east on the floor and from the
    wall's left end as seen from inside (trimesh stores 1 - v)."""
    doc = pool_manifest(pools["full"])
    w, length = doc.world_size
    loaded = scene(exported)
    floor = loaded.geometry["floor"]
    points, uv = world(floor.vertices), floor.visual.uv
    np.testing.assert_allclose(uv[:, 0], points[:, 0] / w, atol=1e-6)
    np.testing.assert_allclose(1 - uv[:, 1], (length - points[:, 1]) / length, atol=1e-6)
    for name in WALLS:
        wall, entry = loaded.geometry[f"wall_{name}"], doc.walls.entry(name)
        points, uv = world(wall.vertices), wall.visual.uv
        along = np.linalg.norm(points[:, :2] - entry.left[:2], axis=1)
        np.testing.assert_allclose(uv[:, 0], along / entry.length_m, atol=1e-6)
        image_depth = entry.pixels[1] * doc.pixel_size
        assert image_depth > DEPTH
        np.testing.assert_allclose(1 - uv[:, 1], -points[:, 2] / image_depth, atol=1e-6)


def test_the_water_is_the_height_and_normal_maps(pools, exported):
    """Water vertex (i, j) sits at the pool's height map sample [i, j] of frame 0 and
    carries its normal, both equal in float32 (the export copies, never resamples)."""
    doc = pool_manifest(pools["full"])
    surface = pool_format.read_surface(pools["full"], doc, doc.files[0])
    height = surface["height"]
    water = scene(exported).geometry["water"]
    points = world(water.vertices).astype(np.float32)
    np.testing.assert_array_equal(points[:, 2], height.ravel())
    rows, cols = height.shape
    np.testing.assert_allclose(points[:cols, 0], np.linspace(0, SIZE[0], cols), atol=FLOAT32)
    np.testing.assert_allclose(points[::cols, 1], np.linspace(SIZE[1], 0, rows), atol=FLOAT32)
    np.testing.assert_array_equal(world(water.vertex_normals).astype(np.float32),
                                  surface["normal"].reshape(-1, 3))


def test_another_frame_has_its_own_water_and_caustics(pools, tmp_path):
    doc = pool_manifest(pools["full"])
    record = doc.files[1]
    gltf.export_gltf(pools["full"], tmp_path / "g", frame=1)
    loaded = scene(tmp_path / "g")
    height = pool_format.read_surface(pools["full"], doc, record)["height"]
    first = pool_format.read_surface(pools["full"], doc, doc.files[0])
    assert np.abs(height - first["height"]).max() > 1e-4  # the frames differ
    np.testing.assert_array_equal(loaded.geometry["water"].vertices[:, 1], height.ravel())
    floor = np.asarray(loaded.geometry["floor"].visual.material.baseColorTexture)
    assert_levels_close(floor, baked_reference(pools["full"], record, "floor",
                                               pool_tiles(*SIZE, round(1 / doc.pixel_size))))


# --- materials and images ------------------------------------------------------------


def srgb8(linear: np.ndarray) -> np.ndarray:
    """An independent 8-bit sRGB encoding (IEC 61966-2-1) of linear values in [0, 1]."""
    v = np.clip(linear.astype(np.float64), 0, 1)
    encoded = np.where(v <= 0.0031308, 12.92 * v, 1.055 * v ** (1 / 2.4) - 0.055)
    return np.rint(encoded * 255).astype(np.uint8)


def pbr_neutral(rgb: np.ndarray) -> np.ndarray:
    """Khronos PBR Neutral of linear ``rgb`` (..., 3), as the Khronos reference GLSL
    writes it (start of compression 0.8 - 0.04, desaturation 0.15)."""
    start, desaturation = 0.8 - 0.04, 0.15
    low = rgb.min(axis=-1, keepdims=True)
    color = rgb - np.where(low < 0.08, low - 6.25 * low * low, 0.04)
    peak = color.max(axis=-1, keepdims=True)
    d = 1 - start
    new_peak = 1 - d * d / (peak + d - start)
    with np.errstate(divide="ignore", invalid="ignore"):
        scaled = color * new_peak / peak
    g = 1 - 1 / (desaturation * (peak - new_peak) + 1)
    return np.where(peak < start, color, scaled * (1 - g) + new_peak * g)


def baked_reference(pool: Path, record: pool_format.PoolFiles, surface: str,
                    albedo: np.ndarray) -> np.ndarray:
    """What a base colour texel must be: a diffuse tile of ``albedo`` (on the light's
    grid) lit by the surface's irradiance E (its EXR), exposed so that a white one
    facing the sun (E = 1, radiance 1/pi) is 1, i.e. albedo x E; PBR Neutral; sRGB."""
    doc = pool_manifest(pool)
    light = pool_format.read_floor(pool, doc, record) if surface == "floor" else \
        pool_format.read_walls(pool, doc, record)[surface.removeprefix("wall_")]
    return srgb8(pbr_neutral(albedo.astype(np.float64) * light))


def assert_levels_close(got: np.ndarray, expected: np.ndarray, name: str = "") -> None:
    """Equal to one 8-bit level (float32 against float64 rounding at a level's edge),
    and exactly equal almost everywhere."""
    assert got.shape == expected.shape, name
    diff = np.abs(got.astype(int) - expected)
    assert diff.max() <= 1 and (diff > 0).mean() < 0.01, (name, diff.max(), (diff > 0).mean())


def test_the_base_colour_is_the_tiles_lit_by_the_caustics(pools, exported):
    """Each box material's base colour is its pool tiles (on the caustic image's grid)
    lit by its caustic EXR, exposed and tone-mapped as a scene render is: against an
    independent PBR Neutral and sRGB encoding, to one level.  Nothing is emitted, and
    the extras name the EXR and the exposure."""
    doc = pool_manifest(pools["full"])
    record, p = doc.files[0], doc.pixel_size
    glb = pygltflib.GLTF2.load(exported / gltf_format.GLB)
    loaded = scene(exported)
    for name in gltf.NODES[:-1]:
        material = next(m for m in glb.materials if m.name == name)
        assert material.emissiveTexture is None and material.emissiveFactor == [0, 0, 0]
        assert material.pbrMetallicRoughness.metallicFactor == 0
        extras = material.extras["caustics"]
        assert extras["exr"] == pool_format.picture(doc, record, name)[1]
        assert extras["exposure"] == math.pi
        if name == "floor":
            rect = doc.world_size
        else:
            wall = doc.walls.entry(name.removeprefix("wall_"))
            rect = (wall.length_m, wall.pixels[1] * p)
        base = np.asarray(loaded.geometry[name].visual.material.baseColorTexture)
        assert_levels_close(base, baked_reference(pools["full"], record, name,
                                                  pool_tiles(*rect, round(1 / p))), name)
    floor = np.asarray(loaded.geometry["floor"].visual.material.baseColorTexture)
    assert floor.std() > 20 and floor.max() < 255  # the caustics, rolled off below white


def test_a_floor_beyond_the_side_limit_is_baked_from_a_mip_level(pools, tmp_path,
                                                                 monkeypatch):
    """With a 48-pixel limit the 96 x 64 floor's light comes from its first MIP level
    (48 x 32, 2x2 means) and the tiles are drawn at 16 pixels a metre: a 48 x 32
    base colour, the reference's at that level."""
    monkeypatch.setattr(gltf, "ALBEDO_MAX_SIDE", 48)
    gltf.export_gltf(pools["full"], tmp_path / "g")
    doc = pool_manifest(pools["full"])
    light = pool_format.read_floor(pools["full"], doc, doc.files[0]).astype(np.float64)
    level = light.reshape(32, 2, 48, 2, -1).mean(axis=(1, 3))
    floor = np.asarray(scene(tmp_path / "g").geometry["floor"].visual.material
                       .baseColorTexture)
    expected = srgb8(pbr_neutral(pool_tiles(*SIZE, 16).astype(np.float64) * level))
    assert_levels_close(floor, expected)


def srgb_decode(v: np.ndarray) -> np.ndarray:
    """The sRGB decoding (IEC 61966-2-1) of values in [0, 1]."""
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


def test_the_water_is_clear_with_the_bakes_ior(pools, exported):
    glb = pygltflib.GLTF2.load(exported / gltf_format.GLB)
    water = next(m for m in glb.materials if m.name == "water")
    ior = pool_manifest(pools["full"]).bake.bake_params().viewing_ior
    assert water.extensions["KHR_materials_transmission"] == {"transmissionFactor": 1.0}
    assert water.extensions["KHR_materials_ior"] == {"ior": ior}
    assert water.extensions["KHR_materials_volume"]["thicknessFactor"] == DEPTH
    assert sorted(glb.extensionsUsed) == sorted(water.extensions)
    assert not water.doubleSided  # the volume lies behind the front (upper) face
    assert not glb.extensionsRequired  # viewers without them still open the file


def test_the_waters_volume_absorbs_as_the_render_does(pools):
    """The view's Beer-Lambert absorption (1/m per channel, the one rule renders share:
    the bake's, or the default clear-pool water when it had none) becomes the
    volume's attenuation: exp(-absorption * depth) passes the pool's depth."""
    pool = gltf.read_pool(pools["full"], 0)
    assert pool.absorption == DEFAULT_ABSORPTION  # this bake absorbs nothing
    absorbing = replace(pool, absorption=(0.5, 0.1, 0.0))
    volumes = [gltf_format.document([gltf.water_mesh(p, gltf.water_material(p))], {})
               .materials[0].extensions["KHR_materials_volume"] for p in (pool, absorbing)]
    for volume, absorption in zip(volumes, (DEFAULT_ABSORPTION, (0.5, 0.1, 0.0)), strict=True):
        assert volume["attenuationDistance"] == DEPTH
        np.testing.assert_allclose(volume["attenuationColor"],
                                   np.exp(-np.array(absorption) * DEPTH), rtol=1e-12)


def test_an_albedo_image_is_laid_over_the_floor_and_repeated_on_the_walls(pools, tmp_path):
    """--albedo IMAGE on the caustics' grid (32 px/m): the floor's base colour is that
    image lit by the floor's light, and each wall's the image at the floor's scale
    from its top-left (a wall of 0.75 m of image rows has 24 of them, the 3 m walls
    96 columns, the 2 m ones 64) lit by the wall's light."""
    image = np.random.default_rng(1).integers(0, 256, (64, 96, 3), dtype=np.uint8)
    Image.fromarray(image).save(tmp_path / "albedo.png")
    gltf.export_gltf(pools["full"], tmp_path / "g", albedo=tmp_path / "albedo.png")
    loaded = scene(tmp_path / "g")
    record = pool_manifest(pools["full"]).files[0]
    linear = srgb_decode(image / 255.0)
    for name, columns in {"floor": 96, "wall_north": 96, "wall_east": 64, "wall_south": 96,
                          "wall_west": 64}.items():
        base = np.asarray(loaded.geometry[name].visual.material.baseColorTexture)
        albedo = linear if name == "floor" else linear[:24, :columns]
        assert_levels_close(base, baked_reference(pools["full"], record, name, albedo), name)


def test_a_coarse_albedo_image_keeps_the_caustics_sharp(pools, tmp_path):
    """An albedo image of 30 x 40 pixels over the 3 x 2 m floor, coarser than its 96 x 64
    caustic pixels: the base colour stays on the caustics' grid, and of one colour
    it is the floor's light pixel for pixel."""
    Image.new("RGB", (30, 40), (200, 200, 200)).save(tmp_path / "albedo.png")
    gltf.export_gltf(pools["full"], tmp_path / "g", albedo=tmp_path / "albedo.png")
    base = np.asarray(scene(tmp_path / "g").geometry["floor"].visual.material
                      .baseColorTexture)
    record = pool_manifest(pools["full"]).files[0]
    grey = np.full((64, 96, 3), srgb_decode(200 / 255))
    assert_levels_close(base, baked_reference(pools["full"], record, "floor", grey))


# --- the file ------------------------------------------------------------------------


def test_the_file_is_well_formed_and_deterministic(pools, exported, tmp_path):
    """pygltflib's validator passes; every POSITION accessor has min/max equal to its
    data; buffer views are 4-byte aligned and inside the one buffer, whose length
    is the binary chunk's; the GLB header's length is the file's; indices address
    existing vertices; the same pool gives the same bytes."""
    data = (exported / gltf_format.GLB).read_bytes()
    magic, version, length = struct.unpack_from("<4sII", data)
    assert (magic, version, length) == (b"glTF", 2, len(data))
    glb = pygltflib.GLTF2.load_from_bytes(data)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "provisional function"
        assert validate(glb) == []
    blob = glb.binary_blob()
    assert glb.buffers[0].byteLength == len(blob) and len(blob) % 4 == 0
    for view in glb.bufferViews:
        assert view.byteOffset % 4 == 0 and view.byteOffset + view.byteLength <= len(blob)

    def array(index: int) -> np.ndarray:
        a = glb.accessors[index]
        view = glb.bufferViews[a.bufferView]
        dtype, width = ((np.float32, {"VEC3": 3, "VEC2": 2}[a.type])
                        if a.componentType == pygltflib.FLOAT else (np.uint32, 1))
        assert a.count * width * 4 == view.byteLength
        return np.frombuffer(blob, dtype, a.count * width, view.byteOffset).reshape(a.count, -1)

    for mesh in glb.meshes:
        (primitive,) = mesh.primitives
        position = glb.accessors[primitive.attributes.POSITION]
        points = array(primitive.attributes.POSITION)
        assert position.min == points.min(0).tolist() and position.max == points.max(0).tolist()
        assert array(primitive.indices).max() < len(points)
    gltf.export_gltf(pools["full"], tmp_path / "again")
    assert (tmp_path / "again" / gltf_format.GLB).read_bytes() == data


@needs_validator
def test_the_khronos_validator_finds_no_error_or_warning(exported):
    """The Khronos glTF-Validator (the npm build, run by node) reports no error and no
    warning; its infos only say that the images' sides are not powers of two."""
    script = ("const v = require(process.argv[1]); const fs = require('fs');"
              "v.validateBytes(new Uint8Array(fs.readFileSync(process.argv[2])))"
              ".then(r => console.log(JSON.stringify(r.issues)));")
    done = subprocess.run(["node", "-e", script, str(VALIDATOR), str(exported / gltf_format.GLB)],
                          capture_output=True, text=True, timeout=60, check=True)
    issues = json.loads(done.stdout)
    assert (issues["numErrors"], issues["numWarnings"]) == (0, 0), issues["messages"]
    assert {m["code"] for m in issues["messages"]} <= {"IMAGE_NPOT_DIMENSIONS"}


def test_the_manifest_says_what_is_inside(pools, exported):
    doc = formats.read_typed(exported, GLTF)
    assert doc.frame == 0 and doc.files.glb == gltf_format.GLB
    cols, rows = pool_manifest(pools["full"]).surface_vertices
    assert doc.nodes["water"] == gltf_format.NodeSize(cols * rows, 2 * (cols - 1) * (rows - 1))
    assert {p.name for p in exported.iterdir()} == {gltf_format.GLB, formats.MANIFEST,
                                                    formats.MARKER}


# --- in a viewer: Blender's glTF importer --------------------------------------------


@pytest.fixture(scope="module")
def viewer(pools, exported, tmp_path_factory) -> dict[str, np.ndarray]:
    """pool.glb imported by Blender's own glTF importer, its floor rendered with Cycles
    from straight above (orthographic, one pixel per floor pixel: 96 x 64, 16
    samples) through the Standard view transform (clipped at 1, as three.js shows
    by default), under a viewer's neutral light (:data:`VIEWER_SKY`,
    :data:`VIEWER_SUN`) and with no light at all: linear RGB (rows, cols, 3) by
    "lit" and "dark".  The walls and the water are left out: their shade and
    refraction are not the floor material's."""
    from caustics.exports.blender import load_bpy, native_output_silenced

    bpy = load_bpy()
    folder = tmp_path_factory.mktemp("viewer")
    with native_output_silenced():
        bpy.ops.wm.read_factory_settings(use_empty=True)
        assert bpy.ops.import_scene.gltf(filepath=str(exported / gltf_format.GLB)) == \
            {"FINISHED"}
    for obj in [o for o in bpy.data.objects if o.name != "floor"]:
        bpy.data.objects.remove(obj)
    scene = bpy.context.scene
    width, length = SIZE
    camera = bpy.data.objects.new("top", bpy.data.cameras.new("top"))
    camera.data.type, camera.data.ortho_scale = "ORTHO", width
    camera.location = (width / 2, length / 2, 3.0)   # looking down, north up
    sun = bpy.data.objects.new("sun", bpy.data.lights.new("sun", "SUN"))
    sun.data.angle = 0.0
    sun.rotation_euler = (math.radians(90 - VIEWER_SUN_ELEVATION), 0, 0)  # in the south
    for obj in (camera, sun):
        scene.collection.objects.link(obj)
    scene.camera = camera
    scene.world = bpy.data.worlds.new("grey")
    background = scene.world.node_tree.nodes["Background"]
    scene.render.engine = "CYCLES"
    scene.render.resolution_x, scene.render.resolution_y = 96, 64
    scene.cycles.samples, scene.cycles.use_denoising, scene.cycles.seed = 16, False, 1
    scene.view_settings.view_transform = "Standard"
    scene.render.image_settings.file_format = "OPEN_EXR"
    pictures = {}
    for name, (sky, strength) in {"lit": (VIEWER_SKY, VIEWER_SUN), "dark": (0, 0)}.items():
        background.inputs["Color"].default_value = (sky, sky, sky, 1)
        sun.data.energy = strength
        scene.render.filepath = str(folder / f"{name}.exr")
        with native_output_silenced():
            bpy.ops.render.render(write_still=True)
        planes, _ = exr.read_exr(scene.render.filepath)
        pictures[name] = np.stack([planes[c] for c in "RGB"], axis=-1)
    return pictures


@pytest.mark.slow
@needs_bpy
def test_in_a_viewer_the_caustics_modulate_the_floor_and_do_not_wash_it_out(pools, viewer):
    """Under a viewer's neutral light at most 0.5 % of the floor's pixels clip (0 %
    measured; the emissive textures of format version 1 clipped 46 %); the caustic
    pattern keeps its contrast: the displayed luminance's standard deviation is at
    least 0.12 (0.18 measured, 0.105 for the emissive export), and after a 1-pixel
    blur it correlates with the pool's floor.0000.png at 0.9 or more (0.97
    measured: the pattern is the frame's, in place).  Without light the floor is
    black: nothing glows on its own."""
    lit = viewer["lit"]
    assert np.isfinite(lit).all()
    assert (lit >= 1).any(axis=-1).mean() <= 0.005
    shown = tone.srgb_oetf(np.clip(lit, 0, 1)) @ np.array([0.2126, 0.7152, 0.0722])
    assert shown.std() >= 0.12
    record = pool_manifest(pools["full"]).files[0]
    with Image.open(pools["full"] / record.floor_png) as picture:
        png = np.asarray(picture.convert("L"), np.float64) / 255
    assert correlation(blur(shown), blur(png)) >= 0.9
    assert viewer["dark"].max() < 0.01


# --- bad input -----------------------------------------------------------------------


@pytest.mark.parametrize("case,message", [
    ("bake", "is not a caustics-pool"), ("missing", "not found"),
    ("no-walls", "made with --no-walls: make it again without --no-walls"),
    ("no-surface", "made with --no-surface: make it again without --no-surface"),
    ("frame", "--frame 5 is not in pool"), ("albedo", "albedo image"),
    ("out is the pool", "is the input folder")])
def test_bad_input_is_one_line_and_keeps_the_export(pools, exported, tmp_path, capsys, case,
                                                    message):
    """Exit 2, one line naming the problem, and an earlier export in --out untouched."""
    out = tmp_path / "gltf"
    out.mkdir()
    for path in exported.iterdir():
        (out / path.name).write_bytes(path.read_bytes())
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    (tmp_path / "albedo.png").write_text("not an image")
    pool = {"bake": pools["full"].parent / "bake", "missing": tmp_path / "nowhere",
            "no-walls": pools["no-walls"], "no-surface": pools["no-surface"]}.get(
                case, pools["full"])
    args = ["export", "gltf", "--pool", str(pool), "--quiet",
            "--out", str(pools["full"] if case == "out is the pool" else out)]
    args += {"frame": ["--frame", "5"], "albedo": ["--albedo", str(tmp_path / "albedo.png")]
             }.get(case, [])
    assert cli.main(args) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("caustics export gltf: error: ") and "\n" not in err, err
    assert message in err, err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_a_failed_run_keeps_the_earlier_export(pools, exported, tmp_path, monkeypatch):
    """The folder is built beside --out and switched in whole: a run that fails while
    writing leaves the earlier export as it was, and no staging folder."""
    out = tmp_path / "gltf"
    gltf.export_gltf(pools["full"], out)
    before = {p.name: p.read_bytes() for p in out.iterdir()}

    def fail(folder: Path, kind: object, manifest: object) -> Path:
        raise OSError("disk on fire")

    monkeypatch.setattr(formats, "write_typed", fail)
    with pytest.raises(OSError):
        gltf.export_gltf(pools["full"], out, frame=1)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["gltf"]  # nor its lock file


def test_a_surface_beyond_the_vertex_limit_is_refused(pools, tmp_path, monkeypatch):
    cols, rows = pool_manifest(pools["full"]).surface_vertices
    monkeypatch.setattr(gltf, "MAX_WATER_VERTICES", cols * rows - 1)
    with pytest.raises(CausticsError, match=f"has {cols}x{rows} vertices, more than the "
                                            f"{cols * rows - 1} a glTF export takes"):
        gltf.export_gltf(pools["full"], tmp_path / "g")
    assert not (tmp_path / "g").exists()


def test_the_command_writes_the_export(pools, tmp_path, capsys):
    out = tmp_path / "gltf"
    assert cli.main(["export", "gltf", "--pool", str(pools["full"]), "--out", str(out),
                     "--frame", "1"]) == 0
    err = capsys.readouterr().err
    assert f"wrote {out / gltf_format.GLB}" in err
    assert formats.read_typed(out, GLTF).frame == 1
    assert set(scene(out).geometry) == set(gltf.NODES)
