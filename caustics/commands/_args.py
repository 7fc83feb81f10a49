"""argparse value types shared by the subcommands: each rejects bad input in one line.

The types parse and reject what is not a value at all (a word for a number, an
empty path, NaN); the physical ranges are checked once, by the library's
parameter classes, so the Python API refuses the same values with the same words.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import sys
from pathlib import Path

from caustics.core.errors import RunFailure
from caustics.core.limits import MAX_SEED
from caustics.model.params import BakeParams
from caustics.tiling.ammann import MAX_TILING_SEED

# argparse reads an argument that starts with '-' as an option unless it looks like a
# negative number ('-1', '-.5').  These also start values: '-3x2', '-1,1,1', '-1e5',
# '-inf', '-nan'.  No option of ours is spelt like that, so they can be values.
_NEGATIVE_VALUE = re.compile(r"^-(?:\.?\d|inf|nan)", re.IGNORECASE)


def accept_negative_values(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Let ``parser`` take '-3x2', '--absorption -1,1,1' or '--wind-dir -inf' as values,
    so that their type reports what is wrong with them (instead of 'expected one
    argument').  Returns the parser."""
    parser._negative_number_matcher = _NEGATIVE_VALUE  # argparse's own hook for this
    return parser


def show(text: str, limit: int = 40) -> str:
    """``repr(text)`` for a message, shortened to about ``limit`` characters."""
    return repr(text) if len(text) <= limit else repr(text[:limit]) + "..."


def _int(text: str) -> int:
    # [0-9], not \d: Python's \d and int() take any script's digits (٨, ３).
    match = re.fullmatch(r"\s*[-+]?([0-9]+)\s*", text)
    if not match:
        raise argparse.ArgumentTypeError(f"{show(text)} is not a whole number")
    if len(match.group(1)) > 30:  # int() would refuse thousands of digits anyway
        raise argparse.ArgumentTypeError(f"{show(text)} is out of range")
    return int(text)


def whole_number(text: str) -> int:
    """Any integer (its range is checked where it is used)."""
    return _int(text)


def positive_int(text: str) -> int:
    """An integer >= 1."""
    value = _int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} must be at least 1")
    return value


def _seed(text: str, name: str, top: int) -> int:
    value = _int(text)
    if not 0 <= value <= top:
        raise argparse.ArgumentTypeError(f"{name} {value} is out of range: use a whole "
                                         f"number 0 to {top}")
    return value


def seed(text: str) -> int:
    """A seed: a whole number 0 to MAX_SEED."""
    return _seed(text, "seed", MAX_SEED)


def tiling_seed(text: str) -> int:
    """A tiling seed: a whole number 0 to 2^32 - 1 (the mapping shader's uint)."""
    return _seed(text, "tiling seed", MAX_TILING_SEED)


def cell(text: str) -> tuple[int, int]:
    """``ROW,COL`` -> a cell of the infinite tiling, e.g. ``-5,1000000``."""
    match = re.fullmatch(r"\s*([-+]?\d{1,12})\s*,\s*([-+]?\d{1,12})\s*", text)
    if not match:
        raise argparse.ArgumentTypeError(f"{show(text)} is not a cell: write ROW,COL, "
                                         "e.g. 0,1000000")
    return int(match.group(1)), int(match.group(2))


def path(text: str) -> Path:
    """A file or folder name; an empty one (which would mean the current folder) is
    refused."""
    if not text.strip():
        raise argparse.ArgumentTypeError(f"{show(text)} is an empty path: give a file or "
                                         "folder name, e.g. ./out")
    # The file system's limits (Linux NAME_MAX and PATH_MAX), so that no call fails on them.
    longest = max((len(os.fsencode(part)) for part in Path(text).parts), default=0)  # "."
    if longest > 255 or len(os.fsencode(text)) > 4095:
        raise argparse.ArgumentTypeError(f"{show(text)} is too long: use at most 255 bytes "
                                         "per name and 4095 in all")
    return Path(text)


def result(text: str) -> None:
    """Print a result line on standard output, written out at once: a full or closed
    output is one line (exit 1), and no flush at exit fails again."""
    try:
        print(text, flush=True)
    except OSError as exc:
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - the interpreter closes it
        raise RunFailure(f"cannot write to standard output: {exc.strerror or exc}; "
                         "redirect it to a file with space") from None


def add_force(parser: argparse.ArgumentParser) -> None:
    """``--force``: replace an earlier output that holds files caustics did not write,
    moving them aside (:func:`caustics.formats.building`)."""
    parser.add_argument("--force", action="store_true",
                        help="replace an earlier --out of this command even if it holds "
                        "files caustics did not write (added or changed since): they are "
                        "moved into DIR.kept beside it")


def finite_float(text: str) -> float:
    """A finite float (NaN and infinities are refused), in ASCII digits."""
    try:
        if not text.isascii():  # float() takes any script's digits too
            raise ValueError(text)
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{show(text)} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{show(text)} is not a finite number")
    return value


def positive_float(text: str) -> float:
    """A finite float > 0."""
    value = finite_float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"{show(text)} must be greater than 0")
    return value


def size(text: str) -> tuple[int, int]:
    """``WxH`` -> (W, H), both whole numbers of tiles (range checked by the tiling)."""
    match = re.fullmatch(r"\s*([-+]?[0-9]+)\s*[xX]\s*([-+]?[0-9]+)\s*", text)
    if not match:
        raise argparse.ArgumentTypeError(f"{show(text)} is not a size: write WxH, e.g. 34x21")
    if max(len(match.group(1)), len(match.group(2))) > 30:
        raise argparse.ArgumentTypeError(f"{show(text)} is out of range: sizes must be "
                                         "positive, up to 100000 tiles per side")
    return int(match.group(1)), int(match.group(2))


def floats(text: str) -> tuple[float, ...]:
    """Comma-separated finite floats, e.g. ``0.5,0.1,0.05``."""
    return tuple(finite_float(part) for part in text.split(","))


def sun(text: str) -> tuple[float, float]:
    """``ELEVATION[,AZIMUTH]`` in degrees -> (elevation, azimuth); azimuth 0 if left out."""
    values = floats(text)
    if len(values) not in (1, 2):
        raise argparse.ArgumentTypeError(f"{show(text)}: give ELEVATION or "
                                         "ELEVATION,AZIMUTH in degrees, e.g. 60,135")
    return (values[0], values[1] if len(values) == 2 else 0.0)


def add_sun_arguments(group: argparse._ActionsContainer) -> None:
    """``--sun`` and ``--ior``: the light a bake refracts (and amplitude "auto" focuses)."""
    d = BakeParams()
    group.add_argument("--sun", type=sun, default=(d.sun_elevation, d.sun_azimuth),
                       metavar="ELEV[,AZIM]", help="sun elevation above the horizon and "
                       "compass azimuth, degrees (default 90: straight down)")
    group.add_argument("--ior", type=finite_float, default=d.ior,
                       help="refractive index of the water (mono maps)")
