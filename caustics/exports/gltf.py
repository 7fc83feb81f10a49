"""``caustics export gltf``: one frame of a pool folder as a glTF 2.0 scene (pool.glb).

The scene has six nodes, each with a mesh of the same name: ``floor`` and
``wall_north``, ``wall_east``, ``wall_south``, ``wall_west`` (one textured quad
each, exactly the pool's box: the floor at z = -depth, the walls from -depth
to the still water line z = 0), and ``water``, the pool surface export's
height field (a vertex per height-map sample, its normal from the normal map,
two triangles per cell).  The box's faces point into the pool, so from outside
a viewer that culls back faces looks in; the water's face points up.

Axes: glTF is y up.  A world point (x, y, z) (z up, x east, y north, metres) is
the glTF point (x, z, -y): +X east, +Y up, +Z south.  That is a rotation
(handedness and winding kept) and the one Blender's importer undoes, so in
Blender the pool lies in the world frame itself.  Texture coordinates have
glTF's origin at the image's top-left, so image row 0 (north, or a wall's
water line) is v = 0.

Materials (metallic-roughness): the floor and the walls carry the caustics in
their base colour, lightmap style, and emit nothing.  A texel is the picture
the scene renders take of a diffuse tile lit by the frame's caustic light
alone (:func:`baked_texels`): radiance ``albedo x E / pi`` (E the pool's EXR,
in units of the sun's irradiance; the albedo
:func:`caustics.scenes.albedo.pool_tiles`, or an ``--albedo`` image laid over
the floor and repeated on the walls, as ``caustics render pool`` does), exposed
by :data:`caustics.io.tone.SCENE_EXPOSURE` (a white tile facing the sun at 1),
Khronos PBR Neutral, sRGB.  Why: the viewer's lights then modulate the
caustics.  Under lights that show a white diffuse surface as white the floor
shows that picture, and it is never brighter than white paper under the same
lights; PBR Neutral keeps the tiles' colours and rolls the caustic lines off
below 1, as a reflectance must stay.  Emission (``emissiveTexture``, this
export's format version 1) is added to the lit base colour and washed the
floor out under any viewer's default lights; ``KHR_materials_emissive_strength``
only scales that glow; ``KHR_materials_unlit`` ignores the viewer's lights (and
Blender imports it as emission).  The texture lies on the finer of the light's
and the albedo's grids, axis by axis, at most :data:`ALBEDO_MAX_SIDE` a side
(the floor's light then from its first MIP level that fits); each material's
``extras.caustics`` names the EXR of the unrounded light and the formula.
The walls show the sun's light only, as the pool's wall images do: a wall in
the pool's shade is dark (the sky light of ``render pool`` is not baked in).

The water is a clear dielectric:
KHR_materials_transmission (factor 1) and KHR_materials_ior with the bake's
index, which both viewers import: Cycles refracts through the real waves, and
three.js, given KHR_materials_volume's thickness (the pool's depth, the water
beneath the surface), bends the floor's image by the waves' normals; the
volume's attenuation is the bake's absorption over that depth.  Alpha blending
would show the floor unrefracted, through a flat film.

Limit: a water surface of more than :data:`MAX_WATER_VERTICES` vertices is
refused (indices are 32-bit, so this is about the file, ~50 bytes a vertex,
and what a viewer draws smoothly), as is a pool made without walls or surface.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

from caustics import formats
from caustics.core.errors import CausticsError
from caustics.core.progress import ProgressFn
from caustics.core.shared import WALLS
from caustics.formats import gltf as gltf_format
from caustics.formats import pool as pool_format
from caustics.formats.gltf import GLTF, Material, Mesh
from caustics.formats.pool import PoolFiles, PoolManifest, WallEntry
from caustics.io import png, tone
from caustics.scenes.albedo import load_albedo, pool_tiles
from caustics.water.surface import grid_triangles

AXES = "glTF (x, y, z) = world (x, z, -y): +x east, +y up, +z south; metres"
NODES = ("floor", *(f"wall_{w}" for w in WALLS), "water")
MAX_WATER_VERTICES = 2**22     # a 16x16 m pool at 128 cells per metre is just over
ALBEDO_MAX_SIDE = 4096         # pixels: base colour images most WebGL devices take
# zlib level of the baked base colours: on the default pool's floor, level 2 took 0.9 s
# for 5.11 MB and level 9 4.6 s for 5.24 MB (the caustics' noise defeats zlib's search).
PNG_LEVEL = 2
_BAND_ROWS = 64  # rows tone-mapped at once: small float64 temporaries, and faster
TILE_ROUGHNESS = 0.4           # glazed pool tiles: a soft sheen
WATER_TINT = (0.85, 0.97, 1.0, 1.0)  # linear: the slight blue-green of clear water
WATER_ROUGHNESS = 0.02
# Two counter-clockwise triangles of a quad given as (top-left, top-right,
# bottom-right, bottom-left) seen from its front.
_QUAD = np.array([[0, 3, 2], [0, 2, 1]], np.uint32)


@dataclass(frozen=True)
class PoolFrame:
    """What the scene needs of one frame of a pool folder (lengths in metres)."""

    folder: Path
    manifest: PoolManifest       # the pool's, with walls and a surface
    files: PoolFiles             # the frame's entry in it
    depth: float
    ior: float                   # the viewing index (BakeParams.viewing_ior)
    absorption: tuple[float, float, float]  # the viewing Beer-Lambert coefficients, 1/m

    @property
    def size(self) -> tuple[float, float]:
        """The pool's (width east, length north)."""
        return self.manifest.world_size

    @property
    def pixel_size(self) -> float:
        """Of the floor and wall images."""
        return self.manifest.pixel_size

    @property
    def walls(self) -> dict[str, WallEntry]:
        """The manifest's wall entries, by name in WALLS order."""
        return {w: self.manifest.walls.entry(w) for w in WALLS}


