"""The benchmarks' other coverage passes give the bake's maps: vertex pulling equals
the geometry shader to float32 rounding, and photon splatting converges to it."""

from __future__ import annotations

import numpy as np
import pytest

from benchmarks.coverage import PulledRenderer
from benchmarks.photons import PhotonSplatter
from caustics.bake.maps import tile_grid
from caustics.transport.refraction import CausticRenderer
from caustics.water.surface import SurfaceSynthesizer

from .golden import SMALL_BAKE
from .test_evaluate import OBLIQUE


def _renderer(cls, gl, params, spectrum, **kwargs):
    renderer = cls(gl, params.surface.tile_res, **kwargs)
    renderer.set_tile((0.0, 0.0, params.surface.tile_size, params.surface.tile_size))
    renderer.load_spectrum(spectrum)
    return renderer


@pytest.mark.parametrize("params", [SMALL_BAKE, OBLIQUE], ids=["mono", "oblique-rgb"])
@pytest.mark.parametrize("instanced", [True, False], ids=["instanced", "indexed"])
def test_vertex_pulling_gives_the_geometry_shaders_maps(gl, params, instanced):
    spectrum = SurfaceSynthesizer(params.rendered_surface).spectrum(20)
    grid, _, _ = tile_grid(params, spectrum)
    shader = _renderer(CausticRenderer, gl, params, spectrum)
    pulled = _renderer(PulledRenderer, gl, params, spectrum, instanced=instanced)
    try:
        for f in (0, 3):
            expected = shader.render_frame(f, grid, params.optics())
            actual = pulled.render_frame(f, grid, params.optics())
            assert expected.max() > 0
            np.testing.assert_allclose(actual, expected, rtol=1e-5, atol=1e-6 * expected.max())
    finally:
        shader.release()
        pulled.release()


def test_photon_maps_converge_to_the_exact_map(gl):
    spectrum = SurfaceSynthesizer(SMALL_BAKE.rendered_surface).spectrum(5)
    grid, _, _ = tile_grid(SMALL_BAKE, spectrum)
    light = SMALL_BAKE.optics()
    renderer = _renderer(CausticRenderer, gl, SMALL_BAKE, spectrum)
    splatter = PhotonSplatter(gl, renderer)
    try:
        exact = renderer.render_frame(2, grid, light)
        errors = []
        for photons in (1 << 12, 1 << 16, 1 << 20):
            image = splatter.splat(photons, grid, light)
            assert image.sum() == pytest.approx(exact.sum(), rel=2e-3)  # same flux
            errors.append(np.abs(image - exact).sum() / exact.sum())
        assert errors[0] > errors[1] > errors[2] and errors[2] < 0.02, errors
    finally:
        splatter.release()
        renderer.release()
