"""Headless GL platform: both backends draw known triangles with additive float blending.

Each backend runs in its own process: EGL and OSMesa contexts do not share a process
cleanly, and a user picks one per run anyway.
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

from caustics.core.errors import CausticsError
from caustics.gl import context
from caustics.gl.info import PROBE_QUADS, PROBE_SIZE, draw_probe

from .conftest import run_caustics

_DRAW = """
import sys, numpy as np
from caustics.gl.context import create_context
from caustics.gl.info import draw_probe
gl = create_context(sys.argv[1])
np.save(sys.argv[2], np.stack([draw_probe(gl, 4)[..., 0], draw_probe(gl, 1)[..., 0]]))
print(gl.backend)
"""


def _draw_in_process(backend: str, tmp_path) -> np.ndarray:
    out = tmp_path / f"{backend}.npy"
    done = subprocess.run([sys.executable, "-c", _DRAW, backend, str(out)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == backend
    return np.load(out)


def analytic_image() -> np.ndarray:
    """Expected image: each quad adds its weight over its pixels (row 0 = bottom in GL)."""
    img = np.zeros((PROBE_SIZE, PROBE_SIZE))
    for q in PROBE_QUADS:
        img[q.y0:q.y1, q.x0:q.x1] += q.weight
    return img


@pytest.mark.parametrize("backend", ["egl", "osmesa"])
def test_backend_sums_equal_analytic_coverage(backend, tmp_path):
    rgba, red = _draw_in_process(backend, tmp_path)
    expected = sum(q.expected() for q in PROBE_QUADS)
    # The weights are exact binary fractions, so any dropped or doubled pixel shows.
    assert rgba.sum(dtype=np.float64) == expected
    assert red.sum(dtype=np.float64) == expected
    np.testing.assert_array_equal(red, analytic_image())


def test_backends_agree(tmp_path):
    np.testing.assert_array_equal(_draw_in_process("egl", tmp_path),
                                  _draw_in_process("osmesa", tmp_path))


def test_default_context_has_additive_float(gl):
    img = draw_probe(gl, 4)
    assert img.shape == (PROBE_SIZE, PROBE_SIZE, 4)
    np.testing.assert_array_equal(img[..., 3], analytic_image())


def test_unknown_backend_is_one_clear_error():
    with pytest.raises(CausticsError, match="unknown GL backend 'vulkan'"):
        context.create_context("vulkan")


def test_env_var_selects_backend(monkeypatch):
    monkeypatch.setenv(context.ENV_VAR, "nonsense")
    with pytest.raises(CausticsError, match=r"\$CAUSTICS_GL"):
        context.create_context(None)


def test_no_driver_names_the_package_to_install(monkeypatch):
    def broken() -> None:
        raise RuntimeError("libEGL.so.1: cannot open shared object file")
    monkeypatch.setitem(context._CREATORS, "egl", broken)
    monkeypatch.setitem(context._CREATORS, "osmesa", broken)
    with pytest.raises(CausticsError) as err:
        context.create_context("auto")
    message = str(err.value)
    assert "\n" not in message
    assert "libegl-mesa0" in message and "libosmesa6" in message
    assert "cannot open shared object" in message


@pytest.mark.subprocess
def test_missing_egl_driver_cli_is_one_line_without_traceback():
    env = dict(os.environ, __EGL_VENDOR_LIBRARY_FILENAMES="/nonexistent/vendor.json")
    done = run_caustics("info", "--gl", "egl", env=env)
    assert done.returncode != 0
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1, done.stderr
    assert "Traceback" not in done.stderr and "apt-get install" in lines[0]


@pytest.mark.subprocess
def test_auto_falls_back_to_osmesa_when_egl_is_missing():
    env = dict(os.environ, __EGL_VENDOR_LIBRARY_FILENAMES="/nonexistent/vendor.json")
    done = run_caustics("info", env=env)
    assert done.returncode == 0, done.stderr
    assert "backend: osmesa" in done.stdout
    assert "float32_additive_blending: True" in done.stdout


@pytest.mark.subprocess
@pytest.mark.parametrize("backend", ["egl", "osmesa"])
def test_info_reports_facts(backend):
    done = run_caustics("info", "--gl", backend)
    assert done.returncode == 0, done.stderr
    facts = dict(line.split(": ", 1) for line in done.stdout.strip().splitlines())
    assert facts["backend"] == backend
    assert int(facts["max_texture_size"]) >= 2048
    assert facts["gl_version"][0].isdigit()
    assert facts["float32_additive_blending"] == "True"
