"""Writes off the critical path: a bounded queue of file writes done by background threads.

A bake renders a map, then EXR-encodes it and fsyncs the file; the encoding
(OpenEXR releases the GIL) and the fsync can run while the next frames are
rendered.  :class:`BackgroundWriter` takes ``write(*item)`` calls from one
producer thread and runs them on ``threads`` threads; ``threads=0`` writes in
the caller, as before (tests and benchmarks compare the two).

Memory stays bounded: :meth:`BackgroundWriter.put` blocks while ``queued``
items wait (:data:`QUEUED` for the bake), so at most ``threads + queued`` items
(maps) are in flight besides the one the producer is making.  Errors keep their
type and one-line message: the first exception of a write (a full disk is
:class:`caustics.core.errors.RunFailure`, a KeyboardInterrupt or SystemExit too)
is raised again in the producer, by the next :meth:`put` or by
:meth:`drain`/:meth:`close`, and no later item is written.
Every write itself is atomic (:mod:`caustics.io.atomic`), so an interrupted run
leaves each queued file complete or absent; :meth:`abort` drops what is queued
and waits only for the writes in progress.

``write`` may be any job, not only a file's: the pool queues each frame's
encoding this way, one writer a lane (:mod:`caustics.pool.pipeline`).
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable

from caustics.core.closing import ClosesOnExit

QUEUED = 2       # items waiting beyond those being written: enough to cover a slow fsync
_STOP = object()  # tells a thread to end


class BackgroundWriter(ClosesOnExit):
    """``write(*item)`` for every :meth:`put` item, on ``threads`` background threads
    (0: in the caller), at most ``queued`` items waiting.  Use as a context manager:
    a clean exit waits for every write (:meth:`close`), an exception drops the
    queued ones (:meth:`abort`)."""

    def __init__(self, write: Callable[..., None], threads: int = 1,
                 queued: int = QUEUED, name: str = "caustics-writer") -> None:
        if queued < 1:  # a Queue of maxsize 0 would be unbounded
            raise ValueError(f"a background writer needs room for 1 queued item, not {queued}")
        self._write = write
        self._queue: queue.Queue = queue.Queue(maxsize=queued)
        self._error: BaseException | None = None
        self._abort = False
        self._threads = [threading.Thread(target=self._run, name=f"{name}-{i}",
                                          daemon=True) for i in range(threads)]
        for thread in self._threads:
            thread.start()

    def put(self, *item: object) -> None:
        """Queue one write (blocks while the queue is full); raises an earlier write's error."""
        self._raise()
        if not self._threads:
            self._write(*item)
            return
        self._queue.put(item)

    def drain(self) -> None:
        """Wait until every queued write is done; raises the first write's error."""
        if self._threads:
            self._queue.join()
        self._raise()

    def close(self) -> None:
        """:meth:`drain`, then end the threads."""
        try:
            self.drain()
        finally:
            self._stop()

    def abort(self) -> None:
        """Drop the queued writes, wait for those in progress, end the threads."""
        self._abort = True
        self._stop()

    def _stop(self) -> None:
        # The threads skip queued items once aborted or failed, so these puts never wait
        # longer than the writes in progress.
        for _ in self._threads:
            self._queue.put(_STOP)
        for thread in self._threads:
            thread.join()
        self._threads = []

    def _raise(self) -> None:
        if self._error is not None:
            error, self._error = self._error, None
            self._abort = True  # nothing after a failed write is written
            raise error

    def _run(self) -> None:
        while True:
            item = self._queue.get()
            try:
                if item is _STOP:
                    return
                if not self._abort and self._error is None:
                    self._write(*item)
            except BaseException as exc:  # KeyboardInterrupt too: the producer re-raises it
                if self._error is None:
                    self._error = exc
            finally:
                self._queue.task_done()
