"""``caustics bake``: one caustic map per tile and frame, streamed to EXR files.

For every Wang tile (the 16 Ammann tiles and the periodic comparison tile) the
surface is synthesised as temporal spectra (memory independent of the frame
count), the margin its light can reach beyond the tile over all frames of the
loop is measured frame by frame, and each frame is refracted onto the floor
on the GPU (:mod:`caustics.transport.refraction`) and written atomically.  A manifest
lists every map with the floor rectangle it covers.  An interrupted bake is
completed by re-running it: finished maps of the same parameters are kept.

Maps are encoded and written on a background thread while the next ones render
(:mod:`caustics.core.writer`); tiles go to ``--jobs`` worker processes here (``auto``:
one per core on a software rasteriser, :func:`choose_jobs`), or to the workers of
a Dask cluster (``--scheduler``, :mod:`caustics.bake.cluster`).
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

import numpy as np

from caustics import formats
from caustics.bake.maps import MapMaker, discard_other_maps, existing_maps
from caustics.core.errors import CausticsError, RunFailure
from caustics.core.limits import MEMORY_BUDGET, gib
from caustics.core.progress import ProgressFn
from caustics.core.writer import BackgroundWriter
from caustics.formats.bake import (
    BAKE,
    BakeManifest,
    MapRecord,
    read_map,
    write_map,
)
from caustics.gl.context import GL, create_context
from caustics.gl.info import software_rasteriser
from caustics.io.atomic import ensure_dir, sweep_temporaries
from caustics.io.contact_sheet import write_contact_sheet
from caustics.model.params import BakeParams
from caustics.tiling.ammann import PERIODIC_TILE
from caustics.tiling.variants import variant_set


def _check_previous(out: Path, digest: str, force: bool) -> Path | None:
    """The complete bake of the same parameters at ``out`` whose maps may be kept,
    None if there is none; CausticsError if ``out`` holds another bake."""
    if force or not (out / formats.MANIFEST).is_file():
        return None
    try:
        old = formats.read_typed(out, BAKE, names=lambda m: ()).params_hash
    except CausticsError as exc:
        raise CausticsError(f"{out} holds a bake whose manifest.json is damaged or of "
                            "another version: pass --force to replace it, or choose "
                            "another --out") from exc
    if old != digest:
        raise CausticsError(f"{out} holds another bake (other parameters): choose another "
                            "--out, or pass --force to replace it")
    return out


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


ORPHAN_POLL_S = 0.5  # seconds between a worker's looks at whether its parent is alive


def _start_worker(backend: str, params: BakeParams, sources: tuple[Path, ...],
                  writers: int, parent: int) -> None:
    global _worker, _parent
    # The parent alone answers Ctrl-C and SIGTERM: it stops the workers and reports.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _parent = parent
    threading.Thread(target=_exit_if_orphaned, daemon=True, name="orphan-watch").start()
    _worker = _Baker(create_context(backend), params, sources, None, writers)


def _exit_if_orphaned() -> None:
    # A worker waiting for its next tile never hears of a parent killed outright (each
    # worker holds the task queue's write end too), and would wait for ever; the
    # temporary file of a write it cuts short is swept when the bake is run again.
    while os.getppid() == _parent:
        time.sleep(ORPHAN_POLL_S)
    os._exit(1)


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
        from caustics.bake.cluster import cluster_records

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
                               initargs=(gl.backend, params, sources, writers, os.getpid()))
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
        # A worker stopped mid-write leaves its temporary file; none is alive now, and
        # this run holds the folder's lock, so none of them is anyone's.
        sweep_temporaries(sources[0])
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


AUTO = "auto"  # jobs: one process on hardware GL, one per core on a software rasteriser
MAX_JOBS = 64  # each worker holds a GL context and a synthesiser (--jobs, and auto's cap)
# Lattice cells (tiles x frames x tile_res^2) below which --jobs auto keeps one process:
# a worker takes about 2-3 s to start (an interpreter and a GL context), and the
# default 8-frame bake (9.6 M cells) takes about 80 s here, so a bake of under 1 M
# cells (about 8 s) gains less than a second worker costs.
AUTO_MIN_CELLS = 1_000_000


def usable_cores() -> int:
    """The CPU cores this process may run on (its affinity mask, which a container, a
    batch scheduler or ``taskset`` may narrow), not the machine's count."""
    affinity = getattr(os, "sched_getaffinity", None)  # Linux only
    return len(affinity(0)) if affinity else os.cpu_count() or 1


