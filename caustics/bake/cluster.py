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

Nothing here waits without a bound: the scheduler must answer as one within
:data:`CONNECT_TIMEOUT` (:func:`check_scheduler`), and a cluster without workers,
at the start or after its last one was lost mid-bake, is waited for
:data:`WORKERS_TIMEOUT` (:class:`_Watch`).

Dask is an optional extra, ``pip install caustics[cluster]``, imported here
alone and only when a cluster is used.
"""

from __future__ import annotations

import asyncio
import contextlib
import ctypes
import ipaddress
import os
import re
import threading
import time
import warnings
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

CONNECT_TIMEOUT = 10.0   # s a scheduler is tried, and must answer as one, before the bake gives up
WORKERS_TIMEOUT = 60.0   # s a scheduler without workers is waited for, at start and mid-bake
WATCH_EVERY = 1.0        # s between looks at the cluster's workers during a bake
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
        with _Watch(client, address) as watch:
            for future in distributed.as_completed(futures, loop=client.loop):
                yield from _result(distributed, future, address, watch)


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


NETWORK_SCHEMES = ("tcp", "tls", "ws", "wss", "ucx")  # the ones another process reaches


def _check_location(address: str, scheme: str, location: str) -> None:
    """CausticsError, at once, for an address no scheduler can have: a scheme of this
    process only, a port beyond 1 to 65535, an IPv4 address with a part over 255."""
    fix = "give the cluster's address, like tcp://host:8786"
    if scheme not in NETWORK_SCHEMES:
        raise CausticsError(f"--scheduler {address!r} is an address of scheme {scheme}, "
                            f"which no other process reaches: {fix}")
    host, _, port = location.rpartition(":")
    if not host or not port.isascii() or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise CausticsError(f"--scheduler {address!r} has no port 1 to 65535: {fix}")
    if re.fullmatch(r"[0-9.]+", host):
        try:
            ipaddress.IPv4Address(host)
        except ValueError:
            raise CausticsError(f"--scheduler {address!r}: {host} is no IPv4 address: "
                                f"{fix}") from None


def check_scheduler(address: str) -> None:
    """One clear line unless a Dask scheduler answers at ``address`` within
    CONNECT_TIMEOUT s: Dask missing, or an address or transport this Dask cannot use
    (CausticsError); nothing there, or something that is no Dask scheduler (RunFailure).
    A Client is no such check: it waits forever on a listener that says nothing, and
    prints clean-up errors when it fails."""
    _distributed()
    connector, location, args = _connector(address)
    asyncio.run(_knock(connector, location, args, address))


def _connector(address: str) -> tuple[object, str, dict]:
    """The Dask connector, location and connection arguments (the TLS of Dask's own
    configuration, as a Client takes it) for ``address``; CausticsError if unusable."""
    from distributed.comm import parse_address
    from distributed.comm.registry import get_backend
    from distributed.security import Security

    try:
        scheme, location = parse_address(address)
        backend = get_backend(scheme)
    except ValueError:
        raise CausticsError(f"--scheduler {address!r} is not a Dask address: give "
                            "one like tcp://host:8786") from None
    _check_location(address, scheme, location)
    try:
        with warnings.catch_warnings():  # a stub transport warns as well as fails
            warnings.simplefilter("ignore")
            connector = backend.get_connector()
    except Exception as exc:  # ucx: a stub since UCX left Distributed (a TypeError)
        raise CausticsError(f"--scheduler {address}: this Dask has no working {scheme}:// "
                            f"transport ({type(exc).__name__}; ucx is in the package "
                            "distributed-ucxx now): give the scheduler's tcp:// address, "
                            "like tcp://host:8786") from None
    args = Security().get_connection_args("client")
    if scheme == "tls" and args.get("ssl_context") is None:
        raise CausticsError(f"--scheduler {address}: tls:// needs a CA file and a client "
                            "certificate, and Dask's configuration names none: set "
                            "distributed.comm.tls.ca-file, .client.cert and .client.key "
                            "(e.g. DASK_DISTRIBUTED__COMM__TLS__CA_FILE), or give the "
                            "scheduler's tcp:// address")
    return connector, location, args


async def _knock(connector: object, location: str, args: dict, address: str) -> None:
    """Connect to ``address`` (retried while refused, as Dask does) and ask who
    answers, all within CONNECT_TIMEOUT s."""
    loop = asyncio.get_running_loop()
    deadline = loop.time() + CONNECT_TIMEOUT
    unreachable = RunFailure(f"cannot reach a Dask scheduler at {address} within "
                             f"{CONNECT_TIMEOUT:g} s: start one there (dask scheduler) or "
                             "fix --scheduler")
    pause = 0.01  # s, doubled up to 1 s: a scheduler still starting is caught soon
    while True:
        left = deadline - loop.time()
        if left <= 0:
            raise unreachable
        try:
            comm = await asyncio.wait_for(connector.connect(location, **args), left)
            break
        except ValueError as exc:  # a malformed host or port
            raise CausticsError(f"--scheduler {address!r} is not a Dask address ({exc}): "
                                "give one like tcp://host:8786") from None
        except RuntimeError as exc:  # Dask's configuration requires encryption
            raise CausticsError(f"--scheduler {address}: {exc}: give the scheduler's "
                                "tls:// address, or change that configuration") from None
        except (OSError, asyncio.TimeoutError):  # refused, unknown host, timed out
            await asyncio.sleep(min(pause, max(deadline - loop.time(), 0)))
            pause = min(2 * pause, 1.0)
    fix = ("check that --scheduler is the address the scheduler prints (tcp://host:8786 "
           "by default), not another service's")
    try:
        kind = await asyncio.wait_for(_identity(comm), max(deadline - loop.time(), 0.1))
    except asyncio.TimeoutError:
        raise RunFailure(f"{address} did not answer as a Dask scheduler: it accepted the "
                         f"connection but said nothing within {CONNECT_TIMEOUT:g} s; {fix}"
                         ) from None
    except Exception:  # garbage decodes as anything: a huge frame, a wrong type, ...
        raise RunFailure(f"{address} did not answer as a Dask scheduler: it closed the "
                         f"connection or sent something else; {fix}") from None
    finally:
        comm.abort()
    if kind != "Scheduler":
        raise CausticsError(f"{address} is a Dask {kind}, not a scheduler: give the "
                            "scheduler's address (the one its workers were started with)")


async def _identity(comm: object) -> object:
    """What answers at the other end of ``comm``: Dask's handshake (as
    :func:`distributed.comm.connect` makes it), then the server's identity op."""
    await comm.write(comm.handshake_info())
    remote = await comm.read()
    comm.handshake_options = comm.handshake_configuration(comm.handshake_info(), remote)
    await comm.write({"op": "identity", "reply": True})
    return (await comm.read())["type"]


