"""One lifecycle for the background workers (the bake's writer, the pool's lanes):
used as a context manager, a worker finishes its work on a clean exit and drops it
when an exception (Ctrl-C included) leaves the block."""

from __future__ import annotations

from types import TracebackType
from typing import TypeVar

_Worker = TypeVar("_Worker", bound="ClosesOnExit")


class ClosesOnExit:
    """``with worker:`` calls :meth:`close` on a clean exit, :meth:`abort` on an
    exception; a subclass defines both."""

    def close(self) -> None:
        """Finish the work queued, then end."""
        raise NotImplementedError

    def abort(self) -> None:
        """Drop the work queued, then end."""
        raise NotImplementedError

    def __enter__(self: _Worker) -> _Worker:
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if kind is None:
            self.close()
        else:
            self.abort()
