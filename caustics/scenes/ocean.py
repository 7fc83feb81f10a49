"""``caustics render ocean``: the open sea of Stam 1997's Figure 9, 3600 instanced tiles.

A window of ``tiles`` = (columns, rows) cells of the seed's aperiodic tiling is
laid on the sea, cell (row, col) over x in [col L, (col+1) L], y in
[(rows-1-row) L, (rows-row) L] (row 0 north, the package conventions), and
drawn in one instanced draw: the tiles' mesh exists once (the bake's (N+1)^2
vertex grid), each frame's water once (a texture array, one layer per tile
variant, of every vertex's unit normal and height), and each instance reads its
cell's variant from a small integer texture by ``gl_InstanceID``.  So the GPU
holds the same buffers for 36 tiles as for 3600, apart from that cells texture
(4 bytes a cell), and draws one pass of full-screen background and one
instanced draw per frame (:data:`DRAW_CALLS`), up to :data:`MAX_DRAW_TRIANGLES`.

The work is bounded (:func:`check_budget`, before anything is made): a frame's
water triangles by :data:`MAX_FRAME_TRIANGLES`, and a sea of more than
:data:`MAX_DRAW_TRIANGLES` is drawn in bands of whole rows, one instanced draw
each (:func:`draw_bands`), finished one at a time: a GL draw cannot be
interrupted, and Ctrl-C or SIGTERM is honoured between two.  A band starting at
row r0 reads its own cells texture, the window's rows r0 to the last: the shader
then places its instances (from ``gl_InstanceID`` and that texture's size) at
their own cells, with the same vertex arithmetic as one draw of the whole sea.

Shading (glsl/scenes/ocean_sea.glsl): the sky and the sun (glsl/scenes/sky.glsl) reflected
through the water's normals, Fresnel-weighted, the deep water's colour
transmitted, and haze towards the horizon's colour with distance.  The horizon:
beyond the tiles the sea goes on as the still plane z = 0 shaded with the
tiles' mean normal (whose shortening widens the sun's glint the way the
tiles' slopes do), the tiles' last :data:`FADE_TILES` tiles blend into it, and
the haze takes both to the sky's horizon colour at infinity, so the window's
edge is no cliff and the sea meets the sky at the true horizon.

The water is the bake's (the waves it refracted), lit by its own sun
(``sun``, by default low ahead of the default camera: a glitter path).
Memory: every variant's surface spectra (as a tile export's), one frame's water
layers and the picture; independent of the number of tiles but for the cells.
"""

from __future__ import annotations

import math
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path

import moderngl
import numpy as np

from caustics import formats
from caustics.core import limits
from caustics.core.errors import CausticsError
from caustics.core.frames import check_frames
from caustics.core.progress import ProgressFn
from caustics.formats import render as render_format
from caustics.formats.bake import Bake
from caustics.formats.render import (
    OceanView,
    RenderCamera,
    RenderFrame,
    RenderManifest,
    RenderVideo,
    Sun,
)
from caustics.gl import shaders
from caustics.gl.context import GL, GLObjects
from caustics.gl.target import SceneTarget, check_picture
from caustics.io import tone
from caustics.light import optics
from caustics.model.params import water_spectra
from caustics.scenes.camera import Camera
from caustics.tiling import ammann as tiling
from caustics.transport.refraction import grid_triangles
from caustics.water.kernel import FieldSpectrum
from caustics.water.waves import harmonics_bound

DRAW_CALLS = 2          # per frame: the background (sky and the sea beyond) + the tiles,
                        # for a sea of one band (draw_bands); one more for each further band
