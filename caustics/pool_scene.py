"""GL: a finished pool drawn through a camera (``caustics render pool``).

Three passes into one :class:`caustics.scene.SceneTarget`: the sky behind
everything (glsl/sky_background.frag), the dry surfaces (the deck around the
pool at the walls' top and the walls' inner faces, glsl/scene_dry.*), and the
water (glsl/pool_water.*): the pool's own height and normal maps displace a
vertex grid, and each fragment reflects the sky and refracts into the box,
whose floor or wall it meets analytically and lights from the pool's caustic
images.  Plain numpy in (:class:`PoolFrame`), a float32 picture out.
"""

from __future__ import annotations

from dataclasses import dataclass

import moderngl
import numpy as np

from .camera import Camera
from .context import GLObjects
from .refraction import grid_triangles
from .scene import SceneTarget
from .shaders import program, set_uniforms

DECK_REACH = 200.0   # m: the deck runs this far from the pool, to near the horizon
DECK_ALBEDO = (0.45, 0.42, 0.38)   # linear RGB of pale stone paving
NEAR, FAR = 0.05, 1000.0            # m: clip distances
SUPERSAMPLE = 2      # rays per pixel side: each pixel is the mean of 2 x 2 rays
GLINT_SCALE = 4.0    # the sun's disc in reflections, x its solid angle (see sky.glsl)
MESH_CELLS = 256     # the water mesh's cells along the pool's longer side, at least
WALL_ORDER = ("north", "east", "south", "west")   # glsl/pool_water.frag's wall numbers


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
class PoolFrame:
    """One frame's inputs: floor and wall irradiance (rows, cols, 3), the surface's
    height (rows, cols) and normals (rows, cols, 3) on its vertex grid."""

    floor: np.ndarray
    walls: dict[str, np.ndarray]
    height: np.ndarray
    normal: np.ndarray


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
    """float32 (n, 9) triangle vertices (position, normal, albedo) of the deck (four
    bands around the pool at the walls' top, DECK_ALBEDO) and the walls' inner faces
    from the floor up to it, where the albedo is (u, v, -1): the pool's albedo image
    at (u, v) (glsl/scene_dry.frag); the water hides what is under it."""
    w, length = geometry.size
    top, reach = geometry.freeboard, DECK_REACH
    quads = [((-reach, -reach), (0.0, length + reach)), ((w, -reach), (w + reach, length + reach)),
             ((0.0, -reach), (w, 0.0)), ((0.0, length), (w, length + reach))]
    vertices = []
    for (x0, y0), (x1, y1) in quads:
        corners = [(x0, y0, top), (x1, y0, top), (x1, y1, top), (x0, y1, top)]
        vertices += _quad(corners, (0.0, 0.0, 1.0), [DECK_ALBEDO] * 4)
    for wall in geometry.walls.values():
        left = np.array(wall.left[:2])
        right = left + np.array(wall.along[:2]) * wall.length
        corners = [(*left, -geometry.depth), (*right, -geometry.depth), (*right, top),
                   (*left, top)]
        # The albedo image repeats on the walls at the floor's scale (pool_water.frag).
        uv = [(run / w, -z / length, -1.0) for run, z in
              ((0.0, -geometry.depth), (wall.length, -geometry.depth), (wall.length, top),
               (0.0, top))]
        vertices += _quad(corners, wall.normal, uv)
    return np.array(vertices, dtype=np.float32)


def _quad(corners: list, normal: tuple, albedo: list) -> list:
    order = (0, 1, 2, 0, 2, 3)
    return [(*corners[k], *normal, *albedo[k]) for k in order]


