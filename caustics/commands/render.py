"""``caustics render SCENE``: a scene seen through a camera, every frame, and its loop.

``render pool --pool DIR``: a finished pool, as Figures 7 and 8 of Stam 1997
(:mod:`caustics.scenes.pool`); ``render ocean --bake DIR``: the open sea of a
bake's tiles, as Figure 9 (:mod:`caustics.scenes.ocean`, imported when used).  Both
write a render folder (:mod:`caustics.formats.render`).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

from caustics.commands._args import (
    accept_negative_values,
    add_force,
    path,
    size,
    sun,
    tiling_seed,
)
from caustics.core.frames import parse_frames
from caustics.core.progress import Progress
from caustics.formats.bake import load_bake
from caustics.gl.context import GL, create_context
from caustics.scenes.camera import parse_camera
from caustics.scenes.pool import render_pool
from caustics.scenes.pool_scene import PoolRenderOptions, read_pool

CAMERA_HELP = ("the camera: eye x,y,z and target x,y,z in metres (x east, y north, z up) "
               "and the vertical field of view in degrees, e.g. -2,-3,4 5,4,-1 50")


def register(sub: argparse._SubParsersAction, parents: list[argparse.ArgumentParser]) -> None:
    """Add the ``render`` subcommand and its scenes (``pool``, ``ocean``)."""
    p = sub.add_parser("render", help="render a pool or the open sea through a camera",
                       description="Render a scene through a camera for every frame: a "
                       "linear EXR and an sRGB PNG per frame, a looping MP4 and GIF, and "
                       "manifest.json; give the scene (pool, ocean).")
    scenes = p.add_subparsers(dest="what", required=True, metavar="SCENE")
    _register_pool(scenes, parents)
    _register_ocean(scenes, parents)


def _common(r: argparse.ArgumentParser, default_out: str) -> None:
    accept_negative_values(r)  # '--size -2x2', '--camera -1,-2,3 ...' are values
    r.add_argument("--out", type=path, default=Path(default_out), metavar="DIR",
                   help=f"output folder (default: ./{default_out})")
    add_force(r)
    r.add_argument("--size", type=size, default=(640, 360), metavar="WxH",
                   help="picture width and height in pixels, even for the video")
    r.add_argument("--frames", default=None, metavar="SEL",
                   help="frames to render, e.g. 0, 0-15, 0,4,8 (default: all, so it loops)")
    r.add_argument("--camera", nargs=3, default=None, metavar=("EYE", "TARGET", "FOV"),
                   help=CAMERA_HELP)
    r.add_argument("--no-video", dest="video", action="store_false",
                   help="skip loop.mp4 and loop.gif")


def _register_pool(scenes: argparse._SubParsersAction,
                   parents: list[argparse.ArgumentParser]) -> None:
    r = scenes.add_parser("pool", parents=parents,
                          help="a pool made by caustics pool, as Stam's Figures 7 and 8",
                          description="Render a pool folder through a camera: the water "
                          "surface (its own height and normal maps) reflects the sky and "
                          "sun (Fresnel) and refracts into the pool, whose tiled floor and "
                          "walls are lit by the pool's caustic images (with --tiles the "
                          "floor's caustics are looked up at render time from a tiles "
                          "export instead, and no floor image is read) and tinted by the "
                          "water's absorption (the bake's, or clear pool water's); a stone "
                          "coping, a paved deck and lawn to the horizon surround it.  The "
                          "default view is Figure 7's, from above the near corner.")
    r.add_argument("--pool", type=path, required=True, metavar="DIR",
                   help="a folder made by caustics pool (with its walls and surface)")
    r.add_argument("--tiles", type=path, default=None, metavar="DIR",
                   help="light the floor at render time from this folder of caustics "
                   "export tiles (of the pool's bake, every frame) with "
                   "caustics_mapping.glsl, reading none of the pool's floor images "
                   "(default: the pool's floor images)")
    _common(r, "render")
    r.add_argument("--preset", choices=("fig7", "fig8"), default="fig7",
                   help="the camera without --camera: fig7 the whole pool from above its "
                   "south-west corner, fig8 a close-up of the floor and the far wall")
    r.add_argument("--albedo", type=path, default=None, metavar="IMAGE",
                   help="an image laid over the floor and repeated on the walls (default: "
                   "square pool tiles with grout lines)")
    r.set_defaults(func=run_pool)


def run_pool(args: argparse.Namespace) -> int:
    """Check the options and the pool, render it, say where the frames are."""
    camera = parse_camera(*args.camera) if args.camera else None
    pool = read_pool(args.pool, floor=args.tiles is None)
    frames = (parse_frames(args.frames, pool.manifest.loop_frames)
              if args.frames is not None else None)
    options = PoolRenderOptions(size=args.size, frames=frames, camera=camera,
                                preset=args.preset, albedo=args.albedo, video=args.video,
                                tiles=args.tiles)
    return _render(args, lambda gl, progress: render_pool(gl, args.pool, args.out, options,
                                                          progress, force=args.force))


def _render(args: argparse.Namespace, render: Callable[[GL, Progress], dict]) -> int:
    """Run ``render`` (a GL context and the progress line -> the manifest), then say
    what it wrote."""
    progress = Progress(quiet=args.quiet)
    manifest = render(create_context(args.gl), progress)
    progress.message(f"render {args.what}: wrote {len(manifest.files)} frames and "
                     f"{args.out / 'manifest.json'}")
    return 0


def _register_ocean(scenes: argparse._SubParsersAction,
                    parents: list[argparse.ArgumentParser]) -> None:
    r = scenes.add_parser("ocean", parents=parents,
                          help="the open sea of a bake's tiles, as Stam's Figure 9",
                          description="Render the open sea: the bake's water tiles laid "
                          "along an aperiodic tiling of CxR tiles (Figure 9's 60x60 = 3600 "
                          "instances) under a low sun, seen through a camera: the sky "
                          "reflected, the sun's glint from the waves' slopes, deep water "
                          "and haze; --shallow shows a sand floor at the bake's depth "
                          "instead, lit by the bake's caustics in every tile.")
    r.add_argument("--bake", type=path, required=True, metavar="DIR",
                   help="a folder made by caustics bake")
    _common(r, "ocean")
    r.add_argument("--tiles", type=size, default=(60, 60), metavar="CxR",
                   help="water tiles laid (columns, rows)")
    r.add_argument("--seed", type=tiling_seed, default=0,
                   help="which infinite tiling, 0 to 2^32-1")
    r.add_argument("--sun", type=sun, default=None, metavar="ELEV[,AZIM]",
                   help="sun elevation above the horizon and compass azimuth, degrees "
                   "(default: the ocean's low sun; with --shallow the bake's, the only "
                   "one allowed)")
    r.add_argument("--lod", choices=("on", "off"), default="on",
                   help="on: far tiles with coarser meshes, each moving the picture by at "
                   "most a quarter of a pixel; off: every tile the bake's full mesh (the "
                   "reference)")
    r.add_argument("--shallow", action="store_true",
                   help="a sand floor at the bake's depth seen through the water (Snell, "
                   "Fresnel, the bake's absorption), lit by the bake's caustics: the floor "
                   "under each tile takes that tile variant's light")
    r.set_defaults(func=run_ocean)


def run_ocean(args: argparse.Namespace) -> int:
    """Check the options, render the sea, say where the frames are."""
    from caustics.scenes.ocean import OceanOptions, check_budget, render_ocean
    from caustics.scenes.sea import check_shallow_sun

    camera = parse_camera(*args.camera) if args.camera else None
    bake = load_bake(args.bake)
    frames = parse_frames(args.frames, bake.frames) if args.frames is not None else None
    sun = args.sun
    if sun is None and args.shallow:   # the caustics were baked for the bake's sun
        sun = (bake.params.sun_elevation, bake.params.sun_azimuth)
    extra = {"sun": sun} if sun is not None else {}
    options = OceanOptions(size=args.size, tiles=args.tiles, seed=args.seed, frames=frames,
                           camera=camera, video=args.video, lod=args.lod == "on",
                           shallow=args.shallow, **extra)
    check_budget(bake, options)  # --tiles and --size, before a GL context is made
    if options.shallow:
        check_shallow_sun(bake, options.sun)
    return _render(args, lambda gl, progress: render_ocean(gl, bake, args.out, options,
                                                           progress, force=args.force))
