"""The pool scene's draw, GL-free: everything :class:`caustics.scenes.pool.PoolRenderer`
draws, as plain values, so that it and the WebGL page of ``caustics export web``
(which calls these same functions) cannot drift.

* :func:`pool_passes`: the three passes in draw order, each a :class:`ScenePass`
  (shader files under glsl/, defines, depth test): the sky behind everything
  (glsl/scenes/sky_background.frag), the dry surfaces (:func:`dry_surfaces`: the
  walls' inner faces, the coping, the deck and the lawn; glsl/scenes/scene_dry.*)
  and the water (glsl/scenes/pool_water.*): the pool's own height and normal maps
  displace a vertex grid, and each fragment reflects the sky and refracts into the
  box, whose floor or wall it meets analytically and lights from the caustics;
* :func:`pool_buffers`: each pass's vertex and index arrays (:class:`DrawBuffers`);
* :func:`scene_uniforms` (static values) and :func:`view_uniforms` (per picture:
  matrices, eye, time, the floor's bounce light), by pass, sampler uniforms apart;
* :func:`pool_samplers`: by pass, each sampler uniform and the texture it reads,
  whose format, filtering and wrapping :data:`TEXTURES` gives.

The passes draw into one RGBA32F target (and depth) of SUPERSAMPLE times the
picture's size a side, cleared to 0, depth test LESS, no blending; each picture
pixel is the mean of its SUPERSAMPLE^2 rays (linear radiance), tone-mapped at
:data:`caustics.io.tone.SCENE_EXPOSURE`.  Lengths in m, world x east, y north,
z up, the still water at z = 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from caustics.core.shared import MAX_REACH, WALLS
from caustics.formats.tiles import TilesManifest
from caustics.light.sky import clear_sky
from caustics.scenes.camera import Camera
from caustics.water.surface import grid_triangles

# Around the basin (m): a coping band of stone at the pool's edge, its lip raised
# above the deck, then the deck's paving, then lawn to near the horizon.
COPING_WIDTH = 0.30
COPING_RISE = 0.04
DECK_WIDTH = 2.5
DECK_REACH = 200.0   # the lawn runs this far from the pool
# Linear RGB albedos (0 to 1, diffuse reflectance) of the dry surfaces.
COPING_ALBEDO = (0.60, 0.57, 0.52)   # pale limestone coping
DECK_ALBEDO = (0.45, 0.42, 0.38)     # sandstone paving
LAWN_ALBEDO = (0.07, 0.14, 0.045)    # mown grass
NEAR, FAR = 0.05, 1000.0            # m: clip distances
SUPERSAMPLE = 2      # rays per pixel side: each pixel is the mean of 2 x 2 rays
GLINT_SCALE = 4.0    # the sun's disc in reflections, x its solid angle (see sky.glsl)
MESH_CELLS = 256     # the water mesh's cells along the pool's longer side, at least
# pool_water.frag's defines for a floor lit from a tiles export: the lookup, and each
# cell's variant read from the pool's cells (the variant cache) instead of descending
# the tiling for the 7 x 7 cells around every shaded point.
LOOKUP_DEFINES = {"CAUSTICS_FLOOR_LOOKUP": 1, "CAUSTICS_VARIANT_CACHE": 1}


@dataclass(frozen=True)
class WallPlace:
    """A side wall as the pool's manifest places it (m, world): its left end at the
    water line seen from inside, the unit vector along it, its inward normal."""

    left: tuple[float, float, float]
    along: tuple[float, float, float]
    normal: tuple[float, float, float]
    length: float


@dataclass(frozen=True)
class PoolGeometry:
    """The box and its light: ``size`` (width east, length north) and ``depth`` in m,
    the walls' top ``freeboard`` (m above the still water), ``vertices`` (columns,
    rows) of the surface grid, the walls by name, the metres a wall image's rows
    span, the unit vector towards the sun, the water's ``ior`` and ``absorption``
    (1/m, R G B)."""

    size: tuple[float, float]
    depth: float
    freeboard: float
    vertices: tuple[int, int]
    walls: dict[str, WallPlace]
    wall_image_depth: float
    to_sun: tuple[float, float, float]
    ior: float
    absorption: tuple[float, float, float]


@dataclass(frozen=True)
class ScenePass:
    """One pass of the pool's draw: its ``name`` ("sky", "dry", "water"), its vertex
    and fragment shaders (paths under glsl/), the ``#define NAME VALUE`` lines put
    after each stage's #version line, and whether it tests (and writes) depth; the
    sky does not (it lies behind everything)."""

    name: str
    vertex: str
    fragment: str
    depth_test: bool
    defines: dict[str, int] = field(default_factory=dict)


def pool_passes(lookup: bool) -> tuple[ScenePass, ...]:
    """The passes in draw order; ``lookup``: the floor lit from a tiles export
    (``caustics_mapping.glsl``), else from the pool's floor image."""
    return (ScenePass("sky", "common/fullscreen.vert", "scenes/sky_background.frag", False),
            ScenePass("dry", "scenes/scene_dry.vert", "scenes/scene_dry.frag", True),
            ScenePass("water", "scenes/pool_water.vert", "scenes/pool_water.frag", True,
                      dict(LOOKUP_DEFINES) if lookup else {}))