def _wait_for_workers(client: object, address: str) -> None:
    try:
        client.wait_for_workers(1, timeout=WORKERS_TIMEOUT)
    except TimeoutError:
        raise RunFailure(f"the Dask scheduler at {address} has had no workers for "
                         f"{WORKERS_TIMEOUT:g} s: start some (dask worker {address} "
                         "--nthreads 1) on machines with caustics installed") from None


class _Watch:
    """Watches the cluster's workers on a thread while a bake runs.

    Tasks without workers wait on the scheduler forever, and so does a result whose
    worker died before it was fetched.  Once the scheduler has had no workers for
    WORKERS_TIMEOUT s (looked at every WATCH_EVERY s), the watch closes the client,
    which cancels every wait, and :attr:`failure` says why.  A scheduler that stops
    answering is left to the client, which cancels the futures itself.
    """

    def __init__(self, client: object, address: str) -> None:
        self.client, self.address = client, address
        self.failure: RunFailure | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="caustics-watch",
                                        daemon=True)

    def __enter__(self) -> _Watch:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        # Bounded: a look at a scheduler that stopped answering may hang for Dask's
        # connect timeout, and the thread ends by itself once it returns.
        self._thread.join(timeout=WATCH_EVERY)

    def _run(self) -> None:
        alone_since: float | None = None  # monotonic s the workers were last missed from
        while not self._stop.wait(WATCH_EVERY):
            try:
                workers = len(self.client.nthreads())
            except Exception:  # the client's own failure (scheduler lost) reports it
                continue
            now = time.monotonic()
            if workers:
                alone_since = None
            elif alone_since is None:
                alone_since = now
            elif now - alone_since >= WORKERS_TIMEOUT and not self._stop.is_set():
                self.failure = RunFailure(
                    f"the Dask scheduler at {self.address} lost its last worker and has "
                    f"had none for {WORKERS_TIMEOUT:g} s: start some (dask worker "
                    f"{self.address} --nthreads 1), then re-run the same command to "
                    "resume; finished maps are kept")
                with contextlib.suppress(Exception):  # no traceback from this thread
                    self.client.close()
                return

    def fetch(self, future: object) -> object:
        """``future``'s result; :attr:`failure` if the watch ended the wait for it."""
        try:
            return future.result()
        except Exception:
            if self.failure is not None:  # cancelled, or the client's loop gone: say why
                raise self.failure from None
            raise


def _result(distributed: ModuleType, future: object, address: str, watch: _Watch
            ) -> Rendered:
    """A task's maps; its CausticsError (bad input, found on the worker) raised here."""
    fix = "re-run the same command to resume; finished maps are kept"
    try:
        result = watch.fetch(future)
    except CausticsError:  # the watch's
        raise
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
