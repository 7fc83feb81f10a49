"""``caustics render ocean``: the open sea of Stam 1997's Figure 9, 3600 instanced tiles.

A window of ``tiles`` = (columns, rows) cells of the seed's aperiodic tiling is
laid on the sea, cell (row, col) over x in [col L, (col+1) L], y in
[(rows-1-row) L, (rows-row) L] (row 0 north, the package conventions), and
drawn instanced: each frame's water exists once (a texture array, one layer per
tile variant, of every vertex's unit normal and height), and each instance
reads its cell's variant from a small integer texture.  So the GPU holds the
same buffers for 36 tiles as for 3600, apart from the cells' textures (12 bytes
a cell).

Level of detail (``lod``, the default; :func:`tile_steps`): a tile is drawn with
the grid of every s-th vertex of the bake's (N+1)^2, s = 1, 2, 4 ... (powers of
two that divide N: a coarse grid's vertices are fine ones, with the same
heights), the coarsest whose height error, seen from the eye, stays within
:data:`LOD_ERROR_PX` pixels: epsilon_s f / d <= LOD_ERROR_PX, epsilon_s
(:func:`level_errors`) the largest height difference (m) between the frame's
water and its grid of step s, over every variant, f the focal length in pixels
and d the distance from the eye to the tile's box (a height error epsilon at
distance d subtends at most epsilon / d radians).  Tiles wholly outside the view
are not drawn.  Seams: a vertex on a tile's edge moves to the nearest vertex of
the coarser of the two grids that meet there (glsl/scenes/ocean.vert), so both
tiles' edges are the same segments between the same vertices, computed alike,
and no crack opens.  The shading reads the normals from the full-resolution
water texture whatever the mesh, so only the surface's place moves (by at most
that error).  One instanced draw per level (and per :data:`MAX_DRAW_TRIANGLES`
of it), each instance finding its cell in a list sorted by level, then
distance, so near tiles are drawn first.  ``lod=False`` draws every tile with
the full grid, as before level of detail (the reference: the same picture,
bit for bit).

The work is bounded (:func:`check_budget`, before anything is made): a frame's
water triangles with the full grid by :data:`MAX_FRAME_TRIANGLES`, and the
draws by :data:`MAX_DRAW_TRIANGLES` each (:func:`draw_chunks`), finished one at
a time: a GL draw cannot be interrupted, and Ctrl-C or SIGTERM is honoured
between two.

Shading (glsl/scenes/ocean_sea.glsl, :mod:`caustics.scenes.sea`): Preetham's sky
(glsl/scenes/sky.glsl) reflected at each pixel's mean normal, Fresnel-weighted;
the sun's glint from the slopes the pixel averages (a Gaussian lobe of their
variance that holds the sun's light, so it rolls off instead of clipping); the
deep water's colour transmitted, or with ``shallow`` a sand floor at the bake's
depth seen through the water (Snell, Fresnel, Beer-Lambert), lit by the bake's
caustics of each cell's variant (the mapping library's lookup); and haze towards
the horizon's colour with distance.  The horizon: beyond the tiles the sea goes
on as the still plane z = 0 shaded with the tiles' mean normal and slope
variance, the tiles' last :data:`FADE_TILES` tiles blend into it, and the haze
takes both to the sky's horizon colour at infinity, so the window's edge is no
cliff and the sea meets the sky at the true horizon.  The exposure is
:func:`caustics.scenes.sea.exposure_for`: the scenes' rule, lowered so the
glint's peak rolls off.

The water is the bake's (the waves it refracted), lit by its own sun
(``sun``, by default low ahead of the default camera: a glitter path; with
``shallow`` the bake's sun, for which the caustics were baked).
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
from caustics.core.frames import select_frames
from caustics.core.progress import ProgressFn
from caustics.formats import render as render_format
from caustics.formats.bake import Bake
from caustics.formats.render import (
    RENDER,
    OceanLod,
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
from caustics.light import optics
from caustics.light.sky import clear_sky
from caustics.mapping import atlas
from caustics.model.params import water_spectra
from caustics.scenes.camera import Camera
from caustics.scenes.levels import level_errors, lod_steps
from caustics.scenes.sea import (
    ShallowFloor,
    check_shallow_sun,
    exposure_for,
    floor_uniforms,
    shallow_view,
    slope_variance,
)
from caustics.tiling import ammann as tiling
from caustics.water.kernel import FieldSpectrum
from caustics.water.surface import grid_triangles
from caustics.water.waves import harmonics_bound

DRAW_CALLS = 2          # per frame without level of detail: the background (sky and the
                        # sea beyond) + the tiles, for a sea of one draw (draw_chunks)
# px: the most a tile's level of detail may move the surface in the picture (its height
# error at the tile's nearest point).  At the README's view (benchmarks/ocean.py) the
# picture's PSNR against the full mesh's was 32, 36, 40 and 44 dB at 1, 1/2, 1/4 and
# 1/8 px (the glitter's pixels flip), for 10 k, 52 k, 0.28 M and 1.2 M of its 118 M
# triangles: a quarter of a pixel leaves 5 dB to spare over 35.
LOD_ERROR_PX = 0.25
FADE_TILES = 3.0        # tiles: the patch's border strip that fades into the sea beyond
MAX_TILES = 1024        # tiles a side: 10^6 instances, a texture side GPUs take
ORDER_WIDTH = 1024      # entries a texel row of the draw order (a power of two)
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
MIN_EYE_HEIGHT = 1e-3   # m: the camera must be above the still water


@dataclass(frozen=True)
class OceanOptions:
    """What to render: the picture's ``size`` (width, height) pixels, ``tiles``
    (columns, rows) of the seed's tiling, ``frames`` (None = the whole loop), the
    ``camera`` (None = :func:`default_camera`), whether to write the loop
    ``video``, the ``sun`` (elevation, compass azimuth in degrees), the haze's
    ``haze_m`` (m: the distance over which the sea fades by 1/e towards the
    horizon's colour; None = clear air) and ``deep_water``, the radiance (RGB, in
    the sun's irradiance per steradian) that the water below the surface sends up;
    ``lod``: far tiles with coarser grids (False: every tile the bake's full grid);
    ``shallow``: a sand floor at the bake's depth seen through the water, lit by the
    bake's caustics (the sun must be the bake's), instead of the deep water."""

    size: tuple[int, int] = (640, 360)
    tiles: tuple[int, int] = (60, 60)
    seed: int = 0
    frames: list[int] | None = None
    camera: Camera | None = None
    video: bool = True
    sun: tuple[float, float] = (12.0, 0.0)
    haze_m: float | None = 80.0
    deep_water: tuple[float, float, float] = (0.0004, 0.0022, 0.0034)
    lod: bool = True
    shallow: bool = False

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
        if not isinstance(self.shallow, bool):
            raise CausticsError(f"shallow {self.shallow!r} must be True (a sand floor lit by "
                                "the caustics) or False (deep water)")
        if not isinstance(self.lod, bool):
            raise CausticsError(f"lod {self.lod!r} must be True (level of detail) or False "
                                "(every tile the full grid)")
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


def draw_chunks(count: int, triangles: int) -> list[tuple[int, int]]:
    """The (first, end) instances of each draw of ``count`` instances of ``triangles``
    triangles each: as many a draw as keep it within :data:`MAX_DRAW_TRIANGLES`, at
    least one."""
    step = max(1, MAX_DRAW_TRIANGLES // triangles)
    return [(first, min(first + step, count)) for first in range(0, count, step)]


def memory_estimate(bake: Bake, options: OceanOptions) -> int:
    """Peak bytes: every variant's spectra, a frame's water layers (numpy and GL with
    mipmaps, about 100 bytes a vertex, and 48 more for the level of detail's error
    arithmetic), the picture (target, read-back and the encoders, about 80 bytes a
    pixel) and the cells (the tiling's arrays and the manifest's list, about 40 bytes
    a cell, 12 bytes a cell in the GL textures, and the level of detail's choice,
    numpy arrays of about 300 bytes a cell); ``shallow``, the frame's atlas of every
    variant's map (numpy, the maps read, GL with mipmaps: 16 bytes a pixel)."""
    surface = bake.params.rendered_surface
    vertices = len(bake.params.tiles) * (surface.tile_res + 1) ** 2
    spectra = vertices * 48 * harmonics_bound(surface.water, surface.geometry)
    width, height = options.size
    columns, rows = options.tiles
    floor = 0
    if options.shallow:   # the frame's atlas: numpy, its maps read, GL with mipmaps
        side = atlas.slot_side(atlas.placements(bake))
        floor = 16 * len(bake.params.tiles) * side * side
    return (spectra + (148 if options.lod else 100) * vertices + 80 * width * height
            + (352 if options.lod else 52) * columns * rows + floor)


def check_budget(bake: Bake, options: OceanOptions) -> None:
    """CausticsError (one line: the limit and the fix) unless the sea of ``options``
    on ``bake``'s tiles fits :data:`caustics.core.limits.MEMORY_BUDGET` and the work
    budget: a frame of full grids within :data:`MAX_FRAME_TRIANGLES` (the most level
    of detail draws) and a tile within :data:`MAX_DRAW_TRIANGLES` (a draw is whole
    tiles).  Makes nothing: the command calls it before a GL context exists."""
    (columns, rows), (width, height) = options.tiles, options.size
    n = bake.params.rendered_surface.tile_res
    limits.check_memory(f"an ocean of {width}x{height} pixels and {columns}x{rows} tiles",
                        memory_estimate(bake, options), "use a smaller --size or fewer "
                        "--tiles, or a bake with a lower --tile-res")
    per_tile = 2 * n * n
    if per_tile > MAX_DRAW_TRIANGLES:
        raise CausticsError(
            f"a tile of {n}x{n} cells is {per_tile} triangles, more than the "
            f"{MAX_DRAW_TRIANGLES} one draw may have (a draw is whole tiles, and Ctrl-C "
            f"waits for it): use a bake with --tile-res {math.isqrt(MAX_DRAW_TRIANGLES // 2)} "
            "or lower")
    if columns * rows * per_tile > MAX_FRAME_TRIANGLES:
        side = min(math.isqrt(MAX_FRAME_TRIANGLES // per_tile), MAX_TILES)
        raise CausticsError(
            f"ocean tiles {columns}x{rows} of {n}x{n} cells are {columns * rows * per_tile} "
            f"triangles a frame, more than the {MAX_FRAME_TRIANGLES} a frame may have "
            "(up to a minute a frame on Mesa llvmpipe): use at most "
            f"{MAX_FRAME_TRIANGLES // per_tile} tiles in all, e.g. --tiles {side}x{side}, "
            "or a bake with a lower --tile-res")


def tile_steps(window: tuple[int, int], tile_size: float, steps: list[int],
               errors: np.ndarray, heights: tuple[float, float], camera: Camera,
               clip: np.ndarray, height_px: int) -> tuple[np.ndarray, np.ndarray]:
    """Each cell's grid step (int32 (rows, columns)), 0 where the tile is wholly
    outside the view, and its distance d (m, from the eye to the tile's box, its
    cell by the water's ``heights``, lowest and highest, m).  The step is the largest
    of ``steps`` whose error (``errors``, m, of :func:`level_errors`, and every finer
    step's) seen from the eye is within :data:`LOD_ERROR_PX`: errors f / d <=
    LOD_ERROR_PX, f the focal length in pixels of a picture ``height_px`` high.
    ``clip`` is the world -> clip matrix (numpy's row-vector convention: p @ clip)."""
    columns, rows = window
    row, col = np.mgrid[0:rows, 0:columns]
    low = np.stack([col * tile_size, (rows - 1 - row) * tile_size], -1)   # (rows, cols, 2)
    box_low = np.concatenate([low, np.full((rows, columns, 1), heights[0])], -1)
    box_high = np.concatenate([low + tile_size, np.full((rows, columns, 1), heights[1])], -1)
    eye = np.asarray(camera.eye, dtype=np.float64)
    distance = np.linalg.norm(np.maximum(np.maximum(box_low - eye, eye - box_high), 0.0),
                              axis=-1)
    focal = height_px / (2.0 * math.tan(math.radians(camera.fov_deg) / 2.0))
    worst = np.maximum.accumulate(errors) * focal   # px at 1 m: a step and all finer ones
    level = np.searchsorted(worst, LOD_ERROR_PX * distance, side="right") - 1
    chosen = np.asarray(steps, dtype=np.int32)[np.maximum(level, 0)]
    # A box is outside the view when its 8 corners are all beyond one plane of the
    # view's frustum (left, right, bottom, top, near; clip coordinates), a corner at a time.
    beyond = np.ones((5, rows, columns), bool)
    for bits in np.ndindex(2, 2, 2):
        corner = np.where(np.array(bits, bool), box_high, box_low)
        x, y, z, w = np.moveaxis(np.concatenate([corner, np.ones((rows, columns, 1))], -1)
                                 @ clip, -1, 0)
        beyond &= np.stack([x > w, x < -w, y > w, y < -w, z < -w])
    return np.where(beyond.any(0), 0, chosen).astype(np.int32), distance


class OceanRenderer:
    """GL: the sea of tile variants ``cells`` ((rows, columns) variant ids), each
    tile an N x N grid of side ``tile_size`` m, ``variants`` layers of water, into
    ``size`` (width, height) pictures, with level of detail (``lod``, see the module)
    or every tile the full grid, over deep water or, given a ``floor``, the shallow
    sea's sand floor it lights.  Call :meth:`release`."""

    def __init__(self, gl: GL, cells: np.ndarray, tile_res: int, tile_size: float,
                 variants: int, size: tuple[int, int], lod: bool = True,
                 floor: ShallowFloor | None = None) -> None:
        self.ctx, self.size, self.cells = gl.ctx, size, np.asarray(cells, dtype=np.int32)
        self.floor = floor
        self.tile_res, self.tile_size, self.lod = tile_res, tile_size, lod
        self.steps = lod_steps(tile_res) if lod else [1]
        self.drawn = (0, 0)   # the last frame's draw calls and water triangles
        self._gl = GLObjects()
        try:
            self._build(variants)
        except BaseException:
            self._gl.release()
            raise

    def _build(self, variants: int) -> None:
        n, ctx = self.tile_res, self.ctx
        rows, columns = self.cells.shape
        self.target = self._gl.keep(SceneTarget(ctx, *self.size))
        defines = {"OCEAN_SHALLOW": 1} if self.floor is not None else {}
        self.tiles = self._gl.keep(shaders.program(ctx, "scenes/ocean.vert", "scenes/ocean.frag",
                                                   defines=defines))
        self.far = self._gl.keep(shaders.program(ctx, "common/fullscreen.vert",
                                                 "scenes/ocean_far.frag", defines=defines))
        self.grids, self.vaos = [], {}   # per step: its vertex and index buffers, its VAO
        for step in self.steps:
            i, j = np.mgrid[0:n + 1:step, 0:n + 1:step]
            vertices = self._gl.keep(ctx.buffer(np.stack([j, i], -1).astype("i4").tobytes()))
            indices = self._gl.keep(ctx.buffer(grid_triangles(n // step, n // step).tobytes()))
            self.grids.append((vertices, indices))
            self.vaos[step] = self._gl.keep(ctx.vertex_array(
                self.tiles, [(vertices, "2i", "in_vertex")], indices))
        self.water = self._gl.keep(ctx.texture_array((n + 1, n + 1, variants), 4, dtype="f4"))
        self.water.filter = moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR
        self.water.repeat_x = self.water.repeat_y = False
        # Per cell, texel (col, row): its variant and its grid step (0: not drawn); and
        # the cells drawn, (row << 16) | col, in draw order, ORDER_WIDTH a texel row.
        order_rows = -(-rows * columns // ORDER_WIDTH)
        self.cell_textures = {}
        for name, size, data in (("u_cells", (columns, rows), self.cells),
                                 ("u_steps", (columns, rows), None),
                                 ("u_order", (ORDER_WIDTH, order_rows), None)):
            texture = self._gl.keep(ctx.texture(size, 1, None if data is None
                                                else data.tobytes(), dtype="i4"))
            texture.filter = moderngl.NEAREST, moderngl.NEAREST
            self.cell_textures[name] = texture
        self.far_vao = self._gl.keep(ctx.vertex_array(self.far, []))
        size = self.tile_size
        shaders.set_uniforms(self.tiles, {
            "u_cells": 0, "u_water": 1, "u_steps": 2, "u_order": 3,
            "u_order_bits": ORDER_WIDTH.bit_length() - 1, "u_tile_res": n,
            "u_tile_size": size, "u_patch": (0.0, 0.0, columns * size, rows * size),
            "u_fade_m": size * min(FADE_TILES, min(rows, columns) / 4)})
        shaders.set_uniforms(self.far, {"u_picture": tuple(map(float, self.size))})

    def gpu_bytes(self) -> dict[str, int]:
        """Bytes of each GL buffer and texture the renderer holds (mipmaps and the
        target's depth included; a shallow sea's floor lookup), by name."""
        (cols, rows, layers), width, height = self.water.size, *self.size
        levels = sum((cols >> k or 1) * (rows >> k or 1)
                     for k in range(max(cols, rows).bit_length()))
        cells = sum(4 * texture.width * texture.height
                    for texture in self.cell_textures.values())
        return {"grid vertices": sum(vertices.size for vertices, _ in self.grids),
                "grid indices": sum(indices.size for _, indices in self.grids),
                "water": 16 * levels * layers, "cells": cells, "target": 20 * width * height,
                **({"floor": self.floor.gpu_bytes()} if self.floor is not None else {})}

    def _draws(self, layers: np.ndarray, camera: Camera, clip: np.ndarray
               ) -> list[tuple[int, int, int]]:
        """Write the cells' steps and draw order for ``camera``; the frame's draws,
        (step, first entry of the order, instances)."""
        rows, columns = self.cells.shape
        if self.lod:
            heights = layers[..., 3]
            steps, distance = tile_steps(
                (columns, rows), self.tile_size, self.steps, level_errors(heights, self.steps),
                (float(heights.min()), float(heights.max())), camera, clip, self.size[1])
            # By step, then distance: the near tiles first, whose depth hides the far ones'.
            order = np.lexsort((distance.ravel(), steps.ravel()))
            order = order[steps.ravel()[order] > 0]
        else:   # every cell, in the window's order, the full grid
            steps = np.ones((rows, columns), np.int32)
            order = np.arange(rows * columns)
        self.cell_textures["u_steps"].write(steps.tobytes())
        texture = self.cell_textures["u_order"]
        packed = np.zeros(texture.width * texture.height, np.int32)
        packed[:len(order)] = (order // columns) << 16 | order % columns
        texture.write(packed.tobytes())
        ordered = steps.ravel()[order]
        draws = []
        for step in self.steps:
            first, end = np.searchsorted(ordered, [step, step + 1])
            m = self.tile_res // step
            draws += [(step, first + a, b - a) for a, b in draw_chunks(end - first, 2 * m * m)]
        return draws

    def render(self, layers: np.ndarray, camera: Camera, look: dict[str, object]
               ) -> np.ndarray:
        """One picture, float32 (height, width, 3) linear radiance, row 0 at the top,
        of the water ``layers`` (:func:`water_layers`) seen by ``camera``; ``look``
        holds the sea's uniforms (:func:`sea_uniforms`).  Sets :attr:`drawn`."""
        self.water.write(np.ascontiguousarray(layers, dtype="f4").tobytes())
        self.water.build_mipmaps()
        width, height = self.size
        view = camera.view()
        eye_height = camera.eye[2] - float(layers[..., 3].max())
        far = 2.0 * (np.linalg.norm(camera.eye) + self.tile_size * max(self.cells.shape))
        projection = camera.projection(width / height, max(eye_height, 1e-3) / 10, far)
        clip = view.astype(np.float64) @ projection
        draws = self._draws(layers, camera, clip)
        frame = {"u_eye": tuple(map(float, camera.eye)),
                 "u_far_normal": tuple(map(float, layers[..., :3].mean(axis=(0, 1, 2)))),
                 "u_far_slopes": slope_variance(layers), **look}
        shaders.set_uniforms(self.far, {**frame, "u_inverse_view_projection": tuple(
            np.linalg.inv(clip).astype("f4").ravel())})
        shaders.set_uniforms(self.tiles, {**frame, "u_view": tuple(view.ravel()),
                                          "u_projection": tuple(projection.ravel())})
        self.target.use()
        self.water.use(location=1)
        for name, location in (("u_cells", 0), ("u_steps", 2), ("u_order", 3)):
            self.cell_textures[name].use(location=location)
        if self.floor is not None:   # the lookup's textures from unit 4 on
            mean = {"u_floor_mean": self.floor.mean}
            shaders.set_uniforms(self.tiles, {**mean, **self.floor.use(4)})
            shaders.set_uniforms(self.far, mean)
        self.ctx.disable(moderngl.DEPTH_TEST)  # the background is behind everything
        self.far_vao.render(moderngl.TRIANGLES, vertices=3)
        self.ctx.enable(moderngl.DEPTH_TEST)
        triangles = 0
        for step, first, count in draws:
            shaders.set_uniforms(self.tiles, {"u_step": step, "u_first": int(first)})
            self.vaos[step].render(moderngl.TRIANGLES, instances=int(count))
            triangles += 2 * (self.tile_res // step) ** 2 * int(count)
            # The driver queues draws: waiting for each here bounds the time spent in one
            # GL call, after which Python delivers a pending Ctrl-C or SIGTERM.
            self.ctx.finish()
        self.drawn = (1 + len(draws), triangles)
        return self.target.read()

    def release(self) -> None:
        """Free the GL objects."""
        self._gl.release()


def sea_uniforms(options: OceanOptions, ior: float) -> dict[str, object]:
    """The sea's light (glsl/scenes/ocean_sea.glsl) for ``options`` and the water's
    ``ior``: the sky, the deep water's colour (a shallow sea's floor:
    :func:`caustics.scenes.sea.floor_uniforms`), the haze."""
    deep = {} if options.shallow else {"u_deep_water": tuple(map(float, options.deep_water))}
    sky = clear_sky(options.sun_towards()).uniforms(radiance=True, irradiance=options.shallow)
    return {**sky, "u_ior": float(ior), **deep,
            "u_haze_per_m": 0.0 if options.haze_m is None else 1.0 / options.haze_m}


def render_ocean(gl: GL, bake: Bake, out: str | Path, options: OceanOptions = OceanOptions(),
                 progress: ProgressFn | None = None, force: bool = False) -> RenderManifest:
    """Render the open sea of ``bake``'s water tiles into the render folder ``out``:
    per frame a linear EXR and an sRGB PNG, the looping MP4 and GIF (``video``) at
    the loop's frame rate, and the manifest, written last.  Everything is checked
    before the first file is written; ``force`` moves what a user added to an earlier
    ``out`` aside.  Returns the manifest."""
    with formats.reading(bake.path):  # an input rebuilt meanwhile is refused
        return _render_ocean(gl, bake, out, options, progress, force)


def _render_ocean(gl: GL, bake: Bake, out: str | Path, options: OceanOptions,
                  progress: ProgressFn | None, force: bool) -> RenderManifest:
    frames = select_frames(options.frames, bake.frames)
    if options.video:
        render_format.check_video_size(*options.size)
    out = formats.check_out(out, RENDER, bake.path, force=force)
    check_budget(bake, options)
    if options.shallow:
        check_shallow_sun(bake, options.sun)
    check_picture(gl.ctx, options.size)
    surface = bake.params.rendered_surface
    camera = options.camera or default_camera(options.tiles, surface.tile_size)
    cells = lay_cells(options.tiles, options.seed, bake)
    spectra = water_spectra(bake.params, progress)
    with ExitStack() as gl_objects:
        floor = None
        if options.shallow:
            floor = ShallowFloor(gl, bake, cells)
            gl_objects.callback(floor.release)
        sea = OceanRenderer(gl, cells, surface.tile_res, surface.tile_size,
                            len(bake.params.tiles), options.size, options.lod, floor)
        gl_objects.callback(sea.release)
        with formats.building(out, RENDER, (bake.path,), force=force) as staging:
            fps = bake.frames / surface.water.loop_seconds
            files, videos, level, drawn = _frames(sea, spectra, frames, camera, options,
                                                  bake, staging, fps, progress)
            manifest = RenderManifest(
                scene="ocean", camera=RenderCamera(camera.eye, camera.target, camera.fov_deg,
                                                   None),
                size=options.size, frames=tuple(frames), loop_frames=bake.frames, fps=fps,
                exposure=level, radiance=render_format.RADIANCE, ior=bake.params.viewing_ior,
                video=videos, files=files, pool=None,
                ocean=_view(bake, options, cells, sea, drawn))
            formats.write_typed(staging, RENDER, manifest)
    return manifest


def _frames(sea: OceanRenderer, spectra: list[FieldSpectrum], frames: list[int],
            camera: Camera, options: OceanOptions, bake: Bake, out: Path, fps: float,
            progress: ProgressFn | None
            ) -> tuple[tuple[RenderFrame, ...], RenderVideo | None, float,
                       list[tuple[int, int]]]:
    """Render and write every frame (and the video); the frames' files, the videos',
    the loop's exposure and each frame's draw calls and water triangles."""
    ior = bake.params.viewing_ior
    look = {**sea_uniforms(options, ior), **(floor_uniforms(bake) if options.shallow else {})}
    loop = bake.params.surface.water.loop_seconds
    records, level, drawn = [], None, []
    video = (render_format.LoopVideo(out, fps, options.size,
                                     render_format.whole_loop(frames, bake.frames))
             if options.video else None)
    try:
        for k, frame in enumerate(frames):
            layers = water_layers(spectra, frame)
            if sea.floor is not None:
                sea.floor.frame(frame)
            if level is None:   # one for the loop
                level = exposure_for(options.sun[0], slope_variance(layers), ior)
            picture = sea.render(layers, camera, look)
            drawn.append(sea.drawn)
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
    return tuple(records), videos, level, drawn


def _view(bake: Bake, options: OceanOptions, cells: np.ndarray, sea: OceanRenderer,
          drawn: list[tuple[int, int]]) -> OceanView:
    surface = bake.params.rendered_surface
    columns, rows = options.tiles
    return OceanView(
        tiles=(columns, rows), seed=options.seed, variants=tuple(map(tuple, cells.tolist())),
        tile_size=surface.tile_size,
        world_size=(columns * surface.tile_size, rows * surface.tile_size),
        loop_seconds=surface.water.loop_seconds, instances=columns * rows,
        draw_calls=max(draws for draws, _ in drawn), gpu_bytes=sea.gpu_bytes(),
        sun=Sun(*options.sun), haze_m=options.haze_m, deep_water=tuple(options.deep_water),
        horizon="beyond the tiles the still plane z = 0, shaded with the tiles' mean normal "
                "and slope variance, the tiles' border fading into it, hazed to the sky's "
                "horizon colour at infinity",
        lod=OceanLod(mode="on" if options.lod else "off",
                     error_px=LOD_ERROR_PX if options.lod else None, steps=tuple(sea.steps),
                     triangles=tuple(triangles for _, triangles in drawn)),
        shallow=shallow_view(bake) if options.shallow else None, bake=bake.describe())
