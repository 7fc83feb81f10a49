"""argparse value types shared by the subcommands: each rejects bad input in one line."""

from __future__ import annotations

import argparse
import math
import re

from ..bake import BakeParams


def positive_int(text: str) -> int:
    """An integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a whole number") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} must be at least 1")
    return value


def finite_float(text: str) -> float:
    """A finite float (NaN and infinities are refused)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def positive_float(text: str) -> float:
    """A finite float > 0."""
    value = finite_float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be greater than 0")
    return value


def size(text: str) -> tuple[int, int]:
    """``WxH`` -> (W, H), both whole numbers of tiles (range checked by the tiling)."""
    match = re.fullmatch(r"\s*(-?\d+)\s*[xX]\s*(-?\d+)\s*", text)
    if not match:
        raise argparse.ArgumentTypeError(f"{text!r} is not a size: write WxH, e.g. 34x21")
    return int(match.group(1)), int(match.group(2))


def floats(text: str) -> tuple[float, ...]:
    """Comma-separated finite floats, e.g. ``0.5,0.1,0.05``."""
    return tuple(finite_float(part) for part in text.split(","))


def sun(text: str) -> tuple[float, float]:
    """``ELEVATION[,AZIMUTH]`` in degrees -> (elevation, azimuth); azimuth 0 if left out."""
    values = floats(text)
    if len(values) not in (1, 2):
        raise argparse.ArgumentTypeError(f"{text!r}: give ELEVATION or ELEVATION,AZIMUTH "
                                         "in degrees, e.g. 60,135")
    return (values[0], values[1] if len(values) == 2 else 0.0)


def add_sun_arguments(group: argparse._ActionsContainer) -> None:
    """``--sun`` and ``--ior``: the light a bake refracts (and amplitude "auto" focuses)."""
    d = BakeParams()
    group.add_argument("--sun", type=sun, default=(d.sun_elevation, d.sun_azimuth),
                       metavar="ELEV[,AZIM]", help="sun elevation above the horizon and "
                       "compass azimuth, degrees (default 90: straight down)")
    group.add_argument("--ior", type=finite_float, default=d.ior,
                       help="refractive index of the water (mono maps)")
