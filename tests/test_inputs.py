"""Hostile input, one case per reported example and its class: each command refuses a
bad or implausible value before it allocates or writes, in one line that names the
value and the fix, with exit status 2 (and never a traceback or silent garbage)."""

from __future__ import annotations

import math
import os
import re
import resource
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from caustics.bake import maps as bake_maps
from caustics.bake.maps import tile_grid
from caustics.cli import main
from caustics.core import limits
from caustics.core.errors import CausticsError
from caustics.core.frames import parse_frames
from caustics.formats import tiling as tiling_format
from caustics.model.params import BakeParams
from caustics.pool.make import PoolOptions
from caustics.tiling import ammann as tiling
from caustics.water.surface import SurfaceParams
from caustics.water.waves import WaterParams

from .conftest import cli

# Small enough for a bake in about a second on CPU GL (17 tiles x 2 frames of 8 px).
SMALL = ["--tile-res", "8", "--frames", "3", "--min-wavelength", "0.3", "--loop-seconds", "0.5",
         "--quiet"]


def _refused(tmp_path: Path, args: list[str], *words: str) -> str:
    """Run ``args`` in an empty ``tmp_path``: exit 2, one line with all ``words``, no file."""
    code, err = cli(*args)
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("caustics"), err
    for word in words:
        assert word in lines[0], (word, lines[0])
    assert "Traceback" not in err
    assert list(tmp_path.iterdir()) == [], "nothing may be written"
    return lines[0]


