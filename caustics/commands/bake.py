"""``caustics bake --depth 2.0``: caustic maps for every tile and frame."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from caustics.bake.run import AUTO, MAX_JOBS, bake
from caustics.commands._args import (
    accept_negative_values,
    add_sun_arguments,
    floats,
    path,
    positive_int,
)
from caustics.commands.surface import add_surface_arguments, band_note, surface_params_from_args
from caustics.core.errors import CausticsError
from caustics.core.limits import GL_MAX_SIDE, check_memory
from caustics.core.progress import Progress
from caustics.gl.context import create_context
from caustics.model.params import BakeParams
from caustics.water.kernel import rms_slope_per_metre


def register(sub: argparse._SubParsersAction, parents: list[argparse.ArgumentParser]) -> None:
    """Add the ``bake`` subcommand."""
    d = BakeParams()
    p = sub.add_parser("bake", parents=parents, help="bake caustic maps for every tile and frame",
                       description="Refract every surface tile onto the floor at --depth and "
                       "accumulate its light in float32 maps (one EXR per tile and frame), "
                       "plus manifest.json and a contact sheet of frame 0.")
    accept_negative_values(p)  # '--absorption -1' is a value, reported as one
    p.add_argument("--out", type=path, default=Path("bake"), metavar="DIR",
                   help="output folder (default: ./bake)")
    light = p.add_argument_group("light")
    light.add_argument("--map-res", type=positive_int, default=d.map_res,
                       help="map pixels across one tile")
    add_sun_arguments(light)
    light.add_argument("--rgb", action="store_true", help="RGB maps with water's dispersion "
                       "(IOR 1.3312/1.3330/1.3371 at 656/589/486 nm)")
    light.add_argument("--absorption", type=floats, default=d.absorption, metavar="A[,G,B]",
                       help="Beer-Lambert absorption in 1/m (one value, or R,G,B with --rgb)")
    light.add_argument("--no-fresnel", dest="fresnel", action="store_false",
                       help="ignore the Fresnel reflection loss at the surface")
    p.add_argument("--half", action="store_true", help="store half-float EXRs")
    workers = p.add_mutually_exclusive_group()
    workers.add_argument("--jobs", type=jobs, default=AUTO,
                         help=f"worker processes, each with its own GL context (same "
                         f"results), 1 to {MAX_JOBS}, or auto: one per core on a software "
                         "rasteriser (llvmpipe), one on hardware GL (default: auto)")
    workers.add_argument("--scheduler", metavar="ADDRESS", default=None,
                         help="bake on the workers of this Dask cluster, e.g. "
                         "tcp://host:8786 (same results; needs caustics[cluster])")
    p.add_argument("--task-frames", type=positive_int, default=None, metavar="N",
                   help="with --scheduler: frames of a tile per cluster task (default: all; "
                   "fewer spread a few tiles over more workers)")
    p.add_argument("--force", action="store_true",
                   help="replace a different bake already in --out, or one holding files "
                   "caustics did not write (moved into DIR.kept beside it); an "
                   "interrupted --force bake resumes")
    add_surface_arguments(p)
    p.set_defaults(func=run)


def jobs(text: str) -> int | str:
    """``--jobs``: 1 to MAX_JOBS worker processes, or auto
    (:func:`caustics.bake.run.choose_jobs`)."""
    if text.strip().lower() == AUTO:
        return AUTO  # the default object itself: argparse then sees no --jobs beside --scheduler
    try:
        value = positive_int(text)
    except argparse.ArgumentTypeError as exc:
        raise argparse.ArgumentTypeError(f"{exc}: use auto or 1 to {MAX_JOBS} worker "
                                         "processes") from None
    if value > MAX_JOBS:
        raise argparse.ArgumentTypeError(f"{value} is out of range: use auto or 1 to "
                                         f"{MAX_JOBS} workers (more only add GL contexts "
                                         "and memory)")
    return value


def check(params: BakeParams, jobs: int | str) -> int:
    """What the parameters imply, before anything is written: the water's amplitude and
    steepness (resolving amplitude auto), troughs that would certainly reach the floor,
    and the memory of ``jobs`` workers (auto is capped by memory instead).  Returns the
    bytes one worker needs at least (maps with the lower bound of their margin)."""
    params.digest()  # resolves the amplitude, with its checks
    amplitude = params.rendered_surface.amplitude
    # Over a bake's millions of samples the surface certainly dips 3 RMS heights.
    if params.depth <= 3 * amplitude:
        auto = params.surface.water.amplitude == "auto"  # its height goes as 1 / depth
        need = math.sqrt(3 * amplitude * params.depth) if auto else 3 * amplitude
        raise CausticsError(f"depth {params.depth:g} m does not reach below the wave "
                            f"troughs (3 RMS heights, {3 * amplitude:.3g} m): every ray would "
                            f"miss the floor; use --depth greater than {need:.3g}"
                            + ("" if auto else " or a smaller --amplitude"))
    # The map's margin is measured tile by tile during the bake; a lower bound here:
    # slopes of twice their RMS, which every tile has, moving light by depth * (1 - 1/n)
    # per unit slope under a vertical sun (an oblique one moves it further).
    slope = 2 * amplitude * rms_slope_per_metre(params.surface.water, params.surface.geometry)
    margin = math.ceil(params.depth * (1 - 1 / max(params.optics().ior)) * slope
                       / params.pixel_size)
    side = params.map_res + 2 * margin
    fix = (f"its light would spread over {margin} pixels beyond the tile at depth "
           f"{params.depth:g} m; lower --map-res, --depth or the wave slopes (--amplitude)")
    if side > GL_MAX_SIDE:
        raise CausticsError(f"a map of {side}x{side} pixels exceeds the limit of "
                            f"{GL_MAX_SIDE} pixels a side: {fix}")
    worker = params.memory_estimate(side)
    check_memory(f"a map of {side}x{side} pixels", worker, fix)
    if jobs != AUTO:
        check_memory(f"{jobs} bake workers", jobs * worker,
                     "use fewer --jobs, or a lower --map-res or --tile-res")
    return worker


def run(args: argparse.Namespace) -> int:
    """Bake and report where the results are."""
    params = BakeParams(surface=surface_params_from_args(args), map_res=args.map_res,
                        rgb=args.rgb, ior=args.ior, absorption=args.absorption,
                        sun_elevation=args.sun[0], sun_azimuth=args.sun[1],
                        fresnel=args.fresnel, half=args.half)
    worker_bytes = check(params, args.jobs)
    progress = Progress(quiet=args.quiet)
    surface = params.surface
    first = (f"bake: {args.out}: {surface.frames} frames, "
             f"{surface.band.describe(surface.water.loop_seconds)}, RMS height "
             f"{params.rendered_surface.amplitude * 1000:.3g} mm, depth {params.depth:g} m")
    note = band_note(params.surface)
    # The bake chooses its processes (--jobs auto) from the context's renderer.
    manifest = bake(create_context(args.gl), params, args.out, force=args.force,
                    progress=progress, jobs=args.jobs, scheduler=args.scheduler,
                    task_frames=args.task_frames, worker_bytes=worker_bytes,
                    report=lambda where: progress.message(f"{first} {where}{note}"))
    progress.message(f"bake: wrote {len(manifest.maps)} maps and their manifest into {args.out}")
    return 0