@dataclass(frozen=True)
class TextureSpec:
    """How a sampler's texture is made: ``what`` it holds (units, row order),
    its GL ``format`` (and sampler type), min and mag filters, wrapping, mipmaps
    and anisotropy.  Texel row 0 is the array's row 0 (uploaded top row first)."""

    what: str
    format: str
    min_filter: str
    mag_filter: str
    wrap: str
    mipmaps: bool = False
    anisotropy: float = 1.0


_IRRADIANCE = ("{} irradiance / the sun's perpendicular irradiance, RGB (a mono pool's "
               "one channel in all three)")
_WALL = _IRRADIANCE.format("the {} wall's") + (", row 0 at the water line, columns left "
                                               "to right as seen from inside the pool")
_LIBRARY = "as caustics.mapping.lookup.FloorMapper uploads it (glsl/library/caustics_mapping.glsl)"
TEXTURES: dict[str, TextureSpec] = {
    "albedo": TextureSpec(
        "linear albedo (0 to 1) covering the floor, row 0 north, repeated on the walls "
        "at the floor's scale (pool_albedo)", "RGB32F, sampler2D", "LINEAR_MIPMAP_LINEAR",
        "LINEAR", "REPEAT", mipmaps=True, anisotropy=16.0),
    "height": TextureSpec(
        "the water's height (m above the still water) on the pool's vertex grid, one "
        "texel a sample, row 0 north (read with texelFetch)", "R32F, sampler2D",
        "NEAREST", "NEAREST", "CLAMP_TO_EDGE"),
    "normal": TextureSpec(
        "the water's unit world normals on the same grid (x east, y north, z up)",
        "RGB32F, sampler2D", "LINEAR", "LINEAR", "CLAMP_TO_EDGE"),
    "floor_light": TextureSpec(
        _IRRADIANCE.format("the floor's") + ", row 0 north (the pool's floor EXR, at most "
        "MAX_FLOOR_SIDE a side)", "RGB32F, sampler2D", "LINEAR", "LINEAR", "CLAMP_TO_EDGE"),
    **{f"wall_light:{w}": TextureSpec(_WALL.format(w), "RGB32F, sampler2D", "LINEAR",
                                      "LINEAR", "CLAMP_TO_EDGE") for w in WALLS},
    "caustics_atlas": TextureSpec(
        "layer f: the tiles export's atlas of frame f (its unorm16 PNG's samples, x "
        "caustics_scales; a float export's values) " + _LIBRARY,
        "R16 or RGB16 unsigned normalised (float export: R32F or RGB32F), sampler2DArray",
        "LINEAR_MIPMAP_LINEAR", "LINEAR", "REPEAT", mipmaps=True),
    "caustics_scales": TextureSpec(
        "texel (v, f): frames[f].scales[v] of tiles.json (1 for a float export) " + _LIBRARY,
        "R32F, sampler2D", "NEAREST", "NEAREST", "REPEAT"),
    "caustics_table": TextureSpec(
        "caustics.formats.lookup.table of tiles.json (its table.i32) " + _LIBRARY,
        "RGBA32I, isampler2D", "NEAREST", "NEAREST", "REPEAT"),
    "caustics_means": TextureSpec(
        "texel (v, f): variant v's mean irradiance over its cell in frame f "
        "(caustics.mapping.atlas.means, mono in R) " + _LIBRARY,
        "RGB32F, sampler2D", "NEAREST", "NEAREST", "REPEAT"),
    "caustics_variant_cache": TextureSpec(
        "texel (x, y): the variant id of cell caustics_variant_origin + (x, y) of the "
        "seed's tiling, the pool's cells and MAX_REACH unlit ones around them "
        "(PoolTiles.variants, row 0 north)", "R32I, isampler2D", "NEAREST", "NEAREST",
        "CLAMP_TO_EDGE"),
}
LIBRARY_TEXTURES = ("caustics_atlas", "caustics_scales", "caustics_table", "caustics_means",
                    "caustics_variant_cache")


