"""The open sea's light (:mod:`caustics.scenes.ocean`): the sun's glint from the
statistics of the water's slopes and the exposure that lets it roll off, and the
shallow sea's sand floor lit by the caustics lookup (``render ocean --shallow``).

The glint (glsl/scenes/ocean_sea.glsl) is the sun reflected by facets whose slopes
are Gaussian about the mean normal, of the variance the pixel averages (the tiles'
own, :func:`slope_variance`, on the sea beyond them): Bruneton, Neyret and
Holzschuch 2010's p(zeta_h) / (4 cos theta_v cos^4 theta_h), which spreads the sun's
irradiance over the lobe, a dimmer glint for rougher water.

The shallow floor (:class:`ShallowFloor`, GL): the ocean's cells are the seed's
tiling, so the floor under cell (col, row) takes the light of that cell's tile
variant, the bake's maps of the frame packed into one atlas
(:func:`caustics.mapping.atlas.packed_tiles`) and read by
``caustics_irradiance_filtered`` (glsl/library/caustics_mapping.glsl) with each
pixel's footprint on the floor.
"""

from __future__ import annotations

import math

import numpy as np

from caustics.core.errors import CausticsError
from caustics.formats.bake import Bake
from caustics.formats.render import OceanShallow
from caustics.gl.context import GL
from caustics.io import tone
from caustics.light import optics
from caustics.light.sky import SUN_SOLID_ANGLE
from caustics.mapping import atlas
from caustics.mapping.lookup import MAX_REACH, MappingPass, table

# Exposed units the sea's glint peaks at (exposure_for): the tone curve's shoulder,
# which PBR Neutral shows at 0.995 (sRGB 254 of 255), so the glint rolls off unclipped.
GLINT_EXPOSED = 12.0
# Wet sand's albedo, linear RGB (dry quartz sand reflects about 0.4, wet about 0.25;
# its iron oxides make it yellow).
SAND_ALBEDO = (0.30, 0.25, 0.17)


def slope_variance(layers: np.ndarray) -> tuple[float, float]:
    """The variance of the water's slopes -dh/dx and -dh/dy (east, north; m/m) over
    every vertex of every variant of ``layers`` (:func:`caustics.scenes.ocean.water_layers`):
    the glint's width on the sea beyond the tiles, and how a pixel's variance shares
    between the axes."""
    normals = layers[..., :3].reshape(-1, 3).astype(np.float64)
    slopes = normals[:, :2] / normals[:, 2:]
    return float(slopes[:, 0].var()), float(slopes[:, 1].var())


def glint_peak(sun_elevation_deg: float, slopes: tuple[float, float], ior: float) -> float:
    """The sun's glint on a sea whose slopes have the variances ``slopes`` (x, y): its
    radiance (sky.glsl's unit) at the mirror point, where the view ray meets the
    water as steeply as the sun's: F p(0) / (4 cos theta), p(0) =
    1 / (2 pi sqrt(vx vy)) the slopes' Gaussian at its mean (the sun's disc widening
    it, as ocean_sea.glsl's sun_glint does), F Fresnel's reflectance and theta the
    sun's zenith angle."""
    cos_theta = math.sin(math.radians(sun_elevation_deg))
    reflectance = 1.0 - float(optics.fresnel_transmittance(cos_theta, ior))
    disc = SUN_SOLID_ANGLE / (8.0 * math.pi)
    density = 1.0 / (2.0 * math.pi * math.sqrt((slopes[0] + disc) * (slopes[1] + disc)))
    return reflectance * density / (4.0 * cos_theta)


def exposure_for(sun_elevation_deg: float, slopes: tuple[float, float], ior: float) -> float:
    """The ocean's exposure: the scenes' :data:`caustics.io.tone.SCENE_EXPOSURE`, but
    no more than puts the glint's peak (:func:`glint_peak`) at :data:`GLINT_EXPOSED`.
    Under a low sun the glitter path is tens of times brighter than a white surface
    facing the sun, so the scenes' rule alone would clip it (2 % of the README's
    picture); under a high one the rule is the scenes'."""
    return min(tone.SCENE_EXPOSURE, GLINT_EXPOSED / glint_peak(sun_elevation_deg, slopes, ior))


def sun_path(bake: Bake) -> tuple[float, float, float]:
    """The share of the sun's light left on its way down to the floor that the bake's
    maps do not already hold: Beer-Lambert over the refracted sun's path when the bake
    had no absorption (renders use the default water's then), else none lost."""
    params = bake.params
    if params.absorption_source == "bake":
        return (1.0, 1.0, 1.0)
    sun = optics.sun_direction(params.sun_elevation, params.sun_azimuth)
    cos_t = math.sqrt(1.0 - (1.0 - sun[2] ** 2) / params.viewing_ior ** 2)
    return tuple(math.exp(-a * params.depth / cos_t)  # type: ignore[return-value]
                 for a in params.viewing_absorption)


