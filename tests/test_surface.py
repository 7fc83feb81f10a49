"""Water-surface tiles: seamless edges, loop closure, statistics, export and CLI."""

import json
from dataclasses import replace

import numpy as np
import pytest

from caustics import formats
from caustics.cli import main
from caustics.core.errors import CausticsError
from caustics.exports.surface import export_surface
from caustics.formats.surface import SURFACE, map_name
from caustics.io.exr import read_exr
from caustics.light.optics import first_focus, normals
from caustics.model.params import BakeParams
from caustics.tiling import ammann as tiling
from caustics.tiling.ammann import EAST, NORTH, SOUTH, WEST
from caustics.tiling.variants import SCHEMES, variant_set
from caustics.water.noise import assemble
from caustics.water.surface import (
    SurfaceParams,
    SurfaceSynthesizer,
    assemble_tiles,
    synthesize_global,
    synthesize_tiles,
)
from caustics.water.waves import SPECTRA, WaterParams, harmonic_of

from .conftest import run_caustics

NAMES = ("height", "grad_x", "grad_y")
SMALL = SurfaceParams(tile_res=16, kernel_half_width=4, frames=8, seed=3,
                      water=WaterParams(min_wavelength=0.15, max_wavelength=0.6,
                                        loop_seconds=1.0, amplitude=0.003))


@pytest.fixture(scope="module")
def small():
    return synthesize_tiles(SMALL)


def cells(params, tiles_with_margin):
    """The variant ids of the inner cells of a tiling window with a one-tile margin."""
    return variant_set(params.corners).assign(tiles_with_margin)


def test_shapes_and_dtype(small):
    count = len(variant_set(SMALL.corners).variants)
    assert count == 73, "the star scheme's variants of 16 Ammann tiles + the periodic one"
    for name in NAMES:
        values = getattr(small, name)
        assert values.shape == (count, 8, 17, 17) and values.dtype == np.float32


@pytest.mark.parametrize("corners", SCHEMES)
def test_matching_edges_are_identical(corners):
    # float64 straight from the FFTs, whose rounding depends on array size: only
    # the shared border profiles make these equal.
    params = replace(SMALL, corners=corners)
    synth = SurfaceSynthesizer(params)
    keys = [synth.variants.edge_keys(v) for v in range(synth.partition.n_tiles)]
    built = np.stack([synth.tile(t)["height"] for t in range(len(keys))])
    n, pairs = SMALL.tile_res, 0
    for a in range(len(keys)):
        for b in range(len(keys)):
            if keys[a][EAST] == keys[b][WEST]:
                assert np.array_equal(built[a, :, :, n], built[b, :, :, 0]), (a, b)
                pairs += 1
            if keys[a][SOUTH] == keys[b][NORTH]:
                assert np.array_equal(built[a, :, n, :], built[b, :, 0, :]), (a, b)
                pairs += 1
    assert pairs > 60


@pytest.mark.parametrize("corners", SCHEMES)
@pytest.mark.parametrize("window", [tiling.aperiodic(7, 6, seed=1), tiling.periodic(5, 4)],
                         ids=["aperiodic", "periodic"])
def test_assembled_tiling_equals_global_synthesis(window, corners):
    """Seamless by construction, for every corner scheme: the tiles laid out equal the
    same operator on one global noise field."""
    params = replace(SMALL, corners=corners)
    tiles = cells(params, window)
    synth = SurfaceSynthesizer(params)
    built = {int(t): synth.tile(int(t)) for t in np.unique(tiles)}
    whole = synthesize_global(params, tiles)
    for name in NAMES:
        laid = assemble([built.get(t, built[int(tiles[0, 0])])[name]
                         for t in range(max(built) + 1)], tiles, SMALL.tile_res)
        scale = np.abs(whole[name]).max()
        # Same noise, different FFT sizes: equal to float64 rounding.
        np.testing.assert_allclose(laid, whole[name], rtol=1e-9, atol=1e-9 * scale)


