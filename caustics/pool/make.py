"""The pool: lay baked tiles along a tiling, make every frame's floor, export it
with the water surface of the same pool.

A pool of W x H tiles of side L (m) covers x in [0, W*L], y in [0, H*L]; its
floor images have ``map_res`` pixels per tile and follow the package
conventions (row 0 north).  Frames are processed one at a time, and each
frame's floor in chunks of cells (:func:`chunks`, about CHUNK_PX pixels a side)
streamed into a tiled, mip-mapped EXR, so the floor's memory does not depend on
its area and a floor may be any number of tiles wide.  What needs the whole
floor at once bounds it to GL's image side: the walls, their shade and the box
picture, and the ``direct`` reference.  The surface export and the walls hold
the pool's whole surface (and the used tiles' surface spectra, independent of
the number of frames).

The floor comes from :mod:`caustics.pool.floor` (the render-time mapping's shader,
or refracted directly as a reference), its measures from
:mod:`caustics.pool.metrics` (on the first chunk: the whole floor up to CHUNK_PX
pixels a side, the default pool's), and every file is written by
:mod:`caustics.formats.pool`.  The exposure of the PNGs is the first frame's
first chunk's.  The light that leaves the floor is
reported per frame as ``lost`` = ``in`` - (floor total) - (walls' totals),
where ``in`` = (flux of the used maps, one per tile placement) - (the light
the walls above the water block, ``blocked``), fluxes in units of sun
irradiance x m^2: zero for a pool with walls and clear water (the walls'
rays are shorter than the maps', so with absorption it is slightly negative).

The four side walls (:mod:`caustics.transport.walls`) receive the light that would land
beyond the floor's edge; they are refracted from the pool's own surface, so a
pool with walls holds the used tiles' surface spectra whatever the outputs.

Frames run as a pipeline (:mod:`caustics.pool.pipeline`): this thread draws and
reads the bake's maps, the ``floor`` and ``walls`` lanes encode and write; the
records, the preview, the manifest and the folder's switch come once every job is done.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import numpy as np
from PIL import Image

from caustics import formats
from caustics.core import limits
from caustics.core.errors import CausticsError
from caustics.core.frames import select_frames
from caustics.core.progress import ProgressFn
from caustics.formats import pool as pool_format
from caustics.formats.bake import Bake, check_maps
from caustics.formats.pool import (
    POOL,
    Figure,
    Figures,
    PoolFiles,
    PoolManifest,
)
from caustics.gl.context import GL
from caustics.io import tiled_exr, tone
from caustics.light.optics import map_flux
from caustics.model.box import wall_rows
from caustics.model.params import BakeParams
from caustics.pool.floor import DirectFloor, MappedFloor
from caustics.pool.metrics import CORNERS, REPETITION, corner_figures, repetition
from caustics.pool.pipeline import Lanes, Prefetch
from caustics.tiling import ammann as tiling
from caustics.tiling.variants import VariantSet
from caustics.transport.walls import BlockedLight, Deck, WallRenderer
from caustics.water.surface import TiledSurface
from caustics.water.waves import harmonics_bound


@dataclass
class FrameImages:
    """One frame's images besides the floor (which goes a chunk at a time to a
    :class:`caustics.formats.pool.FloorWriter`): the PNGs' ``exposure``, the walls'
    irradiance (float32; none with ``--no-walls``), the water ``surface`` (None
    without), and the walls' tone-mapped versions once the walls output made them."""

    exposure: float
    walls: dict[str, np.ndarray] = field(default_factory=dict)
    surface: dict[str, np.ndarray] | None = None
    wall_tones: dict[str, np.ndarray] = field(default_factory=dict)


MAX_FREEBOARD = 100.0  # m: walls above the water, a deep quarry's at most
CHUNK_PX = 2048        # floor pixels: a frame is made in windows of at most this side
# Jobs that may wait in each lane beyond the one running: the floor lane's are chunks (2
# keep it fed while the next is drawn) and a frame's surface, the walls lane's frames.
QUEUED = {"floor": 2, "walls": 1}
SURFACES_HELD = 4  # pool surface frames alive at once: made ahead, drawn, queued, written

