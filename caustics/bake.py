"""``caustics bake``: one caustic map per tile and frame, streamed to EXR files.

For every Wang tile (the 16 Ammann tiles and the periodic comparison tile) the
surface is synthesised as temporal spectra (memory independent of the frame
count), the margin its light can reach beyond the tile over all frames of the
loop is measured frame by frame, and each frame is refracted onto the floor
on the GPU (:mod:`caustics.refraction`) and written atomically.  A manifest
lists every map with the floor rectangle it covers.  An interrupted bake is
completed by re-running it: finished maps of the same parameters are kept.

Maps are encoded and written on a background thread while the next ones render
(:mod:`caustics.writer`); tiles go to ``--jobs`` worker processes here, or to
the workers of a Dask cluster (``--scheduler``, :mod:`caustics.cluster`).
"""

from __future__ import annotations

import hashlib
import json
import math
import multiprocessing
import os
import shutil
import signal
from collections.abc import Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from . import formats, limits, optics, surface
from .atomic import ensure_dir
from .contact_sheet import write_contact_sheet
from .context import GL, create_context
from .errors import CausticsError, RunFailure
from .formats.bake import (
    BakeManifest,
    MapRecord,
    checksum,
    map_name,
    read_map,
    read_own_map,
    stored_pixels,
    write_map,
)
from .progress import ProgressFn
from .refraction import CausticRenderer, MapGrid, Optics
from .tiling import PERIODIC_TILE
from .variants import variant_set
from .water import FieldSpectrum
from .writer import BackgroundWriter

MAX_MAP_RES = 8192


