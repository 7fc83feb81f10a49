"""``caustics export gltf``: a pool frame as pool.glb, read back with trimesh (another
library than the pygltflib that wrote it)."""

from __future__ import annotations

import struct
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
from caustics.model.params import DEFAULT_ABSORPTION
from caustics.pool.make import PoolOptions, make_pool
from caustics.scenes.albedo import pool_tiles

from .test_pool import small_params

DEPTH = 0.74   # m: not a whole number of 1/32 m pixels, so a wall's last row is partial
SIZE = (3, 2)  # tiles of 1 m
FLOAT32 = 1e-5  # m: positions are float32, whose rounding at a few metres is ~2e-7 m


def world(points: np.ndarray) -> np.ndarray:
    """glTF points (y up) back in the world frame (z up): the inverse of gltf.AXES."""
    return np.stack([points[:, 0], -points[:, 2], points[:, 1]], axis=-1)


@pytest.fixture(scope="module")
def pools(gl, tmp_path_factory) -> dict[str, Path]:
    """A small oblique-sun bake's pools: a full one, and one each without walls and
    without surface."""
    root = tmp_path_factory.mktemp("gltf")
    params = small_params(frames=2)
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
    return pool_format.read_pool_manifest(pool)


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
    emitted = np.asarray(loaded.geometry["floor"].visual.material.emissiveTexture)
    np.testing.assert_array_equal(emitted, np.asarray(Image.open(pools["full"]
                                                                 / record.floor_png)))


# --- materials and images ------------------------------------------------------------


def srgb8(linear: np.ndarray) -> np.ndarray:
    """An independent 8-bit sRGB encoding (IEC 61966-2-1) of linear values in [0, 1]."""
    v = np.clip(linear.astype(np.float64), 0, 1)
    encoded = np.where(v <= 0.0031308, 12.92 * v, 1.055 * v ** (1 / 2.4) - 0.055)
    return np.rint(encoded * 255).astype(np.uint8)


def test_the_images_are_the_pools_pictures_and_the_tiles(pools, exported):
    """Each box material emits its caustic PNG pixel for pixel (and byte for byte in
    the buffer), and its base colour is the pool tiles over the same rectangle,
    encoded as sRGB by an independent formula: equal pixel for pixel."""
    doc = pool_manifest(pools["full"])
    record, p = doc.files[0], doc.pixel_size
    loaded = scene(exported)
    glb = pygltflib.GLTF2.load(exported / gltf_format.GLB)
    stored = {bytes(glb.binary_blob()[v.byteOffset:v.byteOffset + v.byteLength])
              for v in (glb.bufferViews[i.bufferView] for i in glb.images)}
    for name in gltf.NODES[:-1]:
        material = loaded.geometry[name].visual.material
        source = pools["full"] / pool_format.picture(doc, record, name)[0]
        assert source.read_bytes() in stored, name
        np.testing.assert_array_equal(np.asarray(material.emissiveTexture),
                                      np.asarray(Image.open(source)), err_msg=name)
        assert list(material.emissiveFactor) == [1, 1, 1] and material.metallicFactor == 0
        if name == "floor":
            rect = doc.world_size
        else:
            wall = doc.walls.entry(name.removeprefix("wall_"))
            rect = (wall.length_m, wall.pixels[1] * p)
        reference = srgb8(pool_tiles(*rect, round(1 / p)))
        np.testing.assert_array_equal(np.asarray(material.baseColorTexture), reference,
                                      err_msg=name)


def test_the_tone_map_is_undone_by_the_extras(pools, exported):
    """The floor material's extras turn each emitted 8-bit texel back into irradiance:
    the pool's EXR value lies in the interval its texel's rounding (half a level)
    allows, for every unclipped pixel."""
    glb = pygltflib.GLTF2.load(exported / gltf_format.GLB)
    extras = next(m for m in glb.materials if m.name == "floor").extras["caustics"]
    doc = pool_manifest(pools["full"])
    record = doc.files[0]
    assert (extras["png"], extras["exr"]) == (record.floor_png, record.floor_exr)
    linear = pool_format.read_floor(pools["full"], doc, record)[..., 0].astype(np.float64)
    level = np.asarray(Image.open(pools["full"] / extras["png"]), np.float64)
    white = extras["white"]

    def decode(srgb: np.ndarray) -> np.ndarray:  # the extras' formula, as written there
        t = np.where(srgb <= 0.04045, srgb / 12.92, ((srgb + 0.055) / 1.055) ** 2.4)
        x = white**2 / 2 * ((t - 1) + np.sqrt((1 - t) ** 2 + 4 * t / white**2))
        return x / extras["exposure"]

    low, high = decode((level - 0.5) / 255), decode(np.minimum(level + 0.5, 255) / 255)
    unclipped = level < 255
    assert unclipped.mean() > 0.9 and linear.max() > 0
    inside = (linear >= low - 1e-6) & (linear <= high + 1e-6)
    assert inside[unclipped].all()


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
    """--albedo IMAGE: the floor shows that image pixel for pixel, and each wall the
    image at the floor's scale from its top-left: here 10 px/m across and 20 down,
    so a wall of 0.75 m of image rows has 15, the 3 m walls 30 columns, the 2 m ones 20."""
    image = np.random.default_rng(1).integers(0, 256, (40, 30, 3), dtype=np.uint8)
    Image.fromarray(image).save(tmp_path / "albedo.png")
    gltf.export_gltf(pools["full"], tmp_path / "g", albedo=tmp_path / "albedo.png")
    loaded = scene(tmp_path / "g")
    base = {name: np.asarray(loaded.geometry[name].visual.material.baseColorTexture)
            for name in gltf.NODES[:-1]}
    np.testing.assert_array_equal(base["floor"], image)
    for name, columns in {"north": 30, "east": 20, "south": 30, "west": 20}.items():
        np.testing.assert_array_equal(base[f"wall_{name}"], image[:15, :columns],
                                      err_msg=name)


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


def test_the_manifest_says_what_is_inside(pools, exported):
    doc = gltf_format.read_gltf_manifest(exported)
    assert doc.frame == 0 and doc.files.glb == gltf_format.GLB
    cols, rows = pool_manifest(pools["full"]).surface_vertices
    assert doc.nodes["water"] == gltf_format.NodeSize(cols * rows, 2 * (cols - 1) * (rows - 1))
    assert {p.name for p in exported.iterdir()} == {gltf_format.GLB, formats.MANIFEST,
                                                    formats.MARKER}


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

    def fail(folder: Path, body: dict) -> Path:
        raise OSError("disk on fire")

    monkeypatch.setattr(gltf_format, "write_gltf_manifest", fail)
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
    assert gltf_format.read_gltf_manifest(out).frame == 1
    assert set(scene(out).geometry) == set(gltf.NODES)
