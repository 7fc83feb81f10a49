"""The pool's frames as a pipeline: GL on the calling thread, the rest beside it.

The thread that owns the GL context (the caller of
:func:`caustics.pool.make.make_pool`) draws each frame's walls and floor chunks
and reads the bake's maps; what needs no GL runs on background threads, so that
frame k is encoded while frame k + 1 is drawn:

* :class:`Lanes`: named lanes of jobs, each a
  :class:`caustics.core.writer.BackgroundWriter` of one thread behind a bounded
  queue.  A lane runs its jobs one at a time in the order given, which is what
  keeps a floor's chunks in order into its tiled EXR; two lanes run side by side.
* :class:`Prefetch`: the next frame's water surface synthesised on one more
  thread while the current one is drawn.

numpy, zlib, OpenEXR and OpenImageIO release the GIL for their heavy work, so
the threads use the other cores; only this thread touches GL.

Memory stays bounded: a lane's :meth:`Lanes.put` blocks the caller while its
queue is full, so at most ``queued + 1`` jobs of a lane (and the data they hold)
are in flight besides the frame being drawn, and one surface frame is made ahead.

Errors keep their type and one-line message: the first exception of a job (a
full disk is :class:`caustics.core.errors.RunFailure`) is raised again on the
calling thread by that lane's next :meth:`Lanes.put` or by :meth:`Lanes.close`,
and nothing later is run.  On any exception in the caller (Ctrl-C, SIGTERM, a
failed job) :meth:`Lanes.abort` (the context manager's exit) drops the queued
jobs, makes each running job stop at its next step (:meth:`Lanes.check`, which
long jobs call between steps, raises :class:`Cancelled`) and joins the threads,
so that no file is written once it returns and the caller's staging folder can
be dropped: the old pool stays as it was.  ``background=False`` runs every job
at once on the calling thread, in the same order (tests compare the two).
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from contextlib import contextmanager
from types import TracebackType
from typing import Generic, Protocol, TypeVar

from caustics.core.closing import ClosesOnExit
from caustics.core.writer import BackgroundWriter

T = TypeVar("T")
Job = Callable[[], None]
_POLL_S = 0.05  # s: how often a waiting job looks whether the run was stopped


class Cancelled(Exception):
    """Raised inside a job by :meth:`Lanes.check` once the lanes are aborted; it never
    reaches the caller, which is already raising the error that aborted them."""


class Lanes(ClosesOnExit):
    """Jobs in named lanes, ``queued`` = {lane: jobs that may wait in it}, each lane
    on one background thread (or, with ``background=False``, on the caller's)."""

    def __init__(self, queued: Mapping[str, int], background: bool = True) -> None:
        self._cancel = threading.Event()
        self._go = threading.Event()  # clear while the caller goes first (:meth:`first`)
        self._go.set()
        self._lanes: dict[str, BackgroundWriter] = {}
        try:
            for name, bound in queued.items():
                self._lanes[name] = BackgroundWriter(self._run, 1 if background else 0,
                                                     bound, f"caustics-pool-{name}")
        except BaseException:
            self.abort()
            raise

    def put(self, lane: str, job: Job) -> None:
        """Queue ``job`` in ``lane`` (blocks while the lane's queue is full); raises an
        earlier job's error of that lane."""
        self._lanes[lane].put(job)

    def check(self) -> None:
        """Raise :class:`Cancelled` once the lanes are aborted, and wait while the
        caller goes :meth:`first`: a long job calls it between its steps, so Ctrl-C
        does not wait for the whole job."""
        while not self._go.wait(_POLL_S) and not self._cancel.is_set():
            pass
        if self._cancel.is_set():
            raise Cancelled("the pool's run was stopped")

    @contextmanager
    def first(self) -> Iterator[None]:
        """Run the caller's block before the lanes' next steps: each job waits at its
        next :meth:`check` until the block ends.  The pool reads the bake's maps so:
        every OpenEXR call holds one lock (:mod:`caustics.io.exr`), and the lanes'
        EXR encodes would otherwise hold up the drawing thread, which all frames
        wait for, and contend with it for the GIL."""
        self._go.clear()
        try:
            yield
        finally:
            self._go.set()

    def close(self, *lanes: str) -> None:
        """Wait for every job of ``lanes`` (default: all), in order, and end their
        threads; raises the first error of a job.  The waits come first, so that an
        interrupt meanwhile still finds the jobs abortable (:meth:`abort`)."""
        names = lanes or tuple(self._lanes)
        for name in names:
            self._lanes[name].drain()
        for name in names:
            self._lanes[name].close()

    def abort(self) -> None:
        """Stop every lane: queued jobs dropped, running ones stopped at their next
        :meth:`check`, threads joined."""
        self._cancel.set()
        for lane in self._lanes.values():
            lane.abort()

    def _run(self, job: Job) -> None:
        self.check()
        job()


class FrameSource(Protocol[T]):
    """Anything with ``frame(frame) -> value``, such as
    :class:`caustics.water.surface.TiledSurface`."""

    def frame(self, frame: int) -> T: ...


class Prefetch(Generic[T]):
    """``source.frame(f)`` of ``frames``, asked for in this order: each is made on a
    background thread (one, so ``source`` is never called twice at once) while the
    one before it is used.  :meth:`frame` returns the value, and again for the same
    frame until the next is asked for; it holds at most two values at a time."""

    def __init__(self, source: FrameSource[T], frames: Sequence[int],
                 background: bool = True) -> None:
        self._source, self._frames = source, list(frames)
        self._pool = (ThreadPoolExecutor(1, thread_name_prefix="caustics-pool-surface")
                      if background else None)
        self._ahead: dict[int, Future] = {}
        self._current: tuple[int, T] | None = None

    def frame(self, frame: int) -> T:
        """``source.frame(frame)``, made ahead; the next frame's is started now."""
        if self._current is not None and self._current[0] == frame:
            return self._current[1]
        self._current = None  # let the frame before go before this one is waited for
        if self._pool is None:
            value = self._source.frame(frame)
        else:
            future = self._ahead.pop(frame, None) or self._pool.submit(self._source.frame, frame)
            following = self._frames.index(frame) + 1 if frame in self._frames else 0
            if 0 < following < len(self._frames) and self._frames[following] not in self._ahead:
                self._ahead[self._frames[following]] = self._pool.submit(
                    self._source.frame, self._frames[following])
            value = future.result()  # the thread's error, with its own type and message
        self._current = (frame, value)
        return value

    def close(self) -> None:
        """Drop what is made ahead and end the thread (waiting for a frame in progress)."""
        self._ahead.clear()
        self._current = None
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)

    def __enter__(self) -> Prefetch[T]:
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
