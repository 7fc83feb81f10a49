"""The ``caustics`` command line: one subcommand per module in caustics/commands/."""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys

from . import __version__, commands
from .context import BACKENDS
from .errors import CausticsError


class _Help(argparse.HelpFormatter):
    """Appends an option's default to its help, unless the help already says it or
    the default means "off" (flags, None)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text, default = action.help or "", action.default
        if "default" in text or default is None or isinstance(default, bool) \
                or default is argparse.SUPPRESS:
            return text
        shown = ",".join(map(str, default)) if isinstance(default, tuple) else str(default)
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


def main(argv: list[str] | None = None) -> int:
    """Entry point: returns the exit status (0 ok, 1 runtime error, 2 bad input)."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except CausticsError as exc:
        print(f"caustics {args.command}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print(f"caustics {args.command}: interrupted; finished files are kept, "
              "re-run to complete", file=sys.stderr)
        return 130
