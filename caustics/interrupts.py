"""Ctrl-C and SIGTERM held back while native libraries start (imports, GL contexts,
shader programs).

An interrupt that lands inside a C extension's initialisation can leave it half
made, and the interpreter may then crash on exit instead of reporting it.
:func:`deferred` records such a signal and delivers it once the block is done,
where it becomes the usual KeyboardInterrupt (or the CLI's SIGTERM exception).
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Iterator
from contextlib import contextmanager

_SIGNALS = (signal.SIGINT, signal.SIGTERM)


@contextmanager
def deferred() -> Iterator[None]:
    """Run the block with SIGINT and SIGTERM postponed to its end (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    previous = {sig: signal.signal(sig, lambda sig, _frame: caught.append(sig))
                for sig in _SIGNALS}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if caught:
            signal.raise_signal(caught[0])