# One per-frame output: (folder, frame, the frame's images) -> {key: file name}.
Output = Callable[[Path, int, FrameImages], dict[str, str]]


@dataclass(frozen=True)
class PoolOptions:
    """What to make: ``size`` (W, H) tiles, tiling ``seed`` and the pool's north-west
    cell ``origin`` (row, col) in that infinite tiling, ``frames`` (None =
    all), ``periodic`` comparison tiling, ``direct`` reference path, PNG bits,
    a looping GIF ``preview``, the water ``surface`` export, the four side
    ``walls``, and their height above the water, ``freeboard`` (m), whose shade
    falls on the water near the sunward walls."""

    size: tuple[int, int] = (8, 5)
    seed: int = 0
    origin: tuple[int, int] = (0, 0)
    frames: list[int] | None = None
    periodic: bool = False
    direct: bool = False
    png_bits: int = 8
    preview: bool = True
    surface: bool = True
    walls: bool = True
    freeboard: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.size, (tuple, list)) or len(self.size) != 2:
            raise CausticsError(f"pool size {self.size!r} must be (width, height) in tiles, "
                                "e.g. (8, 5)")
        tiling.check_size(*self.size)
        tiling.check_tiling_seed(self.seed)
        if not isinstance(self.origin, (tuple, list)) or len(self.origin) != 2 or not all(
                isinstance(v, (int, np.integer)) and not isinstance(v, bool)
                for v in self.origin):
            raise CausticsError(f"pool origin {self.origin!r} must be a cell (row, col) of "
                                "the tiling, e.g. (0, 1000000)")
        if self.frames is not None and (isinstance(self.frames, (str, bytes)) or not all(
                isinstance(f, (int, np.integer)) and not isinstance(f, bool) and f >= 0
                for f in self.frames)):
            raise CausticsError(f"frames {self.frames!r} must be a list of frame numbers "
                                ">= 0, or None for all")
        for name in ("periodic", "direct", "preview", "surface", "walls"):
            if not isinstance(getattr(self, name), bool):
                raise CausticsError(f"{name} {getattr(self, name)!r} must be True or False")
        if isinstance(self.freeboard, bool) or not isinstance(self.freeboard, (int, float)) \
                or not 0.0 <= self.freeboard <= MAX_FREEBOARD:
            raise CausticsError(f"freeboard {self.freeboard!r} m is out of range: give the "
                                f"walls' height above the water, 0 to {MAX_FREEBOARD:g} m")
        if self.png_bits not in (8, 16) or isinstance(self.png_bits, bool):
            raise CausticsError(f"PNG bits {self.png_bits!r} must be 8 or 16")

    def floor_pixels(self, params: BakeParams) -> tuple[int, int]:
        """The floor's (columns, rows) of pixels for a bake of ``params``."""
        width, height = self.size
        return width * params.map_res, height * params.map_res

    def needs_water(self) -> bool:
        """Whether the pool's whole surface is assembled (surface export, direct
        floor, walls, their shade)."""
        return self.surface or self.direct or self.walls or self.freeboard > 0

    def whole_floor(self) -> bool:
        """Whether a frame's whole floor is held at once (the walls, their shade and
        the box picture, or the ``direct`` reference), so it must fit a GL image."""
        return self.walls or self.direct or self.freeboard > 0

    def memory_estimate(self, params: BakeParams) -> int:
        """Peak bytes of making this pool from a bake of ``params``: a chunk of floor
        (GL target, read-back, tone curve and encoders, about 70 bytes a pixel and
        channel) and the frame's atlas of maps; with walls the walls and the whole
        floor read back for the box picture; and for the surface, walls or
        ``direct`` the assembled surface grids, the used tiles' spectra and the
        direct renderer's vertex buffers; and what the pipeline's lanes hold meanwhile
        (:data:`QUEUED`): float32 chunks, frames of walls, :data:`SURFACES_HELD` surfaces."""
        width, height = self.size
        columns, rows = self.floor_pixels(params)
        chunk = min(columns, CHUNK_PX) * min(rows, CHUNK_PX)
        pixels = chunk
        used = min(width * height, len(params.tiles))
        atlas = used * (2 * params.map_res) ** 2  # maps reach half a tile each side, or less
        if self.freeboard > 0:  # the blocked light's target: the floor and the light's reach
            reach = 4 * params.map_res  # two tiles each side at most (mapping.MAX_REACH)
            pixels += (columns + reach) * (rows + reach)
        walls = 4 * wall_rows(params.depth, params.pixel_size) * (columns + rows)
        if self.walls:  # the four walls, the unfolded box picture, the first frame kept
            pixels += 2 * walls + columns * rows
        if self.direct:
            pixels += columns * rows
        channels, target = params.channels, 4 if params.rgb else 1
        need = pixels * (8 * target + 64 * channels) + atlas * 8 * channels
        # The pipeline's lanes: float32 chunks queued and in the drawing thread (a
        # direct floor's chunks are views of its whole frame), and the walls of the
        # frames queued and written.
        held = columns * rows if self.direct else chunk
        need += 4 * channels * (held * (QUEUED["floor"] + 2)
                                + (walls * (QUEUED["walls"] + 1) if self.walls else 0))
        if self.needs_water():
            n = params.surface.tile_res
            vertices = (width * n + 1) * (height * n + 1)
            harmonics = harmonics_bound(params.surface.water, params.surface.geometry)
            # 12 bytes a vertex a surface frame (three float32 grids), and the normals'
            # float64 temporaries while one is written
            need += ((12 * SURFACES_HELD + 36) * vertices
                     + used * 48 * harmonics * (n + 1) ** 2
                     + (250 * vertices if self.direct else 0))
        return need + params.surface.memory_estimate()

    def check_floor(self, params: BakeParams) -> None:
        """Refuse, before any tile is laid, a whole floor larger than GL allows or a
        pool larger than the memory budget for a bake of ``params``."""
        columns, rows = self.floor_pixels(params)
        if self.whole_floor() and max(columns, rows) > limits.GL_MAX_SIDE:
            raise CausticsError(f"pool floor of {columns}x{rows} pixels exceeds the limit of "
                                f"{limits.GL_MAX_SIDE} pixels a side that its walls (and "
                                "--freeboard, --direct) need: use a smaller --size, "
                                "--no-walls, or bake with a lower --map-res")
        limits.check_memory(f"a pool of {columns}x{rows} floor pixels"
                            + (" and its water surface" if self.needs_water() else ""),
                            self.memory_estimate(params),
                            "use a smaller --size, --no-surface, --no-walls, or a bake "
                            "with a lower --map-res or --tile-res")


