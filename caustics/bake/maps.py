"""Caustic maps from parameters, without writing them: a tile's map grid (the
margin its light reaches beyond the tile over the loop, from a bound on its
slopes), :class:`MapMaker` (a tile's maps rendered on the GPU), and the finished
maps of an earlier run found again and verified (:func:`existing_maps`).
"""

from __future__ import annotations

import math
import os
import shutil
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np

from caustics.core import limits
from caustics.core.errors import CausticsError
from caustics.formats.bake import (
    MAP_GLOB,
    MapRecord,
    checksum,
    map_name,
    read_map_header,
    read_own_map,
    stored_pixels,
)
from caustics.gl.context import GL
from caustics.light import optics
from caustics.light.optics import map_flux
from caustics.model.params import BakeParams
from caustics.transport.refraction import CausticRenderer, MapGrid
from caustics.water import surface
from caustics.water.kernel import FieldSpectrum


def tile_grid(params: BakeParams, tile_surface: FieldSpectrum
              ) -> tuple[MapGrid, int, tuple[int, int]]:
    """The map grid of one tile: its light's reach over all frames and channels.

    The map is the tile shifted by the mean refraction shift of an oblique sun
    (whole pixels, so maps stay on the pool's pixel grid) and widened by the
    largest lateral displacement of any ray from that shift, plus one pixel.
    Both are bounded once per tile from its spectra (:func:`_lowest_and_reach`),
    so no frame is evaluated on the CPU.
    """
    light = params.optics()
    size, p = params.surface.tile_size, params.pixel_size
    shift = optics.mean_shift(light.sun, light.ior[0], params.depth)
    lowest, reach = _lowest_and_reach(params, tile_surface, shift)
    if lowest <= -params.depth:
        # A fixed amplitude keeps the troughs where they are; amplitude "auto" scales the
        # waves as 1 / depth, so the troughs clear the floor from sqrt(depth * trough) on.
        auto = params.surface.water.amplitude == "auto"
        need = math.sqrt(-lowest * params.depth) if auto else -lowest
        raise CausticsError(f"depth {params.depth:g} m does not reach below the wave troughs "
                            f"(they may reach {lowest:.4g} m): every ray would miss the "
                            f"floor; use --depth greater than {need:.3g}"
                            + (" (amplitude auto lowers the waves as the floor deepens)"
                               if auto else " or a smaller --amplitude"))
    if not math.isfinite(reach):
        raise CausticsError(f"the light of these waves does not reach the floor at depth "
                            f"{params.depth:g} m as finite points: lower --amplitude")
    margin = math.ceil(reach / p) + 1
    side = params.map_res + 2 * margin
    fix = (f"its light spreads {margin} pixels beyond the tile at depth {params.depth:g} m; "
           "lower --map-res, --depth or the wave slopes (--amplitude)")
    if side > limits.GL_MAX_SIDE:
        raise CausticsError(f"a map of {side}x{side} pixels exceeds the limit of "
                            f"{limits.GL_MAX_SIDE} pixels a side: {fix}")
    limits.check_memory(f"a map of {side}x{side} pixels", params.memory_estimate(side), fix)
    sx, sy = (int(round(s / p)) for s in shift)
    offset = (sx - margin, -sy - margin)
    grid = MapGrid(x0=offset[0] * p, y1=size - offset[1] * p, pixel_size=p,
                   rows=side, cols=side)
    return grid, margin, offset


SLOPE_DIRECTIONS = 16  # directions over a half turn that bound a tile's slope


def _lowest_and_reach(params: BakeParams, tile_surface: FieldSpectrum, shift: np.ndarray
                      ) -> tuple[float, float]:
    """Bounds, at every time of the loop, on the lowest surface point (m) and on the
    largest distance (m, per axis) of a floor hit from its vertex moved by ``shift``,
    for the extreme iors.

    From the spectra's magnitudes (:meth:`FieldSpectrum.bound`), once per tile:
    |h| <= max B_height and |grad h| <= max over directions u_k of B_{u_k . grad h} /
    cos(pi / 2K) (every direction lies within pi / 2K of some +-u_k).  They hold
    for the GPU's float32 frames too: its error (:mod:`caustics.transport.evaluate`) is
    ~1e-6 of these bounds, far inside the margin's extra pixel.
    """
    light = params.optics()
    lowest = -float(tile_surface.bound({"height": 1.0}).max())
    angles = np.arange(SLOPE_DIRECTIONS) * np.pi / SLOPE_DIRECTIONS
    slope = max(float(tile_surface.bound({"grad_x": math.cos(a), "grad_y": math.sin(a)}).max())
                for a in angles) / math.cos(np.pi / (2 * SLOPE_DIRECTIONS))
    reach = 0.0
    for ior in sorted({min(light.ior), max(light.ior)}):
        # The hit's offset from this ior's own mean shift, plus that shift's from the map's.
        apart = float(np.abs(optics.mean_shift(light.sun, ior, params.depth) - shift).max())
        reach = max(reach, apart + optics.offset_bound(light.sun, ior, params.depth,
                                                       -lowest, slope))
    return lowest, reach


