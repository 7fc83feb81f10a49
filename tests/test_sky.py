"""The scenes' light: Preetham's sky (caustics.light.sky) and the tone curve
(caustics.io.tone), each in numpy and in GLSL (glsl/scenes/sky.glsl,
glsl/common/tone.glsl), the two compared, and the sky checked against what
the paper and physics say it must do."""

from __future__ import annotations

import math
from pathlib import Path

import moderngl
import numpy as np
import pytest

from caustics.gl.shaders import program, set_uniforms
from caustics.io import tone
from caustics.light import optics
from caustics.light.sky import clear_sky, sky_irradiance, sun_illuminance

PROBE = Path(__file__).parent / "shaders" / "sky_tone.frag"


def _to_sun(elevation: float, azimuth: float = 0.0) -> tuple[float, float, float]:
    return tuple(-c for c in optics.sun_direction(elevation, azimuth))


def _directions(count: int, seed: int) -> np.ndarray:
    d = np.random.default_rng(seed).normal(size=(count, 3))
    d[:, 2] = np.abs(d[:, 2]) * np.sign(np.arange(count) % 5 - 0.5)  # some below
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def _probe(gl, values: np.ndarray, uniforms: dict) -> np.ndarray:
    """Each row of ``values`` (n, 3) through the probe shader."""
    ctx = gl.ctx
    n = len(values)
    prog = program(ctx, "common/fullscreen.vert", PROBE)
    source = ctx.texture((n, 1), 3, values.astype("f4").tobytes(), dtype="f4")
    source.filter = (moderngl.NEAREST, moderngl.NEAREST)
    target = ctx.texture((n, 1), 4, dtype="f4")
    fbo = ctx.framebuffer([target])
    vao = ctx.vertex_array(prog, [])
    try:
        source.use(0)
        set_uniforms(prog, {"u_input": 0, **uniforms})
        fbo.use()
        ctx.viewport = (0, 0, n, 1)
        vao.render(moderngl.TRIANGLES, vertices=3)
        return np.frombuffer(fbo.read(components=4, dtype="f4"), "f4").reshape(n, 4)[:, :3]
    finally:
        for obj in (vao, fbo, target, source, prog):
            obj.release()


@pytest.mark.parametrize("elevation", [90.0, 45.0, 12.0])
def test_the_shaders_sky_is_the_numpy_sky(gl, elevation):
    """sky_radiance in GLSL equals caustics.light.sky's to 5e-4 relative (float32
    against float64, and the colour matrix's red row cancels to a fifth of its
    terms) over 64 directions, some below the horizon."""
    sky = clear_sky(_to_sun(elevation, 30.0))
    dirs = _directions(64, 1)
    shader = _probe(gl, dirs, {**sky.uniforms(irradiance=False), "u_mode": 0})
    np.testing.assert_allclose(shader, sky.radiance(dirs), rtol=5e-4, atol=1e-7)


def test_the_sky_is_blue_brightest_near_the_sun_and_its_sun_is_the_one_given():
    """At the zenith the sky is blue (B > G > R); around the horizon it is brightest
    towards the sun, which is where to_sun says; below the horizon it is the
    horizon's colour."""
    to_sun = _to_sun(20.0, 135.0)
    sky = clear_sky(to_sun)
    zenith = sky.radiance(np.array([0.0, 0.0, 1.0]))
    assert zenith[2] > zenith[1] > zenith[0] > 0
    azimuths = np.radians(np.arange(0, 360, 5))
    ring = np.stack([np.sin(azimuths), np.cos(azimuths), np.full_like(azimuths, 0.1)], -1)
    ring /= np.linalg.norm(ring, axis=1, keepdims=True)
    luminance = sky.radiance(ring) @ np.array([0.2126, 0.7152, 0.0722])
    assert math.degrees(azimuths[np.argmax(luminance)]) == pytest.approx(135.0, abs=5.0)
    below = ring * np.array([1, 1, -1])
    horizon = ring.copy()
    horizon[:, 2] = 0
    horizon /= np.linalg.norm(horizon, axis=1, keepdims=True)
    np.testing.assert_allclose(sky.radiance(below), sky.radiance(horizon), rtol=1e-9)