def chunks(shape: tuple[int, int], tile_px: int) -> list[tuple[int, int, int, int]]:
    """(row, col, rows, cols) of the windows of cells a floor of ``shape`` (rows,
    cols) cells is made in, row by row: about :data:`CHUNK_PX` pixels a side, and a
    whole number of the floor EXR's tiles."""
    unit = tiled_exr.TILE // math.gcd(tile_px, tiled_exr.TILE)  # cells
    side = max(unit, CHUNK_PX // tile_px // unit * unit)
    rows, cols = shape
    return [(r, c, min(side, rows - r), min(side, cols - c))
            for r in range(0, rows, side) for c in range(0, cols, side)]


def lay_tiles(options: PoolOptions, margin: int = 0) -> np.ndarray:
    """The pool's tiling ``tiles[row, col]`` (H x W, ``caustics tiling``'s for the
    same size and seed), with ``margin`` more tiles around it on every side."""
    width, height = options.size
    if options.periodic:
        return tiling.periodic(width, height, margin)
    return tiling.aperiodic(width, height, options.seed, margin, at=options.origin)


def lay_cells(options: PoolOptions, variants: VariantSet) -> tuple[np.ndarray, np.ndarray]:
    """The pool's Ammann tiling and the tile variant of each of its cells, both H x W;
    the tiles around the pool decide the corners on its border."""
    around = lay_tiles(options, margin=1)
    return around[1:-1, 1:-1], variants.assign(around)


def _outputs(options: PoolOptions, bake: Bake, check: Callable[[], None]
             ) -> list[tuple[str, Output]]:
    """The per-frame outputs besides the floor (see :mod:`caustics.formats.pool`), each
    with the pipeline's lane it runs on (the surface's is the floor's, the lighter
    one) and named by its function in the frame's jobs; ``check`` is the lanes'
    :meth:`~caustics.pool.pipeline.Lanes.check`."""
    def walls(out: Path, frame: int, images: FrameImages) -> dict[str, str]:
        images.wall_tones = {name: tone.tonemap(wall, images.exposure)
                             for name, wall in images.walls.items()}
        return pool_format.write_walls(out, frame, images.walls, images.wall_tones,
                                       bake.channels, bake.params_hash, options.png_bits,
                                       options.freeboard, check)

    def surface(out: Path, frame: int, images: FrameImages) -> dict[str, str]:
        check()
        return pool_format.write_surface(out, frame, images.surface, bake.params_hash)

    return ([("walls", walls)] if options.walls else []) + \
        ([("floor", surface)] if options.surface else [])


def reach(bake: Bake) -> float:
    """How far (m) any baked map reaches beyond its tile: the light's widest sideways
    path, which bounds the strip of surface that can light a wall."""
    size = bake.params.surface.tile_size
    return max(max(-r.rect[0], r.rect[2] - size, -r.rect[1], r.rect[3] - size, 0.0)
               for r in bake.records.values())


class _Sides:
    """What the pool's walls do to each frame (see :mod:`caustics.transport.walls`): the light
    they receive, and with a freeboard the light they keep off the water."""

    def __init__(self, gl: GL, bake: Bake, cells: np.ndarray, water: TiledSurface,
                 options: PoolOptions) -> None:
        params = bake.params
        n, res, size = params.surface.tile_res, params.map_res, params.surface.tile_size
        rows, cols = cells.shape
        self.optics = params.optics()
        grid = ((rows * n, cols * n), size / n, res / n, reach(bake))
        deck = (Deck(options.freeboard, (cols * size, rows * size))
                if options.freeboard > 0 else None)
        self.walls = WallRenderer(gl, *grid, deck) if options.walls else None
        try:
            self.blocked = (BlockedLight(gl, *grid, deck, self.optics.sun,
                                         water.height_bound()) if deck is not None else None)
        except BaseException:
            if self.walls is not None:
                self.walls.release()
            raise

    def frame(self, water: dict[str, np.ndarray]) -> tuple[dict, np.ndarray | None, float]:
        """The walls' images of the frame whose surface is ``water``, and with a
        freeboard the light they keep off the floor (an image of the floor's shape,
        to subtract) and its flux."""
        walls = self.walls.render(water, self.optics) if self.walls is not None else {}
        if self.blocked is None:
            return walls, None, 0.0
        shade, blocked = self.blocked.render(water, self.optics)
        return walls, shade, blocked

    def release(self) -> None:
        for part in (self.walls, self.blocked):
            if part is not None:
                part.release()


def make_pool(gl: GL, bake: Bake, out: str | Path, options: PoolOptions = PoolOptions(),
              progress: ProgressFn | None = None, *, background: bool = True,
              force: bool = False) -> PoolManifest:
    """Make and export the pool's floor (and surface) for the selected frames.

    Everything that can be checked is checked before the first file is written;
    the pool is built beside ``out`` and replaces it as a whole when complete,
    ``manifest.json`` written last.  Returns the manifest (also written).
    ``background`` encodes and writes frames on threads while the next ones are
    drawn (:mod:`caustics.pool.pipeline`); False does it all in turn on this
    thread, with the same files.  ``force`` moves what a user added to an earlier
    ``out`` aside (:func:`caustics.formats.building`).
    """
    with formats.reading(bake.path):  # an input rebuilt meanwhile is refused
        return _make_pool(gl, bake, out, options, progress, background, force)


def _make_pool(gl: GL, bake: Bake, out: str | Path, options: PoolOptions,
               progress: ProgressFn | None, background: bool, force: bool) -> PoolManifest:
    options.check_floor(bake.params)
    tiles, cells = lay_cells(options, bake.variants)
    frames = select_frames(options.frames, bake.frames)
    if not options.direct:
        check_maps(bake, tuple(int(t) for t in np.unique(cells)), frames)
    out = formats.check_out(out, POOL, bake.path, force=force)
    water = (TiledSurface(bake.params.rendered_surface, cells, progress)
             if options.needs_water() else None)
    # GL objects are released however the run ends (a lock held, a shader, a full disk),
    # and the surface thread is ended.
    with ExitStack() as gl_objects:
        surfaces = (gl_objects.enter_context(Prefetch(water, frames, background))
                    if water is not None else None)
        floor = (DirectFloor(gl, bake, cells, surfaces) if options.direct
                 else MappedFloor(gl, bake, cells, options.origin))
        gl_objects.callback(floor.release)
        sides = None
        if options.walls or options.freeboard > 0:
            sides = _Sides(gl, bake, cells, water, options)
            gl_objects.callback(sides.release)
        # Built beside ``out`` and switched in whole: a failed or killed run keeps the
        # old pool.
        with formats.building(out, POOL, (bake.path,), force=force) as staging:
            run = _Run(bake, cells, options, staging, progress)
            records, gif, box = run.frames(frames, (floor, sides), surfaces, background)
            gl_objects.close()
            fps = bake.frames / bake.params.surface.water.loop_seconds
            preview = pool_format.write_preview(staging, gif, fps) if gif else None
            manifest = _manifest(bake, tiles, cells, frames, options, records, run.exposure,
                                 (preview, box))
            formats.write_typed(staging, POOL, manifest)
    return manifest


@dataclass
class _Measures:
    """A frame's numbers, summed over its chunks (the figures of the first chunk)."""

    total: float = 0.0
    repetition: float | None = None
    corners: dict = field(default_factory=dict)


@dataclass
class _Frame:
    """One frame in the pipeline: what this thread made and what its jobs give back,
    each field written by one job, read here once every job of ``jobs`` is in
    ``finished`` (a set: adding to it from two threads is safe)."""

    frame: int
    writer: pool_format.FloorWriter
    blocked: float
    jobs: set[str]
    images: FrameImages | None = None
    measures: _Measures = field(default_factory=_Measures)
    files: dict[str, dict[str, str]] = field(default_factory=dict)  # job -> its files
    on_walls: dict[str, float] = field(default_factory=dict)
    gif: Image.Image | None = None
    finished: set[str] = field(default_factory=set)

    def done(self) -> bool:
        return self.finished >= self.jobs


class _Run:
    """Every frame of the pool of tile variants ``cells``, drawn here and written by
    the pipeline's lanes into folder ``out``."""

    def __init__(self, bake: Bake, cells: np.ndarray, options: PoolOptions, out: Path,
                 progress: ProgressFn | None) -> None:
        self.bake, self.cells, self.options, self.out = bake, cells, options, out
        self.progress, self.size = progress, options.floor_pixels(bake.params)
        self.exposure: float | None = None  # the first frame's first chunk's
        self.made: list[_Frame] = []
        self.box: str | None = None
        self._box_queued, self._reported, self._count = False, 0, 0

    def frames(self, frames: list[int], sources: tuple[MappedFloor | DirectFloor,
                                                        _Sides | None],
               surfaces: Prefetch | None, background: bool
               ) -> tuple[list[PoolFiles], list[Image.Image], str | None]:
        """Make, measure and write ``frames``: their records, the GIF's frames and the
        box picture's name.  Returns once every job is done; on any error, once the
        lanes are stopped and every unfinished floor file dropped."""
        floor, sides = sources
        self._count = len(frames)
        try:
            with Lanes(QUEUED, background) as lanes:
                outputs = _outputs(self.options, self.bake, lanes.check)
                for frame in frames:
                    water = surfaces.frame(frame) if surfaces is not None else None
                    walls, shade, blocked = (sides.frame(water) if sides is not None
                                             else ({}, None, 0.0))
                    state = _Frame(frame, pool_format.FloorWriter(
                        self.out, frame, self.size, self.bake.channels, self.bake.params_hash),
                        blocked, {"floor", *(output.__name__ for _, output in outputs)})
                    self.made.append(state)
                    self._floor(floor, state, shade, lanes)
                    state.images = FrameImages(self.exposure, walls, water)
                    for lane, output in outputs:
                        lanes.put(lane, partial(self._output, state, output))
                    self._follow(lanes)
                lanes.close("floor")
                self._follow(lanes)
                if self.options.walls and not self._box_queued:
                    self._queue_box(lanes)
                lanes.close()
        except BaseException:
            for state in self.made:  # the lanes are stopped: no job holds a writer now
                state.writer.abort()
            raise
        self._follow(None)
        return ([self._record(state) for state in self.made],
                [state.gif for state in self.made if state.gif is not None], self.box)

    def _floor(self, floor: MappedFloor | DirectFloor, state: _Frame,
               shade: np.ndarray | None, lanes: Lanes) -> None:
        """Draw one frame's floor a chunk at a time, each chunk queued to its writer,
        then its close (exposure: from the first chunk of the first frame)."""
        res = self.bake.params.map_res
        with lanes.first():  # the bake's maps read (OpenEXR's lock) before the lanes go on
            floor.frame(state.frame)
        for k, (row, col, rows, cols) in enumerate(chunks(self.cells.shape, res)):
            image = floor.window(row, col, rows, cols)
            if shade is not None:
                image = np.maximum(image - shade[row * res:(row + rows) * res,
                                                 col * res:(col + cols) * res], 0.0)
            if self.exposure is None:  # one exposure for the sequence: no flicker
                self.exposure = tone.auto_exposure(image)
            lanes.put("floor", partial(self._add, state, k == 0, (row, col, rows, cols),
                                       image))
        lanes.put("floor", partial(self._close, state, self.exposure, lanes.check))

    def _add(self, state: _Frame, first: bool, window: tuple[int, int, int, int],
             image: np.ndarray) -> None:
        """(floor lane) One chunk into the frame's floor files, and its measures."""
        row, col, rows, cols = window
        res, measures = self.bake.params.map_res, state.measures
        if first:
            measures.repetition = repetition(image, res)
            measures.corners = corner_figures(image, (rows, cols), res)
        measures.total += map_flux(image, self.bake.params.pixel_size)
        state.writer.add(col * res, row * res, image)

    def _close(self, state: _Frame, exposure: float, check: Callable[[], None]) -> None:
        """(floor lane) The frame's floor EXR finished, its PNG and preview frame."""
        state.files["floor"] = state.writer.close(exposure, self.options.png_bits, check)
        if self.options.preview:
            level = pool_format.preview_level(self.size)
            state.gif = pool_format.preview_frame(
                pool_format.floor_level(self.out, state.frame, level), exposure)
        state.finished.add("floor")

    def _output(self, state: _Frame, output: Output) -> None:
        """(its lane) One of the frame's outputs; then its images are let go (but the
        first frame's wall tones, for the box), and for the walls their light kept."""
        images, job = state.images, output.__name__
        state.files[job] = output(self.out, state.frame, images)
        if job == "walls":
            p = self.bake.params.pixel_size
            state.on_walls = {name: map_flux(wall, p) for name, wall in images.walls.items()}
            images.walls = {}
            if state is not self.made[0]:
                images.wall_tones = {}
        else:
            images.surface = None
        state.finished.add(job)

    def _queue_box(self, lanes: Lanes) -> None:
        """The first frame's floor and walls unfolded into one picture (walls lane)."""
        def box(state: _Frame = self.made[0]) -> None:
            floor = tone.tonemap(pool_format.floor_level(self.out, state.frame, 0),
                                 self.exposure)
            self.box = pool_format.write_box(self.out, floor, state.images.wall_tones,
                                             self.options.png_bits)
            state.images.wall_tones = {}

        lanes.put("walls", box)
        self._box_queued = True

    def _follow(self, lanes: Lanes | None) -> None:
        """Report the frames done so far, in order; queue the box picture once the
        first frame is written (its floor read back, its walls' tones)."""
        while self._reported < len(self.made) and self.made[self._reported].done():
            self._reported += 1
            if self.progress:
                self.progress(self._reported, self._count, "pool")
        if (lanes is not None and self.options.walls and not self._box_queued
                and self.made[0].done()):
            self._queue_box(lanes)

    def _record(self, state: _Frame) -> PoolFiles:
        """The frame's manifest entry: its files and light budget."""
        bake, measures, frame = self.bake, state.measures, state.frame
        incoming = sum(bake.records[int(v), frame].flux for v in self.cells.ravel()) \
            - state.blocked
        return PoolFiles(
            frame=frame, **{key: name for files in state.files.values()
                            for key, name in files.items()},
            flux_in=incoming, flux_blocked=state.blocked, flux_total=measures.total,
            flux_walls=state.on_walls or None,
            flux_lost=incoming - measures.total - sum(state.on_walls.values()),
            repetition=measures.repetition, corners=measures.corners,
            time_s=frame * bake.params.surface.water.loop_seconds / bake.frames)


def _manifest(bake: Bake, tiles: np.ndarray, cells: np.ndarray, frames: list[int],
              options: PoolOptions, records: list[PoolFiles], exposure: float,
              pictures: tuple[str | None, str | None]) -> PoolManifest:
    p, size, res = bake.params.pixel_size, bake.params.surface.tile_size, bake.params.map_res
    height, width = tiles.shape
    known = [r.repetition for r in records if r.repetition is not None]
    corners = {}
    for name in ("corners", "edges", "inside"):
        values = [r.corners[name] for r in records if r.corners[name] is not None]
        corners[name] = float(np.mean(values)) if values else None
    n = bake.params.surface.tile_res
    return PoolManifest(
        tiling=tuple(map(tuple, tiles.tolist())), variants=tuple(map(tuple, cells.tolist())),
        corner_scheme=bake.params.surface.corners, size=(width, height),
        seed=None if options.periodic else options.seed,
        origin=None if options.periodic else tuple(options.origin),
        periodic=options.periodic, method="direct" if options.direct else "composite",
        tile_size=size, pixel_size=p, tile_pixels=res,
        world_size=(width * size, height * size), pixels=(width * res, height * res),
        floor_png_level=pool_format.png_level((width * res, height * res)),
        surface_vertices=(width * n + 1, height * n + 1) if options.surface else None,
        walls=(pool_format.walls_entry(bake.params, (width * res, height * res))
               if options.walls else None),
        freeboard=options.freeboard, channels=tuple(bake.channels), frames=tuple(frames),
        loop_frames=bake.frames, exposure=exposure, png_bits=options.png_bits,
        preview=pictures[0], box=pictures[1],
        repetition=Figure(float(np.mean(known)) if known else None, REPETITION),
        corners=Figures(corners, CORNERS), files=tuple(records),
        bake=bake.describe())