def choose_jobs(jobs: int | str, renderer: str, tasks: int, worker_bytes: float,
                cores: int | None = None, cells: int | None = None) -> tuple[int, str]:
    """The worker processes of a bake and why, in words for its first line.

    ``jobs`` is a count, kept as given, or :data:`AUTO`: one process when
    ``renderer`` (GL_RENDERER) is hardware GL, or when the bake refracts fewer than
    :data:`AUTO_MIN_CELLS` lattice cells in all (``cells``: tiles x frames x
    tile_res^2; None = many); else one per core (``cores``, default
    :func:`usable_cores`), at most ``tasks`` (the tiles to bake) and at most as many
    as :data:`~caustics.core.limits.MEMORY_BUDGET` holds at ``worker_bytes`` bytes
    each (at least one), and at most :data:`MAX_JOBS`.
    """
    if jobs != AUTO:
        return int(jobs), f"--jobs {jobs}"
    name = renderer.split(" (")[0].strip() or "an unnamed renderer"
    if not software_rasteriser(renderer):
        return 1, f"{name}, hardware GL: one process"
    if cells is not None and cells < AUTO_MIN_CELLS:
        return 1, f"{name}, a small bake: one process (another would cost more to start)"
    cores = usable_cores() if cores is None else cores
    by_memory = int(MEMORY_BUDGET // max(worker_bytes, 1))
    count = max(1, min(cores, tasks, by_memory, MAX_JOBS))
    why = f"{name}, a software rasteriser: one per core"
    if count < cores:  # say what held it below the core count
        limit = (f"{tasks} tiles to bake" if tasks <= count else
                 f"{gib(MEMORY_BUDGET)} of memory at {gib(worker_bytes)} each"
                 if by_memory <= count else f"at most {MAX_JOBS}")
        why += f", {count} of {cores}: {limit}"
    return count, why


def _check_workers(jobs: int | str, scheduler: str | None, task_frames: int | None,
                   writers: int) -> None:
    """CausticsError for a combination of workers that cannot be."""
    if jobs != AUTO and (isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1):
        raise CausticsError(f"jobs {jobs!r} must be {AUTO!r} or 1 or more worker processes")
    if scheduler is not None and jobs not in (1, AUTO):
        raise CausticsError("--scheduler and --jobs cannot be combined: a cluster's workers "
                            "are its processes; give one of the two")
    if task_frames is not None and (scheduler is None or task_frames < 1):
        raise CausticsError(f"--task-frames {task_frames} needs --scheduler and a value of "
                            "1 or more (frames of a tile per cluster task)")
    if writers < 0:
        raise CausticsError(f"writers {writers} must be 0 or more threads")


def bake(gl: GL, params: BakeParams, out: Path, *, force: bool = False,
         progress: ProgressFn | None = None, jobs: int | str = 1,
         tiles: tuple[int, ...] | None = None, writers: int = 1,
         scheduler: str | None = None, task_frames: int | None = None,
         worker_bytes: float | None = None,
         report: Callable[[str], None] | None = None) -> BakeManifest:
    """Bake every tile and frame into ``out``; returns the manifest (also written).

    ``jobs`` > 1 bakes tiles in that many worker processes (identical results);
    ``"auto"`` chooses the count from ``gl``'s renderer (:func:`choose_jobs`), with
    ``worker_bytes`` the bytes of one worker (default:
    :meth:`BakeParams.memory_estimate`, maps without their margin).
    ``scheduler`` (a Dask address, ``tcp://host:8786``) bakes them on that cluster's
    workers instead (``jobs`` 1 or "auto"), ``task_frames`` frames of a tile per task
    (default: all; :mod:`caustics.bake.cluster`), the maps written here.  ``report``
    is told where the maps will be made ("on 2 processes (llvmpipe, ...)", "on the
    Dask cluster at ...") before anything is written.  ``writers`` threads encode
    and write the maps while the next ones render (0: in turn, as the tests
    compare; :mod:`caustics.core.writer`).
    ``tiles`` bakes only those variant ids (for measurements; a pool needs
    :attr:`BakeParams.tiles`, the default).
    The new bake is built beside ``out`` and replaces it whole when complete
    (:func:`caustics.formats.building`); maps that an interrupted run left, or
    that ``out`` already holds for the same parameters, are verified and kept
    unless ``force``; ``force`` keeps only an interrupted run's maps of these
    parameters, replaces a bake of others and moves what a user added aside.
    """
    _check_workers(jobs, scheduler, task_frames, writers)
    if scheduler is not None:  # before anything is written
        from caustics.bake.cluster import check_scheduler

        check_scheduler(scheduler)
    out = formats.check_out(out, BAKE, force=force)
    tiles = params.tiles if tiles is None else tuple(tiles)
    if scheduler is not None:
        jobs, where = 1, f"on the Dask cluster at {scheduler}"  # this process only writes
    else:
        cells = len(tiles) * params.surface.frames * params.surface.tile_res ** 2
        jobs, why = choose_jobs(jobs, gl.ctx.info["GL_RENDERER"] if jobs == AUTO else "",
                                len(tiles), worker_bytes or params.memory_estimate(),
                                cells=cells)
        where = f"on {jobs} process{'' if jobs == 1 else 'es'} ({why})"
    if report:
        report(where)
    variants = variant_set(params.surface.corners)
    digest = params.digest()
    previous = _check_previous(out, digest, force)
    # Always resumed: an interrupted --force bake keeps its finished maps too; those of
    # an interrupted bake of other parameters go only with --force.
    with formats.building(out, BAKE, resume=True, force=force) as staging:
        ensure_dir(staging / "maps")
        if force:
            discard_other_maps(staging, digest)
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
        formats.write_typed(staging, BAKE, manifest)
    return manifest


def map_writer(params: BakeParams, out: Path, writers: int) -> BackgroundWriter:
    """The writer of this bake's maps into folder ``out``: ``put(record, pixels)``
    writes the map on one of ``writers`` threads (0: at once, in the caller)."""
    digest = params.digest()

    def write(record: MapRecord, pixels: np.ndarray) -> None:
        _stop_if_orphaned()
        write_map(out, record, pixels, params.channel_names, digest, params.half)

    return BackgroundWriter(write, writers)
