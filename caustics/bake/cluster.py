"""``caustics bake --scheduler ADDRESS``: a bake's maps rendered on a Dask cluster.

The client (the process that runs ``caustics bake``) finds the maps the bake
still lacks (resume: maps present and verified are kept and never sent), sends
one task per tile and run of at most ``task_frames`` of its frames (default:
all of them, so a tile's spectra are synthesised once) to the scheduler, and
writes every map that comes back through the bake's writer.  So the workers
need no shared file system, and the files are those of ``--jobs 1`` byte for
byte.  A worker renders on its own GL context, made once per worker process on
one thread (a GL context belongs to the thread that made it): :func:`render_maps`.
A task that raises is retried (:data:`RETRIES`); one lost with its worker is
rescheduled by Dask itself (its ``distributed.scheduler.allowed-failures``).

Dask is an optional extra, ``pip install caustics[cluster]``, imported here
alone and only when a cluster is used.
"""

from __future__ import annotations

import asyncio
import contextlib
import ctypes
import os
import threading
from collections.abc import Callable, Iterator
from concurrent.futures import CancelledError, ThreadPoolExecutor
from pathlib import Path
from types import ModuleType

import numpy as np

from caustics.bake.maps import MapMaker, existing_maps
from caustics.core.errors import CausticsError, RunFailure
from caustics.core.progress import ProgressFn
from caustics.formats.bake import MapRecord
from caustics.gl.context import GL, create_context
from caustics.model.params import BakeParams

CONNECT_TIMEOUT = 10.0   # s an unreachable scheduler is tried before the bake gives up
WORKERS_TIMEOUT = 60.0   # s a scheduler without workers is waited for
RETRIES = 2              # extra tries of a task that raised (a flaky driver, a full /tmp)
INSTALL = "pip install caustics[cluster]"

Rendered = list[tuple[MapRecord, np.ndarray]]


def cluster_records(address: str, params: BakeParams, sources: tuple[Path, ...],
                    tiles: tuple[int, ...], write: Callable[[MapRecord, np.ndarray], None],
                    progress: ProgressFn | None, task_frames: int | None = None
                    ) -> list[MapRecord]:
    """Every map of ``tiles``, in tile then frame order: those ``sources`` hold
    (:func:`caustics.bake.maps.existing_maps`), the others rendered on the cluster at
    ``address`` and passed to ``write`` as (record, stored pixels)."""
    records = {tile: existing_maps(sources, params, tile) for tile in tiles}
    total = len(tiles) * params.surface.frames
    done = sum(r is not None for maps in records.values() for r in maps)
    if progress:
        progress(done, total, "bake")
    # Closed at once on an interrupt, so the client cancels the cluster's other tasks.
    with contextlib.closing(_rendered(address, params, records, task_frames)) as maps:
        for record, pixels in maps:
            write(record, pixels)
            records[record.variant][record.frame] = record
            done += 1
            if progress:
                progress(done, total, "bake")
    return [r for tile in tiles for r in records[tile]]


def _rendered(address: str, params: BakeParams, records: dict[int, list[MapRecord | None]],
              task_frames: int | None) -> Iterator[tuple[MapRecord, np.ndarray]]:
    """The maps that ``records`` lack, from the cluster, as their tasks finish."""
    todo = list(tasks(records, task_frames or params.surface.frames))
    if not todo:  # a finished bake resumed needs no cluster
        return
    distributed = _distributed()
    with distributed.Client(address, timeout=CONNECT_TIMEOUT, set_as_default=False) as client:
        _wait_for_workers(client, address)
        # No list of the futures is kept: each result is dropped from the cluster once
        # fetched, and closing the client cancels the rest (an interrupt, a failure).
        futures = (client.submit(render_maps, params, tile, frames, retries=RETRIES,
                                 pure=False) for tile, frames in todo)
        for future in distributed.as_completed(futures, loop=client.loop):
            yield from _result(distributed, future, address)


def tasks(records: dict[int, list[MapRecord | None]], size: int
          ) -> Iterator[tuple[int, tuple[int, ...]]]:
    """(tile, frames) of each task: the frames a tile lacks (None in ``records``), in
    runs of at most ``size``."""
    for tile, maps in records.items():
        missing = [f for f, r in enumerate(maps) if r is None]
        for start in range(0, len(missing), size):
            yield tile, tuple(missing[start:start + size])


def _distributed() -> ModuleType:
    try:
        import distributed
    except ImportError:
        raise RunFailure(f"--scheduler needs Dask, which is not installed: {INSTALL}") from None
    return distributed