class PoolRenderer:
    """The pool's programs, textures and buffers for pictures of ``size`` (width,
    height) pixels; ``albedo`` (rows, cols, 3) covers the floor and repeats on the
    walls.  Call :meth:`release`."""

    def __init__(self, ctx: moderngl.Context, geometry: PoolGeometry, albedo: np.ndarray,
                 size: tuple[int, int]) -> None:
        self.ctx, self.geometry, self.size = ctx, geometry, size
        self._gl = GLObjects()
        try:
            self._build(albedo)
        except BaseException:
            self.release()
            raise

    def _build(self, albedo: np.ndarray) -> None:
        ctx, g = self.ctx, self.geometry
        width, height = self.size
        self.target = self._gl.keep(SceneTarget(ctx, width * SUPERSAMPLE, height * SUPERSAMPLE))
        self.sky = self._gl.keep(program(ctx, "fullscreen.vert", "sky_background.frag"))
        self.dry = self._gl.keep(program(ctx, "scene_dry.vert", "scene_dry.frag"))
        self.water = self._gl.keep(program(ctx, "pool_water.vert", "pool_water.frag"))
        self.sky_vao = self._gl.keep(ctx.vertex_array(self.sky, []))
        dry = self._gl.keep(ctx.buffer(dry_surfaces(g).tobytes()))
        self.dry_vao = self._gl.keep(ctx.vertex_array(
            self.dry, [(dry, "3f 3f 3f", "in_position", "in_normal", "in_albedo")]))
        self.mesh_step = mesh_step(g.vertices)
        columns, rows = ((n - 1) // self.mesh_step for n in g.vertices)   # mesh cells
        indices = self._gl.keep(ctx.buffer(grid_triangles(rows, columns).tobytes()))
        self.water_vao = self._gl.keep(ctx.vertex_array(self.water, [], index_buffer=indices,
                                                     index_element_size=4))
        self.albedo = self._gl.keep(ctx.texture(albedo.shape[1::-1], 3,
                                             np.ascontiguousarray(albedo, "f4").tobytes(),
                                             dtype="f4"))
        self.albedo.build_mipmaps()
        self.mean_albedo = albedo.mean(axis=(0, 1))
        self.albedo.filter = (moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR)
        self.albedo.anisotropy = 16.0
        self.albedo.repeat_x = self.albedo.repeat_y = True
        self._textures: dict[str, moderngl.Texture] = {}
        set_uniforms(self.water, {
            "u_pool_size": g.size, "u_vertices": g.vertices, "u_depth": g.depth,
            "u_mesh_step": self.mesh_step,
            "u_ior": g.ior, "u_absorption": g.absorption, "u_glint_scale": GLINT_SCALE,
            "u_wall_image_depth": g.wall_image_depth, "u_to_sun": g.to_sun,
            "u_wall_left": [g.walls[w].left for w in WALL_ORDER],
            "u_wall_along": [g.walls[w].along for w in WALL_ORDER],
            "u_wall_length": [g.walls[w].length for w in WALL_ORDER]})
        set_uniforms(self.dry, {"u_to_sun": g.to_sun})
        set_uniforms(self.sky, {"u_to_sun": g.to_sun, "u_viewport": self.target.size})

    def _texture(self, name: str, image: np.ndarray, smooth: bool) -> str:
        """Upload ``image`` (rows, cols[, c]) float32 as texture ``name`` (made on first
        use, rewritten after); linear filtering if ``smooth``, else texel-exact."""
        data = np.ascontiguousarray(image, dtype="f4")
        components = 1 if data.ndim == 2 else data.shape[2]
        if name not in self._textures:
            tex = self._gl.keep(self.ctx.texture(data.shape[1::-1], components, dtype="f4"))
            tex.filter = (moderngl.LINEAR, moderngl.LINEAR) if smooth else \
                (moderngl.NEAREST, moderngl.NEAREST)
            tex.repeat_x = tex.repeat_y = False
            self._textures[name] = tex
        self._textures[name].write(data.tobytes())
        return name

    def _bind(self, frame: PoolFrame) -> dict[str, int]:
        """Upload ``frame``'s images and bind them (the albedo to unit 0); the
        water program's sampler uniforms -> texture units."""
        samplers = {"u_floor_light": self._texture("floor", frame.floor, True),
                    "u_height": self._texture("height", frame.height, False),
                    "u_normal": self._texture("normal", frame.normal, True),
                    **{f"u_wall_light_{w}": self._texture(w, frame.walls[w], True)
                       for w in WALL_ORDER}}
        self.albedo.use(0)
        units = {"u_albedo": 0}
        for unit, (uniform, name) in enumerate(samplers.items(), start=1):
            self._textures[name].use(unit)
            units[uniform] = unit
        return units

    def render(self, camera: Camera, frame: PoolFrame) -> np.ndarray:
        """The picture (height, width, 3) float32 radiance, row 0 at the top."""
        width, height = self.size
        view_projection = (camera.view() @ camera.projection(width / height, NEAR, FAR)
                           ).astype(np.float64)
        matrix = tuple(view_projection.ravel())
        exitance = self.mean_albedo * frame.floor.mean(axis=(0, 1))
        set_uniforms(self.water, {**self._bind(frame), "u_view_projection": matrix,
                                  "u_eye": camera.eye, "u_floor_exitance": tuple(exitance)})
        set_uniforms(self.dry, {"u_view_projection": matrix, "u_albedo": 0})
        set_uniforms(self.sky, {"u_inverse_view_projection":
                                tuple(np.linalg.inv(view_projection).ravel())})
        self.target.use()
        self.ctx.disable(moderngl.DEPTH_TEST)   # the sky is behind everything: no depth
        self.sky_vao.render(moderngl.TRIANGLES, vertices=3)
        self.ctx.enable(moderngl.DEPTH_TEST)
        self.dry_vao.render(moderngl.TRIANGLES)
        self.water_vao.render(moderngl.TRIANGLES)
        rays = self.target.read()   # each ray's radiance, SUPERSAMPLE^2 per pixel
        return rays.reshape(height, SUPERSAMPLE, width, SUPERSAMPLE, 3).mean(axis=(1, 3))

    def release(self) -> None:
        """Free every GL object."""
        self._gl.release()