def test_float32_tiles_assemble_seamlessly(small):
    """Every tile's block of the assembled float32 tiling is that tile exactly: the
    border rows and columns that neighbours share agree bit for bit (a seam would
    leave one of the two tiles different from the assembled array)."""
    tiles = cells(SMALL, tiling.aperiodic(5, 5, seed=4))
    laid = assemble_tiles(small, tiles)
    n = small.params.tile_res
    assert laid["height"].shape == (small.params.frames, 3 * n + 1, 3 * n + 1)
    for name in NAMES:
        for (r, c), t in np.ndenumerate(tiles):
            block = laid[name][:, r * n: r * n + n + 1, c * n: c * n + n + 1]
            assert np.array_equal(block, getattr(small, name)[t]), (name, r, c)


def test_frame_T_equals_frame_0():
    at_zero = SurfaceSynthesizer(SMALL).tile(6)
    at_loop = SurfaceSynthesizer(SMALL, offset=SMALL.frames).tile(6)
    shifted = SurfaceSynthesizer(SMALL, offset=1).tile(6)
    for name in NAMES:
        scale = np.abs(at_zero[name]).max()
        np.testing.assert_allclose(at_loop[name], at_zero[name], atol=1e-9 * scale)
        # offset 1 is one frame later: the time axis really is being shifted.
        np.testing.assert_allclose(shifted[name], np.roll(at_zero[name], -1, axis=0),
                                   atol=1e-9 * scale)
        assert not np.allclose(shifted[name], at_zero[name], atol=1e-3 * scale)


def test_tile_is_the_stack_of_its_spectrum_frames():
    synth = SurfaceSynthesizer(SMALL)
    spectrum = synth.spectrum(6)
    assert spectrum.frames == SMALL.frames
    tile = synth.tile(6)
    for name in NAMES:
        frames = np.stack([spectrum.frame(f)[name] for f in range(spectrum.frames)])
        assert frames.shape == (8, 17, 17) and frames.dtype == np.float64
        assert np.array_equal(tile[name], frames)
        assert np.array_equal(spectrum.frame(SMALL.frames)[name], frames[0])


def test_tile_state_does_not_grow_with_the_frame_count():
    # SMALL's band needs harmonics up to 4 only: 32 and 128 frames keep the same ones.
    sizes = {}
    for frames in (32, 128):
        synth = SurfaceSynthesizer(replace(SMALL, frames=frames))
        spectrum = synth.spectrum(6)
        sizes[frames] = (spectrum.nbytes, synth.partition.tile_noise(6).nbytes,
                         tuple(spectrum.harmonics))
        assert spectrum.frame(frames - 1)["height"].shape == (17, 17)
    assert sizes[32] == sizes[128]
    assert sizes[32][0] == 3 * len(sizes[32][2]) * 17 * 17 * 16  # complex128 per harmonic


def test_determinism():
    a = synthesize_tiles(SMALL)
    b = synthesize_tiles(SMALL)
    c = synthesize_tiles(replace(SMALL, seed=4))
    assert np.array_equal(a.height, b.height) and np.array_equal(a.grad_x, b.grad_x)
    assert not np.allclose(a.height, c.height)


# Statistics: 2 m tiles, 64 samples, band 0.1-0.5 m, 16 frames; several seeds because
# one seed has only 16 distinct tiles (an assembled surface repeats them).
STATS_WATER = WaterParams(min_wavelength=0.1, max_wavelength=0.5, amplitude=0.003,
                          wind_dir=0.5)
SEEDS = 6


def stats_params(seed, model="dispersive", spectrum="phillips"):
    water = replace(STATS_WATER, model=model, spectrum=spectrum)
    # The water's statistics do not depend on which noise block goes where: the paper's
    # 17 tiles (corners "shared") measure them at a quarter of the variants' cost.
    return SurfaceParams(tile_size=2.0, tile_res=64, kernel_half_width=16, frames=16,
                         seed=seed, water=water, corners="shared")


def stats_heights(model="dispersive", spectrum="phillips"):
    """float64 heights (seeds, tiles, T, 65, 65) of every seed's tiles."""
    return np.stack([synthesize_tiles(stats_params(s, model, spectrum)).height
                     for s in range(SEEDS)]).astype(np.float64)


