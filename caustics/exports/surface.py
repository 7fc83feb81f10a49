"""``caustics surface``: the water-surface tiles as height and normal EXRs per
variant and frame, with their manifest (the folder format is
:mod:`caustics.formats.surface`').
"""

from __future__ import annotations

from pathlib import Path

from caustics import formats
from caustics.core.progress import ProgressFn
from caustics.formats import surface as surface_format
from caustics.formats.surface import SURFACE
from caustics.water.surface import SurfaceParams, SurfaceSynthesizer


def export_surface(params: SurfaceParams, out_dir: str | Path,
                   progress: ProgressFn | None = None, focus_gain: float = 1.0,
                   force: bool = False) -> surface_format.SurfaceManifest:
    """Write per tile and frame a height EXR (channel "height", m) and a normal
    EXR (channels X, Y, Z), plus ``manifest.json``; returns the manifest.

    Amplitude "auto" is resolved for ``focus_gain`` (a bake's, to get its water).
    Tiles are synthesized one at a time and written frame by frame, so memory
    stays at one tile's spectra and one frame.  The folder format is
    :mod:`caustics.formats.surface`'s; ``force`` moves what a user added to an
    earlier ``out_dir`` aside.
    """
    formats.check_out(out_dir, SURFACE, force=force)
    water = params.focused(focus_gain)   # amplitude "auto" resolved once, for this gain
    synth = SurfaceSynthesizer(water)
    count, frames, n = synth.partition.n_tiles, params.frames, params.tile_res
    rect = (0.0, 0.0, float(params.tile_size), float(params.tile_size))
    files = []
    with formats.building(out_dir, SURFACE, force=force) as out:
        for t in range(count):
            spectrum = synth.spectrum(t)
            for f in range(frames):
                names = {q: surface_format.map_name(q, t, f) for q in ("height", "normal")}
                surface_format.write_frame(out, names, spectrum.frame(f))
                for quantity, name in names.items():
                    files.append(surface_format.SurfaceFile(
                        file=name, quantity=quantity, variant=t,
                        tile=int(synth.variants.tile_table[t]), frame=f,
                        time_s=f * params.water.loop_seconds / frames, rect=rect,
                        resolution=(n + 1, n + 1)))
                if progress:
                    progress(t * frames + f + 1, count * frames, "surface maps")
        manifest = surface_format.surface_manifest(
            params.to_dict(), (focus_gain, float(water.water.amplitude)), synth.variants,
            frames, files)
        formats.write_typed(out, SURFACE, manifest)
    return manifest
