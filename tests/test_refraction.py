"""The GL caustic pass against analytic cases and the independent CPU reference."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from caustics.core.errors import CausticsError
from caustics.light import optics
from caustics.light.optics import Optics
from caustics.model.params import BakeParams
from caustics.model.reference import reference_map
from caustics.transport.refraction import CausticRenderer, MapGrid
from caustics.water.surface import SurfaceParams
from caustics.water.waves import WaterParams

T0 = 1.0 - ((1.333 - 1.0) / (1.333 + 1.0)) ** 2   # normal-incidence transmittance


def waves(n: int, amplitude: float, size: float = 1.0, seed: int = 0):
    """A smooth random periodic surface on an (n+1)^2 grid with exact gradients."""
    rng = np.random.default_rng(seed)
    j = np.arange(n + 1) / n * size
    x, y = np.meshgrid(j, size - j)
    h, gx, gy = (np.zeros_like(x) for _ in range(3))
    for _ in range(6):
        kx, ky = rng.integers(-4, 5, 2) * 2 * np.pi / size
        phase, a = rng.uniform(0, 2 * np.pi), amplitude * rng.uniform(0.3, 1.0)
        arg = kx * x + ky * y + phase
        h += a * np.sin(arg)
        gx += a * kx * np.cos(arg)
        gy += a * ky * np.cos(arg)
    return h, gx, gy


def render(gl, h, gx, gy, grid, light, size=1.0):
    renderer = CausticRenderer(gl, h.shape[0] - 1)
    try:
        renderer.set_tile((0.0, 0.0, size, size))
        return renderer.render(h.astype("f4"), gx.astype("f4"), gy.astype("f4"), grid, light)
    finally:
        renderer.release()


def reference(h, gx, gy, grid, light, channel=0):
    return reference_map(h, gx, gy, (0, 0, 1, 1), grid.rect, (grid.rows, grid.cols),
                         depth=light.depth, ior=light.ior[channel], sun=light.sun,
                         fresnel=light.fresnel, absorption=light.absorption[channel])


GRID = MapGrid(x0=-0.25, y1=1.25, pixel_size=1 / 48, rows=72, cols=72)


def test_flat_surface_gives_transmittance(gl):
    z = np.zeros((33, 33))
    img = render(gl, z, z, z, GRID, Optics(depth=2.0))
    lit = img[12:60, 12:60]
    np.testing.assert_allclose(lit, T0, rtol=1e-3)   # the issue's +-0.1 %
    assert img[:12].max() == 0 and img[60:].max() == 0
    assert img.sum() * GRID.pixel_size**2 == pytest.approx(T0, rel=1e-5)


def test_flat_surface_oblique_sun_is_shifted_and_dimmed(gl):
    sun = optics.sun_direction(60.0, 90.0)          # sun in the east: light moves west
    z = np.zeros((33, 33))
    light = Optics(depth=0.3, sun=sun)
    img = render(gl, z, z, z, GRID, light)
    cos_i = -sun[2]
    expected = float(optics.fresnel_transmittance(np.array(cos_i), 1.333)) * cos_i
    shift = optics.mean_shift(sun, 1.333, 0.3)[0] / GRID.pixel_size
    inner = img[16:56, 12 + int(np.ceil(shift)) + 1: 60 + int(np.floor(shift)) - 1]
    np.testing.assert_allclose(inner, expected, rtol=1e-3)
    cols = np.nonzero(img.sum(0))[0]
    assert cols[0] == pytest.approx(12 + shift, abs=1.0)


def test_absorption_is_beer_lambert(gl):
    z = np.zeros((17, 17))
    img = render(gl, z, z, z, GRID, Optics(depth=1.5, absorption=(0.4,)))
    np.testing.assert_allclose(img[20:50, 20:50], T0 * np.exp(-0.4 * 1.5), rtol=1e-3)


@pytest.mark.parametrize("n,amplitude,depth", [(32, 0.004, 2.0), (24, 0.008, 1.0),
                                               (40, 0.002, 3.0)])
def test_matches_cpu_reference(gl, n, amplitude, depth):
    h, gx, gy = waves(n, amplitude, seed=n)
    light = Optics(depth=depth)
    gpu = render(gl, h, gx, gy, GRID, light)
    ref = reference(h, gx, gy, GRID, light)
    assert ref.flux_lost < 1e-9
    # Same model, exact coverage on both sides: only float32 rounding differs.
    rel_l1 = np.abs(gpu - ref.irradiance).sum() / ref.irradiance.sum()
    assert rel_l1 < 2e-3, rel_l1
    assert gpu.max() > 3 * T0, "the test surface must actually focus light"


def test_energy_is_conserved_for_sub_pixel_triangles(gl):
    """A fine surface grid on a coarse map: nearly every refracted triangle is far
    below a pixel, and the brightest caustics are folds of such triangles."""
    h, gx, gy = waves(96, 0.006, seed=3)
    grid = MapGrid(x0=-0.5, y1=1.5, pixel_size=1 / 12, rows=24, cols=24)
    light = Optics(depth=2.0)
    gpu = render(gl, h, gx, gy, grid, light)
    ref = reference(h, gx, gy, grid, light)
    energy = gpu.sum(dtype=np.float64) * grid.pixel_size**2
    assert energy == pytest.approx(ref.flux_in, rel=1e-4)
    np.testing.assert_allclose(gpu, ref.irradiance, rtol=2e-3, atol=1e-3)


def test_degenerate_images_keep_their_flux(gl):
    """A lens focusing exactly on the floor squeezes triangles to points."""
    n, depth, c = 32, 1.0, 1 - 1 / 1.333
    j = np.arange(n + 1) / n
    x, y = np.meshgrid(j, 1 - j)
    # h = -(r^2)/(2 c D): every ray meets the floor at the tile centre (paraxially).
    curv = 1 / (c * depth)
    h = -0.5 * curv * ((x - 0.5) ** 2 + (y - 0.5) ** 2) * 0.02
    gx, gy = -curv * (x - 0.5) * 0.02, -curv * (y - 0.5) * 0.02
    light = Optics(depth=depth, fresnel=False)
    gpu = render(gl, h, gx, gy, GRID, light)
    ref = reference(h, gx, gy, GRID, light)
    assert gpu.sum() * GRID.pixel_size**2 == pytest.approx(ref.flux_in, rel=1e-4)
    np.testing.assert_allclose(gpu, ref.irradiance, rtol=2e-3, atol=1e-2)


def test_rgb_dispersion_separates_channels(gl):
    h, gx, gy = waves(32, 0.004, seed=9)
    light = Optics(depth=3.0, ior=optics.WATER_IOR_RGB, absorption=(0.3, 0.05, 0.02))
    img = render(gl, h, gx, gy, GRID, light)
    assert img.shape == (72, 72, 3)
    for c in range(3):
        ref = reference(h, gx, gy, GRID, light, channel=c)
        rel_l1 = np.abs(img[..., c] - ref.irradiance).sum() / ref.irradiance.sum()
        assert rel_l1 < 2e-3
    assert not np.allclose(img[..., 0], img[..., 2], rtol=1e-2)


_BACKEND = """
import sys, numpy as np
from caustics.gl.context import create_context
from tests.test_refraction import GRID, render, waves
from caustics.transport.refraction import Optics
h, gx, gy = waves(32, 0.004, seed=1)
np.save(sys.argv[2], render(create_context(sys.argv[1]), h, gx, gy, GRID, Optics(depth=2.0)))
"""


@pytest.mark.subprocess
def test_egl_and_osmesa_agree(tmp_path):
    images = []
    for backend in ("egl", "osmesa"):
        out = tmp_path / f"{backend}.npy"
        done = subprocess.run([sys.executable, "-c", _BACKEND, backend, str(out)],
                              capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stderr
        images.append(np.load(out))
    # Both are llvmpipe here; on other drivers float rounding may differ slightly.
    np.testing.assert_allclose(images[0], images[1], rtol=1e-5, atol=1e-6)


@pytest.mark.parametrize("elevation", [90.0, 75.0, 50.0, 30.0])
def test_focusing_gain_matches_the_refraction(elevation):
    """The analytic gain equals the measured floor displacement per unit slope in
    the plane of incidence, relative to a vertical sun's."""
    def per_slope(sun):
        eps, depth = 1e-6, 2.0
        hits = [optics.floor_hits(np.zeros(2), np.array(0.0), np.array(g), np.array(0.0),
                                  sun, 1.333, depth)[0][0] for g in (-eps, eps)]
        return abs(hits[1] - hits[0]) / (2 * eps)

    sun = optics.sun_direction(elevation, 90.0)   # light travels west, along x
    gain = optics.focusing_gain(sun, 1.333)
    assert gain == pytest.approx(per_slope(sun) / per_slope((0.0, 0.0, -1.0)), rel=1e-5)
    assert (gain == 1.0) == (elevation == 90.0)