def test_the_skys_irradiance_is_its_radiance_integrated():
    """sky.irradiance is the integral of L cos(theta) over the hemisphere: checked by
    a Monte Carlo of 2 x 10^5 cosine-distributed directions (pi E[L]) to 1 %;
    and the sky is a fraction of the sun, as a clear day's: 0.1 to 0.6 of the
    sun's irradiance for suns from overhead to 12 degrees."""
    rng = np.random.default_rng(3)
    for elevation in (90.0, 45.0, 12.0):
        sky = clear_sky(_to_sun(elevation))
        u, v = rng.random((2, 200_000))
        r = np.sqrt(u)
        dirs = np.stack([r * np.cos(2 * np.pi * v), r * np.sin(2 * np.pi * v),
                         np.sqrt(1 - u)], -1)
        estimate = np.pi * sky.radiance(dirs).mean(axis=0)
        np.testing.assert_allclose(sky.irradiance, estimate, rtol=0.01)
        np.testing.assert_allclose(sky_irradiance(sky, 256), sky.irradiance, rtol=1e-4)
        luminance = float(sky.irradiance @ np.array([0.2126, 0.7152, 0.0722]))
        assert 0.1 < luminance < 0.6


def test_the_sun_dims_through_more_air():
    """The sun's illuminance falls as it sinks (a longer air mass) and is below the
    128 klux above the atmosphere; about 100 klux overhead on a clear day."""
    overhead, low, setting = (sun_illuminance(math.sin(math.radians(e))) for e in (90, 12, 2))
    assert 90_000 < overhead < 115_000
    assert overhead > low > setting > 0


def test_the_shaders_sun_is_a_disc_of_the_suns_irradiance_where_the_sun_is(gl):
    """sun_radiance(dir, 1) integrates to the sun's irradiance, 1, and is centred on
    to_sun: a fine grid of directions around it, summed, gives 1 to 2 %."""
    to_sun = np.array(_to_sun(35.0, 60.0))
    sky = clear_sky(tuple(to_sun))
    radius = 0.008   # rad, twice the disc's
    k = 48
    a = (np.arange(k) + 0.5) / k * 2 - 1
    ex = np.cross(to_sun, [0.0, 0.0, 1.0])
    ex /= np.linalg.norm(ex)
    ey = np.cross(to_sun, ex)
    grid = to_sun + radius * (a[:, None, None] * ex + a[None, :, None] * ey)
    grid = (grid / np.linalg.norm(grid, axis=-1, keepdims=True)).reshape(-1, 3)
    values = _probe(gl, grid, {**sky.uniforms(irradiance=False), "u_mode": 1})[:, 0]
    solid_angle = (2 * radius / k) ** 2
    assert values.sum() * solid_angle == pytest.approx(1.0, rel=0.02)
    centre = (grid * values[:, None]).sum(axis=0)
    centre /= np.linalg.norm(centre)
    assert math.degrees(math.acos(min(1.0, centre @ to_sun))) < 0.02


def test_the_shaders_tone_curve_is_tonemap(gl):
    """caustics_tone in GLSL equals caustics.io.tone.tonemap (PBR Neutral, sRGB) to
    2e-6 over colours from black to 10^4 times white, grey and coloured: the page
    and the PNGs share one curve."""
    rng = np.random.default_rng(7)
    levels = np.geomspace(1e-4, 1e4, 96)
    colours = np.concatenate([np.repeat(levels[:, None], 3, 1),
                              levels[:, None] * rng.random((96, 3)),
                              np.zeros((1, 3))])
    shader = _probe(gl, colours, {"u_mode": 2, "u_exposure": tone.SCENE_EXPOSURE,
                                  **clear_sky(_to_sun(45.0)).uniforms(irradiance=False)})
    expected = tone.tonemap(colours[None], tone.SCENE_EXPOSURE)[0]
    np.testing.assert_allclose(shader, expected, atol=2e-6)
