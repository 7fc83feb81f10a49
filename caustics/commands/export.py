"""``caustics export WHAT``: baked results in forms other programs read.

``export tiles --bake DIR``: the bake's tile set as per-frame atlases and
``tiles.json``, for a renderer that lays the tiles at render time
(:mod:`caustics.export`).  Each kind of export is one sub-subcommand here.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from .. import formats
from ..bake_dir import load_bake, parse_frames
from ..export import export_tiles
from ..progress import Progress
from ._args import accept_negative_values, path


def register(sub: argparse._SubParsersAction, parents: list[argparse.ArgumentParser]) -> None:
    """Add the ``export`` subcommand and its kinds (``tiles``)."""
    p = sub.add_parser("export", help="export baked results for renderers",
                       description="Write baked results in forms other programs read; "
                       "give the kind of export (tiles).")
    kinds = p.add_subparsers(dest="what", required=True, metavar="WHAT")
    _register_tiles(kinds, parents)


def _register_tiles(kinds: argparse._SubParsersAction,
                    parents: list[argparse.ArgumentParser]) -> None:
    t = kinds.add_parser("tiles", parents=parents[:1],
                         help="the baked tiles as per-frame atlases for a GPU",
                         description="Write per frame one atlas of every tile variant's "
                         "oversized caustic map (float32 EXR, linear PNG, raw half "
                         "floats), atlases of the tiles' water height and normals, the "
                         "lookup table (table.i32) and shader (caustics_mapping.glsl), two "
                         "examples (example_floor.py, index.html), and tiles.json: the "
                         "layout, each variant's place and offset, and how to sum and "
                         "interpolate, so that a renderer lays the tiles on a floor of any "
                         "size at render time.")
    accept_negative_values(t)  # '--frames -1' is reported as a value
    t.add_argument("--bake", type=path, required=True, metavar="DIR",
                   help="a folder made by caustics bake")
    t.add_argument("--out", type=path, default=Path("tiles"), metavar="DIR",
                   help="output folder (default: ./tiles)")
    t.add_argument("--frames", default=None, metavar="SEL",
                   help="frames to export, e.g. 0, 0-15, 0,4,8 (default: all, so it loops)")
    t.add_argument("--png-bits", type=int, choices=(8, 16), default=16,
                   help="bits per PNG sample")
    t.set_defaults(func=run_tiles)


def run_tiles(args: argparse.Namespace) -> int:
    """Check the bake and the selection, export the tiles, say where they are."""
    bake = load_bake(args.bake)
    frames = parse_frames(args.frames, bake.frames) if args.frames is not None else None
    progress = Progress(quiet=args.quiet)
    count = len(frames or range(bake.frames))
    progress.message(f"export tiles: {len(bake.params.tiles)} tile variants x {count} frames "
                     f"from {args.bake}")
    manifest = export_tiles(bake, args.out, frames, args.png_bits, progress)
    width, height = manifest["atlas"]["size_px"]
    progress.message(f"export tiles: {width}x{height}-pixel atlases, wrote "
                     f"{args.out / formats.TILES.manifest}")
    return 0
