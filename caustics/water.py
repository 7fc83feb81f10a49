"""Wind-driven water: an ocean spectrum turned into a windowed space-time kernel.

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

Kernel (both models), with ``A(k) = sqrt(S(k))`` on the band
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
from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np

from .errors import CausticsError

GRAVITY = 9.81  # m/s^2
MODELS = ("dispersive", "stam")
SPECTRA = ("phillips",)
FIRST_ORDER = ("height", "grad_x", "grad_y")
SECOND_ORDER = ("hxx", "hyy", "hxy")
AUTO_SAMPLES = 200_000  # Hessians drawn for amplitude 'auto' (median error ~0.3 %)


@dataclass(frozen=True)
class WaterParams:
    """Water-surface statistics (metres, seconds, radians).

    ``wind_dir`` is the direction the wind blows towards (0 = east, pi/2 =
    north); ``amplitude`` is the RMS height in metres, or ``"auto"`` to put
    the median first-focus distance at the pool depth (see
    :func:`auto_amplitude`).
    """

    model: str = "dispersive"
    spectrum: str = "phillips"
    wind_speed: float = 3.0
    wind_dir: float = 0.0
    amplitude: float | str = "auto"
    min_wavelength: float = 0.04
    max_wavelength: float = 0.5
    loop_seconds: float = 2.0

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            raise CausticsError(f"unknown water model {self.model!r}: use one of "
                                f"{', '.join(MODELS)}")
        if self.spectrum not in SPECTRA:
            raise CausticsError(f"unknown spectrum {self.spectrum!r}: use one of "
                                f"{', '.join(SPECTRA)}")
        for name in ("wind_speed", "min_wavelength", "max_wavelength", "loop_seconds"):
            _check_positive(name, getattr(self, name))
        if not math.isfinite(self.wind_dir):
            raise CausticsError(f"wind_dir {self.wind_dir} is not finite: give radians")
        if self.amplitude != "auto":
            _check_positive("amplitude", self.amplitude, "metres or 'auto'")
        if self.max_wavelength <= self.min_wavelength:
            raise CausticsError(f"max_wavelength {self.max_wavelength} must exceed "
                                f"min_wavelength {self.min_wavelength}")


def _check_positive(name: str, value: object, unit: str = "a positive number") -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise CausticsError(f"{name} {value!r} is not a number: give {unit}")
    if not math.isfinite(value) or value <= 0:
        raise CausticsError(f"{name} {value} must be finite and > 0: give {unit}")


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


def phillips(kx: np.ndarray, ky: np.ndarray, params: WaterParams) -> np.ndarray:
    """Phillips spectrum (relative units), wavenumbers in rad/m.

    ``exp(-1/(kL)^2) / k^4 * (k_hat . w_hat)^2 * exp(-(k l)^2)`` with
    L = wind_speed^2 / g and small-wave cutoff l = min_wavelength / (2 pi).
    """
    k2 = kx**2 + ky**2
    safe = np.where(k2 > 0, k2, 1.0)
    big = params.wind_speed**2 / GRAVITY
    small = params.min_wavelength / (2 * np.pi)
    along = (kx * math.cos(params.wind_dir) + ky * math.sin(params.wind_dir)) ** 2 / safe
    s = np.exp(-1.0 / (safe * big**2)) / safe**2 * along * np.exp(-safe * small**2)
    return np.where(k2 > 0, s, 0.0)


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
    amp = np.sqrt(phillips(kx, ky, params))
    keep &= amp > 0
    if not keep.any():
        raise CausticsError(f"no wave fits {frames} frames per {params.loop_seconds} s loop "
                            f"between {params.min_wavelength} and {params.max_wavelength} m: "
                            "add frames or raise min_wavelength")
    return kx[keep], ky[keep], amp[keep], m[keep]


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
    orders = ("", "x", "y") + (("xx", "yy", "xy") if second else ())
    harmonics, c = _patterns(params, geometry, orders)
    coeffs = _windowed(c, window(geometry), second)
    kernel = SpaceTimeKernel(geometry, harmonics, coeffs)
    # Expected variance = sum over space and time of g^2 (unit white noise).
    scale = amplitude / math.sqrt(space_time_inner(kernel, "height", "height"))
    return SpaceTimeKernel(geometry, harmonics, {n: v * scale for n, v in coeffs.items()})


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


def first_focus(hxx: np.ndarray, hyy: np.ndarray, hxy: np.ndarray, ior: float = 1.333
                ) -> np.ndarray:
    """Depth (m) of the first focus under a vertical sun, inf where the surface is convex.

    The floor at depth D sees x + D c grad h (c = 1 - 1/ior); the Jacobian
    I + D c H first becomes singular at D = 1 / (c |lambda_min|) for lambda_min < 0.
    """
    c = 1.0 - 1.0 / ior
    lam = 0.5 * (hxx + hyy) - np.sqrt(0.25 * (hxx - hyy) ** 2 + hxy**2)
    with np.errstate(divide="ignore"):
        return np.where(lam < 0, 1.0 / (c * np.abs(lam)), np.inf)


def hessian_covariance(kernel: SpaceTimeKernel) -> np.ndarray:
    """3x3 covariance of (hxx, hyy, hxy) of the field: sums of kernel products."""
    return np.array([[space_time_inner(kernel, a, b) for b in SECOND_ORDER]
                     for a in SECOND_ORDER])


@lru_cache(maxsize=64)
def auto_amplitude(params: WaterParams, surface_geometry: KernelGeometry, depth: float,
                   ior: float = 1.333) -> float:
    """RMS height (m) that puts the median first-focus distance at ``depth`` (m).

    The field is Gaussian, so its Hessian at a point is drawn from the kernel's
    (hxx, hyy, hxy) covariance; the median of :func:`first_focus` over
    AUTO_SAMPLES draws (fixed RNG) at unit amplitude is scaled, since focus
    depth goes as 1 / amplitude.
    """
    _check_positive("depth", depth, "the pool depth in metres")
    _check_positive("ior", ior, "a refractive index > 1")
    if ior <= 1:
        raise CausticsError(f"ior {ior} must exceed 1 for refraction to focus light")
    unit = build_kernel(replace(params, amplitude=1.0), surface_geometry, 1.0, second=True)
    cov = hessian_covariance(unit)
    values, vectors = np.linalg.eigh(cov)
    rng = np.random.default_rng(np.random.SeedSequence(0xF0C05))
    draws = (rng.standard_normal((AUTO_SAMPLES, 3)) * np.sqrt(np.clip(values, 0, None))
             ) @ vectors.T
    median = float(np.median(first_focus(draws[:, 0], draws[:, 1], draws[:, 2], ior)))
    return median / depth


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

    def frame(self, f: int) -> dict[str, np.ndarray]:
        """Frame ``f`` of every output, float64 ``(R, C)``; frame f + T is frame f."""
        # Integer phase m f mod T: frame T is bit-identical to frame 0.
        angle = 2 * np.pi * ((self.harmonics * f) % self.frames) / self.frames
        weight = np.where(2 * self.harmonics == self.frames, 1.0, 2.0) / self.frames
        cos, sin = weight * np.cos(angle), weight * np.sin(angle)
        return {name: _harmonic_sum(s, cos, sin) for name, s in self.spectra.items()}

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
