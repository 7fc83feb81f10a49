"""The pool render (``caustics render pool``): a finished pool (``caustics pool``)
seen through a camera, as in Figures 7 and 8 of Stam 1997, every frame into a
render folder.

The pool's folder holds everything but the camera: per frame the floor's and
the walls' caustic irradiance and the water surface, and in its manifest the
box (``world_size``, the walls' places) and the bake's light (depth, sun, ior,
absorption, loop).  Light: the water's index and Beer-Lambert absorption are
the bake's viewing ones (:attr:`caustics.model.params.BakeParams.viewing_ior`,
``viewing_absorption``: a default clear-pool tint when the bake had none, and
then only the view ray and the sky light are tinted: the caustic maps keep
their clear-water light).  Pictures
are tone-mapped at one fixed EXPOSURE, so frames, renders and cameras compare;
the files are written by :mod:`caustics.formats.render`.

:class:`PoolRenderer` draws a frame (GL) in three passes into one
:class:`caustics.gl.target.SceneTarget`: the sky behind everything
(glsl/scenes/sky_background.frag), the dry surfaces (the deck around the pool at
the walls' top and the walls' inner faces, glsl/scenes/scene_dry.*), and the
water (glsl/scenes/pool_water.*): the pool's own height and normal maps displace
a vertex grid, and each fragment reflects the sky and refracts into the box,
whose floor or wall it meets analytically and lights from the pool's caustic
images.  Plain numpy in (:class:`PoolFrame`), a float32 picture out.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from contextlib import ExitStack, nullcontext
from dataclasses import dataclass
from pathlib import Path

import moderngl
import numpy as np

from caustics import formats
from caustics.core.errors import CausticsError
from caustics.core.frames import check_frames
from caustics.core.progress import ProgressFn
from caustics.core.shared import WALLS
from caustics.formats import pool as pool_format
from caustics.formats import render as render_format
from caustics.formats.pool import PoolManifest
from caustics.formats.render import PoolView, RenderCamera, RenderFrame, RenderManifest, RenderVideo
from caustics.gl.context import GL, GLObjects
from caustics.gl.shaders import program, set_uniforms
from caustics.gl.target import SceneTarget, check_picture
from caustics.light import optics
from caustics.model.params import BakeParams
from caustics.scenes.albedo import load_albedo, pool_tiles
from caustics.scenes.camera import Camera
from caustics.transport.refraction import grid_triangles

DECK_REACH = 200.0   # m: the deck runs this far from the pool, to near the horizon
DECK_ALBEDO = (0.45, 0.42, 0.38)   # linear RGB of pale stone paving
NEAR, FAR = 0.05, 1000.0            # m: clip distances
SUPERSAMPLE = 2      # rays per pixel side: each pixel is the mean of 2 x 2 rays
GLINT_SCALE = 4.0    # the sun's disc in reflections, x its solid angle (see sky.glsl)
MESH_CELLS = 256     # the water mesh's cells along the pool's longer side, at least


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
    at (u, v) (glsl/scenes/scene_dry.frag); the water hides what is under it."""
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
        self.sky = self._gl.keep(program(ctx, "common/fullscreen.vert",
                                         "scenes/sky_background.frag"))
        self.dry = self._gl.keep(program(ctx, "scenes/scene_dry.vert", "scenes/scene_dry.frag"))
        self.water = self._gl.keep(program(ctx, "scenes/pool_water.vert", "scenes/pool_water.frag"))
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
            "u_wall_left": [g.walls[w].left for w in WALLS],
            "u_wall_along": [g.walls[w].along for w in WALLS],
            "u_wall_length": [g.walls[w].length for w in WALLS]})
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
                       for w in WALLS}}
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


PRESETS = ("fig7", "fig8")
# Linear multiplier on radiance before tone.tonemap: a white diffuse surface under
# an overhead sun (radiance 1/pi) is exposed to 1, a light grey.
EXPOSURE = math.pi
ALBEDO_PIXELS_PER_M = 256   # the tile albedo's resolution: 3 pixels per grout line
MAX_ALBEDO_SIDE = 4096      # pixels: larger floors get a coarser albedo
MAX_PICTURE_SIDE = 8192     # pixels a side of a rendered frame
MAX_FLOOR_SIDE = 4096       # pixels: larger floors are drawn from a coarser MIP level


