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
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager

_SIGNALS = (signal.SIGINT, signal.SIGTERM)
_early: list[int] = []  # signals held since the program's first line, not yet delivered


def hold_from_start(held: list[int] | None = None) -> None:
    """Hold SIGINT and SIGTERM from now on until the first :func:`deferred` block
    ends and delivers them: the first thing the program does, so that no import
    before the command line's own handlers can be interrupted half way.  ``held``
    are the signals the program's very first lines caught before this module was
    imported (:mod:`caustics.__main__`)."""
    for sig in _SIGNALS:
        signal.signal(sig, lambda sig, _frame: _early.append(sig))
    _early.extend(held or ())


@contextmanager
def deferred(then: Mapping[int, Callable | int] | None = None) -> Iterator[None]:
    """Run the block with SIGINT and SIGTERM postponed to its end (main thread only).

    At the end the handlers found at the start are put back, or ``then``'s (signal
    to handler: the command line installs its own this way, in place of
    :func:`hold_from_start`'s), and the first signal caught, since the block began
    or held since the start, is raised.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught = _early  # held since the start: delivered by this block
    previous = {sig: signal.signal(sig, lambda sig, _frame: caught.append(sig))
                for sig in _SIGNALS}
    try:
        yield
    finally:
        for sig, handler in {**previous, **(then or {})}.items():
            signal.signal(sig, handler)
        if caught:
            first = caught[0]
            caught.clear()
            signal.raise_signal(first)
