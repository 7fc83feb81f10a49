"""Ocean spectra, space-time kernels, analytic derivatives and the curvature statistics."""

import re

import numpy as np
import pytest

from caustics.core.errors import CausticsError
from caustics.water.kernel import (
    KernelOperator,
    build_kernel,
    expected_frame_variance,
    hessian_covariance,
    space_time_inner,
    window,
)
from caustics.water.surface import SurfaceParams, SurfaceSynthesizer
from caustics.water.waves import GRAVITY, SECOND_ORDER, KernelGeometry, WaterParams, jonswap

BAND = WaterParams(min_wavelength=0.25, max_wavelength=0.5, amplitude=0.003, wind_dir=0.3)


def rel(a, b):
    return np.linalg.norm(a - b) / np.linalg.norm(b)


def fd_gradient(table, dx):
    """Central differences inside the kernel grid: (d/dx east, d/dy north)."""
    gx = (table[:, 1:-1, 2:] - table[:, 1:-1, :-2]) / (2 * dx)
    gy = (table[:, :-2, 1:-1] - table[:, 2:, 1:-1]) / (2 * dx)  # row - 1 is north
    return gx, gy


def fd_error(n):
    geo = KernelGeometry(1.0 / n, n // 4, 16)
    kern = build_kernel(BAND, geo, 0.003)
    gx, gy = fd_gradient(kern.table("height"), geo.spacing)
    inner = (slice(None), slice(1, -1), slice(1, -1))
    return max(rel(gx, kern.table("grad_x")[inner]), rel(gy, kern.table("grad_y")[inner]))


def test_gradient_kernels_match_finite_differences_and_converge():
    coarse, fine = fd_error(32), fd_error(64)
    assert coarse < 0.1
    # Central differences are second order: halving dx should cut the error ~4x.
    assert fine < 0.35 * coarse


def test_curvature_kernels_match_finite_differences_of_gradients():
    geo = KernelGeometry(1.0 / 64, 16, 16)
    kern = build_kernel(BAND, geo, 0.003, second=True)
    gxx, gxy = fd_gradient(kern.table("grad_x"), geo.spacing)
    _, gyy = fd_gradient(kern.table("grad_y"), geo.spacing)
    inner = (slice(None), slice(1, -1), slice(1, -1))
    assert rel(gxx, kern.table("hxx")[inner]) < 0.05
    assert rel(gyy, kern.table("hyy")[inner]) < 0.05
    assert rel(gxy, kern.table("hxy")[inner]) < 0.05


def test_window_derivatives_are_analytic():
    geo = KernelGeometry(0.01, 20, 2)
    w = window(geo)
    gx, gy = fd_gradient(w[""][None], geo.spacing)
    assert rel(gx, w["x"][None, 1:-1, 1:-1]) < 0.01
    assert rel(gy, w["y"][None, 1:-1, 1:-1]) < 0.01
    assert w[""][20, 20] == 1.0 and w[""][20, 0] == 0.0  # 1 at the centre, 0 at r = K dx


def test_kernel_loop_closes_at_frame_T():
    geo = KernelGeometry(1.0 / 32, 8, 16)
    kern = build_kernel(WaterParams(min_wavelength=0.1, amplitude=0.003), geo, 0.003)
    for name in ("height", "grad_x", "grad_y"):
        scale = np.abs(kern.at(name, 0.0)).max()
        assert np.allclose(kern.at(name, 16.0), kern.at(name, 0.0), atol=1e-12 * scale)
        # Half-way frames differ: the check above is not vacuous.
        assert not np.allclose(kern.at(name, 8.5), kern.at(name, 0.0), atol=1e-3 * scale)


def layers_of(noise, active):
    """The operator's noise layers equivalent to time-domain noise ``(T, ...)``:
    its rfft at the kept harmonics, scaled to unit variance."""
    frames = noise.shape[0]
    spectrum = np.fft.rfft(noise, axis=0)[active]
    layers = np.empty((2 * len(active),) + noise.shape[1:])
    layers[0::2] = spectrum.real / np.sqrt(frames / 2)
    layers[1::2] = spectrum.imag / np.sqrt(frames / 2)
    return layers


def test_direct_space_time_sum_at_frame_T_equals_frame_0():
    """h(T) summed directly with g(T - t') (no wrap-around) over time-domain noise
    equals frame 0 of the operator on that noise's frequency-domain layers."""
    geo = KernelGeometry(1.0 / 32, 4, 8)
    kern = build_kernel(WaterParams(min_wavelength=0.1, loop_seconds=1.0), geo, 0.003)
    operator = KernelOperator(kern)
    assert operator.active[-1] == 3, "harmonic 4, the Nyquist one of 8 frames, is dropped"
    rng = np.random.default_rng(1)
    noise = rng.standard_normal((8, 14, 15))
    fast = operator.field(operator(layers_of(noise, operator.active))).frame(0)["height"]
    g = kern.at("height", 8 - np.arange(8))  # g(T - t'), t' = 0..T-1
    k = 4
    for i, j in [(0, 0), (3, 4), (5, 6)]:
        patch = noise[:, i: i + 2 * k + 1, j: j + 2 * k + 1][:, ::-1, ::-1]  # convolution
        assert np.isclose(np.sum(g * patch), fast[i, j], rtol=1e-9, atol=1e-15)


def test_frequency_domain_layers_have_the_statistics_of_white_noise():
    """Unit layers give each frame the expected variance sum(g^2), and frame T is frame 0."""
    geo = KernelGeometry(1.0 / 32, 4, 8)
    kern = build_kernel(WaterParams(min_wavelength=0.1, loop_seconds=1.0), geo, 0.003)
    operator = KernelOperator(kern)
    layers = np.random.default_rng(2).standard_normal((operator.layers, 400, 400))
    field = operator.field(operator(layers))
    frames = field.series()["height"]
    # Sampling error here is about 1 %; a wrong layer scale (sqrt(T) for sqrt(T/2)) is 100 %.
    np.testing.assert_allclose(frames.var(axis=(1, 2)), expected_frame_variance(kern),
                               rtol=0.03)
    assert np.array_equal(field.frame(8)["height"], frames[0])


@pytest.mark.parametrize("frames", [8, 9])  # an even and an odd loop
def test_space_time_inner_equals_the_tabulated_sum(frames):
    geo = KernelGeometry(1.0 / 32, 4, frames)
    kern = build_kernel(WaterParams(min_wavelength=0.1, loop_seconds=1.0, wind_dir=0.4), geo,
                        0.003, second=True)
    for a, b in [("height", "height"), ("hxx", "hyy"), ("hxx", "hxy"), ("grad_x", "grad_x")]:
        table = float(kern.table(a).ravel() @ kern.table(b).ravel())
        assert space_time_inner(kern, a, b) == pytest.approx(table, rel=1e-12)


@pytest.mark.parametrize("model", ["dispersive", "stam"])
def test_expected_variance_is_the_amplitude_in_every_frame(model):
    geo = KernelGeometry(1.0 / 32, 8, 16)
    kern = build_kernel(WaterParams(model=model, min_wavelength=0.1), geo, 0.004)
    var = expected_frame_variance(kern)
    assert np.allclose(var, 0.004**2, rtol=1e-9)
    # The kernel's own per-frame energy varies; only the time-invariant filter makes
    # the field stationary.
    energy = (kern.table("height") ** 2).sum(axis=(1, 2))
    assert energy.max() / energy.min() > 1.05


def _ring_wavenumber(coeff, dx):
    spec = np.abs(np.fft.fft2(coeff, s=(256, 256))) ** 2
    f = 2 * np.pi * np.fft.fftfreq(256, dx)
    k = np.hypot(f[None, :], f[:, None])
    return float((spec * k).sum() / spec.sum())


def test_dispersive_harmonics_follow_deep_water_dispersion():
    params = WaterParams(min_wavelength=0.08, max_wavelength=0.5, loop_seconds=2.0)
    geo = KernelGeometry(1.0 / 64, 32, 32)
    kern = build_kernel(params, geo, 0.003)
    resolution = 2 * np.pi / geo.radius
    checked = 0
    for m, coeff in zip(kern.harmonics, kern.coeffs["height"], strict=True):
        omega = 2 * np.pi * m / params.loop_seconds
        expect = omega**2 / GRAVITY
        # Away from the band edges, where the window's smear is one-sided.
        if 2 * np.pi / 0.5 + resolution < expect < 2 * np.pi / 0.08 - resolution:
            assert abs(_ring_wavenumber(coeff, geo.spacing) - expect) < 0.15 * resolution
            checked += 1
    assert checked >= 3


def test_stam_model_is_separable_in_space_and_time():
    geo = KernelGeometry(1.0 / 32, 8, 16)
    stam = build_kernel(WaterParams(model="stam", min_wavelength=0.1), geo, 0.003)
    disp = build_kernel(WaterParams(min_wavelength=0.1), geo, 0.003)
    def rank(kern):
        s = np.linalg.svd(kern.table("height").reshape(16, -1), compute_uv=False)
        return s[1] / s[0]
    assert rank(stam) < 1e-10
    assert rank(disp) > 0.1


def test_empty_band_is_an_error():
    geo = KernelGeometry(1.0 / 32, 8, 2)  # 2 frames: harmonic 1 is their Nyquist, none fits
    with pytest.raises(CausticsError, match=r"slow enough for 2 frames.*--frames 9 or more"):
        build_kernel(WaterParams(min_wavelength=0.1), geo, 0.003)


def test_unsampled_wavelength_is_an_error():
    with pytest.raises(CausticsError, match="min_wavelength"):
        build_kernel(WaterParams(min_wavelength=0.05), KernelGeometry(0.03, 4, 16), 0.003)


@pytest.mark.parametrize("kwargs, match", [
    ({"model": "tessendorf"}, "unknown water model"),
    ({"spectrum": "pm"}, "unknown spectrum"),
    ({"wind_speed": 0.0}, "wind_speed"),
    ({"min_wavelength": float("nan")}, "min_wavelength"),
    ({"loop_seconds": float("inf")}, "loop_seconds"),
    ({"amplitude": -1.0}, "amplitude"),
    ({"amplitude": "big"}, "amplitude"),
    ({"wind_dir": float("nan")}, "wind_dir"),
    ({"min_wavelength": 0.5, "max_wavelength": 0.4}, "must exceed"),
    ({"fetch": 0.0}, r"fetch 0.0 must be finite and > 0: give metres"),
    ({"fetch": -50.0}, r"fetch -50.0 must be finite and > 0"),
    ({"fetch": "far"}, r"fetch 'far' is not a number"),
    ({"spectrum": "phillips", "fetch": 30.0}, r"fetch 30 shapes the JONSWAP spectrum, which "
     r"--spectrum phillips does not use"),
    ({"spectrum": "phillips", "peak_enhancement": 2.0}, r"drop --peak-enhancement"),
    ({"peak_enhancement": 0.5}, r"peak_enhancement 0.5 must be >= 1: 1 is Pierson-Moskowitz"),
    ({"peak_enhancement": float("nan")}, "peak_enhancement nan must be finite"),
])
def test_bad_water_params(kwargs, match):
    with pytest.raises(CausticsError, match=match):
        WaterParams(**kwargs)


def jonswap_peak(params):
    """k_p = omega_p^2 / g (rad/m), omega_p = 22 (g^2/(U F))^(1/3) (Hasselmann et al. 1973)."""
    omega_p = 22.0 * (GRAVITY**2 / (params.wind_speed * params.fetch)) ** (1 / 3)
    return omega_p**2 / GRAVITY


@pytest.mark.parametrize("fetch, gamma", [(50.0, 3.3), (400.0, 1.0), (10.0, 7.0)])
def test_jonswap_peaks_at_k_p(fetch, gamma):
    params = WaterParams(spectrum="jonswap", fetch=fetch, peak_enhancement=gamma,
                         wind_dir=0.3)
    k_p = jonswap_peak(params)
    k = k_p * np.linspace(0.5, 2.0, 30001)
    density = jonswap(k * np.cos(0.3), k * np.sin(0.3), params)
    # Back to the frequency spectrum along the wind: undo the 1/k, the dk -> d omega
    # Jacobian g / (2 omega) and the small-wave cutoff.
    omega = np.sqrt(GRAVITY * k)
    cutoff = np.exp(-(k * params.min_wavelength / (2 * np.pi)) ** 2)
    per_omega = density * k * 2 * omega / GRAVITY / cutoff
    assert k[np.argmax(per_omega)] == pytest.approx(k_p, rel=2e-4)


def test_jonswap_with_gamma_1_is_pierson_moskowitz():
    params = WaterParams(spectrum="jonswap", peak_enhancement=1.0, wind_dir=0.3)
    f = np.linspace(-150.0, 150.0, 80)  # even: k = 0 is not sampled
    kx, ky = np.meshgrid(f, f)
    k = np.hypot(kx, ky)
    along = (kx * np.cos(0.3) + ky * np.sin(0.3)) ** 2 / k**2
    keep = (k > 0.3 * jonswap_peak(params)) & (along > 1e-3)
    # omega^-5 exp(-5/4 (omega_p/omega)^4) per rad/s is k^-4 exp(-5/4 (k_p/k)^2) per area.
    pm = (k**-4 * np.exp(-1.25 * (jonswap_peak(params) / k) ** 2) * along
          * np.exp(-(k * params.min_wavelength / (2 * np.pi)) ** 2))
    ratio = jonswap(kx, ky, params)[keep] / pm[keep]
    assert np.ptp(ratio) < 1e-12 * ratio.mean()
    # Peak enhancement multiplies by gamma^r, which is gamma at the peak (r = 1).
    def at_peak(gamma):
        water = WaterParams(spectrum="jonswap", peak_enhancement=gamma, wind_dir=0.0)
        return jonswap(np.array([jonswap_peak(water)]), np.zeros(1), water)[0]
    assert at_peak(3.3) / at_peak(1.0) == pytest.approx(3.3, rel=1e-12)


def test_hessian_covariance_is_the_unit_kernels_and_cached():
    geo = KernelGeometry(1.0 / 32, 8, 16)
    cov = hessian_covariance(BAND, geo)
    kern = build_kernel(BAND, geo, 0.003, second=True)
    expect = [[space_time_inner(kern, a, b) / 0.003**2 for b in SECOND_ORDER]
              for a in SECOND_ORDER]
    np.testing.assert_allclose(cov, expect, rtol=1e-12)
    assert np.all(np.linalg.eigvalsh(cov) > 0)
    assert hessian_covariance(BAND, geo) is cov and not cov.flags.writeable


# A 0.25 m tile of 16 steps holds the default 4-50 cm band cheaply: every frame count
# and loop length below is synthesised in a second or two.
LOOP_TILE = dict(tile_size=0.25, tile_res=16, kernel_half_width=4)


@pytest.mark.parametrize("loop_seconds", [0.5, 1.0, 2.0, 3.7])
def test_every_loop_moves_or_is_refused_with_a_frame_count_that_does(loop_seconds):
    """Over frame counts and loop lengths: a loop is either refused in one line that
    names a --frames that works, or no two of its frames are the same water."""
    water = WaterParams(loop_seconds=loop_seconds)
    for frames in range(2, 41):
        try:
            params = SurfaceParams(frames=frames, water=water, **LOOP_TILE)
        except CausticsError as exc:
            message = str(exc)
            assert "\n" not in message and "--frames" in message, message
            suggested = int(re.search(r"--frames (\d+)", message).group(1))
            assert suggested > frames
            SurfaceParams(frames=suggested, water=water, **LOOP_TILE)  # that one works
            continue
        assert all(2 * m < frames for m in params.band.harmonics), "below Nyquist"
        heights = SurfaceSynthesizer(params).spectrum(0).series()["height"]
        rms = float(heights.std())
        flat = heights.reshape(frames, -1)
        gaps = np.abs(flat[:, None, :] - flat[None, :, :]).max(axis=2)
        gaps[np.arange(frames), np.arange(frames)] = np.inf
        assert gaps.min() > 1e-3 * rms, (frames, loop_seconds, params.band.harmonics)


def test_the_strobe_of_the_issue_is_refused_and_its_fix_works():
    """8 frames of the default 2 s loop once kept only harmonic 4, their Nyquist: frames
    0, 2, 4, 6 were one picture and 1, 3, 5, 7 another."""
    with pytest.raises(CausticsError, match=r"slow enough for 8 frames.*--frames 9 or more"):
        SurfaceParams(tile_res=64, frames=8)
    with pytest.raises(CausticsError, match=r"repeat every 5 frames.*--frames 11"):
        SurfaceParams(tile_res=64, frames=10)   # harmonic 4 alone, of 10 frames
    assert SurfaceParams(tile_res=64, frames=11).band.harmonics == (4, 5)


def test_auto_amplitude_keeps_the_whole_seas_height_when_frames_cut_the_band():
    """Amplitude auto focuses the whole band at the depth; a loop too short for the
    fast waves drops them instead of raising the slow ones (an 8-frame bake once
    reported 11.9 mm where 32 frames give 2.2 mm)."""
    whole = SurfaceParams(tile_res=64, frames=32)
    for frames in (9, 11, 16, 24):
        cut = SurfaceParams(tile_res=64, frames=frames)
        assert cut.band.harmonics == tuple(h for h in whole.band.harmonics if 2 * h < frames)
        # Fewer waves, less height: never more than the whole sea's.
        assert 0.5 * whole.amplitude < cut.amplitude < whole.amplitude
    assert SurfaceParams(tile_res=64, frames=27).amplitude == pytest.approx(
        whole.amplitude, rel=1e-12)
