"""The Blender scene of a pool (bpy): what :func:`caustics.exports.blender.export_blender`
writes into pool.blend, and what the add-on adds to the open file.

Imported only once ``bpy`` has loaded (:func:`caustics.exports.blender.load_bpy`).

World axes are Blender's own (z up, x east, y north, metres, still water at z = 0),
so the objects are placed as the pool's manifest places them, untransformed:

- ``floor`` and ``wall_north``, ``wall_east``, ``wall_south``, ``wall_west``: one
  quad each, faces into the pool, UVs over their caustic image (row 0 north, or at
  the water line).  Their material emits ``albedo x E x sun / pi`` (see
  :mod:`caustics.exports.blender`), E the frame's irradiance image, an image sequence
  that loops over the bake's frames (cyclic, one file per scene frame from 0).
- ``water``: a vertex per sample of the pool's surface grid, raised each frame by a
  Geometry Nodes modifier to the height image of the scene frame modulo the loop;
  a clear refractor of the bake's index whose shading normals are the pool's normal
  images, tinted by the view ray's Beer-Lambert loss over the depth.
- ``coping``, ``deck``, ``lawn``: the stone lip around the basin, the paving at the
  walls' top beyond it and the grass out towards the horizon (the walls go on above
  the water to them, in plain tiles, when the pool has a freeboard), as caustics
  render pool draws them.
- ``camera``: Figure 7's view (:func:`caustics.scenes.pool_scene.preset_camera`), and
  ``sun``: a sun lamp shining along the bake's sun direction.
"""

from __future__ import annotations

import math
from pathlib import Path

import bpy
import numpy as np
from mathutils import Vector

from caustics.core.shared import WALLS
from caustics.exports import gltf
from caustics.formats.blender import BlenderFrame, BlenderPool
from caustics.formats.schema import FileName
from caustics.scenes import pool_draw
from caustics.scenes.albedo import TILE_ALBEDO

SCENE = "Pool"
UV = "UVMap"
# W/m^2: a white diffuse tile under the overhead sun has radiance 1, as caustics render
# pool's exposure shows it, and the caustic emission's strength is 1.
SUN_STRENGTH = math.pi
SUN_ANGLE_DEG = 0.53      # the sun's disc, as seen from the Earth
SKY = (0.20, 0.30, 0.45)  # linear RGB radiance of a plain blue sky
RESOLUTION = (1280, 720)  # pixels: caustics render pool's 16:9 view, larger
SAMPLES = 128             # Cycles samples per pixel


def build_scene(pool: BlenderPool, folder: Path, first: BlenderFrame,
                albedo: dict[str, FileName]) -> bpy.types.Scene:
    """A new scene of ``pool`` whose images are ``folder``'s files: the sequences
    named like ``first``'s (frame 0), the tile colours ``albedo``."""
    scene = bpy.data.scenes.new(SCENE)
    loop = pool.manifest.loop_frames
    sun = _sun(scene, pool)
    dry = _plain("dry tiles", TILE_ALBEDO)
    for name, corners, v_bottom in _box(pool):
        light = first.floor if name == "floor" else first.walls[name.removeprefix("wall_")]
        material = _tile_material(name, _image(folder / albedo[name], "sRGB", sequence=False),
                                  _image(folder / light, "Linear Rec.709"), loop, sun.data)
        _link(scene, _face(name, corners, v_bottom, [material, dry], pool.manifest.freeboard))
    for name in pool.surroundings:
        _link(scene, _surrounding(pool, name))
    _link(scene, _water(pool, folder, first, loop))
    _camera(scene, pool)
    _settings(scene, pool)
    return scene


def _link(scene: bpy.types.Scene, obj: bpy.types.Object) -> bpy.types.Object:
    scene.collection.objects.link(obj)
    return obj


def _image(path: Path, colour: str, sequence: bool = True) -> bpy.types.Image:
    """An image file in colour space ``colour``; with ``sequence``, the first of the
    numbered files (name.0000.exr, name.0001.exr, ...) of an image sequence."""
    # Absolute: a saved file's relative paths are made from it, not from the cwd.
    image = bpy.data.images.load(str(Path(path).resolve()), check_existing=False)
    if sequence:
        image.source = "SEQUENCE"
    image.colorspace_settings.name = colour
    return image