def pool_samplers(lookup: bool) -> dict[str, dict[str, str]]:
    """By pass name, each sampler uniform -> the texture it reads (a key of
    :data:`TEXTURES`); ``lookup`` as :func:`pool_passes`."""
    floor = ({name: name for name in LIBRARY_TEXTURES} if lookup
             else {"u_floor_light": "floor_light"})
    return {"sky": {},
            "dry": {"u_albedo": "albedo"},
            "water": {"u_albedo": "albedo", "u_height": "height", "u_normal": "normal",
                      **{f"u_wall_light_{w}": f"wall_light:{w}" for w in WALLS}, **floor}}


@dataclass(frozen=True)
class PoolTiles:
    """A tiles export checked to light a pool (:func:`read_pool_tiles`): its folder
    and tiles.json, the pool's ``seed``, ``cells`` = caustics_cells (the pool's
    cells in the seed's tiling: columns [x, z), rows [y, w)), ``variant_means``,
    (loop frames, variants, 3) float32: caustics_means, each variant's mean irradiance
    per frame (a mono export's in R; None until the atlases are read, :meth:`lit`),
    and ``variants``, int32 (rows + 2 MAX_REACH,
    columns + 2 MAX_REACH): the pool's cells' variant ids (its manifest's, which its
    seed's tiling gives) with MAX_REACH never-lit cells (0) around them, row 0
    north: the variant cache, texel (0, 0) at cell :attr:`variant_origin`."""

    path: Path
    manifest: TilesManifest
    seed: int
    cells: tuple[int, int, int, int]
    variant_means: np.ndarray | None
    variants: np.ndarray

    def lit(self, variant_means: np.ndarray) -> PoolTiles:
        """These tiles with their atlases' ``variant_means`` (frames, variants, 3)."""
        return replace(self, variant_means=variant_means)

    @property
    def floor_light(self) -> np.ndarray:
        """(loop frames, 3) float64: the pool floor's mean irradiance in each frame, the
        mean of its cells' caustics_means."""
        if self.variant_means is None:
            raise ValueError("the tiles' atlases are not read yet (PoolTiles.lit)")
        light = np.array(self.variant_means, dtype=np.float64)
        if len(self.manifest.channels) == 1:  # mono: the first component holds the light
            light[..., 1:] = light[..., :1]
        inside = self.variants[MAX_REACH:-MAX_REACH, MAX_REACH:-MAX_REACH]
        return light[:, inside].mean(axis=(1, 2), dtype=np.float64)

    @property
    def variant_origin(self) -> tuple[int, int]:
        """caustics_variant_origin: the (column, row) of the variant cache's texel (0, 0)."""
        return self.cells[0] - MAX_REACH, self.cells[1] - MAX_REACH

    def floor_irradiance(self, time_s: float) -> np.ndarray:
        """The floor's mean irradiance (3,) at ``time_s``, frames interpolated as the
        library interpolates them (tiles.json's "time")."""
        frames = self.manifest.loop_frames
        phase = (time_s % self.manifest.loop_seconds) / self.manifest.loop_seconds * frames
        first = math.floor(phase)
        later = phase - first
        light = self.floor_light
        return (1.0 - later) * light[first % frames] + later * light[(first + 1) % frames]


def scene_uniforms(geometry: PoolGeometry, tiles: PoolTiles | None,
                   picture_size: tuple[int, int], still: bool = False
                   ) -> dict[str, dict[str, object]]:
    """By pass name, the uniforms that stay the same for every picture of a scene of
    ``picture_size`` (width, height) pixels (samplers apart): tuples for vectors,
    lists of them for arrays (u_wall_*: one per wall in WALLS order); ``tiles``
    (None: the floor image) adds the library's, for an atlas of every frame of the
    loop or, ``still``, of the one frame drawn (caustics_frames 1: a
    :class:`caustics.mapping.lookup.FloorMapper` made ``still``).  Lengths in m,
    u_map_pixel the caustic maps' pixel (m)."""
    g = geometry
    width, height = picture_size
    sky = clear_sky(g.to_sun)   # glsl/scenes/sky.glsl's, as much of it as a pass uses
    water: dict[str, object] = {
        **sky.uniforms(), "u_pool_size": g.size, "u_vertices": g.vertices, "u_depth": g.depth,
        "u_mesh_step": mesh_step(g.vertices), "u_ior": g.ior, "u_absorption": g.absorption,
        "u_glint_scale": GLINT_SCALE, "u_wall_image_depth": g.wall_image_depth,
        "u_wall_left": [g.walls[w].left for w in WALLS],
        "u_wall_along": [g.walls[w].along for w in WALLS],
        "u_wall_length": [g.walls[w].length for w in WALLS]}
    if tiles is not None:
        m = tiles.manifest
        water.update({"caustics_frames": 1 if still else m.loop_frames,
                      "caustics_loop_seconds": m.loop_seconds, "caustics_cells": tiles.cells,
                      "caustics_variant_origin": tiles.variant_origin,
                      "u_map_pixel": m.pixel_size})
    return {"sky": {**sky.uniforms(irradiance=False),
                    "u_viewport": (width * SUPERSAMPLE, height * SUPERSAMPLE)},
            "dry": sky.uniforms(radiance=False), "water": water}