@dataclass(frozen=True)
class PoolRenderOptions:
    """``size`` (width, height) pixels, ``frames`` of the pool (None: all it has),
    ``camera`` (None: the ``preset`` view, "fig7" the whole pool from its south-west
    corner or "fig8" a close-up of the far wall), ``albedo`` an image laid over the
    floor and repeated on the walls (None: square pool tiles), ``video`` the MP4
    and GIF."""

    size: tuple[int, int] = (640, 360)
    frames: list[int] | None = None
    camera: Camera | None = None
    preset: str = "fig7"
    albedo: Path | None = None
    video: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.size, (tuple, list)) or len(self.size) != 2 or not all(
                isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= MAX_PICTURE_SIDE
                for v in self.size):
            raise CausticsError(f"picture size {self.size!r} must be (width, height) pixels, "
                                f"1 to {MAX_PICTURE_SIDE} each: use e.g. --size 640x360")
        if not isinstance(self.video, bool):
            raise CausticsError(f"video {self.video!r} must be True or False")
        if self.video:
            render_format.check_video_size(*self.size)
        if self.preset not in PRESETS:
            raise CausticsError(f"camera preset {self.preset!r} is unknown: use one of "
                                f"{', '.join(PRESETS)}")
        if self.camera is not None and not isinstance(self.camera, Camera):
            raise CausticsError(f"camera {self.camera!r} must be a caustics.scenes.camera.Camera "
                                "(or None for the preset)")


@dataclass(frozen=True)
class Pool:
    """A finished pool folder read back: its manifest, the bake's parameters and the
    box the renderer draws."""

    path: Path
    manifest: PoolManifest
    params: BakeParams
    geometry: PoolGeometry


def read_pool(pool_dir: str | Path) -> Pool:
    """The pool at ``pool_dir``, checked to have what a render needs (walls, surface)."""
    path = Path(pool_dir)
    manifest, params = pool_format.read_scene_pool(path, "a render")
    return Pool(path, manifest, params, _geometry(manifest, params))


def _geometry(manifest: PoolManifest, params: BakeParams) -> PoolGeometry:
    """The box and its light from a pool's manifest (which has walls and a surface)
    and its bake's parameters."""
    walls = {name: WallPlace(w.left, w.u, w.normal, w.length_m)
             for name, w in ((n, manifest.walls.entry(n)) for n in WALLS)}
    sun = optics.sun_direction(params.sun_elevation, params.sun_azimuth)
    return PoolGeometry(
        size=manifest.world_size, depth=params.depth, freeboard=manifest.freeboard,
        vertices=manifest.surface_vertices, walls=walls,
        wall_image_depth=manifest.walls.north.pixels[1] * params.pixel_size,
        to_sun=tuple(-c for c in sun), ior=params.viewing_ior,
        absorption=params.viewing_absorption)


def preset_camera(geometry: PoolGeometry, preset: str) -> Camera:
    """The ``preset`` view of a pool: "fig7" from above its south-west corner,
    looking down across it at the far (north-east) corner, the whole pool in view;
    "fig8" a close-up from above the water of the floor and the far (north) wall."""
    w, length = geometry.size
    d, span = geometry.depth, max(geometry.size)
    if preset == "fig7":
        return Camera((-0.18 * w, -0.4 * length, geometry.freeboard + 0.55 * span),
                      (0.6 * w, 0.62 * length, -d), 45.0)
    return Camera((0.45 * w, 0.45 * length, 0.35 * d + 0.15 * span),
                  (0.55 * w, 0.95 * length, -0.6 * d), 45.0)


def check_camera(geometry: PoolGeometry, camera: Camera) -> None:
    """CausticsError unless the eye is above the water and the deck (the render
    looks into the pool from the air)."""
    x, y, z = camera.eye
    w, length = geometry.size
    # The farthest point of the box must lie within the far clip, or the pool is cut.
    reach = math.dist(camera.eye, (w / 2, length / 2, -geometry.depth / 2)) \
        + math.hypot(w, length, geometry.depth) / 2
    if reach > FAR:
        raise CausticsError(f"camera eye {camera.eye} is {reach:.4g} m from the pool's far "
                            f"side, beyond the {FAR:g} m the render draws: move the camera "
                            "closer")
    inside = 0.0 <= x <= w and 0.0 <= y <= length
    if z < -geometry.depth:
        raise CausticsError(f"camera eye {camera.eye} is under the pool's floor "
                            f"(z = {-geometry.depth:g} m): put it above the water, z > 0")
    top = 0.0 if inside else geometry.freeboard
    if z <= top:
        where = "in the water" if inside else "under the deck"
        raise CausticsError(f"camera eye {camera.eye} is {where} (z must exceed {top:g} m "
                            "there): the render looks into the pool from the air")


def pool_albedo(options: PoolRenderOptions, size: tuple[float, float]) -> np.ndarray:
    """The floor's albedo image (walls repeat it): the option's image, or pool tiles."""
    if options.albedo is not None:
        return load_albedo(options.albedo)
    density = min(ALBEDO_PIXELS_PER_M, int(MAX_ALBEDO_SIDE / max(size)))
    return pool_tiles(*size, max(density, 1))