def _loop(user: bpy.types.ImageUser, frames: int) -> None:
    """A sequence's user plays file 0 at scene frame 0 and repeats every ``frames``."""
    user.frame_duration = frames
    user.frame_start = 0
    user.frame_offset = -1       # Blender counts a sequence's first file as 1
    user.use_cyclic = True
    user.use_auto_refresh = True


def _nodes(material: bpy.types.Material) -> bpy.types.NodeTree:
    if material.node_tree is None:
        material.use_nodes = True
    return material.node_tree


def _texture(tree: bpy.types.NodeTree, image: bpy.types.Image, loop: int | None
             ) -> bpy.types.Node:
    """An image texture node on the UV map, a looping sequence when ``loop`` is given."""
    node = tree.nodes.new("ShaderNodeTexImage")
    node.image = image
    node.extension = "EXTEND"
    if loop is not None:
        _loop(node.image_user, loop)
    return node


def _tile_material(name: str, albedo: bpy.types.Image, caustic: bpy.types.Image, loop: int,
                   sun: bpy.types.Light) -> bpy.types.Material:
    """Tiles of colour ``albedo`` that emit what the caustic irradiance lights on them."""
    material = bpy.data.materials.new(name)
    tree = _nodes(material)
    shader = tree.nodes["Principled BSDF"]
    colour = _texture(tree, albedo, None)
    light = _texture(tree, caustic, loop)
    lit = tree.nodes.new("ShaderNodeVectorMath")
    lit.operation = "MULTIPLY"
    tree.links.new(colour.outputs["Color"], lit.inputs[0])
    tree.links.new(light.outputs["Color"], lit.inputs[1])
    tree.links.new(colour.outputs["Color"], shader.inputs["Base Color"])
    tree.links.new(lit.outputs["Vector"], shader.inputs["Emission Color"])
    shader.inputs["Roughness"].default_value = gltf.TILE_ROUGHNESS
    # Radiance of a diffuse tile under irradiance E suns: albedo x E x sun / pi.
    driver = shader.inputs["Emission Strength"].driver_add("default_value").driver
    driver.type = "SCRIPTED"
    energy = driver.variables.new()
    energy.name = "energy"
    energy.targets[0].id_type = "LIGHT"
    energy.targets[0].id = sun
    energy.targets[0].data_path = "energy"
    driver.expression = "energy / pi"   # a simple expression: no Python needed to run it
    return material


def _box(pool: BlenderPool) -> list[tuple[str, np.ndarray, float]]:
    """Each box face's name, corners (top-left, top-right, bottom-right, bottom-left
    seen from inside the pool) and the image's bottom edge (v from the top)."""
    width, length = pool.size
    d = pool.depth
    faces = [("floor", np.array([[0, length, -d], [width, length, -d], [width, 0, -d],
                                 [0, 0, -d]], float), 1.0)]
    for wall in WALLS:
        entry = pool.manifest.walls.entry(wall)
        left, right = entry.left[:2], entry.right[:2]
        corners = np.array([[*left, 0], [*right, 0], [*right, -d], [*left, -d]], float)
        faces.append((f"wall_{wall}", corners,
                      d / (entry.pixels[1] * pool.manifest.pixel_size)))  # last row partial
    return faces


def _mesh(name: str, points: np.ndarray, faces: np.ndarray, uvs: np.ndarray | None = None
          ) -> bpy.types.Mesh:
    """A mesh of ``points`` (n, 3) and polygons ``faces`` (m, k) of k corners each,
    counter-clockwise from the front, with a UV per point (n, 2), origin at the
    image's bottom-left, if ``uvs`` are given."""
    mesh = bpy.data.meshes.new(name)
    mesh.vertices.add(len(points))
    mesh.vertices.foreach_set("co", np.ascontiguousarray(points, np.float32).ravel())
    mesh.loops.add(faces.size)
    mesh.loops.foreach_set("vertex_index", np.ascontiguousarray(faces, np.int32).ravel())
    mesh.polygons.add(len(faces))
    mesh.polygons.foreach_set("loop_start",
                              np.arange(0, faces.size, faces.shape[1], dtype=np.int32))
    if uvs is not None:
        layer = mesh.uv_layers.new(name=UV)
        layer.data.foreach_set("uv", np.ascontiguousarray(uvs[faces.ravel()], np.float32).ravel())
    mesh.update()
    return mesh


