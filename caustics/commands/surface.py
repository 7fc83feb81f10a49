"""``caustics surface --out DIR``: the water-surface tiles as height and normal EXRs.

:func:`add_surface_arguments` and :func:`surface_params_from_args` are the one
place the surface and water options are defined; ``bake`` reuses them.
"""

from __future__ import annotations

import argparse

from caustics.commands._args import (
    accept_negative_values,
    add_force,
    add_sun_arguments,
    finite_float,
    path,
    positive_float,
    positive_int,
    seed,
)
from caustics.core.progress import Progress
from caustics.exports.surface import export_surface
from caustics.model.params import BakeParams
from caustics.tiling.variants import SCHEMES
from caustics.water.surface import SurfaceParams
from caustics.water.waves import MODELS, SPECTRA, WaterParams


def amplitude(text: str) -> float | str:
    """``auto`` or an RMS height in metres > 0."""
    return "auto" if text.strip().lower() == "auto" else positive_float(text)


def add_surface_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the options that define the water surface (defaults = SurfaceParams')."""
    s, w = SurfaceParams(), WaterParams()
    g = parser.add_argument_group("water surface")
    g.add_argument("--frames", type=positive_int, default=s.frames, help="frames per loop")
    g.add_argument("--tile-res", type=positive_int, default=s.tile_res,
                   help="lattice steps per tile edge N (maps are N+1 samples wide)")
    g.add_argument("--kernel", type=positive_int, default=None, metavar="K",
                   help="kernel half-width in lattice steps (default N/4; K < N/2)")
    g.add_argument("--tile-size", type=positive_float, default=s.tile_size,
                   help="tile edge in metres")
    g.add_argument("--seed", type=seed, default=s.seed, help="noise seed")
    g.add_argument("--model", choices=MODELS, default=w.model,
                   help="dispersive: waves travel at their own speed; stam: separable "
                   "time-filtered noise (the paper's method)")
    g.add_argument("--spectrum", choices=tuple(SPECTRA), default=w.spectrum,
                   help="ocean spectrum: phillips (fully developed), jonswap (fetch-limited)")
    g.add_argument("--fetch", type=positive_float, default=w.fetch,
                   help="metres of open water the wind has blown over (--spectrum jonswap)")
    g.add_argument("--peak-enhancement", type=finite_float, default=w.peak_enhancement,
                   metavar="GAMMA", help="JONSWAP peak enhancement gamma >= 1, 1 = "
                   "Pierson-Moskowitz (--spectrum jonswap)")
    g.add_argument("--wind-speed", type=positive_float, default=w.wind_speed, help="m/s")
    g.add_argument("--wind-dir", type=finite_float, default=w.wind_dir,
                   help="radians the wind blows towards, counter-clockwise from east")
    g.add_argument("--amplitude", type=amplitude, default=w.amplitude,
                   help="RMS height in metres, or auto: median first focus at --depth")
    g.add_argument("--depth", type=positive_float, default=s.depth,
                   help="floor depth below the still water in metres (the bake's "
                   "floor, and where --amplitude auto puts the first focus)")
    g.add_argument("--min-wavelength", type=positive_float, default=w.min_wavelength,
                   help="shortest wave in metres")
    g.add_argument("--max-wavelength", type=positive_float, default=w.max_wavelength,
                   help="longest wave in metres")
    g.add_argument("--corners", choices=SCHEMES, default=s.corners,
                   help="noise at the tiling's vertices: star = a corner block per star of "
                   "edge colours (tile variants, no repeated features at corners), "
                   "config = per 2x2 configuration (more variants), shared = the paper's "
                   "one block for all (a visible lattice, for comparison)")
    g.add_argument("--loop-seconds", type=positive_float, default=w.loop_seconds,
                   help="duration of one loop in seconds")


def surface_params_from_args(args: argparse.Namespace) -> SurfaceParams:
    """The SurfaceParams the options describe (CausticsError if inconsistent)."""
    water = WaterParams(model=args.model, spectrum=args.spectrum, wind_speed=args.wind_speed,
                        wind_dir=args.wind_dir, amplitude=args.amplitude,
                        min_wavelength=args.min_wavelength,
                        max_wavelength=args.max_wavelength, loop_seconds=args.loop_seconds,
                        fetch=args.fetch, peak_enhancement=args.peak_enhancement)
    return SurfaceParams(tile_size=args.tile_size, tile_res=args.tile_res,
                         corners=args.corners,
                         kernel_half_width=args.kernel, frames=args.frames, seed=args.seed,
                         depth=args.depth, water=water)


def band_note(params: SurfaceParams) -> str:
    """A warning when the loop's frames drop part of the wave band or leave it too
    few harmonics to travel, else ''."""
    band, water = params.band, params.water
    note = ""
    if len(band.harmonics) < FEW_HARMONICS:
        note = (f"; note: waves on {len(band.harmonics)} harmonic"
                f"{'s' if len(band.harmonics) > 1 else ''} pulse more than they travel "
                f"(more --frames keep more of the band)")
    elif band.shortest >= 1.1 * water.min_wavelength:
        note = (f"; note: {params.frames} frames per {water.loop_seconds:g} s loop keep "
                f"waves from {band.shortest:.3g} m only (more --frames keep the band down "
                f"to {water.min_wavelength:g} m)")
    return note


# Fewer harmonics than this and the water looks like a few standing patterns blinking
# in turn rather than a sea: a warning, since the frames still all differ.
FEW_HARMONICS = 3


def register(sub: argparse._SubParsersAction, parents: list[argparse.ArgumentParser]) -> None:
    """Add the ``surface`` subcommand."""
    p = sub.add_parser("surface", parents=parents[:1], help="export the water-surface tiles",
                       description="Synthesize the 16 seamless, looping Ammann water tiles "
                       "and the periodic comparison tile (Stam's noise partition) and "
                       "write per tile and frame a height "
                       "EXR and a normal EXR plus manifest.json.")
    accept_negative_values(p)  # '--wind-dir -inf' is a value, reported as one
    p.add_argument("--out", type=path, required=True, metavar="DIR", help="output folder")
    add_force(p)
    add_surface_arguments(p)
    add_sun_arguments(p.add_argument_group(
        "light (amplitude auto focuses for it: give a bake's --sun and --ior to get its water)"))
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Synthesize and write the maps; say where they are."""
    params = surface_params_from_args(args)
    # The bake's own rule for amplitude "auto" under this sun, with its checks (the
    # smallest maps: their size plays no part in the water, only in a bake's memory).
    gain = BakeParams(surface=params, map_res=8, ior=args.ior, sun_elevation=args.sun[0],
                      sun_azimuth=args.sun[1]).focus_gain
    progress = Progress(quiet=args.quiet)
    progress.message(f"surface: {params.band.describe(params.water.loop_seconds)}, RMS height "
                     f"{params.focused_amplitude(gain) * 1000:.3g} mm, "
                     f"{params.tile_res + 1}^2 samples x {params.frames} frames per tile"
                     + band_note(params))
    manifest = export_surface(params, args.out, progress, focus_gain=gain, force=args.force)
    progress.message(f"surface: wrote {len(manifest.files)} maps and their manifest into "
                     f"{args.out}")
    return 0
