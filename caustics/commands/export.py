"""``caustics export WHAT``: baked results in forms other programs read.

``export tiles --bake DIR``: the bake's tile set as per-frame atlases and
``tiles.json``, for a renderer that lays the tiles at render time
(:mod:`caustics.exports.tiles`); ``export gltf --pool DIR``: a pool frame as a glTF 2.0
scene (:mod:`caustics.exports.gltf`); ``export blender --pool DIR``: a pool's whole loop
as an animated Blender scene, pool.blend (:mod:`caustics.exports.blender`); ``export web
--pool DIR --tiles DIR``: the pool scene as a WebGL 2 page (:mod:`caustics.exports.web`).  Each kind
of export is one sub-subcommand here.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from caustics.commands._args import accept_negative_values, add_force, path, whole_number
from caustics.core.frames import parse_frames
from caustics.core.progress import Progress
from caustics.exports.budget import mib
from caustics.exports.tiles import export_tiles
from caustics.formats.bake import load_bake
from caustics.formats.tiles import ENCODINGS, TILES, Budget


def register(sub: argparse._SubParsersAction, parents: list[argparse.ArgumentParser]) -> None:
    """Add the ``export`` subcommand and its kinds (``tiles``, ``gltf``, ``blender``,
    ``web``)."""
    p = sub.add_parser("export", help="export baked results for renderers",
                       description="Write baked results in forms other programs read; "
                       "give the kind of export (tiles, gltf, blender, web).")
    kinds = p.add_subparsers(dest="what", required=True, metavar="WHAT")
    _register_tiles(kinds, parents)
    _register_gltf(kinds, parents)
    _register_blender(kinds, parents)
    _register_web(kinds, parents)


def _register_tiles(kinds: argparse._SubParsersAction,
                    parents: list[argparse.ArgumentParser]) -> None:
    t = kinds.add_parser("tiles", parents=parents[:1],
                         help="the baked tiles as atlases for a GPU, within a memory budget",
                         description="Write the atlases of every tile variant's oversized "
                         "caustic map, by default within a GPU-memory budget (--budget, 64 MiB "
                         "for the whole loop): every frame a layer of one KTX2 file per codec "
                         "(BC4 for desktop GPUs, EAC R11 for WebGL 2 and GLES 3, with mip "
                         "levels) and the BC4 set as DDS, at the largest resolution that "
                         "fits; with --budget full or --encoding unorm16 one 16-bit PNG a "
                         "frame (linear, one scale per slot) and the tiles' water height and "
                         "normals, with --encoding float float32 EXRs, linear PNGs and raw "
                         "half floats.  Also the "
                         "lookup table (table.i32) and shader (caustics_mapping.glsl), the "
                         "examples (example_floor.py, index.html, three.html), and tiles.json: "
                         "the "
                         "layout, each variant's place and offset, and how to sum and "
                         "interpolate, so that a renderer lays the tiles on a floor of any "
                         "size at render time (as caustics render pool --tiles DIR does).")
    accept_negative_values(t)  # '--frames -1' is reported as a value
    t.add_argument("--bake", type=path, required=True, metavar="DIR",
                   help="a folder made by caustics bake")
    t.add_argument("--out", type=path, default=Path("tiles"), metavar="DIR",
                   help="output folder (default: ./tiles)")
    add_force(t)
    t.add_argument("--frames", default=None, metavar="SEL",
                   help="frames to export, e.g. 0, 0-15, 0,4,8 (default: all, so it loops)")
    t.add_argument("--budget", default=None, metavar="SIZE",
                   help="GPU memory for the whole loop of one codec's compressed set: "
                   "atlas mip levels, table, scales and means, e.g. 16MiB, 64MiB, 256MiB, "
                   "or full for the bake's own unorm16 set (default: 64MiB)")
    t.add_argument("--encoding", choices=ENCODINGS, default=None,
                   help="the caustic atlases: compressed (default: BC4 and EAC R11 in KTX2, "
                   "BC4 in DDS, within --budget), unorm16 (the default with --budget full: "
                   "16-bit PNGs, one scale per slot, half-float water) or float (float32 "
                   "EXRs, preview PNGs, raw half floats, float32 water; five times "
                   "unorm16's bytes)")
    t.add_argument("--png-bits", type=int, choices=(8, 16), default=None,
                   help="bits per preview PNG sample of --encoding float, which alone has "
                   "preview PNGs (default 16)")
    t.set_defaults(func=run_tiles)


def run_tiles(args: argparse.Namespace) -> int:
    """Check the bake and the selection, export the tiles, say where they are."""
    bake = load_bake(args.bake)
    frames = parse_frames(args.frames, bake.frames) if args.frames is not None else None
    progress = Progress(quiet=args.quiet)
    count = len(frames or range(bake.frames))
    progress.message(f"export tiles: {len(bake.params.tiles)} tile variants x {count} frames "
                     f"from {args.bake}")
    manifest = export_tiles(bake, args.out, frames, args.png_bits, progress, args.encoding,
                            force=args.force, budget=args.budget)
    width, height = manifest.atlas.size_px
    if manifest.budget is not None:
        progress.message(budget_line(manifest.budget, len(manifest.frames)))
    elif args.encoding is None and args.budget is None:
        progress.message("export tiles: the compressed set holds one channel (Y), and this "
                         f"bake has {', '.join(bake.channels)}: wrote the bake's own set, "
                         "unorm16")
    progress.message(f"export tiles: {width}x{height}-pixel {manifest.atlas.encoding} atlases, "
                     f"wrote {args.out / TILES.manifest}")
    return 0


def budget_line(budget: Budget, frames: int) -> str:
    """What a budget chose, in one line: resolution, bytes and the predicted error."""
    asked = "no budget (full)" if budget.asked_bytes is None else mib(budget.asked_bytes)
    errors = ", ".join(f"{codec} {100 * e:.1f} %" for codec, e in budget.predicted_rel_l1.items())
    return (f"export tiles: {asked}: {budget.tile_pixels} pixels a tile (the bake's "
            f"{budget.bake_tile_pixels}), {frames} frames, {mib(budget.gpu_bytes)} on a GPU "
            f"per codec; predicted error {errors} (relative L1 after a 1-pixel blur, frame 0)")


def _register_gltf(kinds: argparse._SubParsersAction,
                   parents: list[argparse.ArgumentParser]) -> None:
    g = kinds.add_parser("gltf", parents=parents[:1],
                         help="one frame of a pool as a glTF 2.0 scene (pool.glb)",
                         description="Write one frame of a pool folder as pool.glb, a glTF "
                         "2.0 binary for Blender, three.js and the like: the floor and the "
                         "four walls with the albedo lit by the caustics baked into the base "
                         "colour (lit again by the viewer's lights, never glowing), and the "
                         "water surface as a clear mesh "
                         "(KHR_materials_transmission, _ior, _volume); y up, metres.")
    accept_negative_values(g)  # '--frame -1' is reported as a frame the pool lacks
    g.add_argument("--pool", type=path, required=True, metavar="DIR",
                   help="a folder made by caustics pool (with its walls and surface)")
    add_force(g)
    g.add_argument("--out", type=path, default=Path("gltf"), metavar="DIR",
                   help="output folder (default: ./gltf)")
    g.add_argument("--frame", type=whole_number, default=0, metavar="N",
                   help="the pool's frame to export (default: 0)")
    _albedo_option(g)
    g.set_defaults(func=run_gltf)


def _albedo_option(parser: argparse.ArgumentParser) -> None:
    """``--albedo``, as ``render pool`` takes it: the scenes' exports lay it alike."""
    parser.add_argument("--albedo", type=path, default=None, metavar="IMAGE",
                        help="an image (PNG, JPEG, EXR) for the tiles' colour, laid over "
                        "the floor and repeated on the walls (default: pool tiles)")