def _frames(pool: Pool, wanted: list[int] | None) -> list[int]:
    have = sorted(pool.manifest.frames)
    frames = check_frames(have if wanted is None else list(wanted), pool.manifest.loop_frames)
    missing = [f for f in frames if f not in have]
    if missing:
        raise CausticsError(f"frame {missing[0]} is not in pool {pool.path} (it has frames "
                            f"{have[0]}-{have[-1]} of {len(have)}): choose --frames among "
                            "them, or make the pool with all frames")
    return frames


def _frame_inputs(pool: Pool, frame: int) -> PoolFrame:
    """The pool's files of ``frame`` as the renderer's RGB inputs."""
    manifest = pool.manifest
    entry = manifest.frame(frame)

    def rgb(image: np.ndarray) -> np.ndarray:
        return np.broadcast_to(image, image.shape[:2] + (3,))

    walls = pool_format.read_walls(pool.path, manifest, entry)
    water = pool_format.read_surface(pool.path, manifest, entry)
    floor = pool_format.read_floor(pool.path, manifest, entry, MAX_FLOOR_SIDE)
    return PoolFrame(rgb(floor),
                     {name: rgb(image) for name, image in walls.items()},
                     water["height"], water["normal"])


def render_pool(gl: GL, pool_dir: str | Path, out: str | Path,
                options: PoolRenderOptions = PoolRenderOptions(),
                progress: ProgressFn | None = None) -> RenderManifest:
    """Render the pool at ``pool_dir`` for the selected frames into the render folder
    ``out``; everything is checked before a file is written.  Returns the manifest."""
    with formats.reading(pool_dir):  # an input rebuilt meanwhile is refused
        return _render_pool(gl, pool_dir, out, options, progress)


def _render_pool(gl: GL, pool_dir: str | Path, out: str | Path,
                 options: PoolRenderOptions,
                 progress: ProgressFn | None) -> RenderManifest:
    pool = read_pool(pool_dir)
    camera = options.camera or preset_camera(pool.geometry, options.preset)
    check_camera(pool.geometry, camera)
    check_picture(gl.ctx, options.size, SUPERSAMPLE)
    frames = _frames(pool, options.frames)
    out = formats.check_out(out, formats.RENDER, pool.path)
    albedo = pool_albedo(options, pool.geometry.size)
    fps = pool.manifest.loop_frames / pool.params.surface.water.loop_seconds
    if progress:  # everything is checked: the progress line starts
        progress(0, len(frames), "render pool")
    with ExitStack() as gl_objects:
        renderer = PoolRenderer(gl.ctx, pool.geometry, albedo, options.size)
        gl_objects.callback(renderer.release)
        with formats.building(out, formats.RENDER, (pool.path,)) as staging:
            looping = render_format.whole_loop(frames, pool.manifest.loop_frames)
            with (render_format.LoopVideo(staging, fps, options.size, looping)
                  if options.video else nullcontext()) as video:
                records = [_frame(renderer, pool, camera, frame, staging, video)
                           for frame in _counted(frames, progress)]
                videos = video.close() if video is not None else None
            manifest = _manifest(pool, camera, options, frames, fps, records, videos)
            render_format.write_render_manifest(staging, manifest)
    return manifest


def _counted(frames: list[int], progress: ProgressFn | None) -> Iterator[int]:
    """``frames``, reporting each one done to ``progress``."""
    for k, frame in enumerate(frames):
        yield frame
        if progress:
            progress(k + 1, len(frames), "render pool")


def _frame(renderer: PoolRenderer, pool: Pool, camera: Camera, frame: int, out: Path,
           video: render_format.LoopVideo | None) -> RenderFrame:
    """Render, write and (to ``video``) add one frame; its manifest entry."""
    picture = renderer.render(camera, _frame_inputs(pool, frame))
    names, srgb = render_format.write_frame(out, frame, picture, EXPOSURE)
    if video is not None:
        video.add(srgb)
    time_s = frame * pool.params.surface.water.loop_seconds / pool.manifest.loop_frames
    return RenderFrame(frame=frame, time_s=time_s, **names)


def _manifest(pool: Pool, camera: Camera, options: PoolRenderOptions, frames: list[int],
              fps: float, records: list[RenderFrame], videos: RenderVideo | None
              ) -> RenderManifest:
    g = pool.geometry
    view = PoolView(str(pool.path.resolve()), pool.manifest.bake.params_hash,
                    str(options.albedo) if options.albedo else "pool tiles", g.absorption,
                    pool.params.absorption_source)
    return RenderManifest(
        scene="pool", camera=RenderCamera(camera.eye, camera.target, camera.fov_deg,
                                          None if options.camera else options.preset),
        size=options.size, frames=tuple(frames), loop_frames=pool.manifest.loop_frames,
        fps=fps, exposure=EXPOSURE, radiance=render_format.RADIANCE, ior=g.ior,
        video=videos, files=tuple(records), pool=view, ocean=None)