def view_matrix(camera: Camera, picture_size: tuple[int, int]) -> np.ndarray:
    """The world -> clip matrix (4x4 float64, row-major for row vectors, ``p @ m``) of
    ``camera`` for a picture of ``picture_size`` (width, height), clipped at NEAR, FAR."""
    width, height = picture_size
    return (camera.view() @ camera.projection(width / height, NEAR, FAR)).astype(np.float64)


def view_uniforms(geometry: PoolGeometry, camera: Camera, picture_size: tuple[int, int],
                  time_s: float, floor_exitance: tuple[float, float, float],
                  lookup: bool) -> dict[str, dict[str, object]]:
    """By pass name, the uniforms of one picture: the matrices (16 floats: the
    row-major :func:`view_matrix` flattened, which GL reads column-major as the
    column-vector matrix: upload as given, no transpose), the eye (m), and for the
    water ``floor_exitance`` (:func:`floor_exitance`) and, with ``lookup``, the loop's
    time ``time_s`` (s; frame f at f x loop seconds / loop frames)."""
    matrix = view_matrix(camera, picture_size)
    water: dict[str, object] = {"u_view_projection": tuple(matrix.ravel()),
                                "u_eye": camera.eye,
                                "u_floor_exitance": tuple(float(c) for c in floor_exitance)}
    if lookup:
        water["u_time"] = float(time_s)
    return {"sky": {"u_inverse_view_projection": tuple(np.linalg.inv(matrix).ravel())},
            "dry": {"u_view_projection": water["u_view_projection"]}, "water": water}


def floor_exitance(albedo_mean: np.ndarray, irradiance: np.ndarray
                   ) -> tuple[float, float, float]:
    """u_floor_exitance, the floor's mean diffuse exitance x pi, which lights the
    walls from below: the albedo image's mean (3,) times the floor's mean
    ``irradiance`` (3,) (the floor image's mean, or :meth:`PoolTiles.floor_irradiance`)."""
    return tuple(float(c) for c in np.asarray(albedo_mean, np.float64)
                 * np.asarray(irradiance, np.float64))


@dataclass(frozen=True)
class DrawBuffers:
    """What one pass draws: ``vertices`` float32 (n, components) interleaved per
    ``attributes`` ((name, components) in order; None: no vertex buffer, vertices
    from gl_VertexID), ``indices`` uint32 (m, 3) triangles (None: unindexed) and
    ``count``, the vertices drawn (the indexed grid's vertex count for the water).
    All are TRIANGLES."""

    vertices: np.ndarray | None
    attributes: tuple[tuple[str, int], ...]
    indices: np.ndarray | None
    count: int


