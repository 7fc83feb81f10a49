"""``python -m caustics`` and the ``caustics`` script: the command line.

Ctrl-C and SIGTERM are held from this module's first line, before the command
line's imports (numpy, moderngl) start: one landing there is reported by
:func:`caustics.cli.main` as one line, like any other.
"""

# The first statements: signal is built into the interpreter, so nothing can land
# between its import and the handlers (importing even threading takes a while on a
# loaded machine); caustics.core.interrupts then takes the held signals over.
import signal

_held: list[int] = []
for _signal in (signal.SIGINT, signal.SIGTERM):
    signal.signal(_signal, lambda number, _frame: _held.append(number))

from caustics.core.interrupts import hold_from_start  # noqa: E402 (after the hold)

hold_from_start(_held)


def run() -> int:
    """Run the command line on ``sys.argv``; returns the exit status.  Once the
    command has returned, its outputs are complete and reported: a signal from then
    on (the interpreter's shutdown, its threads and native libraries' clean-up) no
    longer changes the status or kills the process without a word."""
    from caustics.cli import main  # after the hold: this import takes a while

    status = main()
    for number in (signal.SIGINT, signal.SIGTERM):
        signal.signal(number, signal.SIG_IGN)
    return status


if __name__ == "__main__":
    raise SystemExit(run())
