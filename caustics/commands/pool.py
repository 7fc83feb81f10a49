"""``caustics pool --bake DIR --size 8x5``: the pool floor's caustics and water surface."""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

from caustics.commands._args import (
    accept_negative_values,
    add_force,
    cell,
    finite_float,
    path,
    result,
    size,
    tiling_seed,
)
from caustics.core.frames import parse_frames
from caustics.core.progress import Progress
from caustics.formats.bake import load_bake
from caustics.gl.context import create_context
from caustics.pool.make import PoolOptions, make_pool


def register(sub: argparse._SubParsersAction, parents: list[argparse.ArgumentParser]) -> None:
    """Add the ``pool`` subcommand."""
    p = sub.add_parser("pool", parents=parents,
                       help="composite baked tiles into a pool floor and light its walls",
                       description="Lay the baked tiles along an aperiodic Wang tiling of "
                       "WxH tiles, sum every tile's caustic map (with the light it throws "
                       "onto its neighbours) for every frame, and write the floor (EXR, PNG, "
                       "looping GIF), the four side walls' caustics (EXR and PNG, and floor "
                       "and walls unfolded into one PNG), the water surface (height and "
                       "normal EXRs) and manifest.json.  Prints the floor's repetition "
                       "measure.")
    accept_negative_values(p)  # '--size -3x2' and '--frames -1' are reported as values
    p.add_argument("--bake", type=path, required=True, metavar="DIR",
                   help="a folder made by caustics bake")
    p.add_argument("--size", type=size, default=(8, 5), metavar="WxH",
                   help="tiles across (east) and down (south) (default 8x5)")
    p.add_argument("--seed", type=tiling_seed, default=0,
                   help="which infinite tiling, 0 to 2^32-1 (ignored with --periodic)")
    p.add_argument("--origin", type=cell, default=(0, 0), metavar="ROW,COL",
                   help="the pool's north-west cell in that tiling (default 0,0): pools "
                   "of one seed agree where they overlap")
    p.add_argument("--frames", default=None, metavar="SEL",
                   help="frames to make, e.g. 0, 0-15, 0,4,8 (default: all, so it loops)")
    p.add_argument("--periodic", action="store_true",
                   help="repeat one tile instead (the paper's periodic comparison)")
    p.add_argument("--direct", action="store_true",
                   help="reference path: refract the whole pool surface in one pass "
                   "instead of compositing the baked maps")
    p.add_argument("--out", type=path, default=Path("pool"), metavar="DIR",
                   help="output folder (default: ./pool)")
    add_force(p)
    p.add_argument("--png-bits", type=int, choices=(8, 16), default=8,
                   help="bits per PNG sample")
    p.add_argument("--preview", choices=("gif", "none"), default="gif",
                   help="looping preview of the floor (default gif)")
    p.add_argument("--no-surface", dest="surface", action="store_false",
                   help="skip the water-surface height and normal EXRs")
    p.add_argument("--no-walls", dest="walls", action="store_false",
                   help="skip the four side walls (their light is then reported as lost)")
    p.add_argument("--freeboard", type=finite_float, default=0.0, metavar="METRES",
                   help="height of the walls above the water: near the sunward walls they "
                   "shade the water, and so the floor and walls below (default 0)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Check the options, the bake and the selection, make the pool, print where it is."""
    options = PoolOptions(size=args.size, seed=args.seed, origin=args.origin,
                          periodic=args.periodic,
                          direct=args.direct, png_bits=args.png_bits,
                          preview=args.preview == "gif", surface=args.surface,
                          walls=args.walls, freeboard=args.freeboard)
    bake = load_bake(args.bake)
    options.check_floor(bake.params)  # before a tile is laid
    frames = parse_frames(args.frames, bake.frames) if args.frames is not None else None
    options = replace(options, frames=frames)
    progress = Progress(quiet=args.quiet)
    width, height = args.size
    progress.message(f"pool: {width}x{height} {'periodic' if args.periodic else 'aperiodic'} "
                     f"tiles from {args.bake}, {len(frames or range(bake.frames))} frames")
    manifest = make_pool(create_context(args.gl), bake, args.out, options, progress,
                         force=args.force)
    value = manifest.repetition.value
    # A result, not progress: printed even with --quiet.
    result(f"repetition {'n/a' if value is None else f'{value:.4f}'} (lag-one-tile "
          "autocorrelation of the floor: 1 = repeats every tile, 0 = none)")
    figures = manifest.corners.value
    shown = ", ".join(f"{name} {'n/a' if v is None else f'{v:.3f}'}"
                      for name, v in figures.items())
    result(f"corners: {shown} (mean correlation of floor patches at tile corners, edge "
          "midpoints and, as the baseline, inside tiles: corners far above it repeat)")
    progress.message(f"pool: wrote {len(manifest.files)} frames and "
                     f"{args.out / 'manifest.json'}")
    return 0