def _face(name: str, corners: np.ndarray, v_bottom: float,
          materials: list[bpy.types.Material], freeboard: float) -> bpy.types.Object:
    """A box face from its corners (see :func:`_box`) with its caustic material; a wall
    goes on above the still water to the deck, ``freeboard`` m, in the dry material."""
    uvs = np.array([[0, 1], [1, 1], [1, 1 - v_bottom], [0, 1 - v_bottom]], float)
    faces = [[0, 3, 2, 1]]
    if corners[0, 2] == 0.0 and freeboard > 0:   # a wall, whose top is the water line
        top = corners[:2] + (0.0, 0.0, freeboard)
        corners, uvs = np.concatenate([corners, top]), np.concatenate([uvs, uvs[:2]])
        faces.append([4, 0, 1, 5])
    mesh = _mesh(name, corners, np.array(faces), uvs)
    for material in materials[:len(faces)]:
        mesh.materials.append(material)
    mesh.polygons.foreach_set("material_index", np.arange(len(faces), dtype=np.int32))
    return bpy.data.objects.new(name, mesh)


def _surrounding(pool: BlenderPool, name: str) -> bpy.types.Object:
    """One of the dry surfaces around the basin (the coping, the deck, the lawn out
    towards the horizon, as :func:`caustics.scenes.pool_draw.dry_surfaces` has them), in
    a plain material of its albedo."""
    albedo, triangles = pool.surroundings[name]
    mesh = _mesh(name, triangles.reshape(-1, 3), np.arange(triangles.size // 3).reshape(-1, 3))
    mesh.materials.append(_plain(name, albedo))
    return bpy.data.objects.new(name, mesh)


def _plain(name: str, albedo: tuple[float, float, float]) -> bpy.types.Material:
    """A rough surface of one colour, lit by the scene's lights."""
    material = bpy.data.materials.new(name)
    shader = _nodes(material).nodes["Principled BSDF"]
    shader.inputs["Base Color"].default_value = (*albedo, 1.0)
    shader.inputs["Roughness"].default_value = gltf.TILE_ROUGHNESS
    return material


def _water(pool: BlenderPool, folder: Path, first: BlenderFrame, loop: int
           ) -> bpy.types.Object:
    """The water grid (sample [i, j] at x = j W/(cols-1), y = L - i L/(rows-1), z = 0),
    each vertex's UV at its pixel's centre in the height and normal images."""
    cols, rows = pool.manifest.surface_vertices
    width, length = pool.size
    i, j = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    points = np.stack([j * width / (cols - 1), length - i * length / (rows - 1),
                       np.zeros(i.shape)], axis=-1).reshape(-1, 3)
    uvs = np.stack([(j + 0.5) / cols, (rows - 1 - i + 0.5) / rows], axis=-1).reshape(-1, 2)
    corner = (i[:-1, :-1] * cols + j[:-1, :-1]).ravel()
    faces = np.stack([corner, corner + cols, corner + cols + 1, corner + 1], axis=-1)
    mesh = _mesh("water", points, faces, uvs)
    mesh.shade_smooth()
    mesh.materials.append(_water_material(pool, _image(folder / first.normal, "Non-Color"),
                                          loop))
    water = bpy.data.objects.new("water", mesh)
    modifier = water.modifiers.new("waves", "NODES")
    modifier.node_group = _waves(_image(folder / first.height, "Non-Color"), loop)
    return water


def _waves(height: bpy.types.Image, loop: int) -> bpy.types.NodeTree:
    """Geometry nodes that set each vertex's z to the height image of the scene frame
    modulo ``loop``, sampled at the vertex's UV."""
    tree = bpy.data.node_groups.new("caustics waves", "GeometryNodeTree")
    tree.is_modifier = True
    tree.interface.new_socket("Geometry", in_out="INPUT", socket_type="NodeSocketGeometry")
    tree.interface.new_socket("Geometry", in_out="OUTPUT", socket_type="NodeSocketGeometry")
    new, link = tree.nodes.new, tree.links.new
    given, result = new("NodeGroupInput"), new("NodeGroupOutput")
    time, frame = new("GeometryNodeInputSceneTime"), new("ShaderNodeMath")
    frame.operation = "FLOORED_MODULO"
    frame.inputs[1].default_value = loop
    uv = new("GeometryNodeInputNamedAttribute")
    uv.data_type = "FLOAT_VECTOR"
    uv.inputs["Name"].default_value = UV
    sample = new("GeometryNodeImageTexture")
    sample.interpolation = "Linear"
    sample.extension = "EXTEND"
    sample.inputs["Image"].default_value = height
    channel, offset = new("FunctionNodeSeparateColor"), new("ShaderNodeCombineXYZ")
    move = new("GeometryNodeSetPosition")
    link(time.outputs["Frame"], frame.inputs[0])
    link(frame.outputs["Value"], sample.inputs["Frame"])  # file number = frame in the loop
    link(uv.outputs["Attribute"], sample.inputs["Vector"])
    link(sample.outputs["Color"], channel.inputs["Color"])
    link(channel.outputs["Red"], offset.inputs["Z"])
    link(given.outputs[0], move.inputs["Geometry"])
    link(offset.outputs["Vector"], move.inputs["Offset"])
    link(move.outputs["Geometry"], result.inputs[0])
    return tree


def _water_material(pool: BlenderPool, normal: bpy.types.Image, loop: int
                    ) -> bpy.types.Material:
    """Clear water of the bake's viewing index, its normals the pool's."""
    material = bpy.data.materials.new("water")
    tree = _nodes(material)
    shader = tree.nodes["Principled BSDF"]
    through = np.exp(-np.broadcast_to(pool.params.viewing_absorption, 3) * pool.depth)
    shader.inputs["Base Color"].default_value = (*(np.array(gltf.WATER_TINT[:3]) * through), 1)
    shader.inputs["Transmission Weight"].default_value = 1.0
    shader.inputs["Roughness"].default_value = gltf.WATER_ROUGHNESS
    shader.inputs["IOR"].default_value = pool.params.viewing_ior
    # The images hold world normals, which is what a BSDF's Normal input takes.
    tree.links.new(_texture(tree, normal, loop).outputs["Color"], shader.inputs["Normal"])
    return material


def _sun(scene: bpy.types.Scene, pool: BlenderPool) -> bpy.types.Object:
    light = bpy.data.lights.new("sun", "SUN")
    light.energy = SUN_STRENGTH
    light.angle = math.radians(SUN_ANGLE_DEG)
    sun = bpy.data.objects.new("sun", light)
    sun.rotation_mode = "QUATERNION"
    sun.rotation_quaternion = Vector(pool.sun_direction).to_track_quat("-Z", "Y")
    sun.location = (pool.size[0] / 2, pool.size[1] / 2, 2 * pool.depth)  # to find it
    return _link(scene, sun)


def _camera(scene: bpy.types.Scene, pool: BlenderPool) -> bpy.types.Object:
    view = pool.camera
    data = bpy.data.cameras.new("camera")
    data.sensor_fit = "VERTICAL"
    data.angle_y = math.radians(view.fov_deg)
    data.clip_start, data.clip_end = pool_draw.NEAR, pool_draw.FAR
    camera = bpy.data.objects.new("camera", data)
    camera.location = view.eye
    camera.rotation_mode = "QUATERNION"
    camera.rotation_quaternion = (Vector(view.target) - Vector(view.eye)).to_track_quat("-Z", "Y")
    scene.camera = camera
    return _link(scene, camera)


def _settings(scene: bpy.types.Scene, pool: BlenderPool) -> None:
    """Cycles, the loop as the frame range at the bake's rate, a plain sky."""
    scene.render.engine = "CYCLES"
    scene.cycles.samples = SAMPLES
    scene.render.resolution_x, scene.render.resolution_y = RESOLUTION
    scene.render.resolution_percentage = 100
    scene.frame_start, scene.frame_end = 0, pool.manifest.loop_frames - 1
    scene.frame_current = 0
    whole = math.ceil(pool.fps - 1e-9)
    scene.render.fps, scene.render.fps_base = whole, whole / pool.fps
    world = bpy.data.worlds.new("sky")
    if world.node_tree is None:
        world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (*SKY, 1.0)
    scene.world = world


def rebase(old: Path, new: Path) -> None:
    """Images of files under ``old`` pointed at the same files under ``new``."""
    prefix = str(Path(old).resolve())
    for image in bpy.data.images:
        if image.filepath.startswith(prefix):
            image.filepath = str(Path(new).resolve()) + image.filepath[len(prefix):]
