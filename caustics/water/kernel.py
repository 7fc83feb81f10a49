"""Wind-driven water: an ocean spectrum turned into a windowed space-time kernel.

This module owns the space-time kernel built from a spectrum of
:mod:`caustics.water.waves`, the field operator, and the water's statistics such
as the curvature covariance (:func:`hessian_covariance`).  What the light does
with that curvature (the first focus, amplitude "auto") is
:mod:`caustics.light.optics`'.

The height field is ``h = g (*) w``: white space-time noise ``w`` (unit
variance per lattice sample and frame) convolved with a kernel ``g(t, x)``,
circularly over time (period ``frames``) and as a valid convolution over space
(support radius ``K*dx``).  It is a time-invariant filter of stationary noise,
so every frame has the same expected variance ``sum(g**2)``, and the loop is
exact: frame T is frame 0.

The kernel has only a few temporal harmonics, so the noise is drawn where it
matters, in the temporal frequency domain: the rfft over T frames of unit
white noise has, at each harmonic 0 < m < T/2, independent real and imaginary
parts ~ N(0, T/2), independent across harmonics (the loop keeps no harmonic at
T/2, whose wave would only flip sign from frame to frame).  :class:`KernelOperator`
scales two standard-normal noise layers per kept harmonic accordingly, so the
field has exactly the statistics of filtered time-domain noise, while a tile
holds its outputs' spectra at those harmonics (:class:`FieldSpectrum`) instead
of all T frames: memory does not grow with T.

Kernel (both models), with ``A(k) = sqrt(S(k))``, ``S = SPECTRA[spectrum]``, on the band
``min_wavelength <= 2*pi/|k| <= max_wavelength``::

    dispersive:  g(t, x) = win(x) * sum_k A(k) cos(k.x - omega_m(k) t)
    stam:        g(t, x) = f(t) * win(x) * sum_k A(k) cos(k.x)

``omega_m = 2*pi*m/loop_seconds`` with ``m = max(1, round(sqrt(G|k|) *
loop_seconds / (2*pi)))``: deep-water dispersion quantised to the loop's
harmonics (gravity waves only; no surface tension).  Components with
``m >= frames/2`` (temporal Nyquist) are dropped.  Stam's temporal filter ``f``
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

from caustics.water.waves import (
    FIRST_ORDER,
    SECOND_ORDER,
    KernelGeometry,
    SpaceTimeKernel,
    WaterParams,
    _check_positive,
    _fast_length,
    _grid_size,
    band_components,
)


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


def band_energy(params: WaterParams, geometry: KernelGeometry) -> float:
    """The height variance (m^2, relative) that the loop's kept band carries per
    frame, before any amplitude: what dropping harmonics takes from the sea."""
    kernel = _raw_first_order(_shape_of(params), geometry)
    return space_time_inner(kernel, "height", "height") / geometry.frames


# Steeper than any water, as an RMS slope: Cox & Munk (1954) measured about 0.3 under
# a 20 m/s wind, and a Stokes wave breaks where its slope reaches 0.58 (30 degrees),
# which a random sea with RMS slope 0.5 (27 degrees) passes everywhere.
MAX_RMS_SLOPE = 0.5


def space_time_inner(kernel: SpaceTimeKernel, a: str, b: str) -> float:
    """sum over the T frames and the kernel grid of g_a * g_b, without a T-frame table.

    Discrete orthogonality of the loop harmonics (distinct, 1 <= m < T/2):
    (T / 2) sum_m sum_x Re(c_a conj(c_b)).
    """
    ca, cb = kernel.coeffs[a], kernel.coeffs[b]
    return float(0.5 * kernel.geometry.frames * np.sum((ca * np.conj(cb)).real))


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


class KernelOperator:
    """The field operator of a kernel, for :mod:`caustics.water.noise`'s builders.

    Maps noise layers ``(2H, R+2K, C+2K)`` (standard normal; layers 2h, 2h+1
    are the real and imaginary parts of the noise spectrum at kept harmonic
    ``active[h]``) to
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
        self._spectra = {n: self._kernel_spectrum(kernel.coeffs[n], offset) for n in names}
        self._padded: dict[tuple[int, int], dict[str, np.ndarray]] = {}

    @property
    def layers(self) -> int:
        """Noise layers per lattice point: two per kept harmonic."""
        return 2 * len(self.active)

    def _kernel_spectrum(self, coeffs: np.ndarray, offset: float) -> np.ndarray:
        """rfft over the T frames of ``g(t + offset)`` at the kept harmonics, in closed form.

        For ``g(t) = Re c exp(-2 pi i m t / T)``: ``(T/2) conj(c) exp(2 pi i m offset / T)``
        (0 < m < T/2; no T-frame table needed).
        """
        frames = self.kernel.geometry.frames
        per_harmonic = np.zeros((len(self.active),) + coeffs.shape[1:], dtype=complex)
        np.add.at(per_harmonic, np.searchsorted(self.active, self.kernel.harmonics), coeffs)
        shift = np.exp(2j * np.pi * self.active * offset / frames)[:, None, None]
        return 0.5 * frames * np.conj(per_harmonic) * shift

    def _noise_spectrum(self, layers: np.ndarray) -> np.ndarray:
        """The rfft over time of unit white noise at the kept harmonics, from its layers."""
        frames = self.kernel.geometry.frames
        return (layers[0::2] + 1j * layers[1::2]) * math.sqrt(frames / 2)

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

        field(t) = (2/T) Re sum_{0<m<T/2} S_m exp(+2 pi i m t / T)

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
        """The irfft's weight per kept harmonic, ``(H,)``: 2/T (no harmonic is at T/2)."""
        return np.full(len(self.harmonics), 2.0 / self.frames)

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
