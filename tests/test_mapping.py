"""Render-time mapping: the tiling's descent in GLSL equals the Python tiling, and
caustics_irradiance over an exported tile set equals the compositor's floor."""

from __future__ import annotations

import shutil
import subprocess
from dataclasses import replace

import moderngl
import numpy as np
import pytest

from caustics import formats
from caustics.core.errors import CausticsError
from caustics.exports.tiles import export_tiles
from caustics.formats.bake import load_bake
from caustics.formats.tiles import LIBRARY, TILES
from caustics.gl import shaders, sources
from caustics.io import exr
from caustics.mapping.lookup import FloorMapper, TileLookup, table
from caustics.model.reference import overlap_add
from caustics.pool.make import PoolOptions, make_pool
from caustics.tiling import ammann as tiling

from .test_pool import small_params

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def lookup(gl):
    tiles = TileLookup(gl)
    yield tiles
    tiles.release()


@pytest.mark.parametrize("seed, row, col", [
    (0, 0, 0), (1, -500, -500), (7, 10**6, -10**6), (123456789, -10**6, 10**6),
    (2**32 - 1, -2**24, 2**24 - 1000)])
def test_gpu_tiles_equal_the_python_tiling_cell_for_cell(lookup, seed, row, col):
    """1000 x 1000 windows, near the origin, 10^6 cells away and at the domain's
    edges: the GLSL descent in 32-bit integers gives the same tile at every cell."""
    gpu = lookup.window(row, col, 1000, 1000, seed)
    np.testing.assert_array_equal(gpu, tiling.window(row, col, 1000, 1000, seed))


# caustics_origin of seeds u_first_seed + x, with caustics_tile at cell (0, 0) both ways.
ORIGIN_PROBE = """#version 330
#include "library/caustics_mapping.glsl"
uniform uint u_first_seed;
out ivec4 out_origin;
void main() {
    uint seed = u_first_seed + uint(gl_FragCoord.x);
    ivec2 origin = caustics_origin(seed);
    out_origin = ivec4(origin, caustics_tile(ivec2(0), seed), caustics_tile_at(ivec2(0), origin));
}
"""


@pytest.mark.parametrize("first", [0, 123456789, 2**31 - 2048, 2**32 - 4096])
def test_gpu_origins_equal_the_python_origins(gl, tmp_path, first):
    """caustics_origin, in 32-bit integers, is tiling.origins for 4096 seeds in a row
    (the last block ends at 2^32 - 1), and its tile at cell (0, 0) is square for even
    seeds and oblong for odd ones, so neighbouring seeds differ there on the GPU too."""
    probe = tmp_path / "origin_probe.frag"
    probe.write_text(ORIGIN_PROBE)
    prog = shaders.program(gl.ctx, "common/fullscreen.vert", probe)
    vao = gl.ctx.vertex_array(prog, [])
    texture = gl.ctx.texture((4096, 1), 4, dtype="i4")
    fbo = gl.ctx.framebuffer(color_attachments=[texture])
    try:
        fbo.use()
        gl.ctx.viewport = (0, 0, 4096, 1)
        shaders.set_uniforms(prog, {"u_first_seed": first})
        vao.render(moderngl.TRIANGLES, vertices=3)
        got = np.frombuffer(fbo.read(components=4, dtype="i4"), dtype="i4").reshape(4096, 4)
    finally:
        for obj in (fbo, texture, vao, prog):
            obj.release()
    seeds = np.arange(first, first + 4096, dtype=np.uint64)
    rows, cols = tiling.origins(seeds)
    np.testing.assert_array_equal(got[:, 1], rows)
    np.testing.assert_array_equal(got[:, 0], cols)
    np.testing.assert_array_equal(got[:, 2], got[:, 3])
    np.testing.assert_array_equal(tiling.square(got[:, 2]), seeds % 2 == 0)
    for k in (0, 1, 4095):
        assert tuple(got[k, 1::-1]) == tiling.origin(first + k)
        assert got[k, 2] == tiling.aperiodic(1, 1, first + k)[0, 0]


