"""``caustics tiling WxH``: an aperiodic (or periodic) Wang tiling as JSON and PNG."""

from __future__ import annotations

import argparse
from pathlib import Path

from .. import tiling
from ..formats import tiling as tiling_format
from ..png import write_png
from ._args import size


def register(sub: argparse._SubParsersAction, parents: list[argparse.ArgumentParser]) -> None:
    """Add the ``tiling`` subcommand."""
    p = sub.add_parser("tiling", parents=parents[:1], help="generate an aperiodic Wang tiling",
                       description="Lay W x H Ammann tiles by substitution; print or write "
                       "the tile indices (row 0 at the top) and draw them.")
    p.add_argument("size", type=size, metavar="WxH", help="tiles across x tiles down")
    p.add_argument("--seed", type=int, default=0, help="chooses start tile and offset")
    p.add_argument("--periodic", action="store_true",
                   help="repeat the one periodic tile instead (for comparisons)")
    p.add_argument("--json", type=Path, metavar="FILE", help="write the tiling as JSON")
    p.add_argument("--png", type=Path, metavar="FILE", help="draw the coloured tiles")
    p.add_argument("--tile-pixels", type=int, default=24, help="PNG pixels per tile")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Generate, validate, and write or print the tiling."""
    width, height = args.size
    tiles = (tiling.periodic(width, height) if args.periodic
             else tiling.aperiodic(width, height, args.seed))
    bad = tiling.mismatches(tiles)
    if bad:  # cannot happen for substitution patches; guard the invariant anyway
        raise RuntimeError(f"generated tiling has {len(bad)} edge mismatches: {bad[0]}")
    doc = tiling_format.document(tiles, args.seed, args.periodic)
    if args.json:
        tiling_format.write(args.json, doc)
    if args.png:
        write_png(args.png, tiling.image(tiles, args.tile_pixels))
    if not (args.json or args.png):
        print(tiling_format.dumps(doc))
    return 0