FADE_TILES = 3.0        # tiles: the patch's border strip that fades into the sea beyond
MAX_TILES = 1024        # tiles a side: 10^6 instances, a texture side GPUs take
# Water triangles (2 N^2 a tile) of one draw and of one frame.  Measured here (Mesa
# llvmpipe, LLVM 15, 2 cores that other work shared; the default camera, each draw
# finished): Figure 9's default, 60x60 tiles of a default bake's N = 128 (118 M
# triangles), took 29-33 s a frame at 640x360 in 30 draws of at most 2.0 s each (2.4 s
# at 7680x4320, 11 s there while another render ran); 64x64 tiles of N = 128 (2^27)
# took 46 s, and 1024x1024 of N = 8 (2^27) 12 s in draws of at most 0.6 s.  So a signal
# waits about 2 s, and a frame of MAX_FRAME_TRIANGLES, which holds the default with 14 %
# to spare, takes under a minute.
MAX_DRAW_TRIANGLES = 2**22
MAX_FRAME_TRIANGLES = 2**27
EYE_HEIGHT = 1.5        # the default eye, in tile sides above the still water
LOOK_AHEAD = 15.0       # the default target on the water, in tile sides ahead (north)
FOV_DEG = 40.0          # the default vertical field of view
SKY_WHITE = 5.0        # the tone curve's white, in medians of the sky's radiance
MIN_EYE_HEIGHT = 1e-3   # m: the camera must be above the still water


@dataclass(frozen=True)
class OceanOptions:
    """What to render: the picture's ``size`` (width, height) pixels, ``tiles``
    (columns, rows) of the seed's tiling, ``frames`` (None = the whole loop), the
    ``camera`` (None = :func:`default_camera`), whether to write the loop
    ``video``, the ``sun`` (elevation, compass azimuth in degrees), the haze's
    ``haze_m`` (m: the distance over which the sea fades by 1/e towards the
    horizon's colour; None = clear air) and ``deep_water``, the radiance (RGB, in
    the sun's irradiance per steradian) that the water below the surface sends up."""

    size: tuple[int, int] = (640, 360)
    tiles: tuple[int, int] = (60, 60)
    seed: int = 0
    frames: list[int] | None = None
    camera: Camera | None = None
    video: bool = True
    sun: tuple[float, float] = (12.0, 0.0)
    haze_m: float | None = 80.0
    deep_water: tuple[float, float, float] = (0.0004, 0.0022, 0.0034)

    def __post_init__(self) -> None:
        if not isinstance(self.size, (tuple, list)) or len(self.size) != 2 or not all(
                isinstance(v, int) and not isinstance(v, bool) and 1 <= v <= limits.GL_MAX_SIDE
                for v in self.size):
            raise CausticsError(f"picture size {self.size!r} must be (width, height) pixels, "
                                f"1 to {limits.GL_MAX_SIDE} each, e.g. (640, 360)")
        if not isinstance(self.tiles, (tuple, list)) or len(self.tiles) != 2:
            raise CausticsError(f"ocean tiles {self.tiles!r} must be (columns, rows), "
                                "e.g. (60, 60)")
        columns, rows = tiling.check_size(*self.tiles)
        if max(columns, rows) > MAX_TILES:
            raise CausticsError(f"ocean tiles {columns}x{rows} are too many: use at most "
                                f"{MAX_TILES} a side")
        tiling.check_tiling_seed(self.seed)
        if self.frames is not None and (isinstance(self.frames, (str, bytes)) or not all(
                isinstance(f, (int, np.integer)) and not isinstance(f, bool) and f >= 0
                for f in self.frames)):
            raise CausticsError(f"frames {self.frames!r} must be a list of frame numbers "
                                ">= 0, or None for all")
        if self.camera is not None and not isinstance(self.camera, Camera):
            raise CausticsError(f"ocean camera {self.camera!r} must be a Camera or None")
        if self.camera is not None and self.camera.eye[2] < MIN_EYE_HEIGHT:
            raise CausticsError(f"ocean camera eye z {self.camera.eye[2]:g} m is not above "
                                f"the water: give an eye z of at least {MIN_EYE_HEIGHT:g} m")
        if not isinstance(self.video, bool):
            raise CausticsError(f"video {self.video!r} must be True or False")
        self._check_light()

    def _check_light(self) -> None:
        if not isinstance(self.sun, (tuple, list)) or len(self.sun) != 2:
            raise CausticsError(f"sun {self.sun!r} must be (elevation, azimuth) in degrees, "
                                "e.g. (12, 0)")
        optics.sun_direction(*self.sun)  # checks the elevation
        if self.haze_m is not None and (isinstance(self.haze_m, bool)
                                        or not isinstance(self.haze_m, (int, float))
                                        or not math.isfinite(self.haze_m) or self.haze_m <= 0):
            raise CausticsError(f"haze {self.haze_m!r} m must be a distance > 0, or None "
                                "for clear air")
        if not isinstance(self.deep_water, (tuple, list)) or len(self.deep_water) != 3 \
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                           and math.isfinite(v) and v >= 0 for v in self.deep_water):
            raise CausticsError(f"deep water {self.deep_water!r} must be three radiances "
                                ">= 0 (R, G, B), e.g. (0.0004, 0.0022, 0.0034)")

    def sun_towards(self) -> tuple[float, float, float]:
        """The unit vector from the sea towards the sun (world frame)."""
        return tuple(-c for c in optics.sun_direction(*self.sun))  # type: ignore[return-value]


