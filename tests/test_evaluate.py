"""Surface frames summed on the GPU (caustics.transport.evaluate) and the margins bounded from
the spectra: against the float64 numpy path, within the stated float32 bound."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from caustics.bake.maps import tile_grid
from caustics.light import optics
from caustics.model.params import BakeParams
from caustics.tiling.ammann import EAST, NORTH, SOUTH, WEST
from caustics.transport.evaluate import SurfaceEvaluator, float32_error_bound
from caustics.transport.refraction import CausticRenderer
from caustics.water.surface import SurfaceSynthesizer, vertex_xy
from caustics.water.waves import FIRST_ORDER

from .golden import SMALL_BAKE

# An oblique sun in RGB: dispersion and the mean shift both widen the margin.
OBLIQUE = replace(SMALL_BAKE, rgb=True, sun_elevation=40.0, sun_azimuth=30.0)


@pytest.fixture(scope="module")
def synth():
    return SurfaceSynthesizer(SMALL_BAKE.rendered_surface)


def gpu_frames(gl, spectrum, frames):
    """Frames of ``spectrum`` evaluated on the GPU: {name: float32 (R, C)} per frame."""
    rows, cols = spectrum.spectra["height"].shape[1:]
    evaluator = SurfaceEvaluator(gl.ctx, rows - 1, cols - 1)
    target = gl.ctx.buffer(reserve=rows * cols * 12)
    try:
        evaluator.load(spectrum)
        out = []
        for f in frames:
            evaluator.evaluate(f, target)
            values = np.frombuffer(target.read(), "f4").reshape(rows, cols, 3)
            out.append({name: values[..., k] for k, name in enumerate(FIRST_ORDER)})
        return out
    finally:
        target.release()
        evaluator.release()


def test_gpu_frames_are_within_the_float32_bound(gl, synth):
    spectrum = synth.spectrum(9)
    bound = float32_error_bound(spectrum)
    frames = range(spectrum.frames + 1)
    for f, gpu in zip(frames, gpu_frames(gl, spectrum, frames), strict=True):
        exact = spectrum.frame(f)
        for name in FIRST_ORDER:
            assert np.all(np.abs(gpu[name] - exact[name]) <= bound[name]), (f, name)
            # The bound is tight enough to matter: ~1e-6 of the field's size.
            assert bound[name].max() <= 3e-6 * spectrum.bound({name: 1.0}).max()
    last, first = gpu_frames(gl, spectrum, (spectrum.frames, 0))
    for name in FIRST_ORDER:
        assert np.array_equal(last[name], first[name]), "frame T is frame 0 exactly"


def test_gpu_frames_keep_shared_borders_bit_identical(gl, synth):
    keys = [synth.variants.edge_keys(v) for v in range(synth.partition.n_tiles)]
    frames = (0, 3)
    tiles = {t: gpu_frames(gl, synth.spectrum(t), frames) for t in range(24)}
    n, pairs = SMALL_BAKE.surface.tile_res, 0
    for a in tiles:
        for b in tiles:
            for f in range(len(frames)):
                for name in FIRST_ORDER:
                    if keys[a][EAST] == keys[b][WEST]:
                        assert np.array_equal(tiles[a][f][name][:, n], tiles[b][f][name][:, 0])
                        pairs += 1
                    if keys[a][SOUTH] == keys[b][NORTH]:
                        assert np.array_equal(tiles[a][f][name][n], tiles[b][f][name][0])
                        pairs += 1
    assert pairs > 20


@pytest.mark.parametrize("params", [SMALL_BAKE, OBLIQUE], ids=["mono", "oblique-rgb"])
def test_gpu_path_maps_match_the_numpy_path(gl, params):
    """The float32 frame error (~1e-6 of the slopes) moves images by ~1e-5 pixels:
    maps agree to 1e-5 in relative L1 and 1e-4 of the peak in any pixel."""
    synth = SurfaceSynthesizer(params.rendered_surface)
    renderer = CausticRenderer(gl, params.surface.tile_res)
    size, light = params.surface.tile_size, params.optics()
    try:
        renderer.set_tile((0.0, 0.0, size, size))
        for tile in (5, 72):
            spectrum = synth.spectrum(tile)
            grid, _, _ = tile_grid(params, spectrum)
            renderer.load_spectrum(spectrum)
            for f in (0, 4):
                gpu = renderer.render_frame(f, grid, light)
                frame = spectrum.frame(f)
                cpu = renderer.render(*(frame[k].astype("f4") for k in FIRST_ORDER), grid, light)
                assert cpu.sum() > 0
                assert np.abs(gpu - cpu).sum() <= 1e-5 * np.abs(cpu).sum()
                assert np.abs(gpu - cpu).max() <= 1e-4 * cpu.max()
    finally:
        renderer.release()


def exact_reach(params, spectrum, shift):
    """The per-frame numpy margin the bound replaced: the largest per-axis distance (m)
    over every frame, vertex and extreme ior of a floor hit from its vertex + shift."""
    light, size = params.optics(), params.surface.tile_size
    xy = vertex_xy((0.0, 0.0, size, size), params.surface.tile_res)
    reach = 0.0
    for f in range(spectrum.frames):
        frame = spectrum.frame(f)
        for ior in {min(light.ior), max(light.ior)}:
            hits, _ = optics.floor_hits(xy, frame["height"], frame["grad_x"], frame["grad_y"],
                                        light.sun, ior, params.depth)
            reach = max(reach, float(np.abs(hits - xy - shift).max()))
    return reach


@pytest.mark.parametrize("params", [SMALL_BAKE, OBLIQUE], ids=["mono", "oblique-rgb"])
def test_bounded_margins_hold_all_the_light(params: BakeParams):
    """Every ray of every frame lands inside its map (a triangle's light lies in the
    hull of its vertices' hits, so no light is lost), and the bound's margin is at
    most a few pixels wider than the exact per-frame one."""
    synth = SurfaceSynthesizer(params.rendered_surface)
    light, p = params.optics(), params.pixel_size
    size, n = params.surface.tile_size, params.surface.tile_res
    xy = vertex_xy((0.0, 0.0, size, size), n)
    shift = optics.mean_shift(light.sun, light.ior[0], params.depth)
    for tile in (0, 16, 40, 72):
        spectrum = synth.spectrum(tile)
        grid, margin, _ = tile_grid(params, spectrum)
        x0, y0, x1, y1 = grid.rect
        for f in range(spectrum.frames):
            frame = spectrum.frame(f)
            for ior in light.ior:
                hits, _ = optics.floor_hits(xy, frame["height"], frame["grad_x"],
                                            frame["grad_y"], light.sun, ior, params.depth)
                assert hits[..., 0].min() > x0 + p and hits[..., 0].max() < x1 - p
                assert hits[..., 1].min() > y0 + p and hits[..., 1].max() < y1 - p
        exact = math.ceil(exact_reach(params, spectrum, shift) / p) + 1
        assert exact <= margin <= exact + 4, (tile, margin, exact)
