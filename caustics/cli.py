"""The ``caustics`` command line: one subcommand per module in caustics/commands/."""

from __future__ import annotations

import argparse
import importlib
import os
import pkgutil
import signal
import sys

from caustics import __version__, commands
from caustics.core.errors import CausticsError
from caustics.core.interrupts import deferred


class _Help(argparse.HelpFormatter):
    """Appends an option's default to its help, unless the help already says it or
    the default means "off" (flags, None)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text, default = action.help or "", action.default
        if "default" in text or default is None or isinstance(default, bool) \
                or default is argparse.SUPPRESS:
            return text
        # In the form the option takes: 640x360 for a size (WxH, CxR), 90,0 for a list.
        sep = "x" if action.metavar in ("WxH", "CxR") else ","
        shown = sep.join(map(str, default)) if isinstance(default, tuple) else str(default)
        return f"{text} (default: {shown})".replace("%", "%%")


class _Parser(argparse.ArgumentParser):
    """argparse that shows defaults in --help and reports bad usage as one line
    (no usage dump) with exit status 2."""

    def __init__(self, *args: object, **kwargs: object) -> None:
        kwargs.setdefault("formatter_class", _Help)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> None:
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _common_parents() -> list[argparse.ArgumentParser]:
    from caustics.gl.context import BACKENDS

    quiet = argparse.ArgumentParser(add_help=False)
    quiet.add_argument("--quiet", "-q", action="store_true", help="no progress output")
    gl = argparse.ArgumentParser(add_help=False)
    gl.add_argument("--gl", choices=BACKENDS, default=None,
                    help="OpenGL platform (default: $CAUSTICS_GL or auto = EGL, then OSMesa)")
    return [quiet, gl]


def build_parser() -> argparse.ArgumentParser:
    """The full parser; each commands/ module adds its subcommand via ``register``."""
    parser = _Parser(prog="caustics", description="Bake seamless, looping caustic textures "
                     "and lay them aperiodically (Stam 1997).")
    parser.add_argument("--version", action="version", version=f"caustics {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    parents = _common_parents()
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        if info.name.startswith("_"):  # helpers shared by the commands
            continue
        importlib.import_module(f"{commands.__name__}.{info.name}").register(sub, parents)
    return parser


def _check_working_folder() -> None:
    """CausticsError if the folder this runs in was deleted: every relative path (the
    default --out among them) would fail deep inside a library."""
    try:
        os.getcwd()
    except FileNotFoundError:
        raise CausticsError("the current folder no longer exists: cd into an existing "
                            "folder and run this again") from None


class Terminated(KeyboardInterrupt):
    """SIGTERM, handled like Ctrl-C: every clean-up that survives Ctrl-C runs."""


def _terminate(signum: int, frame: object) -> None:
    raise Terminated


def main(argv: list[str] | None = None) -> int:
    """Entry point: returns the exit status (0 ok, 1 runtime failure, 2 bad input,
    130 interrupted by Ctrl-C, 143 by SIGTERM)."""
    name = "caustics"
    try:
        # The parser imports every command (numpy, moderngl): an early Ctrl-C waits
        # for the imports to finish, then is reported as one line like any other;
        # so does one held since the program's first line (caustics.__main__).
        with deferred({signal.SIGINT: signal.default_int_handler,
                       signal.SIGTERM: _terminate}):
            parser = build_parser()
        args = parser.parse_args(argv)
        # "caustics export tiles", "caustics render pool": the sub-subcommand too
        name = " ".join(["caustics", args.command, *filter(None, [getattr(args, "what", None)])])
        _check_working_folder()
        return int(args.func(args) or 0)
    except CausticsError as exc:
        print(f"{name}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except MemoryError:
        print(f"{name}: error: out of memory: use smaller sizes, fewer --jobs, or a machine "
              "with more memory", file=sys.stderr)
        return 1
    except KeyboardInterrupt as exc:
        how = ("terminated", 143) if isinstance(exc, Terminated) else ("interrupted", 130)
        print(f"{name}: {how[0]}; no half-written file is left and earlier results are "
              "kept: re-run the same command to complete", file=sys.stderr)
        return how[1]