def default_camera(tiles: tuple[int, int], tile_size: float) -> Camera:
    """Fig. 9's view: low above the middle of the window's south edge, looking north
    over the tiles towards the horizon (which lies above the picture's centre)."""
    x = tiles[0] * tile_size / 2
    return Camera((x, 0.0, EYE_HEIGHT * tile_size), (x, LOOK_AHEAD * tile_size, 0.0), FOV_DEG)


def lay_cells(tiles: tuple[int, int], seed: int, bake: Bake) -> np.ndarray:
    """The tile variant of each cell of the window, (rows, columns), as
    :func:`caustics.pool.make.lay_cells` lays a pool of that size and seed."""
    columns, rows = tiles
    return bake.variants.assign(tiling.aperiodic(columns, rows, seed, margin=1))


def water_layers(spectra: list[FieldSpectrum], frame: int) -> np.ndarray:
    """Every variant's water at ``frame``: float32 (variants, N+1, N+1, 4) of the unit
    normal (x, y, z) and the height (m) at each vertex, [i, j] = vertex row i, column j."""
    layers = []
    for spectrum in spectra:
        water = spectrum.frame(frame)
        layers.append(np.concatenate([optics.normals(water["grad_x"], water["grad_y"]),
                                      water["height"][..., None]], axis=-1))
    return np.stack(layers).astype(np.float32)


