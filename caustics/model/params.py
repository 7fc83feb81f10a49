"""What decides a bake's pixels: :class:`BakeParams` (the water, the sun, the
optics and the maps' resolution, lengths in metres, angles in degrees), its one
rule for the light path (:meth:`BakeParams.optics`: the viewing IOR and the
absorption that renders and exports share), and the water tiles such a bake
refracts (:func:`water_spectra`).  No GL: readers of a bake folder need this and
nothing of the renderer.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import asdict, dataclass, field

import numpy as np

from caustics.core import limits
from caustics.core.errors import CausticsError
from caustics.core.progress import ProgressFn
from caustics.light import optics
from caustics.light.optics import Optics
from caustics.tiling.variants import variant_set
from caustics.water import surface
from caustics.water.kernel import FieldSpectrum
from caustics.water.surface import SurfaceSynthesizer

MAX_MAP_RES = 8192
# 1/m (R, G, B): clear pool water, where the bake's absorption is zero (pure water
# absorbs about 0.35, 0.06, 0.01 /m at 650, 550, 450 nm).
DEFAULT_ABSORPTION = (0.35, 0.06, 0.015)


@dataclass(frozen=True)
class BakeParams:
    """Everything that determines a bake's pixels (lengths in metres)."""

    surface: surface.SurfaceParams = field(default_factory=surface.SurfaceParams)
    map_res: int = 256                # map pixels across one tile
    rgb: bool = False                 # three channels with water's dispersion
    ior: float = optics.WATER_IOR     # used when not rgb
    absorption: tuple[float, ...] = (0.0,)  # 1/m, one value or one per channel
    sun_elevation: float = 90.0       # degrees above the horizon
    sun_azimuth: float = 0.0          # degrees, compass direction of the sun
    fresnel: bool = True
    half: bool = False                # store half floats

    def __post_init__(self) -> None:
        if not isinstance(self.surface, surface.SurfaceParams):
            raise CausticsError("surface must be a SurfaceParams")
        for name in ("rgb", "fresnel", "half"):
            if not isinstance(getattr(self, name), bool):
                raise CausticsError(f"{name} {getattr(self, name)!r} must be True or False")
        for name in ("ior", "sun_elevation", "sun_azimuth"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value):
                raise CausticsError(f"--{name.replace('_', '-')} {value!r} is not a finite "
                                    "number: give a real value")
        if isinstance(self.map_res, bool) or not isinstance(self.map_res, int) \
                or not 8 <= self.map_res <= MAX_MAP_RES:
            raise CausticsError(f"map resolution {self.map_res!r} is out of range: use "
                                f"8 to {MAX_MAP_RES} pixels per tile")
        low, high = optics.IOR_RANGE
        if not low <= self.ior <= high:
            raise CausticsError(f"ior {self.ior:.10g} is out of range: use {low:g} to {high:g} "
                                "(water is 1.333; liquids lie between 1.27 and 1.8 and "
                                "diamond is 2.42, and a weaker index barely focuses light)")
        if not isinstance(self.absorption, tuple) \
                or len(self.absorption) not in (1, self.channels) or not all(
                    isinstance(a, (int, float)) and not isinstance(a, bool)
                    and math.isfinite(a) and a >= 0 for a in self.absorption):
            raise CausticsError(f"absorption {self.absorption} must be {self.channels} "
                                "finite value(s) >= 0 in 1/m, e.g. --absorption 0.05,0.02,0.01")
        if max(self.absorption) > optics.MAX_ABSORPTION:
            raise CausticsError(f"absorption {max(self.absorption):g}/m is out of range: "
                                f"use 0 to {optics.MAX_ABSORPTION:g} per metre (pure water "
                                "absorbs 0.0002-0.5/m; at 100/m a centimetre of water is "
                                "opaque)")
        optics.sun_direction(self.sun_elevation, self.sun_azimuth)  # checks the elevation
        if abs(self.sun_azimuth) > 3600.0:  # ten turns: a typo, not a direction
            raise CausticsError(f"sun azimuth {self.sun_azimuth!r} degrees is more than ten "
                                "turns: give a compass direction, 0 to 360 degrees")
        if abs(self.sun_azimuth) > 360.0:  # a compass direction: reduce to one turn
            object.__setattr__(self, "sun_azimuth", self.sun_azimuth % 360.0)
        limits.check_memory(f"a bake with {self.map_res}^2-pixel maps of "
                            f"{self.surface.tile_res}^2-cell tiles", self.memory_estimate(),
                            "lower --map-res or --tile-res")

    def memory_estimate(self, map_side: int | None = None) -> int:
        """Peak bytes of one bake process: the surface synthesis
        (:meth:`SurfaceParams.memory_estimate`), the renderer's vertex buffers and
        a frame's float64 evaluation, and a map of ``map_side`` pixels a side
        (default: ``map_res``, no margin) as GL target, read-back and EXR rows."""
        vertices = (self.surface.tile_res + 1) ** 2
        side = self.map_res if map_side is None else map_side
        target = 4 if self.rgb else 1  # RGBA32F or R32F
        return (self.surface.memory_estimate() + 250 * vertices
                + side * side * (8 * target + 16 * self.channels))

    @property
    def focus_gain(self) -> float:
        """How much more strongly this sun's light focuses than a vertical sun's."""
        sun = optics.sun_direction(self.sun_elevation, self.sun_azimuth)
        return optics.focusing_gain(sun, self.ior)

    @property
    def rendered_surface(self) -> surface.SurfaceParams:
        """The water the bake refracts: ``surface`` with amplitude "auto" resolved for
        this sun (the same waves focus sooner under an oblique sun)."""
        return self.surface.focused(self.focus_gain)

    @property
    def tiles(self) -> tuple[int, ...]:
        """The variant ids a pool may need: every variant of the corner scheme."""
        return tuple(range(len(variant_set(self.surface.corners).variants)))

    @property
    def depth(self) -> float:
        """Floor depth below the still surface (m); one value for surface and light."""
        return self.surface.depth

    @property
    def channels(self) -> int:
        """1 for mono, 3 for RGB."""
        return 3 if self.rgb else 1

    @property
    def channel_names(self) -> tuple[str, ...]:
        """EXR channel names."""
        return ("R", "G", "B") if self.rgb else ("Y",)

    @property
    def pixel_size(self) -> float:
        """Map pixel side (m)."""
        return self.surface.tile_size / self.map_res

    def optics(self) -> Optics:
        """The light path for the renderer."""
        iors = optics.WATER_IOR_RGB if self.rgb else (self.ior,)
        absorption = self.absorption * (self.channels // len(self.absorption))
        return Optics(depth=self.depth, ior=tuple(iors), absorption=tuple(absorption),
                      sun=optics.sun_direction(self.sun_elevation, self.sun_azimuth),
                      fresnel=self.fresnel)

    @property
    def viewing_ior(self) -> float:
        """The index a view ray refracts with in a render or an export: the bake's,
        the green one of an RGB bake."""
        iors = self.optics().ior
        return iors[len(iors) // 2]

    @property
    def viewing_absorption(self) -> tuple[float, float, float]:
        """The water's Beer-Lambert coefficients (1/m, R G B) a view ray is absorbed
        by in a render or an export: the bake's, or :data:`DEFAULT_ABSORPTION` when
        the bake had none (:attr:`absorption_source` says which)."""
        if self.absorption_source == "default":
            return DEFAULT_ABSORPTION
        return tuple(float(a) for a in np.broadcast_to(self.optics().absorption, 3))

    @property
    def absorption_source(self) -> str:
        """Whose absorption renders and exports use: "bake" or "default"."""
        return "bake" if max(self.absorption) > 0 else "default"

    def to_dict(self) -> dict:
        """JSON-ready parameters, enough to reproduce the bake."""
        d = asdict(self)
        d["surface"] = self.surface.to_dict()
        del d["surface"]["amplitude_m"]  # a vertical sun's; the bake's own is below
        d["absorption"] = list(self.absorption)
        d["focus_gain"] = self.focus_gain
        d["amplitude_m"] = self.rendered_surface.amplitude
        return d

    @classmethod
    def from_dict(cls, d: object) -> BakeParams:
        """Inverse of :meth:`to_dict`; CausticsError for anything it did not write."""
        if not isinstance(d, dict):
            raise CausticsError(f"bake parameters {d!r:.40} are not an object")
        try:
            given = {k: d[k] for k in ("focus_gain", "amplitude_m") if k in d}
            d = {k: v for k, v in d.items() if k not in given}
            d["surface"] = surface.SurfaceParams.from_dict(d["surface"])
            d["absorption"] = tuple(d["absorption"])
            params = cls(**d)
            # Written for readers, recomputed here: a value other than the parameters'
            # own is an edit (or another caustics's model), not a bake to trust.
            for name, value in (("focus_gain", params.focus_gain),
                                ("amplitude_m", params.rendered_surface.amplitude)):
                surface.check_derived(name, given.get(name, value), value)
            return params
        except (AttributeError, KeyError, TypeError, ValueError) as exc:
            raise CausticsError(f"bad bake parameters ({type(exc).__name__}: {exc})") from None

    def digest(self) -> str:
        """A short hash of the parameters, stored in every map to recognise it."""
        text = json.dumps(self.to_dict(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def water_spectra(params: BakeParams, progress: ProgressFn | None = None
                  ) -> list[FieldSpectrum]:
    """Every variant's surface spectra, in variant order, of the water a bake of
    ``params`` refracts (the tiles export's height and normal atlases, the ocean)."""
    synth = SurfaceSynthesizer(params.rendered_surface)
    spectra = []
    for k, variant in enumerate(params.tiles):
        spectra.append(synth.spectrum(variant))
        if progress:
            progress(k + 1, len(params.tiles), "surface spectra")
    return spectra