def check_scheduler(address: str) -> None:
    """One clear line if Dask is missing or the scheduler at ``address`` cannot be
    reached within CONNECT_TIMEOUT (a failed Client would print clean-up errors too)."""
    _distributed()
    from distributed.comm import connect

    async def knock() -> None:
        comm = await connect(address, timeout=CONNECT_TIMEOUT)
        await comm.close()

    try:
        asyncio.run(knock())
    except ValueError as exc:
        raise CausticsError(f"--scheduler {address!r} is not a Dask address ({exc}): give "
                            "one like tcp://host:8786") from None
    except OSError:
        raise RunFailure(f"cannot reach a Dask scheduler at {address} within "
                         f"{CONNECT_TIMEOUT:g} s: start one there (dask scheduler) or fix "
                         "--scheduler") from None


def _wait_for_workers(client: object, address: str) -> None:
    try:
        client.wait_for_workers(1, timeout=WORKERS_TIMEOUT)
    except TimeoutError:
        raise RunFailure(f"the Dask scheduler at {address} has had no workers for "
                         f"{WORKERS_TIMEOUT:g} s: start some (dask worker {address} "
                         "--nthreads 1) on machines with caustics installed") from None


def _result(distributed: ModuleType, future: object, address: str) -> Rendered:
    """A task's maps; its CausticsError (bad input, found on the worker) raised here."""
    fix = "re-run the same command to resume; finished maps are kept"
    try:
        result = future.result()
    except distributed.KilledWorker as exc:
        raise RunFailure(f"Dask workers died running a task ({exc.task}): killed, out of "
                         f"memory, or a crashed GL driver; see the workers' logs, then {fix}"
                         ) from None
    except (OSError, CancelledError) as exc:
        raise RunFailure(f"lost the Dask scheduler at {address} ({exc}): {fix}") from None
    except Exception as exc:  # a worker's own failure (GL, driver), after its retries
        raise RunFailure(f"a bake task failed on a Dask worker ({type(exc).__name__}: "
                         f"{exc}): see the workers' logs, then {fix}") from None
    if isinstance(result, CausticsError):
        raise result
    return result


# --- the worker side -------------------------------------------------------------

# glibc mallopt parameters (malloc.h) and the values that restore its default speed here.
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
_TRIM_BYTES, _MMAP_BYTES = 64 << 20, 32 << 20

_lock = threading.Lock()
_gl_thread: ThreadPoolExecutor | None = None  # the one thread that holds the GL context
_gl: GL | None = None
_maker: MapMaker | None = None                 # the latest bake's, on this worker


def _restore_allocator() -> None:
    """Dask's nanny starts workers with MALLOC_TRIM_THRESHOLD_=65536, which also turns
    off glibc's adaptive mmap threshold: every frame's large arrays are then mapped,
    zeroed and unmapped anew, and a render takes ~1.8x as long (benchmarks/cluster.py).
    Fixed thresholds of tens of MiB give the default speed and still return memory."""
    if "MALLOC_TRIM_THRESHOLD_" not in os.environ:
        return
    mallopt = getattr(ctypes.CDLL(None), "mallopt", None)  # glibc only
    if mallopt is not None:
        mallopt(_M_MMAP_THRESHOLD, _MMAP_BYTES)
        mallopt(_M_TRIM_THRESHOLD, _TRIM_BYTES)


def render_maps(params: BakeParams, tile: int, frames: tuple[int, ...]
                ) -> Rendered | CausticsError:
    """The task: (record, stored pixels) of ``frames`` of ``tile``, rendered on this
    worker process's GL context (``$CAUSTICS_GL`` or auto).  Bad input comes back
    as the CausticsError (a value, so Dask does not retry what fails the same way)."""
    global _gl_thread
    with _lock:
        if _gl_thread is None:
            _gl_thread = ThreadPoolExecutor(1, thread_name_prefix="caustics-gl")
    try:
        return _gl_thread.submit(_render, params, tile, frames).result()
    except CausticsError as exc:
        return exc


def _render(params: BakeParams, tile: int, frames: tuple[int, ...]) -> Rendered:
    global _gl, _maker
    if _gl is None:
        _restore_allocator()
        _gl = create_context()
    if _maker is None or _maker.digest != params.digest():
        if _maker is not None:
            _maker.release()
            _maker = None
        _maker = MapMaker(_gl, params)
    return list(_maker.maps(tile, frames))
