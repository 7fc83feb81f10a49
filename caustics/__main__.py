"""``python -m caustics`` and the ``caustics`` script: the command line.

Ctrl-C and SIGTERM are held from this module's first line, before the command
line's imports (numpy, moderngl) start: one landing there is reported by
:func:`caustics.cli.main` as one line, like any other.
"""

from caustics.core.interrupts import hold_from_start

hold_from_start()


def run() -> int:
    """Run the command line on ``sys.argv``; returns the exit status."""
    from caustics.cli import main  # after the hold: this import takes a while

    return main()


if __name__ == "__main__":
    raise SystemExit(run())