@pytest.mark.parametrize("version", ["300 es", "330"])
def test_the_library_compiles_as_glsl_es_300_and_330(tmp_path, version):
    """The reference compiler accepts the library as a host takes it (exported, its
    generated blocks filled) in a WebGL 2 (GLSL ES 3.00) and a GLSL 3.30 core
    fragment shader."""
    validator = shutil.which("glslangValidator")
    assert validator, "glslang-tools is missing: run ./scripts/setup.sh"
    precision = "precision highp float;\nprecision highp int;\n" if "es" in version else ""
    source = (f"#version {version}\n{precision}"
              + sources.standalone(LIBRARY)
              + "\nuniform ivec2 u_first_cell;\nuniform uint u_seed;\nout vec4 colour;\n"
              "void main() {\n    int t = caustics_tile(u_first_cell + ivec2(gl_FragCoord.xy),"
              " u_seed);\n    colour = vec4(float(t) / 15.0);\n}\n")
    path = tmp_path / "probe.frag"
    path.write_text(source)
    done = subprocess.run([validator, str(path)], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr


# --- caustics_irradiance: the tile set looked up at render time ---------------------


@pytest.fixture(scope="module")
def exported(shared_bake, tmp_path_factory):
    """A small star-scheme bake (73 variants, 4 frames), its float tiles export (the
    bake's values exactly) and its default (unorm16) one."""
    root = tmp_path_factory.mktemp("mapping")
    (root / "bake").symlink_to(shared_bake(small_params(frames=4)))
    export_tiles(load_bake(root / "bake"), root / "tiles", encoding="float")
    export_tiles(load_bake(root / "bake"), root / "unorm16", encoding="unorm16")
    return root


@pytest.fixture(scope="module")
def mapper(gl, exported):
    floor = FloorMapper(gl, exported / "tiles", seed=3)
    yield floor
    floor.release()


def _composite(gl, exported, origin, frame, size=(8, 5)):
    """The pool's floor (drawn by the same shader, its variants from Python) and an
    independent numpy overlap-add of the same maps."""
    source = load_bake(exported / "bake")
    out = exported / f"pool_{origin[0]}_{origin[1]}_{size[0]}"
    options = PoolOptions(size=size, seed=3, origin=origin, frames=[frame], walls=False,
                          surface=False, preview=False)
    manifest = make_pool(gl, source, out, options)
    cells = np.array(manifest.variants)
    used = [int(v) for v in np.unique(cells)]
    pad = 4 * source.params.map_res  # beyond any map's reach (MAX_REACH cells)
    expected = overlap_add(cells, {v: source.read(v, frame) for v in used},
                           {v: source.records[v, frame].offset_px for v in used},
                           source.params.map_res, pad)[pad:-pad, pad:-pad]
    floor = exr.read_exr(out / manifest.files[0].floor_exr)[0]["Y"]
    return floor, expected, source


@pytest.mark.parametrize("origin", [(0, 0), (10**6, -10**6)])
@pytest.mark.parametrize("frame", [0, 3])
def test_irradiance_equals_the_composite(gl, exported, mapper, origin, frame):
    """caustics_irradiance over an 8x5 pool (the light of its own cells only, as a
    pool's walls keep it), its variants found on the GPU, equals the pool's floor
    (its variants from Python) and a numpy overlap-add of the maps to 1e-5 of the
    mean, at the origin and 10^6 tiles out: all add the same float32 texels, so
    only the order of additions differs."""
    floor, expected, source = _composite(gl, exported, origin, frame)
    time = frame * source.params.surface.water.loop_seconds / source.frames
    ours = mapper.render(*origin, 5, 8, time, lit=(*origin, 5, 8))
    assert ours.shape == floor.shape == expected.shape
    assert np.abs(ours - floor).max() <= 1e-5 * floor.mean()
    assert np.abs(ours - expected).max() <= 1e-5 * expected.mean()


def test_the_variant_cache_changes_nothing(gl, exported, mapper):
    """The cached lookup (variants found once per window) equals descending the tiling
    at every pixel (the exported library without CAUSTICS_VARIANT_CACHE) exactly."""
    plain = FloorMapper(gl, exported / "tiles", seed=3, cached=False)
    try:
        for origin in [(0, 0), (-3, 10**6)]:
            for filtered, scale in [(False, 1), (True, 8)]:
                a = mapper.render(*origin, 3, 4, 0.7, scale=scale, filtered=filtered)
                b = plain.render(*origin, 3, 4, 0.7, scale=scale, filtered=filtered)
                np.testing.assert_array_equal(a, b)
    finally:
        plain.release()


def test_an_unbounded_floor_adds_the_neighbours_light(gl, exported, mapper):
    """Without bounds every cell throws light: the middle 3x3 cells of a 5x5 pool
    (whose neighbours within reach are all in the pool) are the same."""
    floor, _, _ = _composite(gl, exported, (-2, -2), 0, size=(5, 5))
    px = mapper.tile_px
    ours = mapper.render(-1, -1, 3, 3, 0.0)
    np.testing.assert_allclose(ours, floor[px:4 * px, px:4 * px], rtol=1e-6, atol=1e-7)
    bounded = mapper.render(-1, -1, 3, 3, 0.0, lit=(-1, -1, 3, 3))
    assert not np.allclose(bounded, ours, rtol=1e-3)


def test_time_interpolates_frames_and_loops(gl, exported, mapper):
    """Between frames the irradiance is the linear mix of the two; the loop wraps
    from the last frame to the first."""
    source = load_bake(exported / "bake")
    loop, frames = source.params.surface.water.loop_seconds, source.frames
    at = [mapper.render(0, 0, 2, 3, f * loop / frames) for f in range(frames)]
    np.testing.assert_allclose(mapper.render(0, 0, 2, 3, 0.25 * loop / frames),
                               0.75 * at[0] + 0.25 * at[1], rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(mapper.render(0, 0, 2, 3, (frames - 0.5) * loop / frames),
                               0.5 * at[-1] + 0.5 * at[0], rtol=1e-5, atol=1e-7)
    np.testing.assert_array_equal(mapper.render(0, 0, 2, 3, loop), at[0])


def test_the_table_refuses_what_the_shader_cannot_read(exported):
    lookup = formats.read_typed(exported / "tiles", TILES).lookup()
    assert table(lookup).shape == (20, 256, 4)
    with pytest.raises(CausticsError, match="corner schemes star and shared"):
        table(replace(lookup, corner_scheme="config"))
    with pytest.raises(CausticsError, match="reach 3 cells"):
        table(replace(lookup, reach_cells=3))
    far = (replace(lookup.variants[0], id=300),)
    with pytest.raises(CausticsError, match="more than the 256 the lookup table holds"):
        table(replace(lookup, variants=far))


def test_the_mapper_refuses_an_export_missing_frames(gl, exported, mapper, tmp_path):
    partial = tmp_path / "tiles"
    export_tiles(load_bake(exported / "bake"), partial, frames=[0, 2])
    with pytest.raises(CausticsError, match=r"holds frames \[0, 2\] of the loop's 4"):
        FloorMapper(gl, partial, seed=0)
    with pytest.raises(CausticsError, match="scale 0"):
        mapper.render(0, 0, 1, 1, 0.0, scale=0, filtered=True)


@pytest.mark.parametrize("scale", [2, 4, 8, 16, 32])
def test_the_filtered_lookup_averages_the_exact_floor(mapper, scale):
    """caustics_irradiance_filtered, one screen pixel per ``scale`` x ``scale`` map
    pixels, against the box average of the exact floor over the same pixels.  The
    floor's mean is kept to 0.5 % (measured <= 0.13 %: trilinear mips, and the
    far field's per-cell means, conserve light) and the pictures agree to 12 %
    relative L1 (measured 1.2 to 8.8 %: trilinear is not a box, and levels 2-3
    blend into the far field); a wrong gradient, level or map placement blurs
    or moves the light by far more."""
    exact = mapper.render(0, 0, 8, 8, 0.0)
    ours = mapper.render(0, 0, 8, 8, 0.0, scale=scale, filtered=True)
    rows, cols = exact.shape
    box = exact.reshape(rows // scale, scale, cols // scale, scale).mean((1, 3))
    assert ours.mean() == pytest.approx(exact.mean(), rel=5e-3)
    assert np.abs(ours - box).sum() / box.sum() < 0.12


def test_the_filtered_lookup_is_the_exact_one_at_one_map_pixel_a_pixel(mapper):
    exact = mapper.render(0, 0, 3, 4, 0.0)
    filtered = mapper.render(0, 0, 3, 4, 0.0, scale=1, filtered=True)
    assert np.abs(filtered - exact).max() <= 1e-3 * exact.mean()  # measured 9e-5
    with pytest.raises(CausticsError, match="scale 3"):
        mapper.render(0, 0, 3, 4, 0.0, scale=3, filtered=True)


@pytest.mark.parametrize("filtered, scale", [(False, 1), (True, 2), (True, 4)])
def test_the_default_export_draws_the_float_exports_floor(gl, exported, mapper, filtered,
                                                          scale):
    """The unorm16 export (R16 samples times each slot's scale, filtered and
    mipmapped as stored) draws the float export's floor, exact and filtered, to
    1e-3 relative L1 and 2e-3 of the mean at any pixel (measured <= 2.7e-5 and
    1.9e-4: half a 16-bit level of a slot's scale per map, a few maps added); a
    scale of another slot or frame, or light lost to filtering encoded values,
    is off by whole per cent."""
    encoded = FloorMapper(gl, exported / "unorm16", seed=3)
    try:
        assert encoded.atlas.dtype == "nu2"
        for time in (0.0, 0.7):
            ours = encoded.render(-2, 10**6, 4, 4, time, scale=scale, filtered=filtered)
            floats = mapper.render(-2, 10**6, 4, 4, time, scale=scale, filtered=filtered)
            assert np.abs(ours - floats).sum() <= 1e-3 * floats.sum()
            assert np.abs(ours - floats).max() <= 2e-3 * floats.mean()
            assert floats.std() > 0.1 * floats.mean()
    finally:
        encoded.release()


@pytest.mark.parametrize("encoding", ["tiles", "unorm16"])
def test_a_still_mapper_reads_and_holds_only_the_frames_it_shows(gl, exported, encoding,
                                                                 monkeypatch):
    """FloorMapper(still=True), as render pool uses it: one atlas layer, each frame
    read when shown, and frame k drawn at any time as the whole loop's mapper draws
    it at frame k's time (to 1e-5 of the mean: the same texels)."""
    from caustics.formats import tiles as tiles_format
    read = []
    for name in ("read_atlas", "read_atlas_unorm16"):
        real = getattr(tiles_format, name)
        monkeypatch.setattr(tiles_format, name, lambda folder, manifest, entry, real=real:
                            read.append(entry.frame) or real(folder, manifest, entry))
    still = FloorMapper(gl, exported / encoding, seed=3, still=True)
    whole = FloorMapper(gl, exported / encoding, seed=3)
    try:
        assert still.atlas.size[2] == 1 and whole.atlas.size[2] == 4
        read.clear()
        loop = still.manifest.loop_seconds / still.manifest.loop_frames
        for frame in (2, 2, 3):
            still.show(frame)
            for filtered, scale in ((False, 1), (True, 4)):
                ours = still.render(0, 0, 2, 3, 0.123, scale=scale, filtered=filtered)
                theirs = whole.render(0, 0, 2, 3, frame * loop, scale=scale, filtered=filtered)
                assert np.abs(ours - theirs).max() <= 1e-5 * theirs.mean()
        assert read == [2, 3]   # shown again: not read again
        with pytest.raises(CausticsError, match="must be one of the loop's 0 to 3"):
            still.show(4)
        with pytest.raises(CausticsError, match="still=True"):
            whole.show(0)
    finally:
        still.release()
        whole.release()