@pytest.fixture(scope="module")
def stats():
    return stats_heights()


@pytest.mark.slow
@pytest.mark.parametrize("model", ["dispersive", "stam"])
def test_frame_variance_is_stationary_and_equals_amplitude(model, stats):
    h = stats if model == "dispersive" else stats_heights(model)
    var = h.var(axis=(0, 1, 3, 4))
    spread = var / var.mean() - 1
    assert np.abs(spread).max() < 0.05, spread
    assert abs(np.sqrt(var.mean()) / 0.003 - 1) < 0.03


def _periodogram(h, dx, size=128):
    n = h.shape[-1]
    taper = np.outer(np.hanning(n), np.hanning(n))
    centred = h - h.mean(axis=(-1, -2), keepdims=True)
    power = np.abs(np.fft.fft2(centred * taper, s=(size, size))) ** 2
    f = 2 * np.pi * np.fft.fftfreq(size, dx)
    return power.reshape(-1, size, size).mean(axis=0), f[None, :], -f[:, None]  # rows south


@pytest.mark.slow
@pytest.mark.parametrize("spectrum", list(SPECTRA))
def test_power_spectrum_follows_the_target(spectrum, stats):
    # The band's Phillips and JONSWAP (peak at 0.17 m) centroids are 18 rad/m apart,
    # so the centroid check below tells the two apart.
    params = stats_params(0, spectrum=spectrum)
    dx = params.tile_size / params.tile_res
    measured, kx, ky = _periodogram(stats if spectrum == "phillips"
                                    else stats_heights(spectrum=spectrum), dx)
    k = np.hypot(kx, ky)
    with np.errstate(divide="ignore"):
        wavelength = 2 * np.pi / k
    target = np.where((wavelength >= 0.1) & (wavelength <= 0.5) & (harmonic_of(k, 2.0) <= 8),
                      SPECTRA[spectrum](kx, ky, params.water), 0.0)
    resolution = 2 * np.pi / params.geometry.radius  # the window's k resolution, rad/m
    def centroid(p):
        return (p * k).sum() / p.sum()
    def along_wind(p, direction):
        near = np.abs(np.cos(np.arctan2(ky, kx) - direction)) >= np.cos(np.pi / 4)
        return p[near].sum() / p.sum()
    # Radial: power-weighted mean |k| within a quarter of the window's resolution.
    assert abs(centroid(measured) - centroid(target)) < 0.25 * resolution
    # Nothing leaks further than one resolution outside the band.
    outside = (k < 2 * np.pi / 0.5 - resolution) | (k > 2 * np.pi / 0.1 + resolution)
    assert measured[outside].sum() / measured.sum() < 0.01
    # Directional: the (k.w)^2 factor puts ~82 % within 45 degrees of the wind axis.
    assert abs(along_wind(measured, 0.5) - along_wind(target, 0.5)) < 0.06
    assert along_wind(measured, -0.5) < 0.5  # y is north: a flipped axis would fail


def fd4(h, axis, dx):
    """Fourth-order central first derivative along ``axis`` (interior only)."""
    def s(o):
        return np.take(h, range(2 + o, h.shape[axis] - 2 + o), axis=axis)
    return (-s(2) + 8 * s(1) - 8 * s(-1) + s(-2)) / (12 * dx)


def crop(a, axis):
    return np.take(a, range(2, a.shape[axis] - 2), axis=axis)


def test_gradients_match_finite_differences_of_heights():
    params = SurfaceParams(tile_res=64, kernel_half_width=16, frames=16,
                           water=WaterParams(min_wavelength=0.15, amplitude=0.003))
    tile = SurfaceSynthesizer(params).tile(4)
    dx = params.tile_size / params.tile_res
    gx = fd4(tile["height"], 2, dx)
    gy = -fd4(tile["height"], 1, dx)  # row index grows southwards
    ref_x, ref_y = crop(tile["grad_x"], 2), crop(tile["grad_y"], 1)
    assert np.linalg.norm(gx - ref_x) / np.linalg.norm(ref_x) < 0.01
    assert np.linalg.norm(gy - ref_y) / np.linalg.norm(ref_y) < 0.01


