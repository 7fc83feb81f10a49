"""The sea: :class:`WaterParams` (wind, band, model, amplitude; lengths in metres,
times in seconds), the ocean spectra (:data:`SPECTRA`: Phillips and JONSWAP),
the kernel's sampling (:class:`KernelGeometry`), and the band of waves the loop
can show (its components, shortest and longest waves, harmonics, memory).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from caustics.core.errors import CausticsError

GRAVITY = 9.81  # m/s^2
MODELS = ("dispersive", "stam")
MIN_AMPLITUDE = 1e-9  # m: a nanometre is water flat to float32 (the flat-water tests')
FIRST_ORDER = ("height", "grad_x", "grad_y")
SECOND_ORDER = ("hxx", "hyy", "hxy")


@dataclass(frozen=True)
class WaterParams:
    """Water-surface statistics (metres, seconds, radians).

    ``spectrum`` names an entry of :data:`SPECTRA`; ``wind_speed`` is in m/s and
    ``wind_dir`` is the direction the wind blows towards (0 = east, pi/2 =
    north); ``amplitude`` is the RMS height in metres, or ``"auto"`` to put
    the median first-focus distance of the whole band at the pool depth (see
    :func:`caustics.light.optics.amplitude_for_focus`; a loop whose frames cannot
    show the band's fastest waves keeps the rest at that sea's height).  ``fetch`` (m, the distance
    the wind has blown over the water) and ``peak_enhancement`` (gamma >= 1,
    dimensionless; 1 is Pierson-Moskowitz) shape the ``"jonswap"`` spectrum only.
    """

    model: str = "dispersive"
    spectrum: str = "phillips"
    wind_speed: float = 3.0
    wind_dir: float = 0.0
    amplitude: float | str = "auto"
    min_wavelength: float = 0.04
    max_wavelength: float = 0.5
    loop_seconds: float = 2.0
    # 50 m, a large pool or a sheltered cove: at the default 3 m/s wind the JONSWAP
    # peak is at 0.17 m, mid-band in the default 4-50 cm on a log scale, so both
    # its rise and its tail are synthesised.
    fetch: float = 50.0
    peak_enhancement: float = 3.3

    def __post_init__(self) -> None:
        if not isinstance(self.model, str) or self.model not in MODELS:
            raise CausticsError(f"unknown water model {self.model!r}: use one of "
                                f"{', '.join(MODELS)}")
        if not isinstance(self.spectrum, str) or self.spectrum not in SPECTRA:
            raise CausticsError(f"unknown spectrum {self.spectrum!r}: use one of "
                                f"{', '.join(SPECTRA)}")
        for name in ("min_wavelength", "max_wavelength"):
            _check_positive(name, getattr(self, name), "metres")
        _check_positive("fetch", self.fetch, "metres of open water upwind")
        _check_positive("peak_enhancement", self.peak_enhancement, "gamma >= 1")
        if self.peak_enhancement < 1:
            raise CausticsError(f"peak_enhancement {self.peak_enhancement} must be >= 1: "
                                "1 is Pierson-Moskowitz, 3.3 the JONSWAP mean")
        for name, (low, high, why) in LIMITS.items():
            _check_range(name, getattr(self, name), low, high, why)
        if self.spectrum != "jonswap":
            # Ignored, they would still change the parameters' hash: a rerun with the
            # same water would be refused as another bake.
            for name in ("fetch", "peak_enhancement"):
                if getattr(self, name) != getattr(WaterParams, name):
                    raise CausticsError(
                        f"{name} {getattr(self, name):g} shapes the JONSWAP spectrum, which "
                        f"--spectrum {self.spectrum} does not use: drop --{name.replace('_', '-')}"
                        ", or add --spectrum jonswap")
        if not isinstance(self.wind_dir, (int, float)) or isinstance(self.wind_dir, bool) \
                or not math.isfinite(self.wind_dir):
            raise CausticsError(f"wind_dir {self.wind_dir!r} is not a finite number: give "
                                "radians counter-clockwise from east")
        if abs(self.wind_dir) > 20 * math.pi:  # ten turns: a typo, not a direction
            raise CausticsError(f"wind_dir {self.wind_dir!r} radians is more than ten turns: "
                                "give a direction, 0 to 2 pi radians from east")
        if abs(self.wind_dir) > 2 * math.pi:  # one turn either way is kept as given
            object.__setattr__(self, "wind_dir", self.wind_dir % (2 * math.pi))
        if self.amplitude != "auto":
            _check_positive("amplitude", self.amplitude, "metres or 'auto'")
            if self.amplitude < MIN_AMPLITUDE:
                raise CausticsError(f"amplitude {self.amplitude!r} m is below a nanometre, "
                                    "flatter than any number of the surface resolves: give "
                                    "--amplitude in metres (e.g. 0.002), or auto")
            # Stokes' limit: no water wave is steeper than H/lambda = 1/7, so the RMS
            # height of a sea whose longest wave is lambda stays below lambda/20.
            if self.amplitude > self.max_wavelength / 20:
                raise CausticsError(
                    f"amplitude {self.amplitude:g} m is too high for waves up to "
                    f"max_wavelength {self.max_wavelength:g} m: no wave is steeper than "
                    f"height/length 1/7, so the RMS height must stay below "
                    f"{self.max_wavelength / 20:.3g} m; lower --amplitude or use auto")
        if self.max_wavelength <= self.min_wavelength:
            raise CausticsError(f"max_wavelength {self.max_wavelength} must exceed "
                                f"min_wavelength {self.min_wavelength}")


def _check_positive(name: str, value: object, unit: str = "a positive number") -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise CausticsError(f"{name} {value!r} is not a number: give {unit}")
    if not math.isfinite(value) or value <= 0:
        raise CausticsError(f"{name} {value} must be finite and > 0: give {unit}")


def _check_range(name: str, value: object, low: float, high: float, why: str) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value):
        raise CausticsError(f"{name} {value!r} is not a finite number: use {low:g} to "
                            f"{high:g} {why}")
    if not low <= value <= high:
        raise CausticsError(f"{name} {value:g} is out of range: use {low:g} to {high:g} "
                            f"{why}")


@dataclass(frozen=True)
class KernelGeometry:
    """Sampling of a kernel: lattice ``spacing`` dx (m), half-width K, loop ``frames`` T."""

    spacing: float
    half_width: int
    frames: int

    @property
    def radius(self) -> float:
        """Window radius K*dx in metres."""
        return self.half_width * self.spacing


@dataclass(frozen=True, eq=False)
class SpaceTimeKernel:
    """``g_name(t) = Re sum_h coeffs[name][h] * exp(-2 pi i harmonics[h] t / T)``.

    ``coeffs[name]`` is complex ``(n_harmonics, 2K+1, 2K+1)``; names are
    "height" (m per unit noise), "grad_x", "grad_y" (per unit noise) and, when
    built with ``second=True``, "hxx", "hyy", "hxy" (1/m per unit noise).
    """

    geometry: KernelGeometry
    harmonics: np.ndarray
    coeffs: dict[str, np.ndarray]

    def at(self, name: str, frames: np.ndarray | float) -> np.ndarray:
        """The kernel at (fractional) frame times, ``(len(frames), 2K+1, 2K+1)``.

        Evaluated from the harmonic sum, not a table, so ``at(name, T)`` really
        tests that the loop closes.
        """
        t = np.atleast_1d(np.asarray(frames, dtype=float))
        phase = np.exp(-2j * np.pi * np.outer(t, self.harmonics) / self.geometry.frames)
        return np.einsum("th,hab->tab", phase, self.coeffs[name]).real

    def table(self, name: str, offset: float = 0.0) -> np.ndarray:
        """The kernel at frames ``offset + 0..T-1``, ``(T, 2K+1, 2K+1)``."""
        return self.at(name, np.arange(self.geometry.frames) + offset)


def _spread(kx: np.ndarray, ky: np.ndarray, params: WaterParams,
            radial: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    """``radial(k^2) * (k_hat . w_hat)^2 * exp(-(k l)^2)``, 0 at k = 0.

    The directional factor and the small-wave cutoff l = min_wavelength / (2 pi)
    every spectrum shares, so spectra differ only radially.
    """
    k2 = kx**2 + ky**2
    safe = np.where(k2 > 0, k2, 1.0)
    small = params.min_wavelength / (2 * np.pi)
    along = (kx * math.cos(params.wind_dir) + ky * math.sin(params.wind_dir)) ** 2 / safe
    return np.where(k2 > 0, radial(safe) * along * np.exp(-safe * small**2), 0.0)


def phillips(kx: np.ndarray, ky: np.ndarray, params: WaterParams) -> np.ndarray:
    """Phillips spectrum (relative units), wavenumbers in rad/m.

    ``exp(-1/(kL)^2) / k^4 * (k_hat . w_hat)^2 * exp(-(k l)^2)`` with
    L = wind_speed^2 / g and small-wave cutoff l = min_wavelength / (2 pi).
    """
    big = params.wind_speed**2 / GRAVITY
    return _spread(kx, ky, params, lambda k2: np.exp(-1.0 / (k2 * big**2)) / k2**2)


def _jonswap_frequency(omega: np.ndarray, params: WaterParams) -> np.ndarray:
    """JONSWAP frequency spectrum S(omega) (m^2 s) of Hasselmann et al. (1973), omega in rad/s."""
    u, fetch, g = params.wind_speed, params.fetch, GRAVITY
    alpha = 0.076 * (u**2 / (fetch * g)) ** 0.22
    peak = 22.0 * (g**2 / (u * fetch)) ** (1 / 3)
    sigma = np.where(omega <= peak, 0.07, 0.09)
    shape = np.exp(-((omega - peak) ** 2) / (2 * sigma**2 * peak**2))
    return (alpha * g**2 / omega**5 * np.exp(-1.25 * (peak / omega) ** 4)
            * params.peak_enhancement**shape)


def jonswap(kx: np.ndarray, ky: np.ndarray, params: WaterParams) -> np.ndarray:
    """JONSWAP spectrum of fetch-limited seas (relative units), wavenumbers in rad/m.

    ``S(omega) = alpha g^2 omega^-5 exp(-5/4 (omega_p/omega)^4) gamma^r`` with
    ``r = exp(-(omega - omega_p)^2 / (2 sigma^2 omega_p^2))``, sigma 0.07 below
    omega_p and 0.09 above, ``alpha = 0.076 (U^2/(F g))^0.22`` and
    ``omega_p = 22 (g^2/(U F))^(1/3)`` (U = wind_speed, F = fetch, gamma =
    peak_enhancement); S(omega) peaks at k_p = omega_p^2 / g.  Deep-water
    dispersion omega = sqrt(g k) moves it to the wavenumber plane:
    ``S(omega) domega/dk / k`` with domega/dk = g / (2 omega), for gamma = 1 the
    Pierson-Moskowitz ``k^-4 exp(-5/4 (k_p/k)^2)``, whose plane density peaks at
    sqrt(5/8) k_p (about 0.98 k_p for gamma = 3.3).  Times Phillips' spreading
    (k_hat . w_hat)^2 and cutoff exp(-(k l)^2): the two differ only radially.
    """
    def radial(k2: np.ndarray) -> np.ndarray:
        k = np.sqrt(k2)
        omega = np.sqrt(GRAVITY * k)
        # dk -> domega along a ray; 1/k turns the density per ring into one per area.
        return _jonswap_frequency(omega, params) * GRAVITY / (2 * omega) / k

    return _spread(kx, ky, params, radial)


# Name -> relative spectral density over the wavenumber plane (rad/m); the CLI's choices.
SPECTRA: dict[str, Spectrum] = {"phillips": phillips, "jonswap": jonswap}


@dataclass(frozen=True)
class LoopBand:
    """What a loop keeps of the wave band: its distinct temporal ``harmonics`` (each
    m < T/2, ascending) and its ``shortest`` and ``longest`` waves (m)."""

    harmonics: tuple[int, ...]
    shortest: float
    longest: float

    def describe(self, loop_seconds: float) -> str:
        """``9 harmonics (4-12 of the 2 s loop), waves 0.04-0.5 m``."""
        count = len(self.harmonics)
        which = (f"{self.harmonics[0]}" if count == 1
                 else f"{self.harmonics[0]}-{self.harmonics[-1]}")
        return (f"{count} harmonic{'s' if count > 1 else ''} ({which} of the "
                f"{loop_seconds:g} s loop), waves {self.shortest:.3g}-{self.longest:.3g} m")


@lru_cache(maxsize=64)
def loop_band(params: WaterParams, geometry: KernelGeometry) -> LoopBand:
    """The kept band (:func:`band_components`) summarised, cached: a bake and its
    checks ask for it several times."""
    kx, ky, _, m = band_components(params, geometry)
    k = np.hypot(kx, ky)
    return LoopBand(tuple(int(h) for h in np.unique(m)), float(2 * np.pi / k.max()),
                    float(2 * np.pi / k.min()))


def check_loop_moves(params: WaterParams, geometry: KernelGeometry) -> LoopBand:
    """The kept band, or CausticsError if its frames repeat inside the loop.

    Frame f + d equals frame f for every kept harmonic m exactly when T divides m d,
    so the loop's own period is T / gcd(T, m_1, m_2, ...): a gcd above 1 (all the
    waves on harmonic 4 of 10 frames, say) makes a loop of T / gcd pictures shown
    gcd times, a strobe rather than water that travels.
    """
    band = loop_band(params, geometry)
    repeat = math.gcd(geometry.frames, *band.harmonics)
    if repeat > 1:
        better = _moving_frames(params, geometry)
        raise CausticsError(
            f"{geometry.frames} frames per {params.loop_seconds:g} s loop repeat every "
            f"{geometry.frames // repeat} frames: the waves it keeps lie on loop "
            f"harmonic{'s' if len(band.harmonics) > 1 else ''} "
            f"{', '.join(map(str, band.harmonics))}, all multiples of {repeat}; use "
            f"--frames {better}" + (" or more" if better > geometry.frames else ""))
    return band


def whole_band(params: WaterParams, geometry: KernelGeometry) -> KernelGeometry:
    """``geometry`` with at least the frames that keep the whole band (every harmonic
    up to the shortest wave's below T/2); ``geometry`` itself when it already does."""
    fastest = int(harmonic_of(np.array([2 * np.pi / params.min_wavelength]),
                              params.loop_seconds)[0])
    return replace(geometry, frames=max(geometry.frames, 2 * fastest + 1))


def _moving_frames(params: WaterParams, geometry: KernelGeometry) -> int:
    """The smallest frame count above ``geometry.frames`` whose loop keeps waves and
    does not repeat: from the harmonics of the whole band (no frame cut), those each
    count keeps, m < T/2."""
    whole = loop_band(params, whole_band(params, geometry)).harmonics
    frames = geometry.frames + 1
    while True:  # ends: a prime above every harmonic is coprime with them all
        kept = [m for m in whole if 2 * m < frames]
        if kept and math.gcd(frames, *kept) == 1:
            return frames
        frames += 1


def _nyquist_advice(params: WaterParams, geometry: KernelGeometry) -> str:
    """How to make a band that the frames cut away entirely visible: the frames that
    keep its slowest wave and all of it, or the longer (slower) waves that fit."""
    frames, loop = geometry.frames, params.loop_seconds
    longest = min(params.max_wavelength, longest_wave(geometry))
    lowest, highest = (int(m) for m in harmonic_of(
        np.array([2 * np.pi / longest, 2 * np.pi / params.min_wavelength]), loop))
    advice = (f"use --frames {2 * lowest + 1} or more (--frames {2 * highest + 1} keeps the "
              f"whole band)")
    fitting = (frames - 1) // 2  # the highest harmonic these frames show
    if fitting >= 1:
        # Waves whose frequency rounds to harmonic <= fitting: longer than this.
        needed = GRAVITY * (loop / (fitting + 0.5)) ** 2 / (2 * np.pi)
        if needed < longest_wave(geometry):
            advice += f", or raise --max-wavelength above {needed:.3g} m (slower waves)"
    return advice


def harmonic_of(k: np.ndarray, loop_seconds: float) -> np.ndarray:
    """Loop harmonic m >= 1 nearest to deep-water dispersion omega = sqrt(G k)."""
    m = np.rint(np.sqrt(GRAVITY * k) * loop_seconds / (2 * np.pi)).astype(np.int64)
    return np.maximum(m, 1)


def _grid_size(half_width: int) -> int:
    # A periodic grid much wider than the window: the kernel needs no wrap
    # and the spectrum is sampled 4x finer than the window resolves.
    return max(64, 1 << (8 * half_width + 8 - 1).bit_length())


def _wavenumbers(geometry: KernelGeometry) -> tuple[np.ndarray, np.ndarray]:
    m = _grid_size(geometry.half_width)
    f = 2 * np.pi * np.fft.fftfreq(m, d=geometry.spacing)
    # Rows go south, so grid row offset a has y = -a*dx: flip ky's sign.
    return np.broadcast_to(f[None, :], (m, m)), np.broadcast_to(-f[:, None], (m, m))


def band_components(params: WaterParams, geometry: KernelGeometry
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Kept spectral components ``(kx, ky, amplitude sqrt(S), harmonic m)``, 1-D arrays;
    every kept harmonic is below the temporal Nyquist limit, 1 <= m < T/2.

    Raises CausticsError if the band is empty after the temporal Nyquist cut or
    cannot be sampled at this spacing.
    """
    dx, frames = geometry.spacing, geometry.frames
    if params.min_wavelength <= 2 * dx:
        raise CausticsError(f"min_wavelength {params.min_wavelength} m is below 2 samples "
                            f"(dx = {dx:.4g} m): raise it above {2 * dx:.4g} or raise tile_res")
    kx, ky = _wavenumbers(geometry)
    k = np.hypot(kx, ky)
    with np.errstate(divide="ignore"):
        wavelength = np.where(k > 0, 2 * np.pi / np.where(k > 0, k, 1.0), np.inf)
    m = harmonic_of(k, params.loop_seconds)
    # Strictly below T/2: the Nyquist harmonic only flips sign from frame to frame, a
    # strobe in place rather than a wave that travels.
    keep = ((wavelength >= params.min_wavelength) & (wavelength <= params.max_wavelength)
            & (2 * m < frames))
    if not keep.any():
        raise CausticsError(f"no wave between {params.min_wavelength:g} and "
                            f"{params.max_wavelength:g} m is slow enough for {frames} frames "
                            f"per {params.loop_seconds:g} s loop (each needs more than 2 "
                            f"frames per period): {_nyquist_advice(params, geometry)}")
    with np.errstate(over="ignore", under="ignore", divide="ignore", invalid="ignore"):
        amp = np.sqrt(SPECTRA[params.spectrum](kx, ky, params))
    keep &= np.isfinite(amp) & (amp > 0)
    if not keep.any():
        raise CausticsError(f"a {params.wind_speed:g} m/s wind raises no waves between "
                            f"{params.min_wavelength} and {params.max_wavelength} m "
                            f"({params.spectrum} spectrum): raise --wind-speed or choose "
                            "shorter wavelengths")
    return kx[keep], ky[keep], amp[keep], m[keep]


def longest_wave(geometry: KernelGeometry) -> float:
    """The longest wavelength (m) the kernel's periodic spectral grid holds."""
    return _grid_size(geometry.half_width) * geometry.spacing


def harmonics_bound(params: WaterParams, geometry: KernelGeometry) -> int:
    """At most how many temporal harmonics the band keeps (without building its grid):
    the loop harmonics between the band's longest and shortest waves, and only those
    below the T/2 the frames can show."""
    longest = min(params.max_wavelength, longest_wave(geometry))
    lowest, highest = harmonic_of(np.array([2 * np.pi / longest,
                                            2 * np.pi / params.min_wavelength]),
                                  params.loop_seconds)
    return int(max(1, min((geometry.frames - 1) // 2, highest) - lowest + 1))


def kernel_bytes(params: WaterParams, geometry: KernelGeometry) -> int:
    """Peak bytes of building a kernel: the band's wavenumber grid (about ten float64
    arrays of M^2) and, per derivative order, the complex spectra and their inverse
    FFT of every kept harmonic (four M^2 complex arrays each); M = the kernel grid."""
    grid = _grid_size(geometry.half_width) ** 2
    return 80 * grid + 64 * harmonics_bound(params, geometry) * grid


def operator_bytes(params: WaterParams, geometry: KernelGeometry, rows: int, cols: int
                   ) -> int:
    """Peak bytes of one :class:`KernelOperator` call on a ``rows`` x ``cols`` vertex
    grid, with its outputs: the noise layers, their temporal spectra, the cached
    kernel FFTs of the three outputs, one convolution's temporaries and the cropped
    outputs, per kept harmonic."""
    k = geometry.half_width
    padded = (rows + 2 * k) * (cols + 2 * k)
    fast = _fast_length(rows + 2 * k) * _fast_length(cols + 2 * k)
    harmonics = harmonics_bound(params, geometry)
    return harmonics * (32 * padded + 96 * fast + 48 * rows * cols)


# Plausible ranges (low, high, why) of the water's scalar quantities.
LIMITS: dict[str, tuple[float, float, str]] = {
    "wind_speed": (0.1, 50.0, "m/s: calmer air raises no wind waves, and 50 m/s is beyond "
                   "the strongest sustained hurricane winds"),
    "loop_seconds": (0.1, 3600.0, "seconds: shorter than the period of a 2 cm wave, or "
                     "longer than an hour, which no texture loop needs"),
    "fetch": (1.0, 1e6, "metres: JONSWAP's fetch laws hold from metres to 1000 km of "
              "open water"),
    "peak_enhancement": (1.0, 10.0, "(gamma): 1 is Pierson-Moskowitz, 3.3 the JONSWAP "
                         "mean, and measured seas stay below 7"),
}


Spectrum = Callable[[np.ndarray, np.ndarray, WaterParams], np.ndarray]


def _fast_length(n: int) -> int:
    """Smallest 2^a 3^b 5^c >= n: pocketfft is slow on large prime sizes (e.g. 97)."""
    best = 1 << (n - 1).bit_length()
    p5 = 1
    while p5 < best:
        p35 = p5
        while p35 < best:
            p = p35
            while p < n:
                p *= 2
            best = min(best, p)
            p35 *= 3
        p5 *= 5
    return best
