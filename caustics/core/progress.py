"""Progress on a terminal: one self-overwriting line on stderr, silent with --quiet."""

from __future__ import annotations

import sys
import time
from collections.abc import Callable

ProgressFn = Callable[[int, int, str], None]


class Progress:
    """Call as ``progress(done, total, label)``; prints at most ~10 times a second."""

    def __init__(self, quiet: bool = False, stream: object = None) -> None:
        self._stream = stream or sys.stderr
        self._quiet = quiet
        self._last = 0.0
        self._start = time.monotonic()

    def __call__(self, done: int, total: int, label: str = "") -> None:
        if self._quiet:
            return
        now = time.monotonic()
        if done < total and now - self._last < 0.1:
            return
        self._last = now
        elapsed = now - self._start
        eta = elapsed / done * (total - done) if done else 0.0
        tty = getattr(self._stream, "isatty", lambda: False)()
        line = f"{label} {done}/{total} ({100 * done / max(total, 1):.0f}%, {elapsed:.1f}s"
        line += f", eta {eta:.0f}s)" if done < total else ")"
        if tty:
            self._stream.write("\r\x1b[K" + line + ("\n" if done >= total else ""))
        elif done >= total:
            self._stream.write(line + "\n")
        self._stream.flush()

    def message(self, text: str) -> None:
        """A line of information, also silenced by --quiet."""
        if not self._quiet:
            print(text, file=self._stream, flush=True)
