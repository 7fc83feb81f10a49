"""Wind-driven water: an ocean spectrum turned into a windowed space-time kernel.

This module owns the water and its statistics: the spectra (:data:`SPECTRA`),
the space-time kernel, the field operator, and the curvature covariance
(:func:`hessian_covariance`).  What the light does with that curvature (the
first focus, amplitude "auto") is :mod:`caustics.optics`'.

The height field is ``h = g (*) w``: white space-time noise ``w`` (unit
variance per lattice sample and frame) convolved with a kernel ``g(t, x)``,
circularly over time (period ``frames``) and as a valid convolution over space
(support radius ``K*dx``).  It is a time-invariant filter of stationary noise,
so every frame has the same expected variance ``sum(g**2)``, and the loop is
exact: frame T is frame 0.

The kernel has only a few temporal harmonics, so the noise is drawn where it
matters, in the temporal frequency domain: the rfft over T frames of unit
white noise has, at each harmonic 0 < m < T/2, independent real and imaginary
parts ~ N(0, T/2), and at m = T/2 a real value ~ N(0, T), independent across
harmonics.  :class:`KernelOperator` scales two standard-normal noise layers per
kept harmonic accordingly, so the field has exactly the statistics of filtered
time-domain noise, while a tile holds its outputs' spectra at those harmonics
(:class:`FieldSpectrum`) instead of all T frames: memory does not grow with T.

Kernel (both models), with ``A(k) = sqrt(S(k))``, ``S = SPECTRA[spectrum]``, on the band
``min_wavelength <= 2*pi/|k| <= max_wavelength``::

    dispersive:  g(t, x) = win(x) * sum_k A(k) cos(k.x - omega_m(k) t)
    stam:        g(t, x) = f(t) * win(x) * sum_k A(k) cos(k.x)

``omega_m = 2*pi*m/loop_seconds`` with ``m = max(1, round(sqrt(G|k|) *
loop_seconds / (2*pi)))``: deep-water dispersion quantised to the loop's
harmonics (gravity waves only; no surface tension).  Components with
``m > frames/2`` (temporal Nyquist) are dropped.  Stam's temporal filter ``f``
has the same per-harmonic energy as the dispersive model (its marginal
frequency distribution) but no coupling to ``|k|``: each noise sample is a
time series filtered in time, spatially uncorrelated, then filtered in space.

Both are stored as a :class:`SpaceTimeKernel`: harmonics ``m`` and complex
spatial coefficients ``c_m`` with ``g(t) = Re sum_m c_m exp(-2 pi i m t / T)``
(t in frames).  The spatial patterns are summed spectrally on a periodic
M x M grid, multiplied by the compact window ``win = (1 - r^2/R^2)^3``
(R = K*dx; C2 at r = R, so gradients and curvatures stay continuous) and
cropped to (2K+1)^2.  Gradient and curvature kernels are exact derivatives of
the windowed kernel (product rule with analytic window derivatives).

Kernel arrays are ``[t, a, b]``: row offset a-K (south positive), column offset
b-K (east positive), i.e. x = (b-K)*dx, y = -(a-K)*dx in metres.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from .errors import CausticsError

GRAVITY = 9.81  # m/s^2
MODELS = ("dispersive", "stam")
FIRST_ORDER = ("height", "grad_x", "grad_y")
SECOND_ORDER = ("hxx", "hyy", "hxy")


@dataclass(frozen=True)
class WaterParams:
    """Water-surface statistics (metres, seconds, radians).

    ``spectrum`` names an entry of :data:`SPECTRA`; ``wind_speed`` is in m/s and
    ``wind_dir`` is the direction the wind blows towards (0 = east, pi/2 =
    north); ``amplitude`` is the RMS height in metres, or ``"auto"`` to put
    the median first-focus distance at the pool depth (see
    :func:`caustics.optics.amplitude_for_focus`).  ``fetch`` (m, the distance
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
        if not isinstance(self.wind_dir, (int, float)) or isinstance(self.wind_dir, bool) \
                or not math.isfinite(self.wind_dir):
            raise CausticsError(f"wind_dir {self.wind_dir!r} is not a finite number: give "
                                "radians counter-clockwise from east")
        if abs(self.wind_dir) > 2 * math.pi:  # one turn either way is kept as given
            object.__setattr__(self, "wind_dir", self.wind_dir % (2 * math.pi))
        if self.amplitude != "auto":
            _check_positive("amplitude", self.amplitude, "metres or 'auto'")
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


Spectrum = Callable[[np.ndarray, np.ndarray, WaterParams], np.ndarray]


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


def shortest_wave(params: WaterParams, geometry: KernelGeometry) -> float:
    """The shortest wavelength (m) the loop keeps: waves faster than its temporal
    Nyquist limit are dropped, which with few frames cuts the band's short end."""
    kx, ky, _, _ = band_components(params, geometry)
    return float(2 * np.pi / np.hypot(kx, ky).max())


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
    """Kept spectral components ``(kx, ky, amplitude sqrt(S), harmonic m)``, 1-D arrays.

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
    keep = ((wavelength >= params.min_wavelength) & (wavelength <= params.max_wavelength)
            & (m <= frames // 2))
    if not keep.any():
        raise CausticsError(f"no wave fits {frames} frames per {params.loop_seconds} s loop "
                            f"between {params.min_wavelength} and {params.max_wavelength} m: "
                            "add frames or raise min_wavelength")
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
    the loop harmonics between the band's longest and shortest waves, and at most
    the T/2 the frames can show."""
    longest = min(params.max_wavelength, longest_wave(geometry))
    lowest, highest = harmonic_of(np.array([2 * np.pi / longest,
                                            2 * np.pi / params.min_wavelength]),
                                  params.loop_seconds)
    return int(max(1, min(geometry.frames // 2, highest) - lowest + 1))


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


def _patterns(params: WaterParams, geometry: KernelGeometry, orders: tuple[str, ...]
              ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Unwindowed spatial coefficients per harmonic and derivative order, cropped."""
    kx, ky, amp, m = band_components(params, geometry)
    harmonics = np.unique(m)
    # Stam: same per-harmonic energy, every harmonic carries the whole spatial spectrum.
    energy = np.array([np.sum(amp[m == h] ** 2) for h in harmonics])
    factors = {"": 1.0, "x": 1j * kx, "y": 1j * ky, "xx": -kx * kx, "yy": -ky * ky,
               "xy": -kx * ky}
    size = _grid_size(geometry.half_width)
    step = 2 * np.pi / (size * geometry.spacing)
    col = np.rint(kx / step).astype(np.int64) % size
    row = np.rint(-ky / step).astype(np.int64) % size
    crop = np.arange(-geometry.half_width, geometry.half_width + 1) % size
    out = {}
    for order in orders:
        spectra = np.zeros((len(harmonics), size, size), dtype=complex)
        weights = amp * factors[order]
        if params.model == "dispersive":
            spectra[np.searchsorted(harmonics, m), row, col] = weights
        else:
            spectra[:, row, col] = weights[None, :] * np.sqrt(energy / energy.sum())[:, None]
        # c(a, b) = sum_k weight(k) exp(i k.x), the unnormalised inverse FFT.
        full = np.fft.ifft2(spectra) * size * size
        out[order] = full[:, crop[:, None], crop[None, :]]
    return harmonics, out


def window(geometry: KernelGeometry) -> dict[str, np.ndarray]:
    """The window (1 - r^2/R^2)^3 and its analytic derivatives on the kernel grid.

    Keys "", "x", "y", "xx", "yy", "xy" (derivatives in metres^-order).
    """
    k, dx, r = geometry.half_width, geometry.spacing, geometry.radius
    offsets = np.arange(-k, k + 1) * dx
    x = offsets[None, :]
    y = -offsets[:, None]
    s = (x * x + y * y) / r**2
    inside = s < 1
    q = np.where(inside, 1 - s, 0.0)
    return {"": q**3, "x": -6 * x * q**2 / r**2, "y": -6 * y * q**2 / r**2,
            "xx": 24 * x * x * q / r**4 - 6 * q**2 / r**2,
            "yy": 24 * y * y * q / r**4 - 6 * q**2 / r**2,
            "xy": 24 * x * y * q / r**4}


def _windowed(c: dict[str, np.ndarray], w: dict[str, np.ndarray], second: bool
              ) -> dict[str, np.ndarray]:
    """Product rule: derivatives of win * c."""
    out = {"height": w[""] * c[""],
           "grad_x": w["x"] * c[""] + w[""] * c["x"],
           "grad_y": w["y"] * c[""] + w[""] * c["y"]}
    if second:
        out["hxx"] = w["xx"] * c[""] + 2 * w["x"] * c["x"] + w[""] * c["xx"]
        out["hyy"] = w["yy"] * c[""] + 2 * w["y"] * c["y"] + w[""] * c["yy"]
        out["hxy"] = (w["xy"] * c[""] + w["x"] * c["y"] + w["y"] * c["x"]
                      + w[""] * c["xy"])
    return out


def build_kernel(params: WaterParams, geometry: KernelGeometry, amplitude: float,
                 second: bool = False) -> SpaceTimeKernel:
    """The space-time kernel whose field has RMS height ``amplitude`` (metres).

    ``second`` adds the curvature kernels hxx, hyy, hxy.
    """
    _check_positive("amplitude", amplitude, "metres")
    kernel = (_raw_kernel(params, geometry, second) if second
              else _raw_first_order(_shape_of(params), geometry))
    # Expected variance = sum over space and time of g^2 (unit white noise).
    scale = amplitude / math.sqrt(space_time_inner(kernel, "height", "height"))
    return SpaceTimeKernel(geometry, kernel.harmonics,
                           {n: v * scale for n, v in kernel.coeffs.items()})


def _raw_kernel(params: WaterParams, geometry: KernelGeometry, second: bool
                ) -> SpaceTimeKernel:
    """The windowed kernel before it is scaled to an amplitude."""
    orders = ("", "x", "y") + (("xx", "yy", "xy") if second else ())
    harmonics, c = _patterns(params, geometry, orders)
    return SpaceTimeKernel(geometry, harmonics, _windowed(c, window(geometry), second))


def _shape_of(params: WaterParams) -> WaterParams:
    """``params`` with the amplitude, which only scales a kernel, left out of the key."""
    return params if params.amplitude == "auto" else replace(params, amplitude="auto")


@lru_cache(maxsize=4)
def _raw_first_order(params: WaterParams, geometry: KernelGeometry) -> SpaceTimeKernel:
    """:func:`_raw_kernel` of the first order, cached: the slope check of
    :func:`rms_slope_per_metre` and the synthesiser then build it once.  Read-only."""
    kernel = _raw_kernel(params, geometry, False)
    for values in kernel.coeffs.values():
        values.setflags(write=False)
    return kernel


def rms_slope_per_metre(params: WaterParams, geometry: KernelGeometry) -> float:
    """The field's RMS slope |grad h| per metre of RMS height (1/m): the amplitude at
    which the water gets as steep as it may is MAX_RMS_SLOPE / this."""
    kernel = _raw_first_order(_shape_of(params), geometry)
    height = space_time_inner(kernel, "height", "height")
    slope = space_time_inner(kernel, "grad_x", "grad_x") + space_time_inner(
        kernel, "grad_y", "grad_y")
    return math.sqrt(slope / height)


# Steeper than any water, as an RMS slope: Cox & Munk (1954) measured about 0.3 under
# a 20 m/s wind, and a Stokes wave breaks where its slope reaches 0.58 (30 degrees),
# which a random sea with RMS slope 0.5 (27 degrees) passes everywhere.
MAX_RMS_SLOPE = 0.5


def space_time_inner(kernel: SpaceTimeKernel, a: str, b: str) -> float:
    """sum over the T frames and the kernel grid of g_a * g_b, without a T-frame table.

    Discrete orthogonality of the loop harmonics (distinct, 1 <= m <= T/2):
    T sum_x [sum_{m<T/2} Re(c_a conj(c_b)) / 2 + Re c_a Re c_b at m = T/2].
    """
    frames = kernel.geometry.frames
    ca, cb = kernel.coeffs[a], kernel.coeffs[b]
    nyquist = 2 * kernel.harmonics == frames
    weight = np.where(nyquist, 1.0, 0.5)
    terms = (ca * np.conj(cb)).real
    terms[nyquist] = ca[nyquist].real * cb[nyquist].real
    return float(frames * np.sum(weight[:, None, None] * terms))


def expected_frame_variance(kernel: SpaceTimeKernel, name: str = "height") -> np.ndarray:
    """Expected variance of each frame f: sum over t', x of g((f - t') mod T, x)^2."""
    table = kernel.table(name)
    frames = kernel.geometry.frames
    return np.array([np.sum(table[(f - np.arange(frames)) % frames] ** 2)
                     for f in range(frames)])


@lru_cache(maxsize=64)
def hessian_covariance(params: WaterParams, geometry: KernelGeometry) -> np.ndarray:
    """3x3 covariance (1/m^2) of the field's (hxx, hyy, hxy) at RMS height 1 m.

    Sums of curvature-kernel products; it scales as amplitude^2.  Cached and
    read-only, because building the curvature kernels is the slow part of
    amplitude "auto", which a bake resolves more than once.
    """
    unit = build_kernel(params, geometry, 1.0, second=True)
    cov = np.array([[space_time_inner(unit, a, b) for b in SECOND_ORDER]
                    for a in SECOND_ORDER])
    cov.setflags(write=False)
    return cov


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


class KernelOperator:
    """The field operator of a kernel, for :mod:`caustics.noise`'s builders.

    Maps noise layers ``(2H, R+2K, C+2K)`` (standard normal; layers 2h, 2h+1
    are the real and imaginary parts of the noise spectrum at kept harmonic
    ``active[h]``, the imaginary one unused at the Nyquist harmonic T/2) to
    the outputs' temporal spectra ``{name: (H, R, C)}`` (complex128): per
    harmonic a zero-padded spatial FFT convolution (batched with fft2), the
    valid part cropped.  :meth:`field` wraps them for frame evaluation.
    ``offset`` shifts time by that many frames (``offset=T`` must reproduce
    ``offset=0``).
    """

    def __init__(self, kernel: SpaceTimeKernel, names: tuple[str, ...] = FIRST_ORDER,
                 offset: float = 0.0) -> None:
        self.kernel = kernel
        self.names = names
        self.active = np.unique(kernel.harmonics)
        frames = kernel.geometry.frames
        self._nyquist = 2 * self.active == frames  # (H,) bool; only the last can be True
        self._spectra = {n: self._kernel_spectrum(kernel.coeffs[n], offset) for n in names}
        self._padded: dict[tuple[int, int], dict[str, np.ndarray]] = {}

    @property
    def layers(self) -> int:
        """Noise layers per lattice point: two per kept harmonic."""
        return 2 * len(self.active)

    def _kernel_spectrum(self, coeffs: np.ndarray, offset: float) -> np.ndarray:
        """rfft over the T frames of ``g(t + offset)`` at the kept harmonics, in closed form.

        For ``g(t) = Re c exp(-2 pi i m t / T)``: ``(T/2) conj(c) exp(2 pi i m offset / T)``
        below Nyquist, ``T Re(c exp(-pi i offset))`` at m = T/2 (no T-frame table needed).
        """
        frames = self.kernel.geometry.frames
        per_harmonic = np.zeros((len(self.active),) + coeffs.shape[1:], dtype=complex)
        np.add.at(per_harmonic, np.searchsorted(self.active, self.kernel.harmonics), coeffs)
        shift = np.exp(2j * np.pi * self.active * offset / frames)[:, None, None]
        out = 0.5 * frames * np.conj(per_harmonic) * shift
        out[self._nyquist] = out[self._nyquist].real * 2  # conj(z) + z at m = T/2
        return out

    def _noise_spectrum(self, layers: np.ndarray) -> np.ndarray:
        """The rfft over time of unit white noise at the kept harmonics, from its layers."""
        frames = self.kernel.geometry.frames
        out = (layers[0::2] + 1j * layers[1::2]) * math.sqrt(frames / 2)
        out[self._nyquist] = layers[0::2][self._nyquist] * math.sqrt(frames)
        return out

    def _kernel_ffts(self, shape: tuple[int, int]) -> dict[str, np.ndarray]:
        if shape not in self._padded:
            self._padded[shape] = {n: np.fft.fft2(s, s=shape) for n, s in self._spectra.items()}
        return self._padded[shape]

    def __call__(self, layers: np.ndarray) -> dict[str, np.ndarray]:
        """Valid spatial convolution, per kept harmonic, of the noise with every named kernel."""
        k = self.kernel.geometry.half_width
        if (layers.ndim != 3 or layers.shape[0] != self.layers
                or min(layers.shape[1:]) < 2 * k + 1):
            raise ValueError(f"noise shape {layers.shape} does not fit {self.layers} layers, "
                             f"K={k}")
        rows, cols = layers.shape[1] - 2 * k, layers.shape[2] - 2 * k
        # Circular convolution of the padded size leaves outputs from index 2K on unwrapped.
        shape = (_fast_length(layers.shape[1]), _fast_length(layers.shape[2]))
        spectrum = np.fft.fft2(self._noise_spectrum(layers), s=shape)
        out = {}
        for name, kernel in self._kernel_ffts(shape).items():
            conv = np.fft.ifft2(spectrum * kernel)[:, 2 * k: 2 * k + rows, 2 * k: 2 * k + cols]
            out[name] = conv.copy()  # a copy, so the padded array is freed
            # The Nyquist spectrum of a real series is real; irfft drops this rounding too.
            out[name][self._nyquist] = out[name][self._nyquist].real
        return out

    def field(self, spectra: dict[str, np.ndarray]) -> FieldSpectrum:
        """Outputs of :meth:`__call__` (or a builder's tile of them) as a :class:`FieldSpectrum`."""
        return FieldSpectrum(self.active, self.kernel.geometry.frames, spectra)


@dataclass(frozen=True, eq=False)
class FieldSpectrum:
    """A looping field held as its temporal spectra at the kept harmonics.

    ``spectra[name][h]`` is complex ``(R, C)``: the rfft over the ``frames`` T of
    output ``name`` at harmonic ``harmonics[h]`` (every other harmonic is zero),
    in the output's units times frames.  Frame t is the irfft, evaluated on demand::

        field(t) = (1/T) (2 Re sum_{0<m<T/2} S_m exp(+2 pi i m t / T) + S_{T/2} (-1)^t)

    at ``H (R C)`` complex multiply-adds per output, independent of T.
    """

    harmonics: np.ndarray
    frames: int
    spectra: dict[str, np.ndarray]

    @property
    def nbytes(self) -> int:
        """Bytes held by the spectra (the state that would otherwise grow with T)."""
        return sum(s.nbytes for s in self.spectra.values())

    @property
    def weights(self) -> np.ndarray:
        """The irfft's weight per kept harmonic, ``(H,)``: 2/T, and 1/T at m = T/2."""
        return np.where(2 * self.harmonics == self.frames, 1.0, 2.0) / self.frames

    def phasors(self, f: int) -> tuple[np.ndarray, np.ndarray]:
        """Frame ``f``'s weighted phasors ``(w cos, w sin)`` per harmonic, float64 ``(H,)``:
        ``field(f) = sum_h Re(S_h) w cos - Im(S_h) w sin``."""
        # Integer phase m f mod T: frame T is bit-identical to frame 0.
        angle = 2 * np.pi * ((self.harmonics * f) % self.frames) / self.frames
        return self.weights * np.cos(angle), self.weights * np.sin(angle)

    def frame(self, f: int) -> dict[str, np.ndarray]:
        """Frame ``f`` of every output, float64 ``(R, C)``; frame f + T is frame f."""
        cos, sin = self.phasors(f)
        return {name: _harmonic_sum(s, cos, sin) for name, s in self.spectra.items()}

    def bound(self, combination: dict[str, float]) -> np.ndarray:
        """Per sample, ``sum_h w_h |sum_name c_name S_name,h|``, float64 ``(R, C)``: an
        upper bound on ``|sum_name c_name field_name(t)|`` at every time t, fractional
        frames included (each harmonic's phasor has modulus w_h)."""
        total = sum(c * self.spectra[name] for name, c in combination.items())
        return np.tensordot(self.weights, np.abs(total), axes=1)

    def series(self) -> dict[str, np.ndarray]:
        """All T frames stacked, float64 ``(T, R, C)`` per output (grows with T)."""
        frames = [self.frame(f) for f in range(self.frames)]
        return {name: np.stack([f[name] for f in frames]) for name in self.spectra}


def _harmonic_sum(spectra: np.ndarray, cos: np.ndarray, sin: np.ndarray) -> np.ndarray:
    """sum_h Re(spectra[h] (cos[h] + i sin[h])), ``(R, C)``.

    Elementwise real arithmetic, no BLAS: equal spectra give bit-equal values
    whatever the array's size, so tiles' shared borders stay identical.
    """
    out = np.zeros(spectra.shape[1:])
    for s, c, si in zip(spectra, cos, sin, strict=True):
        out += c * s.real - si * s.imag
    return out