@pytest.fixture(scope="module")
def small_bake(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("inputs") / "bake"
    assert main(["bake", *SMALL, "--map-res", "8", "--out", str(out)]) == 0
    return out


# --- sizes: memory follows the request, and a size too large is refused ---------------

def _limited(limit: int):
    return lambda: resource.setrlimit(resource.RLIMIT_AS, (limit, limit))


@pytest.mark.subprocess
def test_long_strip_tiling_is_small(tmp_path):
    """``tiling 100000x1`` is inside the stated range: it must not grow a square patch
    to twice the longer side (12.6 GB before), so it runs in 2 GiB of address space."""
    out = tmp_path / "t.json"
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    done = subprocess.run([sys.executable, "-m", "caustics", "tiling", "100000x1",
                           "--json", str(out)], capture_output=True, text=True, timeout=120,
                          preexec_fn=_limited(2 * 2**30), env=env)
    assert done.returncode == 0, done.stderr
    tiles = np.array(tiling_format.read(out).tiles)
    assert tiles.shape == (1, 100000) and tiling.mismatches(tiles) == []


def test_tiling_memory_follows_its_area():
    assert tiling.memory_estimate(100000, 1) < 2**27
    assert tiling.memory_estimate(100000, 100000) > limits.MEMORY_BUDGET
    tiles = tiling.aperiodic(1, 100000, 12345)
    assert tiles.shape == (100000, 1) and tiling.mismatches(tiles) == []


@pytest.mark.parametrize("args, words", [
    (["tiling", "100000x100000"], ["100000x100000", "GiB", "use a smaller size"]),
    (["tiling", "4000x4000", "--png", "t.png", "--tile-pixels", "40"],
     ["160000x160000-pixel PNG", "GiB", "--tile-pixels"]),
    (["tiling", "3x2", "--tile-pixels", "0", "--png", "t.png"], ["--tile-pixels 0", "5 to 256"]),
    (["tiling", "3x2", "--tile-pixels", "100000", "--png", "t.png"], ["out of range"]),
    (["tiling", "3x2", "--json", "t.x", "--png", "t.x"], ["--json and --png", "two files"]),
])
def test_tiling_sizes(tmp_path, monkeypatch, args, words):
    monkeypatch.chdir(tmp_path)
    _refused(tmp_path, args, *words)


def test_pool_size_is_checked_before_the_tiling_is_laid(tmp_path, monkeypatch, small_bake):
    monkeypatch.chdir(tmp_path)
    laid = []
    monkeypatch.setattr(tiling, "aperiodic", lambda *a: laid.append(a))
    base = ["pool", "--bake", str(small_bake), "--out", "p"]
    _refused(tmp_path, [*base, "--size", "100000x100000"], "100000x100000", "GiB")
    # 3000 tiles of 8 px: a 24000 px floor, beyond GL's 16384 (the composite's words).
    _refused(tmp_path, [*base, "--size", "3000x3"], "pool floor of 24000x24 pixels",
             "exceeds the limit of 16384", "smaller --size", "lower --map-res")
    assert laid == []


@pytest.mark.parametrize("selection, words", [
    ("0-99999999999", ["frame 99999999999 is out of range", "3 frames (0-2)"]),
    ("9" * 5000, ["is out of range", "3 frames"]),
    ("-1", ["malformed", "0 to 2"]),
    ("1-0", ["backwards"]),
])
def test_frame_selection_is_checked_before_it_is_expanded(tmp_path, monkeypatch, small_bake,
                                                           selection, words):
    monkeypatch.chdir(tmp_path)
    _refused(tmp_path, ["pool", "--bake", str(small_bake), "--out", "p", "--frames",
                        selection], *words)


@pytest.mark.parametrize("value, words", [("-0.1", ["freeboard -0.1 m is out of range"]),
                                          ("nan", ["nan"]), ("1e9", ["out of range", "100"])])
def test_freeboard_is_checked(tmp_path, monkeypatch, small_bake, value, words):
    monkeypatch.chdir(tmp_path)
    _refused(tmp_path, ["pool", "--bake", str(small_bake), "--out", "p", "--freeboard",
                        value], *words)


def test_a_huge_frame_range_costs_nothing():
    with pytest.raises(CausticsError, match="out of range"):
        parse_frames("0-99999999999999", 32)
    assert parse_frames("0-3,2", 32) == [0, 1, 2, 3]


@pytest.mark.parametrize("args, words", [
    (["--tile-res", "20000"], ["tile_res 20000 is out of range", "8 to 4096"]),
    (["--tile-res", "4096"], ["needs about", "GiB", "--tile-res"]),
    (["--tile-res", "2048", "--kernel", "1000"], ["needs about", "GiB", "--kernel"]),
    (["--kernel", "1"], ["kernel_half_width 1", "K >= 2"]),
    (["--map-res", "8192", "--rgb"], ["needs about", "GiB", "--map-res"]),
    (["--map-res", "100000"], ["map resolution 100000 is out of range", "8 to 8192"]),
    (["--frames", "100000"], ["frames 100000 is out of range", "2 to 4096"]),
    (["--jobs", "1000"], ["--jobs", "1 to 64"]),
])
def test_bake_sizes_are_bounded_by_memory(tmp_path, monkeypatch, args, words):
    monkeypatch.chdir(tmp_path)
    _refused(tmp_path, ["bake", *SMALL, "--out", "b", *args], *words)


# --- quantities: physical plausibility, with the reason --------------------------------

@pytest.mark.parametrize("args, words", [
    (["--ior", "1e100"], ["ior 1e+100 is out of range", "1.1 to 2.5", "diamond"]),
    (["--ior", "1.0"], ["ior 1 is out of range"]),
    (["--depth", "1e300"], ["depth 1e+300 m is out of range", "0.001 to 1000 m", "float32"]),
    (["--depth", "1e-6"], ["depth 1e-06 m is out of range"]),
    (["--amplitude", "1e300"], ["amplitude 1e+300 m is too high", "1/7", "--amplitude"]),
    (["--tile-res", "16", "--frames", "4", "--min-wavelength", "0.2", "--max-wavelength", "0.9",
      "--amplitude", "0.04"], ["amplitude 0.04 m is too steep", "slope 0.66", "--amplitude"]),
    (["--wind-speed", "1000"], ["wind_speed 1000 is out of range", "0.1 to 50 m/s"]),
    (["--wind-speed", "0.01"], ["wind_speed 0.01 is out of range"]),
    (["--max-wavelength", "1e300"], ["max_wavelength 1e+300 m is longer than", "use at most"]),
    (["--min-wavelength", "0.1"], ["min_wavelength 0.1 m is below 2 samples"]),
    (["--loop-seconds", "1e6"], ["loop_seconds 1e+06 is out of range", "0.1 to 3600"]),
    (["--loop-seconds", "0.01"], ["loop_seconds 0.01 is out of range"]),
    (["--absorption", "1e6"], ["absorption 1e+06/m is out of range", "0 to 100"]),
    (["--tile-size", "1e6"], ["tile_size 1e+06 m is out of range", "0.01 to 100 m"]),
    (["--fetch", "1e12", "--spectrum", "jonswap"], ["fetch 1e+12 is out of range"]),
    (["--peak-enhancement", "1e300"], ["peak_enhancement 1e+300 is out of range", "1 to 10"]),
    (["--sun", "0.5"], ["sun elevation 0.5 deg", "horizon"]),
    (["--wind-speed", "0.1", "--min-wavelength", "0.4"], ["raises no waves", "--wind-speed"]),
])
def test_implausible_quantities(tmp_path, monkeypatch, args, words):
    monkeypatch.chdir(tmp_path)
    _refused(tmp_path, ["bake", *SMALL, "--out", "b", *args], *words)


def test_sun_azimuth_and_wind_direction_are_normalised():
    """A few turns are reduced to one; more than ten is a typo (1e300 was once reduced
    to a meaningless remainder), refused in one line."""
    surface = SurfaceParams(tile_res=8, frames=3, water=WaterParams(
        wind_dir=5 * math.pi, min_wavelength=0.3, loop_seconds=0.5))
    assert surface.water.wind_dir == pytest.approx(math.pi)
    params = BakeParams(surface=surface, sun_elevation=60.0, sun_azimuth=725.0)
    assert params.sun_azimuth == pytest.approx(5.0)
    with pytest.raises(CausticsError, match="more than ten turns"):
        WaterParams(wind_dir=1e300)
    with pytest.raises(CausticsError, match="more than ten turns"):
        BakeParams(surface=surface, sun_azimuth=1e300)
    assert BakeParams(sun_azimuth=-45.0).sun_azimuth == -45.0  # within a turn: as given
    assert math.isfinite(params.focus_gain)


# --- misleading messages -------------------------------------------------------------

@pytest.mark.parametrize("args, words", [
    (["tiling", "-3x2"], ["tiling width -3 is out of range", "sizes must be positive"]),
    (["tiling", "3x-2"], ["tiling height -2", "positive"]),
    (["tiling", "3x2", "--seed", "-1"], ["--seed", "seed -1 is out of range", "0 to"]),
    (["tiling", "3x2", "--seed", "1e3"], ["'1e3' is not a whole number"]),
    (["bake", *SMALL, "--out", "b", "--rgb", "--absorption", "-1,1,1"],
     ["absorption (-1.0, 1.0, 1.0)", ">= 0"]),
    (["bake", *SMALL, "--out", "b", "--absorption", "-1"], ["absorption (-1.0,)", ">= 0"]),
    (["bake", *SMALL, "--out", "b", "--wind-dir", "inf"], ["--wind-dir", "'inf' is not a finite"]),
    (["bake", *SMALL, "--out", "b", "--wind-dir", "-inf"], ["--wind-dir", "'-inf' is not a fin"]),
    (["bake", *SMALL, "--out", "b", "--depth", "nan"], ["--depth", "'nan' is not a finite"]),
    (["bake", *SMALL, "--out", "b", "--ior", "-1e5"], ["ior -100000 is out of range"]),
    (["pool", "--bake", "b", "--size", "-3x2"], ["tiling width -3", "positive"]),
    (["surface", *SMALL, "--out", "s", "--tile-res", "9" * 5000], ["--tile-res", "out of range"]),
])
def test_messages_name_the_value(tmp_path, monkeypatch, args, words):
    monkeypatch.chdir(tmp_path)
    _refused(tmp_path, args, *words)


def test_shallow_auto_depth_advises_a_depth_that_works(tmp_path, monkeypatch):
    """``--depth 1e-6`` used to advise a depth above 44 km: the advice came from waves
    resolved for the tiny depth.  Amplitude auto scales the waves as 1/depth."""
    monkeypatch.chdir(tmp_path)
    line = _refused(tmp_path, ["bake", *SMALL, "--out", "b", "--depth", "0.01"],
                    "too shallow for amplitude auto", "use --depth")
    advice = float(re.search(r"use --depth ([0-9.e+-]+)", line).group(1))
    assert 0.01 < advice < 10
    surface = SurfaceParams(tile_res=8, frames=3, depth=advice * 1.01,
                            water=WaterParams(min_wavelength=0.3, loop_seconds=0.5))
    assert surface.amplitude > 0  # the advised depth is accepted


def test_trough_advice_follows_the_amplitude_rule(monkeypatch):
    """tile_grid's "every ray would miss the floor": a fixed amplitude keeps its troughs,
    amplitude auto halves them when the depth doubles."""
    monkeypatch.setattr(bake_maps, "_lowest_and_reach", lambda *a: (-3.0, 0.1))
    water = WaterParams(min_wavelength=0.3, loop_seconds=0.5)
    auto = BakeParams(surface=SurfaceParams(tile_res=8, frames=3, depth=1.0, water=water),
                      map_res=8)
    with pytest.raises(CausticsError, match=r"greater than 1\.73 \(amplitude auto"):
        tile_grid(auto, None)
    fixed = BakeParams(surface=SurfaceParams(tile_res=8, frames=3, depth=1.0, water=WaterParams(
        min_wavelength=0.3, loop_seconds=0.5, amplitude=0.004)), map_res=8)
    with pytest.raises(CausticsError, match=r"greater than 3 or a smaller --amplitude"):
        tile_grid(fixed, None)


def test_a_margin_beyond_gl_is_refused(monkeypatch):
    monkeypatch.setattr(bake_maps, "_lowest_and_reach", lambda *a: (-0.01, 100000.0))
    params = BakeParams(surface=SurfaceParams(tile_res=8, frames=3, water=WaterParams(
        min_wavelength=0.3, loop_seconds=0.5)), map_res=8)
    with pytest.raises(CausticsError, match="exceeds the limit of 16384 pixels a side"):
        tile_grid(params, None)


# --- empty paths -----------------------------------------------------------------------

@pytest.mark.parametrize("args", [
    ["bake", *SMALL, "--out", ""],
    ["bake", *SMALL, "--out", "  "],
    ["surface", *SMALL, "--out", ""],
    ["pool", "--bake", "b", "--out", ""],
    ["pool", "--bake", "", "--out", "p"],
    ["tiling", "3x2", "--json", ""],
    ["tiling", "3x2", "--png", ""],
])
def test_empty_paths_are_refused(tmp_path, monkeypatch, args):
    monkeypatch.chdir(tmp_path)
    _refused(tmp_path, args, "is an empty path")


# --- the library refuses what the CLI refuses -------------------------------------------

@pytest.mark.parametrize("make, match", [
    (lambda: SurfaceParams(tile_res=20000), "tile_res"),
    (lambda: SurfaceParams(seed=-1), "seed"),
    (lambda: SurfaceParams(seed=2**64), "seed"),
    (lambda: SurfaceParams(depth=1e300), "depth"),
    (lambda: SurfaceParams(water=WaterParams(amplitude=1e300)), "amplitude"),
    (lambda: BakeParams(ior=1e100), "ior"),
    (lambda: BakeParams(absorption=(float("nan"),)), "absorption"),
    (lambda: BakeParams(map_res=8.5), "map resolution"),
    (lambda: BakeParams(rgb="yes"), "rgb"),
    (lambda: PoolOptions(size=(100000, 100000)), "GiB"),
    (lambda: PoolOptions(seed=-1), "seed"),
    (lambda: PoolOptions(frames=[-1]), "frames"),
    (lambda: PoolOptions(png_bits=12), "PNG bits"),
    (lambda: tiling.aperiodic(3, 2, -1), "tiling seed"),
    (lambda: tiling.aperiodic(3, 2, 1.5), "tiling seed"),
    (lambda: tiling.patch(0, 80), "substitution steps"),
    (lambda: tiling.image(np.zeros((2, 2), dtype=int), 0), "tile pixels"),
])
def test_library_refuses_the_same_values(make, match):
    with pytest.raises(CausticsError, match=match):
        make()