def read_pool(folder: str | Path, frame: int) -> PoolFrame:
    """The pool folder's manifest entries for ``frame``; CausticsError (one line) if it
    is not a pool, has no walls or surface, lacks the frame or has too big a surface
    (its images are read, and checked, by :func:`light_images`)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise CausticsError(f"pool folder {folder} not found: run caustics pool --out "
                            f"{folder} first, or point --pool at a pool folder")
    manifest, params = pool_format.read_scene_pool(folder, "a glTF export")
    if frame not in manifest.frames:
        have = sorted(manifest.frames)
        listed = ", ".join(map(str, have[:8])) + (", ..." if len(have) > 8 else "")
        raise CausticsError(f"--frame {frame} is not in pool {folder} (its frames: {listed}): "
                            "choose one of them, or make the pool with that frame")
    cols, rows = manifest.surface_vertices
    if cols * rows > MAX_WATER_VERTICES:
        raise CausticsError(f"pool {folder}'s water surface has {cols}x{rows} vertices, more "
                            f"than the {MAX_WATER_VERTICES} a glTF export takes: export a "
                            "smaller pool (--size) or one baked with a lower --tile-res")
    return PoolFrame(folder, manifest, manifest.frame(frame), params.depth,
                     params.viewing_ior, params.viewing_absorption)


def to_gltf(points: np.ndarray) -> np.ndarray:
    """World points or vectors (..., 3), z up, as float32 glTF ones, y up (:data:`AXES`)."""
    p = np.asarray(points, np.float64)
    return np.stack([p[..., 0], p[..., 2], -p[..., 1]], axis=-1).astype(np.float32)


def quad(name: str, corners: np.ndarray, normal: tuple[float, float, float],
         v_bottom: float, material: Material) -> Mesh:
    """A textured quad from its world ``corners`` (top-left, top-right, bottom-right,
    bottom-left seen from the front) with the image's bottom edge at ``v_bottom``."""
    uvs = np.array([[0, 0], [1, 0], [1, v_bottom], [0, v_bottom]], np.float32)
    return Mesh(name, to_gltf(corners), to_gltf(np.tile(normal, (4, 1))), _QUAD, material, uvs)


def box_meshes(pool: PoolFrame, materials: dict[str, Material]) -> list[Mesh]:
    """The floor and the four walls as quads (images: floor row 0 north, wall row 0 at
    the water line, wall columns left to right as seen from inside)."""
    width, length = pool.size
    d = pool.depth
    floor = np.array([[0, length, -d], [width, length, -d], [width, 0, -d], [0, 0, -d]])
    meshes = [quad("floor", floor, (0, 0, 1), 1.0, materials["floor"])]
    for wall, entry in pool.walls.items():
        left, right = entry.left[:2], entry.right[:2]
        corners = np.array([[*left, 0], [*right, 0], [*right, -d], [*left, -d]])
        v_bottom = d / (entry.pixels[1] * pool.pixel_size)  # its last row may be partial
        meshes.append(quad(f"wall_{wall}", corners, entry.normal, v_bottom,
                           materials[f"wall_{wall}"]))
    return meshes