def test_auto_amplitude_follows_an_oblique_sun():
    surface = SurfaceParams(tile_res=24, kernel_half_width=6, frames=7, depth=1.0,
                            water=WaterParams(min_wavelength=0.1, max_wavelength=0.45,
                                              loop_seconds=1.0))
    overhead = BakeParams(surface=surface, map_res=32)
    low_sun = BakeParams(surface=surface, map_res=32, sun_elevation=45.0)
    gain = optics.focusing_gain(low_sun.optics().sun, 1.333)
    assert gain > 1.5
    # The first focus scales as 1/amplitude, so the oblique sun needs gain times less.
    assert low_sun.rendered_surface.amplitude == pytest.approx(
        overhead.rendered_surface.amplitude / gain, rel=1e-9)
    assert low_sun.surface == overhead.surface, "the bake does not change its surface"
    assert low_sun.to_dict()["focus_gain"] == gain


def test_first_focus_is_set_by_the_most_concave_curvature():
    c = 1.0 - 1.0 / 1.333
    # Curvatures -2 and +1 per metre along axes turned by 30 degrees: only the
    # trough focuses, at 1 / (2 c), wherever the axes point.
    turn = np.radians(30.0)
    rot = np.array([[np.cos(turn), -np.sin(turn)], [np.sin(turn), np.cos(turn)]])
    h = rot @ np.diag([-2.0, 1.0]) @ rot.T
    assert optics.first_focus(h[0, 0], h[1, 1], h[0, 1]) == pytest.approx(1 / (2 * c))
    assert optics.first_focus(np.array(2.0), np.array(1.0), np.array(0.5)) == np.inf


