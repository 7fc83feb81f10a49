"""``caustics tiling WxH``: an aperiodic (or periodic) Wang tiling as JSON and PNG."""

from __future__ import annotations

import argparse

from caustics.commands._args import (
    accept_negative_values,
    cell,
    path,
    result,
    size,
    tiling_seed,
    whole_number,
)
from caustics.core.errors import CausticsError
from caustics.core.limits import check_memory
from caustics.formats import tiling as tiling_format
from caustics.io.contact_sheet import label_cells
from caustics.io.png import write_png
from caustics.tiling import ammann as tiling
from caustics.tiling.variants import SCHEMES, variant_set


def register(sub: argparse._SubParsersAction, parents: list[argparse.ArgumentParser]) -> None:
    """Add the ``tiling`` subcommand."""
    p = sub.add_parser("tiling", parents=parents[:1], help="generate an aperiodic Wang tiling",
                       description="Lay W x H Ammann tiles by substitution; print or write "
                       "the tile indices (row 0 at the top) and draw them.")
    accept_negative_values(p)  # so that '-3x2' is reported as a size, not as an option
    p.add_argument("size", type=size, metavar="WxH", help="tiles across x tiles down")
    p.add_argument("--seed", type=tiling_seed, default=0, help="which infinite aperiodic "
                   "tiling, 0 to 2^32-1: the same seed gives the same tiles at the same "
                   "cells, whatever the size")
    p.add_argument("--origin", type=cell, default=(0, 0), metavar="ROW,COL",
                   help=f"the window's north-west cell in that tiling; the window lies "
                   f"within +-{tiling.DOMAIN - 1} (default 0,0)")
    p.add_argument("--periodic", action="store_true",
                   help="repeat the one periodic tile instead (for comparisons)")
    p.add_argument("--json", type=path, metavar="FILE", help="write the tiling as JSON")
    p.add_argument("--png", type=path, metavar="FILE", help="draw the coloured tiles")
    p.add_argument("--variants", choices=SCHEMES, default=None, metavar="SCHEME",
                   help="also report each cell's tile variant for a bake of this --corners "
                   f"scheme ({', '.join(SCHEMES)}): in the JSON, and as numbers in the PNG")
    p.add_argument("--tile-pixels", type=whole_number, default=24,
                   help=f"PNG pixels per tile, {tiling.MIN_TILE_PIXELS} to "
                   f"{tiling.MAX_TILE_PIXELS}")
    p.set_defaults(func=run)


def check(args: argparse.Namespace) -> tuple[int, int]:
    """Every option against the others and the memory budget, before any work."""
    width, height = tiling.check_size(*args.size)
    if args.json and args.png and args.json.resolve() == args.png.resolve():
        raise CausticsError(f"--json and --png both name {args.json}: give two files")
    for target in (args.json, args.png):
        if target is not None:
            tiling_format.check_target(target)
    p = args.tile_pixels
    if not tiling.MIN_TILE_PIXELS <= p <= tiling.MAX_TILE_PIXELS:
        raise CausticsError(f"--tile-pixels {p} is out of range: use {tiling.MIN_TILE_PIXELS}"
                            f" to {tiling.MAX_TILE_PIXELS} (fewer cannot show a tile's four "
                            "edge colours)")
    # The tiling, its edge check (8 bytes a tile) and its JSON: the nested lists and
    # the text, about 64 bytes a tile (measured: 1.6 GB for 4000x4000 in all).
    need = tiling.memory_estimate(width, height) + 8 * width * height
    if args.json or not args.png:
        need += 64 * width * height
    check_memory(f"a {width}x{height} tiling", need, "use a smaller size")
    if args.png:
        check_memory(f"a {width * p}x{height * p}-pixel PNG of the tiling",
                     need + tiling.image_bytes(width, height, p),
                     "use a smaller --tile-pixels or a smaller size")
    return width, height


def run(args: argparse.Namespace) -> int:
    """Generate, validate, and write or print the tiling."""
    width, height = check(args)
    # The tiles around the window decide the variants on its border, as in a pool.
    around = (tiling.periodic(width, height, margin=1) if args.periodic
              else tiling.aperiodic(width, height, args.seed, margin=1, at=args.origin))
    tiles = around[1:-1, 1:-1]
    bad = tiling.mismatches(tiles)
    if bad:  # cannot happen for substitution patches; guard the invariant anyway
        raise RuntimeError(f"generated tiling has {len(bad)} edge mismatches: {bad[0]}")
    cells = None if args.variants is None else variant_set(args.variants).assign(around)
    doc = tiling_format.document(tiles, args.seed, args.periodic, cells, args.variants,
                                 args.origin)
    if args.json:
        tiling_format.write(args.json, doc)
    if args.png:
        picture = tiling.image(tiles, args.tile_pixels)
        if cells is not None:
            picture = label_cells(picture, cells, args.tile_pixels)
        write_png(args.png, picture, colour="srgb")
    if not (args.json or args.png):
        result(tiling_format.dumps(doc))
    return 0