def water_mesh(pool: PoolFrame, material: Material) -> Mesh:
    """The frame's water surface: the pool's height and normal maps as a vertex grid
    (sample [i, j] at x = j*W/(cols-1), y = L - i*L/(rows-1))."""
    surface = pool_format.read_surface(pool.folder, pool.manifest, pool.files)
    height = surface["height"]
    rows, cols = height.shape
    width, length = pool.size
    y, x = np.meshgrid(length - np.arange(rows) * length / (rows - 1),
                       np.arange(cols) * width / (cols - 1), indexing="ij")
    positions = to_gltf(np.stack([x, y, height], axis=-1).reshape(-1, 3))
    normals = to_gltf(surface["normal"].reshape(-1, 3))
    return Mesh("water", positions, normals, grid_triangles(rows - 1, cols - 1), material)


def albedo_images(pool: PoolFrame, image: np.ndarray | None) -> dict[str, np.ndarray]:
    """Each box surface's linear albedo, float32 (rows, cols, 3), over the same
    rectangle as its caustic image: pool tiles at the caustics' pixel density or
    less (:data:`ALBEDO_MAX_SIDE`), or the linear ``image`` laid over the floor
    and repeated at that scale on the walls, from their top-left."""
    rects = {"floor": pool.size, **{f"wall_{w}": (e.length_m, e.pixels[1] * pool.pixel_size)
                                    for w, e in pool.walls.items()}}
    if image is not None:
        return {name: _repeated(image, rect, pool.size) for name, rect in rects.items()}
    longest = max(max(r) for r in rects.values())
    density = max(1, min(round(1 / pool.pixel_size), math.floor(ALBEDO_MAX_SIDE / longest)))
    return {name: pool_tiles(*rect, density) for name, rect in rects.items()}


def albedo_pngs(pool: PoolFrame, image: np.ndarray | None) -> dict[str, bytes]:
    """:func:`albedo_images` as 8-bit sRGB PNGs."""
    return {name: png.encode_png(tone.to_png_array(tone.srgb_oetf(np.clip(albedo, 0, 1))), 8,
                                 colour="srgb")
            for name, albedo in albedo_images(pool, image).items()}


def light_images(pool: PoolFrame) -> dict[str, np.ndarray]:
    """Each box surface's caustic irradiance in the frame (units of the sun's
    irradiance), float32 (rows, cols, channels) from the pool's EXRs, checked; the
    floor at its first MIP level of at most :data:`ALBEDO_MAX_SIDE` a side."""
    floor = pool_format.read_floor(pool.folder, pool.manifest, pool.files,
                                   max_side=ALBEDO_MAX_SIDE)
    walls = pool_format.read_walls(pool.folder, pool.manifest, pool.files)
    return {"floor": floor, **{f"wall_{w}": light for w, light in walls.items()}}


def baked_texels(albedo: np.ndarray, light: np.ndarray) -> np.ndarray:
    """The 8-bit sRGB colour, uint8 (rows, cols, 3), of a diffuse surface of linear
    ``albedo`` (rows, cols, 3) lit by the irradiance ``light`` (rows', cols', 1 or 3;
    units of the sun's) over the same rectangle, as the scene renders expose and
    tone-map it: radiance ``albedo x light / pi`` at
    :data:`caustics.io.tone.SCENE_EXPOSURE`.  Both are resampled onto the finer of
    their grids, axis by axis, at most :data:`ALBEDO_MAX_SIDE` a side."""
    shape = tuple(min(ALBEDO_MAX_SIDE, max(a, b))
                  for a, b in zip(albedo.shape[:2], light.shape[:2], strict=True))
    albedo, light = _resampled(albedo, shape), _resampled(light, shape)
    return np.concatenate([tone.to_png_array(tone.tonemap(
        albedo[i:i + _BAND_ROWS] * light[i:i + _BAND_ROWS] / math.pi, tone.SCENE_EXPOSURE))
        for i in range(0, shape[0], _BAND_ROWS)])


