"""The shared float32 accumulation pass and the shader loader's errors."""

from __future__ import annotations

import moderngl
import numpy as np
import pytest

from caustics.core.errors import CausticsError
from caustics.gl import shaders
from caustics.gl.accumulate import Accumulator
from caustics.gl.info import PROBE_QUADS, PROBE_SIZE, quad_vertices

from .conftest import REPO
from .test_context import analytic_image

FLOOR = REPO / "benchmarks" / "glsl"  # the benchmarks' cheapest raster floor


@pytest.mark.parametrize("channels", [1, 3, 4])
def test_overlapping_draws_sum_exactly(gl, channels):
    prog = shaders.program(gl.ctx, "probe/probe.vert", "probe/probe.frag")
    vbo = gl.ctx.buffer(quad_vertices(PROBE_QUADS, PROBE_SIZE).tobytes())
    vao = gl.ctx.vertex_array(prog, [(vbo, "2f 1f", "in_position", "in_weight")])
    targets = Accumulator(gl.ctx)

    def draw() -> None:  # one draw call per quad: the sum must span draw calls
        for k in range(len(PROBE_QUADS)):
            vao.render(moderngl.TRIANGLES, vertices=6, first=6 * k)

    try:
        # Twice on the cached target: the second pass starts from a cleared target.
        for _ in range(2):
            img = targets.accumulate(PROBE_SIZE, PROBE_SIZE, channels, draw)
            assert img.dtype == np.float32 and img.flags.writeable
            expected = analytic_image()
            if channels > 1:
                expected = np.repeat(expected[..., None], channels, -1)
            np.testing.assert_array_equal(img, expected)  # exact binary fractions
    finally:
        for obj in (targets, vao, vbo, prog):
            obj.release()


def test_oversized_target_is_refused_with_the_fix(gl):
    limit = gl.ctx.info["GL_MAX_TEXTURE_SIZE"]
    targets = Accumulator(gl.ctx, "pool floor", "use a smaller --size")
    with pytest.raises(CausticsError, match=rf"pool floor of 1x{limit + 1} pixels exceeds "
                                            rf"this GL's limit of {limit}: use a smaller --size"):
        targets.accumulate(limit + 1, 1, 1, lambda: None)
    targets.release()


def test_unknown_uniform_names_it_and_the_program(gl):
    prog = shaders.program(gl.ctx, FLOOR / "floor.vert", FLOOR / "floor.frag")
    try:
        shaders.set_uniforms(prog, {"u_map_pixels": (4, 4)})
        with pytest.raises(CausticsError, match="uniform u_map_size .*floor.vert"):
            shaders.set_uniforms(prog, {"u_map_size": (4, 4)})
    finally:
        prog.release()


def test_shader_syntax_error_names_the_file_and_line(gl, tmp_path):
    """A driver's error names the file and its own line, through an #include and the
    #define lines a program adds (the #line directives the loader writes)."""
    (tmp_path / "part.glsl").write_text("// a shared part\nfloat part() {\n    return 1.0\n}\n")
    broken = tmp_path / "broken.frag"
    broken.write_text('#version 330\nout vec4 out_value;\n#include "part.glsl"\n'
                      "void main() { out_value = vec4(part()) }\n")
    with pytest.raises(CausticsError) as info:
        shaders.program(gl.ctx, FLOOR / "floor.vert", broken, defines={"A": 1, "B": 2})
    message = str(info.value)
    assert "floor.vert + " in message and "broken.frag failed" in message, message
    assert "part.glsl:4(" in message, message    # the missing ';' before line 4's '}'
    shaders.program(gl.ctx, FLOOR / "floor.vert", FLOOR / "floor.frag").release()