def run_gltf(args: argparse.Namespace) -> int:
    """Export the pool's frame as glTF, say where it is."""
    from caustics.exports.gltf import export_gltf

    progress = Progress(quiet=args.quiet)
    manifest = export_gltf(args.pool, args.out, args.frame, args.albedo, progress,
                           force=args.force)
    water = manifest.nodes["water"].vertices
    progress.message(f"export gltf: frame {args.frame} of {args.pool}, {water} water "
                     f"vertices, wrote {args.out / manifest.files.glb}")
    return 0


def _register_blender(kinds: argparse._SubParsersAction,
                      parents: list[argparse.ArgumentParser]) -> None:
    b = kinds.add_parser("blender", parents=parents[:1],
                         help="a pool's whole loop as an animated Blender scene (pool.blend)",
                         description="Write a pool folder as pool.blend (made with bpy, the "
                         "optional extra caustics[blender]) beside the image sequences it "
                         "reads by relative paths, so the folder can be moved: the floor "
                         "and the four walls lit by their caustic images, the water as a "
                         "mesh the height images move, Figure 7's camera and a sun lamp "
                         "along the bake's sun, looping over the pool's frames.")
    b.add_argument("--pool", type=path, required=True, metavar="DIR",
                   help="a folder made by caustics pool (with its walls, surface and every "
                   "frame)")
    add_force(b)
    b.add_argument("--out", type=path, default=Path("blender"), metavar="DIR",
                   help="output folder (default: ./blender)")
    _albedo_option(b)
    b.set_defaults(func=run_blender)


