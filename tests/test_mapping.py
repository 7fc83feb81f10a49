"""Render-time mapping: the tiling's descent in GLSL equals the Python tiling."""

from __future__ import annotations

import shutil
import subprocess

import numpy as np
import pytest

from caustics import shaders, tiling
from caustics.mapping import LIBRARY, TileLookup, glsl_tables, library_tables


@pytest.fixture(scope="module")
def lookup(gl):
    tiles = TileLookup(gl)
    yield tiles
    tiles.release()


def test_the_shader_tables_are_the_tilings():
    """The constants in glsl/caustics_mapping.glsl are derived from ammann16.json;
    regenerate the block with caustics.mapping.glsl_tables() if this fails."""
    assert library_tables((shaders.glsl_dir() / LIBRARY).read_text()) == glsl_tables()


@pytest.mark.parametrize("seed, row, col", [
    (0, 0, 0), (1, -500, -500), (7, 10**6, -10**6), (123456789, -10**6, 10**6),
    (2**32 - 1, -2**24, 2**24 - 1000)])
def test_gpu_tiles_equal_the_python_tiling_cell_for_cell(lookup, seed, row, col):
    """1000 x 1000 windows, near the origin, 10^6 cells away and at the domain's
    edges: the GLSL descent in 32-bit integers gives the same tile at every cell."""
    gpu = lookup.window(row, col, 1000, 1000, seed)
    np.testing.assert_array_equal(gpu, tiling.window(row, col, 1000, 1000, seed))


@pytest.mark.parametrize("version", ["300 es", "330"])
def test_the_library_compiles_as_glsl_es_300_and_330(tmp_path, version):
    """The reference compiler accepts the library in a WebGL 2 (GLSL ES 3.00) and a
    GLSL 3.30 core fragment shader."""
    validator = shutil.which("glslangValidator")
    assert validator, "glslang-tools is missing: run ./scripts/setup.sh"
    precision = "precision highp float;\nprecision highp int;\n" if "es" in version else ""
    source = (f"#version {version}\n{precision}"
              + shaders.source(LIBRARY)
              + "\nuniform ivec2 u_first_cell;\nuniform uint u_seed;\nout vec4 colour;\n"
              "void main() {\n    int t = caustics_tile(u_first_cell + ivec2(gl_FragCoord.xy),"
              " u_seed);\n    colour = vec4(float(t) / 15.0);\n}\n")
    path = tmp_path / "probe.frag"
    path.write_text(source)
    done = subprocess.run([validator, str(path)], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