def _resampled(image: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """float32 ``image`` (rows, cols, channels) on a (rows', cols') grid over the same
    rectangle: Pillow's bilinear filter, widened to the pixels it covers when it
    shrinks; the same pixels when the grid is the image's."""
    return np.stack([np.asarray(Image.fromarray(np.ascontiguousarray(plane, np.float32), "F")
                                .resize(shape[::-1], Image.Resampling.BILINEAR))
                     for plane in np.moveaxis(image, -1, 0)], axis=-1)


def _repeated(image: np.ndarray, rect: tuple[float, float], floor: tuple[float, float]
              ) -> np.ndarray:
    """``image``, which spans the ``floor`` (m), repeated pixel for pixel over ``rect``."""
    rows, cols = image.shape[:2]
    across = max(1, round(rect[0] * cols / floor[0]))
    down = max(1, round(rect[1] * rows / floor[1]))
    return image[np.arange(down)[:, None] % rows, np.arange(across)[None, :] % cols]


def box_materials(pool: PoolFrame, albedo: dict[str, np.ndarray]) -> dict[str, Material]:
    """Floor and wall materials: the base colour ``albedo[name]`` lit by the frame's
    caustics (:func:`baked_texels`), nothing emitted, and in ``extras`` the formula
    and the light's EXR."""
    light = light_images(pool)
    return {name: Material(name, roughness=TILE_ROUGHNESS, base_colour_png=png.encode_png(
                               baked_texels(albedo[name], light[name]), 8, PNG_LEVEL,
                               colour="srgb"),
                           extras={"caustics": _light_extras(pool, name)})
            for name in NODES[:-1]}


def _light_extras(pool: PoolFrame, surface: str) -> dict:
    return {"exr": pool_format.picture(pool.manifest, pool.files, surface)[1],
            "units": "irradiance E in units of the sun's irradiance perpendicular to its rays",
            "exposure": tone.SCENE_EXPOSURE,
            "base_colour": "sRGB-encoded Khronos PBR Neutral of exposure * albedo * E / pi "
                           "(a diffuse tile lit by the caustics alone, as the scene renders "
                           "expose it)"}


def water_material(pool: PoolFrame) -> Material:
    """Clear water of the bake's refractive index over the pool's depth; one-sided
    (facing up), as a volume beneath a surface must be."""
    # The view ray's Beer-Lambert loss through the depth: the maps hold the light's own.
    through = tuple(np.exp(-np.broadcast_to(pool.absorption, 3) * pool.depth).tolist())
    return Material("water", base_colour=WATER_TINT, roughness=WATER_ROUGHNESS, ior=pool.ior,
                    thickness=pool.depth, attenuation=through, extras={"caustics": {
                        "ior": pool.ior, "height_exr": pool.files.surface_height,
                        "normal_exr": pool.files.surface_normal}})


def scene_extras(pool: PoolFrame) -> dict:
    """What the scene says about itself: axes, the pool's box, the frame."""
    return {"caustics": {"axes": AXES, "world": "z up, x east, y north, water at z = 0",
                         "size_m": list(pool.size), "depth_m": pool.depth,
                         "frame": pool.files.frame, "time_s": pool.files.time_s}}


def scene_meshes(pool: PoolFrame, albedo: np.ndarray | None) -> list[Mesh]:
    """The six meshes of :data:`NODES` with their materials, base colour from the
    linear ``albedo`` image (None: pool tiles)."""
    materials = box_materials(pool, albedo_images(pool, albedo))
    return [*box_meshes(pool, materials), water_mesh(pool, water_material(pool))]


def export_gltf(pool_dir: str | Path, out: str | Path, frame: int = 0,
                albedo: Path | None = None, progress: ProgressFn | None = None,
                force: bool = False) -> gltf_format.GltfManifest:
    """Export ``frame`` of the pool folder ``pool_dir`` as ``out``/pool.glb, the base
    colour from ``albedo`` (an image file) or pool tiles.  Everything is read and
    checked before ``out`` is touched; it is built beside ``out`` and switched in
    whole, manifest last; ``force`` moves what a user added to an earlier ``out``
    aside.  Returns the manifest."""
    with formats.reading(pool_dir):  # an input rebuilt meanwhile is refused
        return _export_gltf(pool_dir, out, frame, albedo, progress, force)


def _export_gltf(pool_dir: str | Path, out: str | Path, frame: int,
                 albedo: Path | None, progress: ProgressFn | None, force: bool
                 ) -> gltf_format.GltfManifest:
    pool = read_pool(pool_dir, frame)
    image = load_albedo(albedo) if albedo is not None else None
    out = formats.check_out(out, GLTF, pool.folder, force=force)
    meshes = scene_meshes(pool, image)
    if progress:
        progress(1, 2, "export gltf")
    doc = gltf_format.document(meshes, scene_extras(pool))
    with formats.building(out, GLTF, (pool.folder,), force=force) as staging:
        manifest = gltf_format.GltfManifest(
            pool=str(pool.folder.resolve()), frame=frame, time_s=pool.files.time_s,
            files=gltf_format.GltfFiles(gltf_format.write_glb(staging, doc)), axes=AXES,
            nodes={m.name: gltf_format.NodeSize(len(m.positions), len(m.indices))
                   for m in meshes},
            albedo=str(albedo) if albedo is not None else "pool tiles")
        formats.write_typed(staging, GLTF, manifest)
    if progress:
        progress(2, 2, "export gltf")
    return manifest