def pool_buffers(geometry: PoolGeometry) -> dict[str, DrawBuffers]:
    """By pass name, its buffers: the sky one triangle over the viewport
    (glsl/common/fullscreen.vert), the dry surfaces (:func:`dry_surfaces`), the
    water a grid of every :func:`mesh_step`-th surface sample (glsl/scenes/pool_water.vert
    places vertex k at column k mod columns, row k div columns)."""
    dry = dry_surfaces(geometry)
    step = mesh_step(geometry.vertices)
    columns, rows = ((n - 1) // step for n in geometry.vertices)   # mesh cells
    return {"sky": DrawBuffers(None, (), None, 3),
            "dry": DrawBuffers(dry, (("in_position", 3), ("in_normal", 3), ("in_albedo", 3)),
                               None, len(dry)),
            "water": DrawBuffers(None, (), grid_triangles(rows, columns),
                                 (rows + 1) * (columns + 1))}


def mesh_step(vertices: tuple[int, int]) -> int:
    """Surface samples per water mesh cell: the largest power of two that divides both
    sides' cells and leaves at least MESH_CELLS cells along the longer side (the
    heights move the surface by centimetres; the normals keep full resolution)."""
    step = 1
    while all((n - 1) % (2 * step) == 0 for n in vertices) \
            and (max(vertices) - 1) // (2 * step) >= MESH_CELLS:
        step *= 2
    return step


def dry_surfaces(geometry: PoolGeometry) -> np.ndarray:
    """float32 (n, 9) triangle vertices (position, normal, albedo) of the dry
    surfaces: the walls' inner faces from the floor up to the deck (albedo (u, v,
    -1): the pool's albedo image at (u, v), glsl/scenes/scene_dry.frag; the water
    hides what is under it), the coping (COPING_WIDTH of COPING_ALBEDO around the
    edge, COPING_RISE above the deck, with its inner and outer faces), the deck
    (DECK_WIDTH beyond it) and the lawn out to DECK_REACH, all flat-shaded."""
    w, length = geometry.size
    deck, lip = geometry.freeboard, geometry.freeboard + COPING_RISE
    vertices = []
    for wall in geometry.walls.values():
        left = np.array(wall.left[:2])
        right = left + np.array(wall.along[:2]) * wall.length
        corners = [(*left, -geometry.depth), (*right, -geometry.depth), (*right, deck),
                   (*left, deck)]
        # The albedo image repeats on the walls at the floor's scale (pool_water.frag).
        uv = [(run / w, -z / length, -1.0) for run, z in
              ((0.0, -geometry.depth), (wall.length, -geometry.depth), (wall.length, deck),
               (0.0, deck))]
        vertices += _quad(corners, wall.normal, uv)
    outer = COPING_WIDTH + DECK_WIDTH
    vertices += _ring(geometry.size, 0.0, COPING_WIDTH, lip, COPING_ALBEDO)
    vertices += _ring_face(geometry.size, 0.0, deck, lip, -1.0, COPING_ALBEDO)
    vertices += _ring_face(geometry.size, COPING_WIDTH, deck, lip, 1.0, COPING_ALBEDO)
    vertices += _ring(geometry.size, COPING_WIDTH, outer, deck, DECK_ALBEDO)
    vertices += _ring(geometry.size, outer, DECK_REACH, deck, LAWN_ALBEDO)
    return np.array(vertices, dtype=np.float32)


def _ring(size: tuple[float, float], inner: float, outer: float, z: float,
          albedo: tuple[float, float, float]) -> list:
    """The level band at height ``z`` between the pool's rectangle grown by ``inner``
    and by ``outer`` (m), facing up: four quads (west and east full length)."""
    w, length = size
    a, b = inner, outer
    quads = [((-b, -b), (-a, length + b)), ((w + a, -b), (w + b, length + b)),
             ((-a, -b), (w + a, -a)), ((-a, length + a), (w + a, length + b))]
    out = []
    for (x0, y0), (x1, y1) in quads:
        corners = [(x0, y0, z), (x1, y0, z), (x1, y1, z), (x0, y1, z)]
        out += _quad(corners, (0.0, 0.0, 1.0), [albedo] * 4)
    return out


def _ring_face(size: tuple[float, float], grow: float, z0: float, z1: float, facing: float,
               albedo: tuple[float, float, float]) -> list:
    """The vertical faces from ``z0`` to ``z1`` around the pool's rectangle grown by
    ``grow`` (m), facing out (``facing`` 1) or in towards the pool (-1)."""
    w, length = size
    x0, y0, x1, y1 = -grow, -grow, w + grow, length + grow
    sides = [((x0, y0), (x1, y0), (0.0, -1.0)), ((x1, y0), (x1, y1), (1.0, 0.0)),
             ((x1, y1), (x0, y1), (0.0, 1.0)), ((x0, y1), (x0, y0), (-1.0, 0.0))]
    out = []
    for (ax, ay), (bx, by), (nx, ny) in sides:
        corners = [(ax, ay, z0), (bx, by, z0), (bx, by, z1), (ax, ay, z1)]
        out += _quad(corners, (facing * nx, facing * ny, 0.0), [albedo] * 4)
    return out


def _quad(corners: list, normal: tuple, albedo: list) -> list:
    order = (0, 1, 2, 0, 2, 3)
    return [(*corners[k], *normal, *albedo[k]) for k in order]