def check_shallow_sun(bake: Bake, sun: tuple[float, float]) -> None:
    """CausticsError (one line) unless ``sun`` (elevation, azimuth; degrees) is
    ``bake``'s: a shallow sea's floor is lit by the caustics baked for that sun."""
    params = bake.params
    baked = (float(params.sun_elevation), float(params.sun_azimuth))
    if tuple(map(float, sun)) != baked:
        raise CausticsError(f"a shallow sea is lit by the caustics baked for the bake's sun "
                            f"{baked[0]:g},{baked[1]:g}, not --sun {sun[0]:g},"
                            f"{sun[1]:g}: leave --sun out (--shallow takes the "
                            "bake's) or bake with that sun")


def floor_uniforms(bake: Bake) -> dict[str, object]:
    """The shallow sea's floor (glsl/scenes/ocean_sea.glsl with OCEAN_SHALLOW): its
    depth, albedo and the water's absorption (the bake's viewing absorption)."""
    return {"u_depth": float(bake.params.depth), "u_sand": SAND_ALBEDO,
            "u_absorption": tuple(map(float, bake.params.viewing_absorption)),
            "u_sun_path": sun_path(bake)}


def shallow_view(bake: Bake) -> OceanShallow:
    """The manifest's record of a shallow sea's floor."""
    params = bake.params
    return OceanShallow(
        depth_m=float(params.depth), sand=SAND_ALBEDO,
        absorption=tuple(map(float, params.viewing_absorption)),  # type: ignore[arg-type]
        absorption_source=params.absorption_source,  # type: ignore[arg-type]
        light="the bake's caustics of each cell's tile variant (caustics_irradiance_filtered "
              "over the pixel's footprint) and the sky through the surface; beyond the "
              "tiles their mean")


class ShallowFloor:
    """GL: the caustics lookup's textures for the sea floor under the window of
    ``cells`` (variant ids, (rows, columns)): the bake's maps of the variants used,
    one frame at a time (:meth:`frame`), and the cells' variants, ``MAX_REACH``
    unlit cells around them.  :meth:`use` binds them from texture unit ``first``
    on and returns the uniforms of a program that includes the library with
    CAUSTICS_VARIANT_CACHE.  Call :meth:`release`."""

    def __init__(self, gl: GL, bake: Bake, cells: np.ndarray) -> None:
        self.bake = bake
        self.grid, self.packed, self.body = atlas.packed_tiles(
            bake, sorted(int(v) for v in np.unique(cells)))
        rows, columns = cells.shape
        self.window = np.asarray(cells)
        self.cells = (0, 0, columns, rows)   # lit: (x, y, z, w) = columns [x, z), rows [y, w)
        self.mapping = MappingPass(gl, table(self.body, corners=False), 0, self.grid.size,
                                   layers=1, loop_seconds=1.0)
        try:
            self.variants = self.mapping.cache.write(np.pad(np.asarray(cells, np.int32),
                                                            MAX_REACH))
        except BaseException:
            self.mapping.release()
            raise
        self.mean = (0.0, 0.0, 0.0)

    def frame(self, frame: int) -> None:
        """Make ``frame``'s maps the floor's light (and :attr:`mean`, the window's
        mean irradiance in the sun's: each cell's map's light, spread over its cell)."""
        maps = [self.bake.read(v, frame) for v in self.packed]
        # caustics_means: each variant's map's light spread over its cell (mono: in R).
        light = np.zeros((self.mapping.variants, 3), np.float32)
        for v, irradiance in zip(self.packed, maps, strict=True):
            total = irradiance.reshape(irradiance.shape[0] * irradiance.shape[1], -1).sum(
                0, dtype=np.float64)
            light[v, :total.size] = total / self.body.tile_pixels ** 2
        self.mapping.write_layer(0, self.grid.place(maps, np.float32), light)
        self.mapping.build_mipmaps()
        used = light[self.window].mean(axis=(0, 1))
        self.mean = tuple(float(used[0 if self.mapping.channels == 1 else c]) for c in range(3))

    def use(self, first: int) -> dict[str, object]:
        """Bind the lookup's textures to units ``first`` to ``first + 4``; their uniforms."""
        for k, texture in enumerate((self.mapping.atlas, self.mapping.table, self.mapping.means,
                                     self.variants, self.mapping.scales)):
            texture.use(location=first + k)
        return {"caustics_atlas": first, "caustics_table": first + 1,
                "caustics_means": first + 2, "caustics_variant_cache": first + 3,
                "caustics_scales": first + 4, "caustics_frames": 1,
                "caustics_loop_seconds": 1.0, "caustics_cells": self.cells,
                "caustics_variant_origin": (-MAX_REACH, -MAX_REACH)}

    def gpu_bytes(self) -> int:
        """Bytes of the lookup's GL textures (the atlas with its mipmaps)."""
        width, height = self.mapping.atlas.size[:2]
        texel = 4 * (1 if self.mapping.channels == 1 else 3)
        small = sum(t.width * t.height * t.components * 4 for t in (
            self.mapping.table, self.mapping.means, self.mapping.scales, self.variants))
        return width * height * texel * 4 // 3 + small

    def release(self) -> None:
        """Free the GL objects."""
        self.mapping.release()