def test_amplitude_for_focus_scales_with_depth_and_curvature():
    cov = np.array([[4.0e4, 1.0e4, 0.0], [1.0e4, 3.0e4, 0.0], [0.0, 0.0, 1.0e4]])  # 1/m^2
    unit = optics.amplitude_for_focus(cov, 1.0)
    # Focus depth goes as 1 / amplitude and as 1 / curvature.
    assert optics.amplitude_for_focus(cov, 2.5) == pytest.approx(unit / 2.5, rel=1e-12)
    assert optics.amplitude_for_focus(4 * cov, 1.0) == pytest.approx(unit / 2, rel=1e-12)
    # A stronger lens (higher index) focuses sooner, so needs a smaller amplitude.
    assert optics.amplitude_for_focus(cov, 1.0, ior=1.5) < unit


@pytest.mark.parametrize("depth, ior, match", [
    (0.0, 1.333, "depth 0.0 must be finite and > 0"),
    (float("nan"), 1.333, "depth nan"),
    (1.0, 1.0, "ior 1.0 must be finite and exceed 1"),
])
def test_amplitude_for_focus_rejects_bad_inputs(depth, ior, match):
    with pytest.raises(CausticsError, match=match):
        optics.amplitude_for_focus(np.eye(3), depth, ior)
