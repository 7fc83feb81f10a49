"""The pool render (``caustics render pool``): a finished pool (``caustics pool``)
seen through a camera, as in Figures 7 and 8 of Stam 1997, every frame into a
render folder.

The pool's folder (read by :mod:`caustics.scenes.pool_scene`) holds everything but
the camera: per frame the floor's and
the walls' caustic irradiance and the water surface, and in its manifest the
box (``world_size``, the walls' places) and the bake's light (depth, sun, ior,
absorption, loop).  With a tiles export of the same bake (``--tiles``,
:func:`read_pool_tiles`) the floor's caustics are instead evaluated at each
shaded point by ``glsl/library/caustics_mapping.glsl`` over the pool's cells of
its seed's tiling, and no floor image of the pool is read.  Light: the water's
index and Beer-Lambert absorption are the bake's viewing ones
(:attr:`caustics.model.params.BakeParams.viewing_ior`, ``viewing_absorption``: a
default clear-pool tint when the bake had none, and then only the view ray and
the sky light are tinted: the caustic maps keep their clear-water light).
Pictures are tone-mapped at one fixed EXPOSURE, so frames, renders and cameras
compare; the files are written by :mod:`caustics.formats.render`.

:class:`PoolRenderer` draws a frame (GL) as :mod:`caustics.scenes.pool_draw` says
(the passes, buffers, uniforms and textures, GL-free, which the WebGL page of
``caustics export web`` follows too).  Plain numpy in
(:class:`caustics.scenes.pool_scene.PoolFrame`), a float32 picture out.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import ExitStack, nullcontext
from pathlib import Path

import moderngl
import numpy as np

from caustics import formats
from caustics.core.progress import ProgressFn
from caustics.core.shared import WALLS
from caustics.formats import render as render_format
from caustics.formats.render import (
    RENDER,
    PoolView,
    RenderCamera,
    RenderFrame,
    RenderManifest,
    RenderVideo,
)
from caustics.gl.context import GL, GLObjects
from caustics.gl.shaders import program, set_uniforms
from caustics.gl.target import SceneTarget, check_picture
from caustics.mapping.lookup import FloorMapper
from caustics.scenes.camera import Camera
from caustics.scenes.pool_draw import (
    SUPERSAMPLE,
    TEXTURES,
    PoolGeometry,
    PoolTiles,
    floor_exitance,
    pool_buffers,
    pool_passes,
    pool_samplers,
    scene_uniforms,
    view_uniforms,
)
from caustics.scenes.pool_scene import (
    EXPOSURE,
    Pool,
    PoolFrame,
    PoolRenderOptions,
    check_camera,
    frame_inputs,
    pool_albedo,
    pool_frames,
    preset_camera,
    read_pool,
    read_pool_tiles,
)


class PoolRenderer:
    """The pool's programs, textures and buffers for pictures of ``size`` (width,
    height) pixels, drawn as :func:`pool_passes` say; ``albedo`` (rows, cols, 3)
    covers the floor and repeats on the walls; ``tiles`` lights the floor (None:
    each frame's floor image).  Call :meth:`release`."""

    def __init__(self, gl: GL, geometry: PoolGeometry, albedo: np.ndarray,
                 size: tuple[int, int], tiles: PoolTiles | None = None) -> None:
        self.ctx, self.geometry, self.size, self.tiles = gl.ctx, geometry, size, tiles
        self._gl = GLObjects()
        try:
            self._build(gl, albedo)
        except BaseException:
            self.release()
            raise

    def _build(self, gl: GL, albedo: np.ndarray) -> None:
        ctx, lookup = self.ctx, self.tiles is not None
        width, height = self.size
        self.target = self._gl.keep(SceneTarget(ctx, width * SUPERSAMPLE, height * SUPERSAMPLE))
        self.passes = pool_passes(lookup)
        buffers = pool_buffers(self.geometry)
        self.programs: dict[str, moderngl.Program] = {}
        self._draws: dict[str, tuple[moderngl.VertexArray, int | None]] = {}
        for p in self.passes:
            prog = self.programs[p.name] = self._gl.keep(
                program(ctx, p.vertex, p.fragment, defines=p.defines))
            b = buffers[p.name]
            content = [] if b.vertices is None else [(
                self._gl.keep(ctx.buffer(b.vertices.tobytes())),
                " ".join(f"{n}f" for _, n in b.attributes), *(a for a, _ in b.attributes))]
            indices = None if b.indices is None else self._gl.keep(ctx.buffer(b.indices.tobytes()))
            vao = self._gl.keep(ctx.vertex_array(prog, content, index_buffer=indices,
                                                 index_element_size=4))
            self._draws[p.name] = (vao, b.count if indices is None else None)
        self.mean_albedo = albedo.mean(axis=(0, 1), dtype=np.float64)
        self._textures: dict[str, moderngl.Texture] = {}
        self._made(self._gl.keep(ctx.texture(albedo.shape[1::-1], 3,
                                             np.ascontiguousarray(albedo, "f4").tobytes(),
                                             dtype="f4")), "albedo")
        if lookup:
            # One frame at a time: only the frames drawn are read and held.
            self._mapper = mapper = self._gl.keep(
                FloorMapper(gl, self.tiles.path, self.tiles.seed, still=True))
            if self.tiles.variant_means is None:   # tiles.json's means of every frame
                self.tiles = self.tiles.lit(mapper.variant_means)
            self._textures.update({"caustics_atlas": mapper.atlas, "caustics_table": mapper.table,
                                   "caustics_scales": mapper.scales, "caustics_means": mapper.means,
                                   "caustics_variant_cache": mapper.cache.write(
                                       self.tiles.variants)})
        samplers = pool_samplers(lookup)
        # One texture unit per texture, in a fixed order, the same for every pass.
        self._units = {name: unit for unit, name in enumerate(
            dict.fromkeys(t for uses in samplers.values() for t in uses.values()))}
        for name, values in scene_uniforms(self.geometry, self.tiles, self.size,
                                           still=True).items():
            set_uniforms(self.programs[name], {
                **values, **{u: self._units[t] for u, t in samplers[name].items()}})

    def _made(self, tex: moderngl.Texture, name: str) -> None:
        """Give ``tex`` the filtering and wrapping TEXTURES says for ``name``."""
        spec = TEXTURES[name]
        if spec.mipmaps:
            tex.build_mipmaps()
        tex.filter = getattr(moderngl, spec.min_filter), getattr(moderngl, spec.mag_filter)
        tex.repeat_x = tex.repeat_y = spec.wrap == "REPEAT"
        tex.anisotropy = spec.anisotropy
        self._textures[name] = tex

    def _upload(self, name: str, image: np.ndarray) -> None:
        """Upload ``image`` (rows, cols[, c]) float32 as texture ``name`` (made on first
        use, rewritten after)."""
        data = np.ascontiguousarray(image, dtype="f4")
        if name not in self._textures:
            components = 1 if data.ndim == 2 else data.shape[2]
            self._made(self._gl.keep(self.ctx.texture(data.shape[1::-1], components,
                                                      dtype="f4")), name)
        self._textures[name].write(data.tobytes())

    def render(self, camera: Camera, frame: PoolFrame, time_s: float) -> np.ndarray:
        """The picture (height, width, 3) float32 radiance, row 0 at the top, of
        ``frame`` at ``time_s`` (s of the loop: the tiles' frames are looked up then)."""
        width, height = self.size
        images = {"height": frame.height, "normal": frame.normal,
                  **{f"wall_light:{w}": frame.walls[w] for w in WALLS}}
        if self.tiles is None:
            images["floor_light"] = frame.floor
            light = frame.floor.mean(axis=(0, 1), dtype=np.float64)
        else:
            light = self.tiles.floor_irradiance(time_s)
            self._mapper.show(frame.index)
        for name, image in images.items():
            self._upload(name, image)
        for name, unit in self._units.items():
            self._textures[name].use(unit)
        views = view_uniforms(self.geometry, camera, self.size, time_s,
                              floor_exitance(self.mean_albedo, light), self.tiles is not None)
        self.target.use()
        for p in self.passes:
            set_uniforms(self.programs[p.name], views[p.name])
            (self.ctx.enable if p.depth_test else self.ctx.disable)(moderngl.DEPTH_TEST)
            vao, count = self._draws[p.name]
            if count is None:
                vao.render(moderngl.TRIANGLES)
            else:
                vao.render(moderngl.TRIANGLES, vertices=count)
        rays = self.target.read()   # each ray's radiance, SUPERSAMPLE^2 per pixel
        return rays.reshape(height, SUPERSAMPLE, width, SUPERSAMPLE, 3).mean(axis=(1, 3))

    def release(self) -> None:
        """Free every GL object."""
        self._gl.release()




def render_pool(gl: GL, pool_dir: str | Path, out: str | Path,
                options: PoolRenderOptions = PoolRenderOptions(),
                progress: ProgressFn | None = None, force: bool = False) -> RenderManifest:
    """Render the pool at ``pool_dir`` for the selected frames into the render folder
    ``out``; everything is checked before a file is written.  ``force`` moves what a
    user added to an earlier ``out`` aside.  Returns the manifest."""
    inputs = (pool_dir,) if options.tiles is None else (pool_dir, options.tiles)
    with formats.reading(*inputs):  # an input rebuilt meanwhile is refused
        return _render_pool(gl, pool_dir, out, options, progress, force)


def _render_pool(gl: GL, pool_dir: str | Path, out: str | Path,
                 options: PoolRenderOptions,
                 progress: ProgressFn | None, force: bool) -> RenderManifest:
    pool = read_pool(pool_dir, floor=options.tiles is None)
    camera = options.camera or preset_camera(pool.geometry, options.preset)
    check_camera(pool.geometry, camera)
    check_picture(gl.ctx, options.size, SUPERSAMPLE)
    frames = pool_frames(pool, options.frames)
    inputs = (pool.path,) if options.tiles is None else (pool.path, Path(options.tiles))
    out = formats.check_out(out, RENDER, *inputs, force=force)
    tiles = None if options.tiles is None else read_pool_tiles(options.tiles, pool, light=False)
    albedo = pool_albedo(options, pool.geometry.size)
    fps = pool.manifest.loop_frames / pool.params.surface.water.loop_seconds
    if progress:  # everything is checked: the progress line starts
        progress(0, len(frames), "render pool")
    with ExitStack() as gl_objects:
        renderer = PoolRenderer(gl, pool.geometry, albedo, options.size, tiles)
        gl_objects.callback(renderer.release)
        with formats.building(out, RENDER, inputs, force=force) as staging:
            looping = render_format.whole_loop(frames, pool.manifest.loop_frames)
            with (render_format.LoopVideo(staging, fps, options.size, looping)
                  if options.video else nullcontext()) as video:
                records = [_frame(renderer, pool, camera, frame, staging, video)
                           for frame in _counted(frames, progress)]
                videos = video.close() if video is not None else None
            manifest = _manifest(pool, camera, options, frames, fps, records, videos)
            formats.write_typed(staging, RENDER, manifest)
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
    time_s = frame * pool.params.surface.water.loop_seconds / pool.manifest.loop_frames
    picture = renderer.render(camera, frame_inputs(pool, frame, renderer.tiles is None),
                              time_s)
    names, srgb = render_format.write_frame(out, frame, picture, EXPOSURE)
    if video is not None:
        video.add(srgb)
    return RenderFrame(frame=frame, time_s=time_s, **names)


def _manifest(pool: Pool, camera: Camera, options: PoolRenderOptions, frames: list[int],
              fps: float, records: list[RenderFrame], videos: RenderVideo | None
              ) -> RenderManifest:
    g = pool.geometry
    view = PoolView(str(pool.path.resolve()), pool.manifest.bake.params_hash,
                    str(options.albedo) if options.albedo else "pool tiles", g.absorption,
                    pool.params.absorption_source,
                    None if options.tiles is None else str(Path(options.tiles).resolve()))
    return RenderManifest(
        scene="pool", camera=RenderCamera(camera.eye, camera.target, camera.fov_deg,
                                          None if options.camera else options.preset),
        size=options.size, frames=tuple(frames), loop_frames=pool.manifest.loop_frames,
        fps=fps, exposure=EXPOSURE, radiance=render_format.RADIANCE, ior=g.ior,
        video=videos, files=tuple(records), pool=view, ocean=None)