def fd4_second(h, axis, dx):
    """Fourth-order central second derivative along ``axis`` (interior only)."""
    def s(o):
        return np.take(h, range(2 + o, h.shape[axis] - 2 + o), axis=axis)
    return (-s(2) + 16 * s(1) - 30 * s(0) + 16 * s(-1) - s(-2)) / (12 * dx * dx)


def measured_median_focus(params, seeds):
    """Median first-focus depth from finite-difference Hessians of synthesized tiles."""
    dx = params.tile_size / params.tile_res
    focus = []
    for seed in range(seeds):
        h = synthesize_tiles(replace(params, seed=seed)).height
        h = h.astype(np.float64)  # (tiles, T, rows, cols)
        hxx = crop(fd4_second(h, 3, dx), 2)
        hyy = crop(fd4_second(h, 2, dx), 3)
        hxy = -fd4(fd4(h, 3, dx), 2, dx)  # minus: rows grow southwards
        focus.append(first_focus(hxx, hyy, hxy).ravel())
    return float(np.median(np.concatenate(focus)))


@pytest.mark.slow
def test_auto_amplitude_puts_the_median_focus_at_the_depth():
    depth = 1.2
    params = SurfaceParams(tile_res=64, kernel_half_width=16, frames=16, depth=depth,
                           water=WaterParams(min_wavelength=0.15, amplitude="auto"))
    measured = measured_median_focus(params, seeds=2)
    # Measured 1.0 % off; 10 % more amplitude would be 9 % off.
    assert abs(measured / depth - 1) < 0.03, measured


@pytest.mark.parametrize("kwargs, match", [
    ({"tile_res": 16, "kernel_half_width": 8}, "too large"),
    ({"tile_res": 16, "kernel_half_width": 0}, "kernel_half_width"),
    ({"tile_size": 0.0}, "tile_size"),
    ({"tile_size": float("nan")}, "tile_size"),
    ({"depth": float("inf")}, "depth"),
    ({"frames": 1}, "frames"),
    ({"tile_res": 2}, "tile_res"),
    ({"seed": -1}, "seed"),
])
def test_bad_surface_params(kwargs, match):
    with pytest.raises(CausticsError, match=match):
        SurfaceParams(**kwargs)


@pytest.mark.slow
def test_params_round_trip_through_json():
    doc = json.loads(json.dumps(SMALL.to_dict()))
    assert SurfaceParams.from_dict(doc) == SMALL
    assert doc["amplitude_m"] == pytest.approx(0.003)
    auto = SurfaceParams(water=WaterParams(amplitude="auto"), depth=2.0)
    assert auto.to_dict()["amplitude_m"] == pytest.approx(auto.amplitude)
    assert 1e-4 < auto.amplitude < 0.05


EXPORT = SurfaceParams(tile_res=8, kernel_half_width=2, frames=4,
                       water=WaterParams(min_wavelength=0.3, max_wavelength=0.9,
                                         loop_seconds=1.0, amplitude=0.002))


@pytest.mark.slow
def test_export_writes_maps_and_manifest(tmp_path):
    export_surface(EXPORT, tmp_path)
    manifest = formats.read_typed(tmp_path, SURFACE)  # every file checked
    assert len(manifest.files) == len(variant_set("star").variants) * 4 * 2
    assert SurfaceParams.from_dict(manifest.params) == EXPORT
    tiles = synthesize_tiles(EXPORT)
    entry = next(f for f in manifest.files
                 if f.variant == 3 and f.frame == 2 and f.quantity == "height")
    assert entry.file == map_name("height", 3, 2) and entry.rect == (0, 0, 1, 1)
    height, _ = read_exr(tmp_path / entry.file, expect=["height"])
    assert np.array_equal(height["height"], tiles.height[3, 2])
    normal, _ = read_exr(tmp_path / map_name("normal", 3, 2), expect=["X", "Y", "Z"])
    expect = normals(tiles.grad_x[3, 2], tiles.grad_y[3, 2])
    for i, axis in enumerate("XYZ"):
        np.testing.assert_allclose(normal[axis], expect[..., i], rtol=1e-6)


