"""Seamless, looping water-surface tiles: height and slope per Wang tile and frame.

Joins :mod:`caustics.water.noise` (Stam's partition) and :mod:`caustics.water` (the
space-time kernel).  A tile is an (N+1) x (N+1) vertex grid over its own
rectangle [0, 0, L, L] (row 0 north, col 0 west); frame f is at time
f * loop_seconds / frames and frame ``frames`` equals frame 0.  A tile is held
as a :class:`~caustics.water.kernel.FieldSpectrum` (its outputs at the kernel's few
temporal harmonics, independent of the frame count) and its frames are
evaluated one at a time.  Arrays are float64 while computed and float32 once
stored.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, replace

import numpy as np

from caustics.core.errors import CausticsError
from caustics.core.limits import check_memory, check_seed
from caustics.core.progress import ProgressFn
from caustics.light.optics import amplitude_for_focus
from caustics.tiling.variants import check_scheme, variant_set
from caustics.water.kernel import (
    MAX_RMS_SLOPE,
    FieldSpectrum,
    KernelOperator,
    band_energy,
    build_kernel,
    hessian_covariance,
    rms_slope_per_metre,
)
from caustics.water.noise import NoisePartition, TileBuilder, assemble
from caustics.water.waves import (
    FIRST_ORDER,
    KernelGeometry,
    LoopBand,
    WaterParams,
    check_loop_moves,
    harmonics_bound,
    kernel_bytes,
    longest_wave,
    loop_band,
    operator_bytes,
    whole_band,
)

MAX_TILE_RES = 4096   # lattice steps per tile; memory_estimate usually binds first
MAX_FRAMES = 4096     # frames per loop: a map per tile variant each (73 by default)
# Plausible ranges (low, high, why) of SurfaceParams' lengths in metres.
SURFACE_LIMITS = {
    "tile_size": (0.01, 100.0, "a tile holds its waves from 2 samples up to a few tile "
                  "sizes, centimetre ripples to metre swell"),
    "depth": (0.001, 1000.0, "caustics fade within tens of metres, and the floor's "
              "float32 coordinates keep sub-pixel precision to 1000 m"),
}


@dataclass(frozen=True)
class SurfaceParams:
    """Everything that determines the tiles.

    ``tile_size`` L (m), ``tile_res`` N (lattice steps per tile edge),
    ``kernel_half_width`` K (lattice steps; None = N // 4), ``frames`` T per
    loop, ``seed``, ``depth`` (m: the floor below the still surface), the
    ``water`` statistics and the ``corners`` scheme of the noise partition
    (:data:`caustics.tiling.variants.SCHEMES`: "star" gives each tiling vertex a
    corner block by the edge colours meeting there, "shared" is the paper's
    one block for all).  Amplitude "auto" is resolved for a vertical sun;
    :meth:`focused` resolves it for another sun's focusing gain.
    """

    tile_size: float = 1.0
    tile_res: int = 128
    kernel_half_width: int | None = None
    frames: int = 32
    seed: int = 0
    depth: float = 2.0
    water: WaterParams = field(default_factory=WaterParams)
    corners: str = "star"

    def __post_init__(self) -> None:
        check_scheme(self.corners)
        _check_int("tile_res", self.tile_res, 8, "use at least 8 samples per tile")
        if self.tile_res > MAX_TILE_RES:
            raise CausticsError(f"tile_res {self.tile_res} is out of range: use 8 to "
                                f"{MAX_TILE_RES} lattice steps per tile")
        if self.kernel_half_width is None:
            object.__setattr__(self, "kernel_half_width", self.tile_res // 4)
        k = self.kernel_half_width
        # K = 1 puts the window's zero on the neighbouring samples: heights without slopes.
        _check_int("kernel_half_width", k, 2, "use K >= 2 (a half-width of 1 gives water "
                   "without slopes)")
        if 2 * k + 1 >= self.tile_res:
            raise CausticsError(f"kernel half-width {k} is too large for tile_res "
                                f"{self.tile_res}: need K < N/2 - 1/2, i.e. K <= "
                                f"{(self.tile_res - 2) // 2}, or raise tile_res")
        _check_int("frames", self.frames, 2, "use at least 2 frames per loop")
        if self.frames > MAX_FRAMES:
            raise CausticsError(f"frames {self.frames} is out of range: use 2 to "
                                f"{MAX_FRAMES} frames per loop (a bake writes a map per "
                                "tile variant and frame)")
        check_seed("seed", self.seed)
        for name, (low, high, why) in SURFACE_LIMITS.items():
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value) or value <= 0:
                raise CausticsError(f"{name} {value!r} must be a finite number > 0 (metres)")
            if not low <= value <= high:
                raise CausticsError(f"{name} {value:g} m is out of range: use {low:g} to "
                                    f"{high:g} m ({why})")
        if not isinstance(self.water, WaterParams):
            raise CausticsError("water must be a WaterParams")
        self._check_band()
        check_memory(f"a surface of {self.tile_res}^2 cells with kernel half-width {k} "
                     f"and up to {harmonics_bound(self.water, self.geometry)} harmonics",
                     self.memory_estimate(), "lower --tile-res or --kernel (or --frames "
                     "or --loop-seconds, which set how many harmonics are kept)")
        # After the memory check: it lays the band's spectral grid, which the memory
        # estimate covers.
        check_loop_moves(self.water, self.geometry)  # no two frames alike

    def _check_band(self) -> None:
        """The wave band against the sampling: at least two samples per shortest wave,
        and no wave longer than the kernel's spectral grid holds."""
        dx, water = self.tile_size / self.tile_res, self.water
        if water.min_wavelength <= 2 * dx:
            raise CausticsError(f"min_wavelength {water.min_wavelength:g} m is below 2 "
                                f"samples (dx = {dx:.4g} m): raise it above {2 * dx:.4g} "
                                "or raise tile_res")
        longest = longest_wave(self.geometry)
        if water.max_wavelength > longest:
            raise CausticsError(f"max_wavelength {water.max_wavelength:g} m is longer than "
                                f"the {longest:.4g} m the kernel's spectral grid holds "
                                f"(tile_size {self.tile_size:g} m, kernel half-width "
                                f"{self.kernel_half_width}): use at most {longest:.4g} m")

    @property
    def band(self) -> LoopBand:
        """What the loop keeps of the wave band: its harmonics and wavelengths."""
        return loop_band(self.water, self.geometry)

    def memory_estimate(self) -> int:
        """Peak bytes of synthesising these tiles (:mod:`caustics.water`'s estimates):
        building a kernel (one derivative order at a time, so the curvature kernels of
        amplitude "auto" cost no more), one tile's operator call, and the tile spectra
        that the border profiles and a bake keep."""
        geometry, n = self.geometry, self.tile_res + 1
        held = 4 * 48 * harmonics_bound(self.water, geometry) * n * n
        return max(kernel_bytes(self.water, geometry),
                   operator_bytes(self.water, geometry, n, n)) + held

    @property
    def geometry(self) -> KernelGeometry:
        """Kernel sampling: spacing L/N, half-width K, frames T."""
        return KernelGeometry(self.tile_size / self.tile_res, int(self.kernel_half_width),
                              self.frames)

    @property
    def amplitude(self) -> float:
        """RMS height in metres; "auto" puts the median first focus of a vertical sun
        at ``depth`` for the whole band, of which the loop keeps its share."""
        return self.focused_amplitude(1.0)

    def focused_amplitude(self, focus_gain: float) -> float:
        """RMS height in metres; "auto" puts the median first focus at ``depth`` for a
        light that focuses ``focus_gain`` times as strongly as a vertical sun
        (:func:`caustics.light.optics.focusing_gain`).

        CausticsError if the waves would be steeper than water gets: an RMS slope
        above :data:`caustics.water.kernel.MAX_RMS_SLOPE`, or an RMS height above a
        twentieth of the longest wave the loop keeps (Stokes' limit, see
        :class:`~caustics.water.waves.WaterParams`; a narrow band of short waves, which
        few frames leave, must not be given the height of the band's longest).
        """
        auto = self.water.amplitude == "auto"
        if auto:
            # The whole band's sea focuses at depth; frames too few for its fastest
            # waves drop them and leave the others at their height, instead of
            # heaping the sea's height onto the slow waves that remain.
            whole = whole_band(self.water, self.geometry)
            metres = amplitude_for_focus(hessian_covariance(self.water, whole),
                                         float(self.depth) * float(focus_gain))
            if whole != self.geometry:
                metres *= math.sqrt(band_energy(self.water, self.geometry)
                                    / band_energy(self.water, whole))
        else:
            metres = float(self.water.amplitude)
        per_metre = rms_slope_per_metre(self.water, self.geometry)
        highest = min(MAX_RMS_SLOPE / per_metre if per_metre > 0 else math.inf,
                      self.band.longest / 20)
        if metres > highest:
            why = (f"RMS height {metres * 1000:.3g} mm and RMS slope {metres * per_metre:.2f}"
                   f": water breaks beyond {highest * 1000:.3g} mm and slope {MAX_RMS_SLOPE}")
            if auto:  # its height goes as 1 / depth
                raise CausticsError(
                    f"depth {self.depth:g} m is too shallow for amplitude auto: focusing "
                    f"the light there needs {why}; use --depth {self.depth * metres / highest:.3g}"
                    " or more, or give --amplitude in metres")
            raise CausticsError(f"amplitude {metres:g} m is too steep for these waves ({why}):"
                                f" use --amplitude {highest:.3g} or less")
        return metres

    def focused(self, focus_gain: float) -> SurfaceParams:
        """These parameters with amplitude "auto" fixed in metres for ``focus_gain``:
        the water a bake under that sun refracts."""
        metres = self.focused_amplitude(focus_gain)
        return replace(self, water=replace(self.water, amplitude=metres))

    def to_dict(self) -> dict[str, object]:
        """JSON-ready parameters, plus the resolved ``amplitude_m``."""
        doc = asdict(self)
        doc["amplitude_m"] = self.amplitude
        return doc

    @classmethod
    def from_dict(cls, doc: dict[str, object]) -> SurfaceParams:
        """Inverse of :meth:`to_dict` (extra keys such as ``amplitude_m`` are ignored)."""
        try:
            water = WaterParams(**doc.get("water", {}))  # type: ignore[arg-type]
            names = {f.name for f in fields(cls)} - {"water"}
            unknown = sorted(set(doc) - names - {"water", "amplitude_m"})
            if unknown:
                raise ValueError(f"unknown field {unknown[0]!r}")
            if "kernel_half_width" in doc and doc["kernel_half_width"] is None:
                raise ValueError("kernel_half_width null: to_dict writes the one it chose")
            params = cls(water=water, **{k: v for k, v in doc.items() if k in names})
            if "amplitude_m" in doc:
                check_derived("amplitude_m", doc["amplitude_m"], params.amplitude)
            return params
        except (AttributeError, TypeError, ValueError) as exc:
            raise CausticsError(f"bad surface parameters ({exc}): re-export the manifest"
                                ) from exc


def check_derived(name: str, given: object, computed: float) -> None:
    """ValueError unless ``given`` (a derived number a manifest records for its readers,
    such as ``amplitude_m``) is ``computed`` from the parameters, to 1e-9: they are
    written, never read back."""
    if isinstance(given, bool) or not isinstance(given, (int, float)) \
            or not math.isclose(given, computed, rel_tol=1e-9, abs_tol=0.0):
        raise ValueError(f"{name} {given!r} is not the {computed!r} these parameters give")


def vertex_xy(rect: tuple[float, float, float, float], n: int) -> np.ndarray:
    """World (x, y) in metres of an (n+1) x (n+1) vertex grid over ``rect`` =
    (x0, y0, x1, y1): sample [i, j] at x = x0 + j*(x1-x0)/n, y = y1 - i*(y1-y0)/n."""
    x0, y0, x1, y1 = map(float, rect)
    steps = np.arange(n + 1)
    x, y = np.meshgrid(x0 + steps * (x1 - x0) / n, y1 - steps * (y1 - y0) / n)
    return np.stack([x, y], axis=-1)


def grid_triangles(rows: int, cols: int) -> np.ndarray:
    """Index triples of a (rows+1) x (cols+1) vertex grid, two triangles per cell:
    (i,j),(i+1,j),(i,j+1) and (i+1,j),(i+1,j+1),(i,j+1); vertex index i*(cols+1)+j."""
    i, j = np.mgrid[0:rows, 0:cols]
    v = (i * (cols + 1) + j).ravel()
    below, right = v + cols + 1, v + 1
    return np.stack([np.stack([v, below, right], 1), np.stack([below, below + 1, right], 1)],
                    1).reshape(-1, 3).astype("u4")


def _check_int(name: str, value: object, low: int, fix: str) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise CausticsError(f"{name} {value!r} is invalid: {fix}")


@dataclass(frozen=True, eq=False)
class SurfaceTiles:
    """float32 ``(tiles, T, N+1, N+1)`` heights (m) and world gradients dh/dx, dh/dy."""

    params: SurfaceParams
    height: np.ndarray
    grad_x: np.ndarray
    grad_y: np.ndarray


class SurfaceSynthesizer:
    """Builds one tile variant at a time (for streaming); border profiles are shared.

    ``partition`` is the noise partition of the tile variants of the
    ``corners`` scheme (:mod:`caustics.tiling.variants`) for these sizes and seed, with
    the operator's noise layers (two per kept temporal harmonic).  A tile index
    here is a variant id; :attr:`variants` says which Ammann tile each is.
    """

    def __init__(self, params: SurfaceParams, offset: float = 0.0) -> None:
        self.params = params
        kernel = build_kernel(params.water, params.geometry, params.amplitude)
        self.operator = KernelOperator(kernel, FIRST_ORDER, offset)
        self.variants = variant_set(params.corners)
        self.partition = NoisePartition(params.tile_res, int(params.kernel_half_width),
                                        self.operator.layers, params.seed, self.variants)
        self._builder = TileBuilder(self.operator, self.partition)

    def spectrum(self, index: int) -> FieldSpectrum:
        """Variant ``index`` as spectra: ``.frame(f)`` gives {"height" (m), "grad_x",
        "grad_y"} float64 ``(N+1, N+1)``; memory independent of the frame count."""
        return self.operator.field(self._builder.tile(index))

    def tile(self, index: int) -> dict[str, np.ndarray]:
        """Tile ``index``: {"height", "grad_x", "grad_y"} float64 ``(T, N+1, N+1)``."""
        return self.spectrum(index).series()


def synthesize_tiles(params: SurfaceParams, progress: ProgressFn | None = None,
                     offset: float = 0.0) -> SurfaceTiles:
    """Every tile variant (of the 16 Ammann tiles and the periodic one); ``offset``
    shifts time by that many frames (T loops back to 0)."""
    synth = SurfaceSynthesizer(params, offset)
    count = synth.partition.n_tiles
    shape = (count, params.frames, params.tile_res + 1, params.tile_res + 1)
    out = {name: np.empty(shape, dtype=np.float32) for name in FIRST_ORDER}
    for t in range(count):
        spectrum = synth.spectrum(t)
        for f in range(params.frames):
            for name, values in spectrum.frame(f).items():
                out[name][t, f] = values
        if progress:
            progress(t + 1, count, "surface tiles")
    return SurfaceTiles(params, **out)


def synthesize_global(params: SurfaceParams, tiles_array: np.ndarray) -> dict[str, np.ndarray]:
    """The operator on the whole noise of a tiling of variant ids (test path):
    float64 ``(T, H*N+1, W*N+1)`` per name; equals the assembled tiles to rounding."""
    synth = SurfaceSynthesizer(params)
    return synth.operator.field(synth.operator(synth.partition.global_noise(tiles_array))
                                ).series()


def assemble_tiles(surface: SurfaceTiles, tiles_array: np.ndarray) -> dict[str, np.ndarray]:
    """The tiles laid out as a tiling: ``(T, H*N+1, W*N+1)`` per name."""
    n = surface.params.tile_res
    return {name: assemble(getattr(surface, name), tiles_array, n) for name in FIRST_ORDER}


class TiledSurface:
    """The water surface of a whole tiling, one frame at a time, from the same tiles.

    Holds the used tiles' surface spectra (complex; used tiles x kept harmonics x
    (N+1)^2 x 48 bytes, independent of the frame count) and assembles a frame's
    (H*N+1) x (W*N+1) vertex grids on demand, as :func:`caustics.water.noise.assemble`.
    """

    def __init__(self, params: SurfaceParams, tiles: np.ndarray,
                 progress: ProgressFn | None = None) -> None:
        synth = SurfaceSynthesizer(params)
        used = np.unique(tiles)
        self.tile_res = params.tile_res
        self._local = np.searchsorted(used, tiles)  # the tiling in indices into _spectra
        self._spectra = []
        self._last: tuple[int, dict[str, np.ndarray]] | None = None
        for k, tile in enumerate(used):
            self._spectra.append(synth.spectrum(int(tile)))
            if progress:
                progress(k + 1, len(used), "surface tiles")

    def height_bound(self) -> float:
        """An upper bound (m) on the surface's height at any vertex and time."""
        return max(float(s.bound({"height": 1.0}).max()) for s in self._spectra)

    def frame(self, frame: int) -> dict[str, np.ndarray]:
        """Height (m) and world gradients, float32 (H*N+1, W*N+1) each."""
        # Several outputs ask for the same frame: assemble it once.
        if self._last is None or self._last[0] != frame:
            tiles = [s.frame(frame) for s in self._spectra]
            self._last = (frame, {name: assemble([t[name].astype(np.float32) for t in tiles],
                                                 self._local, self.tile_res)
                                  for name in FIRST_ORDER})
        return self._last[1]
