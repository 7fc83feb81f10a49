"""``caustics bake --depth 2.0``: caustic maps for every tile and frame."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..bake import BakeParams, bake
from ..context import create_context
from ..progress import Progress
from ._args import add_sun_arguments, floats, positive_int
from .surface import add_surface_arguments, band_note, surface_params_from_args


def register(sub: argparse._SubParsersAction, parents: list[argparse.ArgumentParser]) -> None:
    """Add the ``bake`` subcommand."""
    d = BakeParams()
    p = sub.add_parser("bake", parents=parents, help="bake caustic maps for every tile and frame",
                       description="Refract every surface tile onto the floor at --depth and "
                       "accumulate its light in float32 maps (one EXR per tile and frame), "
                       "plus manifest.json and a contact sheet of frame 0.")
    p.add_argument("--out", type=Path, default=Path("bake"), metavar="DIR",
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
    p.add_argument("--jobs", type=positive_int, default=1,
                   help="worker processes, each with its own GL context (same results)")
    p.add_argument("--force", action="store_true",
                   help="replace a different bake already in --out")
    add_surface_arguments(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Bake and report where the results are."""
    params = BakeParams(surface=surface_params_from_args(args), map_res=args.map_res,
                        rgb=args.rgb, ior=args.ior, absorption=args.absorption,
                        sun_elevation=args.sun[0], sun_azimuth=args.sun[1],
                        fresnel=args.fresnel, half=args.half)
    progress = Progress(quiet=args.quiet)
    progress.message(f"bake: {args.out}: {params.surface.frames} frames, RMS height "
                     f"{params.rendered_surface.amplitude * 1000:.3g} mm, depth {params.depth} m"
                     + band_note(params.surface))
    manifest = bake(create_context(args.gl), params, args.out, force=args.force,
                    progress=progress, jobs=args.jobs)
    progress.message(f"bake: wrote {len(manifest.maps)} maps and their manifest into {args.out}")
    return 0