@pytest.mark.slow
def test_cli_surface(tmp_path):
    args = ["surface", "--quiet", "--out", str(tmp_path), "--tile-res", "8", "--kernel", "2",
            "--frames", "4", "--min-wavelength", "0.3", "--max-wavelength", "0.9",
            "--loop-seconds", "1", "--amplitude", "auto", "--depth", "1.0"]
    assert main(args) == 0
    manifest = formats.read_typed(tmp_path, SURFACE)  # every file checked
    assert SurfaceParams.from_dict(manifest.params).water.amplitude == "auto"
    assert manifest.amplitude_m > 0


@pytest.mark.slow
@pytest.mark.subprocess
def test_cli_surface_jonswap(tmp_path):
    # A 0.5 s loop: 4 frames keep harmonics 1 and 2, waves down to 0.06 m.
    done = run_caustics("surface", "--quiet", "--spectrum", "jonswap", "--fetch", "30",
                        "--out", str(tmp_path), "--tile-res", "16", "--frames", "4",
                        "--loop-seconds", "0.5", "--min-wavelength", "0.15")
    assert done.returncode == 0, done.stderr
    manifest = formats.read_typed(tmp_path, SURFACE)  # every file checked
    water = SurfaceParams.from_dict(manifest.params).water
    assert (water.spectrum, water.fetch, water.peak_enhancement) == ("jonswap", 30, 3.3)
    assert len(manifest.files) == len(variant_set("star").variants) * 4 * 2


@pytest.mark.parametrize("args, message", [
    (["--tile-res", "8", "--kernel", "4"], "too large"),
    (["--spectrum", "jonswap", "--peak-enhancement", "0.5"], "peak_enhancement 0.5 must be >= 1"),
])
def test_cli_reports_bad_values(tmp_path, capsys, args, message):
    assert main(["surface", "--quiet", "--out", str(tmp_path), *args]) == 2
    assert message in capsys.readouterr().err


def test_band_note_warns_when_few_frames_cut_the_band():
    from caustics.commands.surface import band_note
    few = SurfaceParams(tile_res=64, frames=16)
    shortest = few.band.shortest
    assert 0.09 < shortest < 0.13      # m <= 7 harmonics of a 2 s loop: omega <= 22 rad/s
    assert f"from {shortest:.3g} m only" in band_note(few)
    assert band_note(SurfaceParams(tile_res=64, frames=32)) == ""
    assert "pulse more than they travel" in band_note(SurfaceParams(tile_res=64, frames=11))


@pytest.mark.slow
def test_cli_surface_reproduces_the_water_of_an_oblique_sun_bake(tmp_path):
    """Amplitude auto depends on the sun; the bake records it and ``surface --sun``
    gives the very heights the bake refracts."""
    args = ["surface", "--quiet", "--tile-res", "8", "--kernel", "2", "--frames", "4",
            "--min-wavelength", "0.3", "--max-wavelength", "0.9", "--loop-seconds", "1",
            "--depth", "1.0"]
    assert main([*args, "--out", str(tmp_path / "low"), "--sun", "40,120"]) == 0
    assert main([*args, "--out", str(tmp_path / "high")]) == 0
    surface = SurfaceParams(tile_res=8, kernel_half_width=2, frames=4, depth=1.0,
                            water=WaterParams(min_wavelength=0.3, max_wavelength=0.9,
                                              loop_seconds=1.0))
    baked = BakeParams(surface=surface, sun_elevation=40.0, sun_azimuth=120.0)
    expected = SurfaceSynthesizer(baked.rendered_surface).tile(3)["height"][2]
    low, _ = read_exr(tmp_path / "low" / map_name("height", 3, 2))
    high, _ = read_exr(tmp_path / "high" / map_name("height", 3, 2))
    np.testing.assert_array_equal(low["height"], expected.astype(np.float32))
    ratio = np.abs(low["height"]).sum() / np.abs(high["height"]).sum()
    assert ratio == pytest.approx(1 / baked.focus_gain, rel=1e-5)
    manifest = formats.read_typed(tmp_path / "low", SURFACE)
    assert manifest.focus_gain == baked.focus_gain