def _verified(folder: Path, name: str, channels: tuple[str, ...]
              ) -> tuple[str | None, MapRecord | None]:
    """(parameter hash, record) of map ``name`` in ``folder`` if its pixels match its
    checksum; (None, None) if it is missing or damaged."""
    if not (folder / name).is_file():
        return None, None
    try:
        return read_own_map(folder, name, channels)
    except CausticsError:  # damaged (our writes are atomic, so not by us)
        return None, None


def _existing(sources: tuple[Path, ...], name: str, digest: str,
              channels: tuple[str, ...]) -> MapRecord | None:
    """A finished map of this bake, verified pixel for pixel, or None if it must be
    (re)made.  ``sources`` are the staging folder (what an interrupted run left)
    and, if there is one, the complete bake being replaced; a map found there is
    linked into the staging folder (files are replaced, never changed, so sharing
    is safe)."""
    staging = sources[0]
    for folder in sources:
        found, record = _verified(folder, name, channels)
        if found is not None and found != digest and folder == staging:
            raise CausticsError(f"{staging} holds an interrupted bake with other parameters: "
                                "pass --force to discard it, or choose another --out")
        if found == digest:
            if folder != staging:
                _share(folder / name, staging / name)
            return record
    return None


def discard_other_maps(staging: Path, digest: str) -> None:
    """Remove the maps of other parameters that an interrupted bake left in the staging
    folder (``bake --force``): those of ``digest`` stay, to be verified and kept."""
    for path in sorted(staging.glob(MAP_GLOB)):
        try:
            _, found, _ = read_map_header(path)
        except CausticsError:
            continue  # damaged: remade and replaced like any map that fails its check
        if found != digest:
            path.unlink()


class MapMaker:
    """Renders the maps of one bake's parameters: the GL renderer and the surface
    synthesiser, nothing written (a bake process and a cluster worker use it)."""

    def __init__(self, gl: GL, params: BakeParams) -> None:
        self.params = params
        self.digest = params.digest()
        self.synth = surface.SurfaceSynthesizer(params.rendered_surface)
        self.renderer = CausticRenderer(gl, params.surface.tile_res)

    def maps(self, tile: int, frames: Sequence[int]
             ) -> Iterator[tuple[MapRecord, np.ndarray]]:
        """(record, :func:`stored_pixels`) of each of ``frames`` of ``tile``, in order; the
        tile's spectra are synthesised once, and not at all for no frames."""
        if not frames:
            return
        # The tile's spectra, not its frames: uploaded once, each frame summed on the GPU.
        tile_surface = self.synth.spectrum(tile)
        grid, margin, offset = tile_grid(self.params, tile_surface)
        self.renderer.load_spectrum(tile_surface)
        for f in frames:
            yield self._render(tile, f, grid, margin, offset)

    def _render(self, tile: int, frame: int, grid: MapGrid, margin: int,
                offset: tuple[int, int]) -> tuple[MapRecord, np.ndarray]:
        p = self.params
        self.renderer.set_tile((0.0, 0.0, p.surface.tile_size, p.surface.tile_size))
        image = self.renderer.render_frame(frame, grid, p.optics())
        flux = map_flux(image, grid.pixel_size)
        pixels = stored_pixels(image, p.half)
        rec = MapRecord(tile, frame, map_name(tile, frame), grid.rect,
                        (grid.cols, grid.rows), margin, offset, flux, checksum(pixels))
        return rec, pixels

    def release(self) -> None:
        """Free the GL objects."""
        self.renderer.release()


def existing_maps(sources: tuple[Path, ...], params: BakeParams, tile: int
                  ) -> list[MapRecord | None]:
    """Every frame's finished map of ``tile`` (:func:`_existing`), None where it must be made."""
    digest = params.digest()
    return [_existing(sources, map_name(tile, f), digest, params.channel_names)
            for f in range(params.surface.frames)]


def _share(source: Path, target: Path) -> None:
    target.unlink(missing_ok=True)
    try:
        os.link(source, target)
    except OSError:  # a file system without hard links
        shutil.copyfile(source, target)