def draw_bands(tiles: tuple[int, int], tile_res: int) -> list[tuple[int, int]]:
    """The (first, end) rows of each instanced draw of a sea of ``tiles`` (columns,
    rows) tiles of ``tile_res`` N: as many whole rows a draw as keep it within
    :data:`MAX_DRAW_TRIANGLES` (2 N^2 a tile), at least one."""
    columns, rows = tiles
    step = max(1, MAX_DRAW_TRIANGLES // (columns * 2 * tile_res**2))
    return [(first, min(first + step, rows)) for first in range(0, rows, step)]


def memory_estimate(bake: Bake, options: OceanOptions) -> int:
    """Peak bytes: every variant's spectra, a frame's water layers (numpy and GL with
    mipmaps, about 100 bytes a vertex), the picture (target, read-back and the
    encoders, about 80 bytes a pixel) and the cells (the tiling's arrays and the
    manifest's list, about 40 bytes a cell, and 4 bytes a cell in each band's cells
    texture, which holds the rows from the band's first on)."""
    surface = bake.params.rendered_surface
    vertices = len(bake.params.tiles) * (surface.tile_res + 1) ** 2
    spectra = vertices * 48 * harmonics_bound(surface.water, surface.geometry)
    width, height = options.size
    columns, rows = options.tiles
    textures = 4 * columns * sum(rows - first for first, _ in
                                 draw_bands(options.tiles, surface.tile_res))
    return (spectra + 100 * vertices + 80 * width * height + 40 * columns * rows
            + textures)


def check_budget(bake: Bake, options: OceanOptions) -> None:
    """CausticsError (one line: the limit and the fix) unless the sea of ``options``
    on ``bake``'s tiles fits :data:`caustics.core.limits.MEMORY_BUDGET` and the work
    budget: a frame within :data:`MAX_FRAME_TRIANGLES` and a row of tiles within
    :data:`MAX_DRAW_TRIANGLES` (a draw is whole rows).  Makes nothing: the command
    calls it before a GL context exists."""
    (columns, rows), (width, height) = options.tiles, options.size
    n = bake.params.rendered_surface.tile_res
    limits.check_memory(f"an ocean of {width}x{height} pixels and {columns}x{rows} tiles",
                        memory_estimate(bake, options), "use a smaller --size or fewer "
                        "--tiles, or a bake with a lower --tile-res")
    per_tile = 2 * n * n
    most_columns = MAX_DRAW_TRIANGLES // per_tile
    if columns * rows * per_tile > MAX_FRAME_TRIANGLES:
        side = min(math.isqrt(MAX_FRAME_TRIANGLES // per_tile), most_columns, MAX_TILES)
        raise CausticsError(
            f"ocean tiles {columns}x{rows} of {n}x{n} cells are {columns * rows * per_tile} "
            f"triangles a frame, more than the {MAX_FRAME_TRIANGLES} a frame may have "
            "(up to a minute a frame on Mesa llvmpipe): use at most "
            f"{MAX_FRAME_TRIANGLES // per_tile} tiles in all, e.g. --tiles {side}x{side}, "
            "or a bake with a lower --tile-res")
    if columns > most_columns:
        fewer = f"use at most {most_columns} columns of --tiles, or" if most_columns else "use"
        raise CausticsError(
            f"ocean tiles {columns}x{rows}: a row of {columns} tiles of {n}x{n} cells is "
            f"{columns * per_tile} triangles, more than the {MAX_DRAW_TRIANGLES} one draw "
            f"may have (a draw is whole rows, and Ctrl-C waits for it): {fewer} a bake "
            "with a lower --tile-res")


class OceanRenderer:
    """GL: the sea of tile variants ``cells`` ((rows, columns) variant ids), each
    tile an N x N grid of side ``tile_size`` m, ``variants`` layers of water, into
    ``size`` (width, height) pictures, in the :func:`draw_bands` of the sea.  Call
    :meth:`release`."""

    def __init__(self, gl: GL, cells: np.ndarray, tile_res: int, tile_size: float,
                 variants: int, size: tuple[int, int]) -> None:
        self.ctx, self.size, self.cells = gl.ctx, size, np.asarray(cells, dtype=np.int32)
        self.tile_res, self.tile_size = tile_res, tile_size
        rows, columns = self.cells.shape
        self._gl = GLObjects()
        try:
            self._build(variants, rows, columns)
        except BaseException:
            self._gl.release()
            raise

    def _build(self, variants: int, rows: int, columns: int) -> None:
        n, ctx = self.tile_res, self.ctx
        self.target = self._gl.keep(SceneTarget(ctx, *self.size))
        self.tiles = self._gl.keep(shaders.program(ctx, "scenes/ocean.vert", "scenes/ocean.frag"))
        self.far = self._gl.keep(shaders.program(ctx, "common/fullscreen.vert",
                                                 "scenes/ocean_far.frag"))
        i, j = np.mgrid[0:n + 1, 0:n + 1]
        self.vertices = self._gl.keep(ctx.buffer(np.stack([j, i], -1).astype("i4").tobytes()))
        self.indices = self._gl.keep(ctx.buffer(grid_triangles(n, n).tobytes()))
        self.water = self._gl.keep(ctx.texture_array((n + 1, n + 1, variants), 4, dtype="f4"))
        self.water.filter = moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR
        self.water.repeat_x = self.water.repeat_y = False
        self.bands = draw_bands((columns, rows), n)
        self.cell_textures = []  # a band's: the window's rows from its first on
        for first, _ in self.bands:
            texture = self._gl.keep(ctx.texture((columns, rows - first), 1,
                                                self.cells[first:].tobytes(), dtype="i4"))
            texture.filter = moderngl.NEAREST, moderngl.NEAREST
            self.cell_textures.append(texture)
        self.tile_vao = self._gl.keep(ctx.vertex_array(
            self.tiles, [(self.vertices, "2i", "in_vertex")], self.indices))
        self.far_vao = self._gl.keep(ctx.vertex_array(self.far, []))
        size = self.tile_size
        shaders.set_uniforms(self.tiles, {
            "u_cells": 0, "u_water": 1, "u_tile_res": n, "u_tile_size": size,
            "u_patch": (0.0, 0.0, columns * size, rows * size),
            "u_fade_m": size * min(FADE_TILES, min(rows, columns) / 4)})
        shaders.set_uniforms(self.far, {"u_picture": tuple(map(float, self.size))})

    def gpu_bytes(self) -> dict[str, int]:
        """Bytes of each GL buffer and texture the renderer holds (mipmaps and the
        target's depth included), by name."""
        (cols, rows, layers), width, height = self.water.size, *self.size
        levels = sum((cols >> k or 1) * (rows >> k or 1)
                     for k in range(max(cols, rows).bit_length()))
        cells = sum(4 * texture.width * texture.height for texture in self.cell_textures)
        return {"grid vertices": self.vertices.size, "grid indices": self.indices.size,
                "water": 16 * levels * layers, "cells": cells, "target": 20 * width * height}

    @property
    def draw_calls(self) -> int:
        """Draws a frame takes: the background and one per band of rows."""
        return 1 + len(self.bands)

    def render(self, layers: np.ndarray, camera: Camera, look: dict[str, object]
               ) -> np.ndarray:
        """One picture, float32 (height, width, 3) linear radiance, row 0 at the top,
        of the water ``layers`` (:func:`water_layers`) seen by ``camera``; ``look``
        holds the sea's uniforms (:func:`sea_uniforms`)."""
        self.water.write(np.ascontiguousarray(layers, dtype="f4").tobytes())
        self.water.build_mipmaps()
        width, height = self.size
        view = camera.view()
        eye_height = camera.eye[2] - float(layers[..., 3].max())
        far = 2.0 * (np.linalg.norm(camera.eye) + self.tile_size * max(self.cells.shape))
        projection = camera.projection(width / height, max(eye_height, 1e-3) / 10, far)
        frame = {"u_eye": tuple(map(float, camera.eye)),
                 "u_far_normal": tuple(map(float, layers[..., :3].mean(axis=(0, 1, 2)))),
                 **look}
        shaders.set_uniforms(self.far, {**frame, "u_inverse_view_projection": tuple(
            np.linalg.inv(view.astype(np.float64) @ projection).astype("f4").ravel())})
        shaders.set_uniforms(self.tiles, {**frame, "u_view": tuple(view.ravel()),
                                          "u_projection": tuple(projection.ravel())})
        self.target.use()
        self.water.use(location=1)
        self.ctx.disable(moderngl.DEPTH_TEST)  # the background is behind everything
        self.far_vao.render(moderngl.TRIANGLES, vertices=3)
        self.ctx.enable(moderngl.DEPTH_TEST)
        columns = self.cells.shape[1]
        for (first, end), cells in zip(self.bands, self.cell_textures, strict=True):
            cells.use(location=0)
            self.tile_vao.render(moderngl.TRIANGLES, instances=(end - first) * columns)
            # The driver queues draws: waiting for each here bounds the time spent in one
            # GL call, after which Python delivers a pending Ctrl-C or SIGTERM.
            self.ctx.finish()
        return self.target.read()

    def release(self) -> None:
        """Free the GL objects."""
        self._gl.release()


def sea_uniforms(options: OceanOptions, ior: float) -> dict[str, object]:
    """The sea's light (glsl/scenes/ocean_sea.glsl) for ``options`` and the water's ``ior``."""
    return {"u_to_sun": options.sun_towards(), "u_ior": float(ior),
            "u_deep_water": tuple(map(float, options.deep_water)),
            "u_haze_per_m": 0.0 if options.haze_m is None else 1.0 / options.haze_m}


def exposure(picture: np.ndarray, camera: Camera) -> float:
    """The exposure that puts :data:`SKY_WHITE` times the median of the sky the
    ``camera`` sees (of the whole picture, if it sees none) at the tone curve's
    white: the sky and the sea's reflections of it show, while the sun and its
    glints, hundreds of times brighter, clip (an exposure for the brightest pixels,
    as tone.auto_exposure's, would leave the sea black)."""
    height, width = picture.shape[:2]
    y, x = np.mgrid[0:height, 0:width]
    sky = camera.ray(x, y, width, height)[1][..., 2] > 0
    level = SKY_WHITE * float(np.median(picture[sky] if sky.any() else picture))
    return tone.WHITE / level if level > 0 else 1.0


def render_ocean(gl: GL, bake: Bake, out: str | Path, options: OceanOptions = OceanOptions(),
                 progress: ProgressFn | None = None) -> RenderManifest:
    """Render the open sea of ``bake``'s water tiles into the render folder ``out``:
    per frame a linear EXR and an sRGB PNG, the looping MP4 and GIF (``video``) at
    the loop's frame rate, and the manifest, written last.  Everything is checked
    before the first file is written.  Returns the manifest."""
    with formats.reading(bake.path):  # an input rebuilt meanwhile is refused
        return _render_ocean(gl, bake, out, options, progress)


def _render_ocean(gl: GL, bake: Bake, out: str | Path, options: OceanOptions,
                  progress: ProgressFn | None) -> RenderManifest:
    frames = check_frames(list(range(bake.frames)) if options.frames is None
                          else list(options.frames), bake.frames)
    if options.video:
        render_format.check_video_size(*options.size)
    out = formats.check_out(out, formats.RENDER, bake.path)
    check_budget(bake, options)
    check_picture(gl.ctx, options.size)
    surface = bake.params.rendered_surface
    camera = options.camera or default_camera(options.tiles, surface.tile_size)
    cells = lay_cells(options.tiles, options.seed, bake)
    spectra = water_spectra(bake.params, progress)
    with ExitStack() as gl_objects:
        sea = OceanRenderer(gl, cells, surface.tile_res, surface.tile_size,
                            len(bake.params.tiles), options.size)
        gl_objects.callback(sea.release)
        with formats.building(out, formats.RENDER, (bake.path,)) as staging:
            fps = bake.frames / surface.water.loop_seconds
            files, videos, level = _frames(sea, spectra, frames, camera, options, bake,
                                           staging, fps, progress)
            manifest = RenderManifest(
                scene="ocean", camera=RenderCamera(camera.eye, camera.target, camera.fov_deg,
                                                   None),
                size=options.size, frames=tuple(frames), loop_frames=bake.frames, fps=fps,
                exposure=level, radiance=render_format.RADIANCE, ior=bake.params.viewing_ior,
                video=videos, files=files, pool=None,
                ocean=_view(bake, options, cells, sea))
            render_format.write_render_manifest(staging, manifest)
    return manifest


def _frames(sea: OceanRenderer, spectra: list[FieldSpectrum], frames: list[int],
            camera: Camera, options: OceanOptions, bake: Bake, out: Path, fps: float,
            progress: ProgressFn | None
            ) -> tuple[tuple[RenderFrame, ...], RenderVideo | None, float]:
    """Render and write every frame (and the video); the frames' files, the videos'
    and the loop's exposure."""
    look = sea_uniforms(options, bake.params.viewing_ior)
    loop = bake.params.surface.water.loop_seconds
    records, level = [], None
    video = (render_format.LoopVideo(out, fps, options.size,
                                     render_format.whole_loop(frames, bake.frames))
             if options.video else None)
    try:
        for k, frame in enumerate(frames):
            picture = sea.render(water_layers(spectra, frame), camera, look)
            level = exposure(picture, camera) if level is None else level  # one for the loop
            names, srgb = render_format.write_frame(out, frame, picture, level)
            if video is not None:
                video.add(srgb)
            records.append(RenderFrame(frame=frame, time_s=frame * loop / bake.frames, **names))
            if progress:
                progress(k + 1, len(frames), "ocean")
    except BaseException as exc:  # the video's temporary files go with the run
        if video is not None:
            video.discard(exc)
        raise
    videos = video.close() if video is not None else None
    return tuple(records), videos, level


def _view(bake: Bake, options: OceanOptions, cells: np.ndarray, sea: OceanRenderer
          ) -> OceanView:
    surface = bake.params.rendered_surface
    columns, rows = options.tiles
    return OceanView(
        tiles=(columns, rows), seed=options.seed, variants=tuple(map(tuple, cells.tolist())),
        tile_size=surface.tile_size,
        world_size=(columns * surface.tile_size, rows * surface.tile_size),
        loop_seconds=surface.water.loop_seconds, instances=columns * rows,
        draw_calls=sea.draw_calls, gpu_bytes=sea.gpu_bytes(),
        sun=Sun(*options.sun), haze_m=options.haze_m, deep_water=tuple(options.deep_water),
        horizon="beyond the tiles the still plane z = 0, shaded with the tiles' mean normal, "
                "the tiles' border fading into it, hazed to the sky's horizon colour at "
                "infinity",
        bake=bake.describe())
