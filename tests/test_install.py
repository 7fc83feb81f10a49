"""The package works when installed from a wheel, away from the source checkout:
shaders in glsl/ must travel inside the wheel."""

from __future__ import annotations

import subprocess
import sys
import zipfile

import pytest

from .conftest import REPO

pytestmark = pytest.mark.install

_DRAW = ("from caustics.gl.context import create_context; from caustics.gl.info import draw_probe;"
         "import caustics.gl.sources as s; print(s.glsl_dir());"
         "print(float(draw_probe(create_context(), 1).sum()))")


def _run(*cmd, cwd=None):
    done = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, cwd=cwd,
                          timeout=900)
    assert done.returncode == 0, f"{cmd}: {done.stdout}\n{done.stderr}"
    return done.stdout


def test_wheel_installs_and_draws(tmp_path):
    dist = tmp_path / "dist"
    _run(sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation",
         "-w", dist, REPO, cwd=tmp_path)
    wheel = next(dist.glob("caustics-*.whl"))
    names = zipfile.ZipFile(wheel).namelist()
    assert "caustics/glsl/probe/probe.vert" in names
    assert "caustics/glsl/library/caustics_mapping.glsl" in names
    assert "caustics/tiling/ammann16.json" in names
    benchmark_only = {p.name for p in (REPO / "benchmarks" / "glsl").iterdir()}
    assert not [n for n in names if n.rsplit("/", 1)[-1] in benchmark_only]
    assert {f"caustics/exports/examples/{n}" for n in ("example_floor.py", "example_floor.frag",
                                               "index.html", "example.js", "common.js")
            } <= set(names)
    assert {"caustics/exports/web_page/index.html", "caustics/exports/web_page/pool.js",
            "caustics/glsl/web/resolve.frag", "caustics/glsl/common/tone.glsl",
            "caustics/glsl/scenes/underwater.glsl"} <= set(names)
    venv = tmp_path / "venv"
    _run(sys.executable, "-m", "venv", venv)
    py = venv / "bin" / "python"
    _run(py, "-m", "pip", "install", "-q", wheel, cwd=tmp_path)
    info = _run(venv / "bin" / "caustics", "info", cwd=tmp_path)
    assert "float32_additive_blending: True" in info
    out = _run(py, "-c", _DRAW, cwd=tmp_path).split()
    assert out[0].startswith(str(venv)), "shaders must come from the installed package"
    assert float(out[1]) > 0