def run_blender(args: argparse.Namespace) -> int:
    """Export the pool as a Blender scene, say where it is."""
    from caustics.exports.blender import export_blender

    progress = Progress(quiet=args.quiet)
    manifest = export_blender(args.pool, args.out, args.albedo, progress, force=args.force)
    progress.message(f"export blender: {manifest.loop_frames} frames of {args.pool}, "
                     f"{len(manifest.objects)} objects, wrote {args.out / manifest.blend}")
    return 0


def _register_web(kinds: argparse._SubParsersAction,
                  parents: list[argparse.ArgumentParser]) -> None:
    w = kinds.add_parser("web", parents=parents[:1],
                         help="the pool scene as a WebGL 2 page (index.html)",
                         description="Write a self-contained WebGL 2 page of a pool: the "
                         "scene render pool draws, with its shader files as GLSL ES 3.00 "
                         "and the floor's caustics looked up at render time from a tiles "
                         "export; orbit and zoom (drag and wheel, or touch), play and pause "
                         "the loop.  Open index.html?view=fig7|fig8&frame=N&size=WxH (a "
                         "browser started with --allow-file-access-from-files, or the folder "
                         "served over HTTP).  The pool's water and wall light are 16-bit "
                         "PNGs, the tiles' atlases their own.")
    w.add_argument("--pool", type=path, required=True, metavar="DIR",
                   help="a folder made by caustics pool --seed S (with its walls, surface "
                   "and every frame)")
    w.add_argument("--tiles", type=path, required=True, metavar="DIR",
                   help="a folder made by caustics export tiles from the pool's bake (every "
                   "frame, --encoding unorm16)")
    add_force(w)
    w.add_argument("--out", type=path, default=Path("web"), metavar="DIR",
                   help="output folder (default: ./web)")
    _albedo_option(w)
    w.set_defaults(func=run_web)


def run_web(args: argparse.Namespace) -> int:
    """Export the pool as a web page, say where it is and how large it is."""
    from caustics.exports.web import export_web, folder_bytes

    progress = Progress(quiet=args.quiet)
    manifest = export_web(args.pool, args.tiles, args.out, args.albedo, progress,
                          force=args.force)
    progress.message(f"export web: {manifest.loop_frames} frames of {args.pool}, "
                     f"{folder_bytes(args.out) / 1e6:.1f} MB, wrote {args.out / 'index.html'}")
    return 0