@dataclass(frozen=True)
class BakeParams:
    """Everything that determines a bake's pixels (lengths in metres)."""

    surface: surface.SurfaceParams = field(default_factory=surface.SurfaceParams)
    map_res: int = 256                # map pixels across one tile
    rgb: bool = False                 # three channels with water's dispersion
    ior: float = optics.WATER_IOR     # used when not rgb
    absorption: tuple[float, ...] = (0.0,)  # 1/m, one value or one per channel
    sun_elevation: float = 90.0       # degrees above the horizon
    sun_azimuth: float = 0.0          # degrees, compass direction of the sun
    fresnel: bool = True
    half: bool = False                # store half floats

    def __post_init__(self) -> None:
        if not isinstance(self.surface, surface.SurfaceParams):
            raise CausticsError("surface must be a SurfaceParams")
        for name in ("rgb", "fresnel", "half"):
            if not isinstance(getattr(self, name), bool):
                raise CausticsError(f"{name} {getattr(self, name)!r} must be True or False")
        for name in ("ior", "sun_elevation", "sun_azimuth"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value):
                raise CausticsError(f"--{name.replace('_', '-')} {value!r} is not a finite "
                                    "number: give a real value")
        if isinstance(self.map_res, bool) or not isinstance(self.map_res, int) \
                or not 8 <= self.map_res <= MAX_MAP_RES:
            raise CausticsError(f"map resolution {self.map_res!r} is out of range: use "
                                f"8 to {MAX_MAP_RES} pixels per tile")
        low, high = optics.IOR_RANGE
        if not low <= self.ior <= high:
            raise CausticsError(f"ior {self.ior:g} is out of range: use {low:g} to {high:g} "
                                "(water is 1.333; liquids lie between 1.27 and 1.8 and "
                                "diamond is 2.42, and a weaker index barely focuses light)")
        if not isinstance(self.absorption, tuple) \
                or len(self.absorption) not in (1, self.channels) or not all(
                    isinstance(a, (int, float)) and not isinstance(a, bool)
                    and math.isfinite(a) and a >= 0 for a in self.absorption):
            raise CausticsError(f"absorption {self.absorption} must be {self.channels} "
                                "finite value(s) >= 0 in 1/m, e.g. --absorption 0.05,0.02,0.01")
        if max(self.absorption) > optics.MAX_ABSORPTION:
            raise CausticsError(f"absorption {max(self.absorption):g}/m is out of range: "
                                f"use 0 to {optics.MAX_ABSORPTION:g} per metre (pure water "
                                "absorbs 0.0002-0.5/m; at 100/m a centimetre of water is "
                                "opaque)")
        optics.sun_direction(self.sun_elevation, self.sun_azimuth)  # checks the elevation
        if abs(self.sun_azimuth) > 360.0:  # a compass direction: reduce to one turn
            object.__setattr__(self, "sun_azimuth", self.sun_azimuth % 360.0)
        limits.check_memory(f"a bake with {self.map_res}^2-pixel maps of "
                            f"{self.surface.tile_res}^2-cell tiles", self.memory_estimate(),
                            "lower --map-res or --tile-res")

    def memory_estimate(self, map_side: int | None = None) -> int:
        """Peak bytes of one bake process: the surface synthesis
        (:meth:`SurfaceParams.memory_estimate`), the renderer's vertex buffers and
        a frame's float64 evaluation, and a map of ``map_side`` pixels a side
        (default: ``map_res``, no margin) as GL target, read-back and EXR rows."""
        vertices = (self.surface.tile_res + 1) ** 2
        side = self.map_res if map_side is None else map_side
        target = 4 if self.rgb else 1  # RGBA32F or R32F
        return (self.surface.memory_estimate() + 250 * vertices
                + side * side * (8 * target + 16 * self.channels))

    @property
    def focus_gain(self) -> float:
        """How much more strongly this sun's light focuses than a vertical sun's."""
        sun = optics.sun_direction(self.sun_elevation, self.sun_azimuth)
        return optics.focusing_gain(sun, self.ior)

    @property
    def rendered_surface(self) -> surface.SurfaceParams:
        """The water the bake refracts: ``surface`` with amplitude "auto" resolved for
        this sun (the same waves focus sooner under an oblique sun)."""
        return self.surface.focused(self.focus_gain)

    @property
    def tiles(self) -> tuple[int, ...]:
        """The variant ids a pool may need: every variant of the corner scheme."""
        return tuple(range(len(variant_set(self.surface.corners).variants)))

    @property
    def depth(self) -> float:
        """Floor depth below the still surface (m); one value for surface and light."""
        return self.surface.depth

    @property
    def channels(self) -> int:
        """1 for mono, 3 for RGB."""
        return 3 if self.rgb else 1

    @property
    def channel_names(self) -> tuple[str, ...]:
        """EXR channel names."""
        return ("R", "G", "B") if self.rgb else ("Y",)

    @property
    def pixel_size(self) -> float:
        """Map pixel side (m)."""
        return self.surface.tile_size / self.map_res

    def optics(self) -> Optics:
        """The light path for the renderer."""
        iors = optics.WATER_IOR_RGB if self.rgb else (self.ior,)
        absorption = self.absorption * (self.channels // len(self.absorption))
        return Optics(depth=self.depth, ior=tuple(iors), absorption=tuple(absorption),
                      sun=optics.sun_direction(self.sun_elevation, self.sun_azimuth),
                      fresnel=self.fresnel)

    def to_dict(self) -> dict:
        """JSON-ready parameters, enough to reproduce the bake."""
        d = asdict(self)
        d["surface"] = self.surface.to_dict()
        del d["surface"]["amplitude_m"]  # a vertical sun's; the bake's own is below
        d["absorption"] = list(self.absorption)
        d["focus_gain"] = self.focus_gain
        d["amplitude_m"] = self.rendered_surface.amplitude
        return d

    @classmethod
    def from_dict(cls, d: dict) -> BakeParams:
        """Inverse of :meth:`to_dict`."""
        d = {k: v for k, v in d.items() if k not in ("focus_gain", "amplitude_m")}
        d["surface"] = surface.SurfaceParams.from_dict(d["surface"])
        d["absorption"] = tuple(d["absorption"])
        return cls(**d)

    def digest(self) -> str:
        """A short hash of the parameters, stored in every map to recognise it."""
        text = json.dumps(self.to_dict(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def map_flux(image: np.ndarray, pixel_size: float) -> float:
    """Total light in a map (sun irradiance x m^2; the channel mean for RGB)."""
    channels = 1 if image.ndim == 2 else image.shape[-1]
    return float(image.sum(dtype=np.float64)) * pixel_size**2 / channels


def tile_grid(params: BakeParams, tile_surface: FieldSpectrum
              ) -> tuple[MapGrid, int, tuple[int, int]]:
    """The map grid of one tile: its light's reach over all frames and channels.

    The map is the tile shifted by the mean refraction shift of an oblique sun
    (whole pixels, so maps stay on the pool's pixel grid) and widened by the
    largest lateral displacement of any ray from that shift, plus one pixel.
    Both are bounded once per tile from its spectra (:func:`_lowest_and_reach`),
    so no frame is evaluated on the CPU.
    """
    light = params.optics()
    size, p = params.surface.tile_size, params.pixel_size
    shift = optics.mean_shift(light.sun, light.ior[0], params.depth)
    lowest, reach = _lowest_and_reach(params, tile_surface, shift)
    if lowest <= -params.depth:
        # A fixed amplitude keeps the troughs where they are; amplitude "auto" scales the
        # waves as 1 / depth, so the troughs clear the floor from sqrt(depth * trough) on.
        auto = params.surface.water.amplitude == "auto"
        need = math.sqrt(-lowest * params.depth) if auto else -lowest
        raise CausticsError(f"depth {params.depth:g} m does not reach below the wave troughs "
                            f"(they may reach {lowest:.4g} m): every ray would miss the "
                            f"floor; use --depth greater than {need:.3g}"
                            + (" (amplitude auto lowers the waves as the floor deepens)"
                               if auto else " or a smaller --amplitude"))
    if not math.isfinite(reach):
        raise CausticsError(f"the light of these waves does not reach the floor at depth "
                            f"{params.depth:g} m as finite points: lower --amplitude")
    margin = math.ceil(reach / p) + 1
    side = params.map_res + 2 * margin
    fix = (f"its light spreads {margin} pixels beyond the tile at depth {params.depth:g} m; "
           "lower --map-res, --depth or the wave slopes (--amplitude)")
    if side > limits.GL_MAX_SIDE:
        raise CausticsError(f"a map of {side}x{side} pixels exceeds the limit of "
                            f"{limits.GL_MAX_SIDE} pixels a side: {fix}")
    limits.check_memory(f"a map of {side}x{side} pixels", params.memory_estimate(side), fix)
    sx, sy = (int(round(s / p)) for s in shift)
    offset = (sx - margin, -sy - margin)
    grid = MapGrid(x0=offset[0] * p, y1=size - offset[1] * p, pixel_size=p,
                   rows=side, cols=side)
    return grid, margin, offset


SLOPE_DIRECTIONS = 16  # directions over a half turn that bound a tile's slope


def _lowest_and_reach(params: BakeParams, tile_surface: FieldSpectrum, shift: np.ndarray
                      ) -> tuple[float, float]:
    """Bounds, at every time of the loop, on the lowest surface point (m) and on the
    largest distance (m, per axis) of a floor hit from its vertex moved by ``shift``,
    for the extreme iors.

    From the spectra's magnitudes (:meth:`FieldSpectrum.bound`), once per tile:
    |h| <= max B_height and |grad h| <= max over directions u_k of B_{u_k . grad h} /
    cos(pi / 2K) (every direction lies within pi / 2K of some +-u_k).  They hold
    for the GPU's float32 frames too: its error (:mod:`caustics.evaluate`) is
    ~1e-6 of these bounds, far inside the margin's extra pixel.
    """
    light = params.optics()
    lowest = -float(tile_surface.bound({"height": 1.0}).max())
    angles = np.arange(SLOPE_DIRECTIONS) * np.pi / SLOPE_DIRECTIONS
    slope = max(float(tile_surface.bound({"grad_x": math.cos(a), "grad_y": math.sin(a)}).max())
                for a in angles) / math.cos(np.pi / (2 * SLOPE_DIRECTIONS))
    reach = 0.0
    for ior in sorted({min(light.ior), max(light.ior)}):
        # The hit's offset from this ior's own mean shift, plus that shift's from the map's.
        apart = float(np.abs(optics.mean_shift(light.sun, ior, params.depth) - shift).max())
        reach = max(reach, apart + optics.offset_bound(light.sun, ior, params.depth,
                                                       -lowest, slope))
    return lowest, reach


def _verified(folder: Path, name: str, channels: tuple[str, ...]
              ) -> tuple[str | None, MapRecord | None]:
    """(parameter hash, record) of map ``name`` in ``folder`` if its pixels match its
    checksum; (None, None) if it is missing or damaged."""
    if not (folder / name).is_file():
        return None, None
    try:
        return read_own_map(folder, name, channels)
    except CausticsError:  # damaged (our writes are atomic, so not by us)
        return None, None


def _existing(sources: tuple[Path, ...], name: str, digest: str,
              channels: tuple[str, ...]) -> MapRecord | None:
    """A finished map of this bake, verified pixel for pixel, or None if it must be
    (re)made.  ``sources`` are the staging folder (what an interrupted run left)
    and, if there is one, the complete bake being replaced; a map found there is
    linked into the staging folder (files are replaced, never changed, so sharing
    is safe)."""
    staging = sources[0]
    for folder in sources:
        found, record = _verified(folder, name, channels)
        if found is not None and found != digest and folder == staging:
            raise CausticsError(f"{staging} holds an interrupted bake with other parameters: "
                                "pass --force to discard it, or choose another --out")
        if found == digest:
            if folder != staging:
                _share(folder / name, staging / name)
            return record
    return None


def _share(source: Path, target: Path) -> None:
    target.unlink(missing_ok=True)
    try:
        os.link(source, target)
    except OSError:  # a file system without hard links
        shutil.copyfile(source, target)


def _check_previous(out: Path, digest: str, force: bool) -> Path | None:
    """The complete bake of the same parameters at ``out`` whose maps may be kept,
    None if there is none; CausticsError if ``out`` holds another bake."""
    if force or not (out / formats.MANIFEST).is_file():
        return None
    try:
        old = formats.read_manifest(out, formats.BAKE, "").get("params_hash")
    except CausticsError as exc:
        raise CausticsError(f"{out} holds a bake whose manifest.json is damaged or of "
                            "another version: pass --force to replace it, or choose "
                            "another --out") from exc
    if old != digest:
        raise CausticsError(f"{out} holds another bake (other parameters): choose another "
                            "--out, or pass --force to replace it")
    return out


class MapMaker:
    """Renders the maps of one bake's parameters: the GL renderer and the surface
    synthesiser, nothing written (a bake process and a cluster worker use it)."""

    def __init__(self, gl: GL, params: BakeParams) -> None:
        self.params = params
        self.digest = params.digest()
        self.synth = surface.SurfaceSynthesizer(params.rendered_surface)
        self.renderer = CausticRenderer(gl, params.surface.tile_res)

    def maps(self, tile: int, frames: Sequence[int]
             ) -> Iterator[tuple[MapRecord, np.ndarray]]:
        """(record, :func:`stored_pixels`) of each of ``frames`` of ``tile``, in order; the
        tile's spectra are synthesised once, and not at all for no frames."""
        if not frames:
            return
        # The tile's spectra, not its frames: uploaded once, each frame summed on the GPU.
        tile_surface = self.synth.spectrum(tile)
        grid, margin, offset = tile_grid(self.params, tile_surface)
        self.renderer.load_spectrum(tile_surface)
        for f in frames:
            yield self._render(tile, f, grid, margin, offset)

    def _render(self, tile: int, frame: int, grid: MapGrid, margin: int,
                offset: tuple[int, int]) -> tuple[MapRecord, np.ndarray]:
        p = self.params
        self.renderer.set_tile((0.0, 0.0, p.surface.tile_size, p.surface.tile_size))
        image = self.renderer.render_frame(frame, grid, p.optics())
        flux = map_flux(image, grid.pixel_size)
        pixels = stored_pixels(image, p.half)
        rec = MapRecord(tile, frame, map_name(tile, frame), grid.rect,
                        (grid.cols, grid.rows), margin, offset, flux, checksum(pixels))
        return rec, pixels

    def release(self) -> None:
        """Free the GL objects."""
        self.renderer.release()


def map_writer(params: BakeParams, out: Path, writers: int) -> BackgroundWriter:
    """The writer of this bake's maps into folder ``out``: ``put(record, pixels)``
    writes the map on one of ``writers`` threads (0: at once, in the caller)."""
    digest = params.digest()

    def write(record: MapRecord, pixels: np.ndarray) -> None:
        _stop_if_orphaned()
        write_map(out, record, pixels, params.channel_names, digest, params.half)

    return BackgroundWriter(write, writers)


def existing_maps(sources: tuple[Path, ...], params: BakeParams, tile: int
                  ) -> list[MapRecord | None]:
    """Every frame's finished map of ``tile`` (:func:`_existing`), None where it must be made."""
    digest = params.digest()
    return [_existing(sources, map_name(tile, f), digest, params.channel_names)
            for f in range(params.surface.frames)]


class _Baker(MapMaker):
    """One bake in progress: renders the maps that ``sources`` lack and writes them.

    ``sources`` are where finished maps may be found (:func:`_existing`); the
    first is the staging folder every map is written to, through a
    :class:`BackgroundWriter` of ``writers`` threads.
    """

    def __init__(self, gl: GL, params: BakeParams, sources: tuple[Path, ...],
                 progress: ProgressFn | None, writers: int = 1) -> None:
        super().__init__(gl, params)
        self.sources, self.progress = sources, progress
        self.writer = map_writer(params, sources[0], writers)
        self.total = 0  # maps to make, set by the caller
        self.count = 0

    def tile(self, tile: int) -> list[MapRecord]:
        """All frames of one tile; finished maps of this bake are kept, not redone."""
        records = existing_maps(self.sources, self.params, tile)
        missing = [f for f, r in enumerate(records) if r is None]
        if len(missing) < len(records):
            self._tick(len(records) - len(missing))
        for rec, pixels in self.maps(tile, missing):
            self.writer.put(rec, pixels)
            records[rec.frame] = rec
            self._tick()
        return records

    def _tick(self, maps: int = 1) -> None:
        self.count += maps
        if self.progress:
            self.progress(self.count, self.total, "bake")


_worker: _Baker | None = None  # the bake of one worker process
_parent: int | None = None     # a worker's parent process


def _start_worker(backend: str, params: BakeParams, sources: tuple[Path, ...],
                  writers: int) -> None:
    global _worker, _parent
    # The parent alone answers Ctrl-C and SIGTERM: it stops the workers and reports.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _parent = os.getppid()
    _worker = _Baker(create_context(backend), params, sources, None, writers)


def _stop_if_orphaned() -> None:
    # A worker whose bake died (its lock gone) must not write into a folder that a
    # new run may now own.
    if _parent is not None and os.getppid() != _parent:
        raise SystemExit(1)


def _worker_tile(tile: int) -> list[MapRecord]:
    records = _worker.tile(tile)
    _worker.writer.drain()  # the parent counts the tile's maps as written
    return records


def _bake_records(gl: GL, params: BakeParams, sources: tuple[Path, ...],
                  progress: ProgressFn | None, jobs: int, tiles: tuple[int, ...],
                  writers: int = 1, scheduler: str | None = None,
                  task_frames: int | None = None) -> list[MapRecord]:
    total = len(tiles) * params.surface.frames
    if scheduler is not None:
        from .cluster import cluster_records  # imports Dask, an optional extra

        with map_writer(params, sources[0], writers) as writer:
            return cluster_records(scheduler, params, sources, tiles, writer.put, progress,
                                   task_frames)
    if jobs == 1:
        baker = _Baker(gl, params, sources, progress, writers)
        baker.total = total
        try:
            with baker.writer:  # every map written before the manifest
                return [r for tile in tiles for r in baker.tile(tile)]
        finally:
            baker.release()
    # Each worker has its own GL context: spawned, never forked from a live one.
    records = []
    pool = ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn"),
                               initializer=_start_worker,
                               initargs=(gl.backend, params, sources, writers))
    try:
        try:
            for tile_records in pool.map(_worker_tile, tiles):
                records.extend(tile_records)
                if progress:
                    progress(len(records), total, "bake")
        except BrokenProcessPool as exc:
            raise RunFailure("a bake worker process died (killed, or out of memory): re-run "
                             "the same command to resume; finished maps are kept") from exc
    except BaseException:
        _stop_workers(pool)
        raise
    pool.shutdown()
    return records


def _stop_workers(pool: ProcessPoolExecutor) -> None:
    """Shut the pool down now: on an interrupt its workers must not finish their tiles."""
    # The executor has no public way to stop running tasks before Python 3.14.
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.terminate()
        process.join()


def _check_workers(jobs: int, scheduler: str | None, task_frames: int | None,
                   writers: int) -> None:
    """CausticsError for a combination of workers that cannot be."""
    if scheduler is not None and jobs != 1:
        raise CausticsError("--scheduler and --jobs cannot be combined: a cluster's workers "
                            "are its processes; give one of the two")
    if task_frames is not None and (scheduler is None or task_frames < 1):
        raise CausticsError(f"--task-frames {task_frames} needs --scheduler and a value of "
                            "1 or more (frames of a tile per cluster task)")
    if writers < 0:
        raise CausticsError(f"writers {writers} must be 0 or more threads")


def bake(gl: GL, params: BakeParams, out: Path, *, force: bool = False,
         progress: ProgressFn | None = None, jobs: int = 1,
         tiles: tuple[int, ...] | None = None, writers: int = 1,
         scheduler: str | None = None, task_frames: int | None = None) -> BakeManifest:
    """Bake every tile and frame into ``out``; returns the manifest (also written).

    ``jobs`` > 1 bakes tiles in that many worker processes (identical results).
    ``scheduler`` (a Dask address, ``tcp://host:8786``) bakes them on that cluster's
    workers instead, ``task_frames`` frames of a tile per task (default: all;
    :mod:`caustics.cluster`), the maps written here.  ``writers`` threads encode
    and write the maps while the next ones render (0: in turn, as the tests
    compare; :mod:`caustics.writer`).
    ``tiles`` bakes only those variant ids (for measurements; a pool needs
    :attr:`BakeParams.tiles`, the default).
    The new bake is built beside ``out`` and replaces it whole when complete
    (:func:`caustics.formats.building`); maps that an interrupted run left, or
    that ``out`` already holds for the same parameters, are verified and kept
    unless ``force``.
    """
    _check_workers(jobs, scheduler, task_frames, writers)
    if scheduler is not None:  # before anything is written
        from .cluster import check_scheduler  # imports Dask, an optional extra

        check_scheduler(scheduler)
    out = formats.check_out(out, formats.BAKE)
    tiles = params.tiles if tiles is None else tuple(tiles)
    variants = variant_set(params.surface.corners)
    digest = params.digest()
    previous = _check_previous(out, digest, force)
    with formats.building(out, formats.BAKE, resume=not force) as staging:
        ensure_dir(staging / "maps")
        sources = (staging,) if previous is None else (staging, previous)
        records = _bake_records(gl, params, sources, progress, jobs, tiles, writers,
                                scheduler, task_frames)
        manifest = BakeManifest(params=params.to_dict(), params_hash=digest,
                                tile_size=params.surface.tile_size,
                                pixel_size=params.pixel_size, frames=params.surface.frames,
                                channels=params.channel_names, tiles=tiles,
                                variants=variants.variants, corners=variants.corners,
                                maps=tuple(records))
        # One variant of each Ammann tile (the first baked), for people to look at.
        first = {}
        for r in records:
            tile = int(variants.tile_table[r.variant])
            if r.frame == 0 and tile < PERIODIC_TILE:
                first.setdefault(tile, r)
        write_contact_sheet(staging / formats.bake.CONTACT_SHEET,
                            [read_map(staging, first[t], params.channel_names)
                             for t in sorted(first)], [f"tile {t}" for t in sorted(first)])
        formats.write_manifest(staging, formats.BAKE, manifest.to_json())
    return manifest
