"""The HLSL, WGSL and MSL ports of the mapping library (caustics.exports.ports),
proven by running them: the WGSL, and the HLSL recompiled by glslang's HLSL front
end, as compute shaders through wgpu on Mesa's lavapipe (Vulkan on the CPU), against
the GLSL library run by moderngl on llvmpipe, over the same textures."""

from __future__ import annotations

import functools
import shutil
import struct
import subprocess
from pathlib import Path

import moderngl
import numpy as np
import pytest

from caustics import formats
from caustics.core.errors import CausticsError
from caustics.exports import ports
from caustics.exports.tiles import export_tiles
from caustics.formats import tiles_sets
from caustics.formats.bake import load_bake
from caustics.formats.tiles import (
    LIBRARY,
    TILES,
    read_atlas_unorm16,
    read_set,
)
from caustics.gl import sources
from caustics.mapping.lookup import table
from caustics.tiling import ammann as tiling

from .test_pool import small_params

MIP_LEVELS = 4  # the filtered lookup reads levels 0-3 (it is the far field from 8 px on)
HLSL_EVERY = 9  # the HLSL runs every 9th query (see its test)


@pytest.fixture(scope="module")
def library() -> str:
    return sources.standalone(LIBRARY)


@pytest.fixture(scope="module")
def made(library) -> dict[str, str]:
    missing = [tool for tool in ports.TOOLS if shutil.which(tool) is None]
    assert not missing, f"{missing} missing: {[ports.TOOLS[t] for t in missing]}"
    return ports.translate(library)


def test_each_port_has_the_entry_points_and_how_to_bind(made, library):
    bindings = ports.prepared(library)[1]
    assert set(made) == set(ports.PORTS)
    for lang, text in made.items():
        head = text.split("\n\n", 1)[0]
        assert head.startswith(f"// caustics_mapping.{lang}: the render-time mapping library")
        for binding in bindings:
            assert f"  {binding.binding}: " in head and binding.name in head, (lang, binding)
        # no sampler: every texture is read by address, the atlas filtered after decoding
        assert "caustics_uniforms" in head and "sampler_" not in head
        for entry in ports.ENTRY_POINTS:
            assert f"{entry}(" in text.split("\n\n", 1)[1], (lang, entry)
        # The stub that made the tools keep the functions is gone.
        assert "caustics_port_sink" not in text and "gl_WorkGroupSize" not in text


def test_the_shipped_ports_are_the_librarys(made, library):
    """glsl/library/'s ports, which a tiles export copies, are what the tools make of
    the library now (made again, the same bytes)."""
    stale = [ports.PORTS[lang] for lang, text in ports.shipped().items()
             if text.decode() != made[lang]]
    assert not stale, f"{stale} are stale: run python -m caustics.exports.ports"
    assert ports.translate(library) == made


def test_a_tiles_export_holds_the_ports(exported):
    """The export's ports are the shipped ones, named in tiles.json and checked on read."""
    manifest = formats.read_typed(exported, TILES)
    assert sorted(manifest.mapping.ports) == sorted(ports.PORTS.values())
    for lang, text in ports.shipped().items():
        assert (exported / ports.PORTS[lang]).read_bytes() == text


def test_a_missing_tool_is_one_line_naming_its_install(library, monkeypatch):
    real = shutil.which
    monkeypatch.setattr(ports.shutil, "which", lambda n: None if n == "naga" else real(n))
    with pytest.raises(CausticsError) as caught:
        ports.translate(library)
    message = str(caught.value)
    assert "\n" not in message and "naga is missing" in message
    assert "cargo install naga-cli --version 30.0.1" in message


def test_the_msl_round_trips_through_spirv_cross(made, tmp_path):
    """What this machine can check of the MSL (no Metal compiler here): SPIRV-Cross
    wrote it from SPIR-V that glslang validates, and its functions take the resources
    as arguments, as Metal requires (run: spirv-val on the SPIR-V it came from)."""
    metal = made["metal"]
    assert "#include <metal_stdlib>" in metal
    signature = metal[metal.index("float3 caustics_irradiance_filtered("):].split("\n")[0]
    for resource in ("texture2d_array<float> caustics_atlas",
                     "texture2d<int> caustics_table", "constant caustics_uniforms& caustics"):
        assert resource in signature, resource
    (tmp_path / "vulkan.comp").write_text(ports.prepared(sources.standalone(LIBRARY))[0])
    done = subprocess.run(["glslangValidator", "-V", "--spirv-val", "-o",
                           str(tmp_path / "v.spv"), str(tmp_path / "vulkan.comp")],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr


# --- execution: the ports on lavapipe against the GLSL on llvmpipe ------------------


@pytest.fixture(scope="module", params=["unorm16", "compressed"])
def exported(request, shared_bake, tmp_path_factory) -> Path:
    """A small bake's tiles export (4 frames): unorm16 (linear) and compressed (the
    square-root transfer the ports decode as the GLSL does)."""
    root = tmp_path_factory.mktemp("ports")
    (root / "bake").symlink_to(shared_bake(small_params(frames=4)))
    export_tiles(load_bake(root / "bake"), root / "tiles", encoding=request.param)
    return root / "tiles"


@pytest.fixture(scope="module")
def resources(exported):
    """The textures of :func:`exported`, as arrays: the atlas layers RGBA float32 (the
    16-bit samples / 65535, or the BC4 set's decoded level 0, as a GPU reads them),
    caustics_table, the means RGBA, the slot scales; the seed and the uniforms."""
    root = exported.parent
    manifest = formats.read_typed(root / "tiles", TILES)
    frames = sorted(manifest.frames, key=lambda entry: entry.frame)
    if manifest.atlas.encoding == "compressed":
        texture = read_set(root / "tiles", manifest, "bc4")
        layers = [tiles_sets.layer_values(texture, k)[..., None].astype(np.float32)
                  for k in range(len(frames))]
    else:
        layers = [read_atlas_unorm16(root / "tiles", manifest, f).astype(np.float32)
                  / np.float32(65535) for f in frames]
    scales = np.array([f.scales for f in frames], np.float32)  # 1 in a float export
    height, width = layers[0].shape[:2]
    atlas = np.zeros((len(layers), height, width, 4), np.float32)
    for f, layer in enumerate(layers):
        atlas[f, :, :, :layer.shape[2]] = layer
    mean = np.zeros((len(layers), len(manifest.variants), 4), np.float32)
    for k, f in enumerate(frames):
        mean[k, :, :1] = f.means
    low, high = -tiling.DOMAIN, tiling.DOMAIN
    uniforms = {"caustics_seed": 3, "caustics_frames": len(layers),
                "caustics_loop_seconds": manifest.loop_seconds,
                "caustics_cells": (low, low, high, high)}
    return {"atlas": atlas, "caustics_table": table(manifest.lookup()),
            "caustics_means": mean, "caustics_scales": scales[:, :, None],
            "uniforms": uniforms, "loop": manifest.loop_seconds, "frames": len(layers)}


def _queries(resources) -> np.ndarray:
    """Cells near the origin, 10^6 tiles out and at the domain's edge (their
    neighbourhood within reach + 1 inside +-2^24), fractions of a cell, times
    (on a frame, between, past the loop) and gradients below, inside and above the
    blend into the far field (0.5, 5 and 12 map pixels a screen pixel), as
    (cell.x, cell.y, 0, 0 | frac.x, frac.y, time, 0 | dx, dy) rows."""
    edge = tiling.DOMAIN - 5
    bases = [(0, 0), (10**6, -10**6), (edge, -edge)]
    loop, frames = resources["loop"], resources["frames"]
    fracs = [(0.0, 0.0), (0.5, 0.25), (0.999, 0.001), (0.37, 0.81)]
    times = [0.0, 0.3 * loop / frames, 0.77 * loop, 2.5 * loop + 0.1 * loop / frames]
    rows = []
    for bx, by in bases:
        for ox in (-1, 0, 1):
            for oy in (-1, 0, 1):
                for k, (fx, fy) in enumerate(fracs):
                    for t, time in enumerate(times):
                        g = (0.5, 5.0, 12.0)[(k + t + ox) % 3]
                        rows.append((bx + ox, by + oy, fx, fy, time, g * 0.8, g * 0.1,
                                     -g * 0.2, g * 0.9))
    q = np.zeros(len(rows), dtype=[("cell", "<i4", 4), ("at", "<f4", 4), ("grad", "<f4", 4)])
    for i, (cx, cy, fx, fy, time, *grad) in enumerate(rows):
        q[i] = ((cx, cy, 0, 0), (fx, fy, time, 0), grad)
    return q


FLAT = ("caustics_table", "caustics_means", "caustics_scales")  # 2D textures besides the atlas
RESULT = np.dtype([("exact", "<f4", 4), ("filtered", "<f4", 4), ("tile", "<i4", 4)])


def _glsl_results(gl, library, resources, queries) -> tuple[np.ndarray, list[np.ndarray]]:
    """The GLSL library on llvmpipe (moderngl), one query a workgroup, and the atlas's
    mip levels as GL made them (level 0 is the atlas)."""
    ctx = gl.ctx
    source = "#version 430\n" + library + "\n" + sources.standalone("ports/probe_gl.glsl")
    program = ctx.compute_shader(source)
    layers, height, width, _ = resources["atlas"].shape
    atlas = ctx.texture_array((width, height, layers), 4, data=resources["atlas"].tobytes(),
                              dtype="f4")
    atlas.build_mipmaps(max_level=MIP_LEVELS - 1)
    atlas.filter = moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR
    atlas.repeat_x = atlas.repeat_y = False
    mips = [resources["atlas"]] + [_level(ctx, atlas, level) for level in range(1, MIP_LEVELS)]
    textures = {"caustics_atlas": atlas}
    for name in FLAT:
        data = resources[name]
        textures[name] = ctx.texture(data.shape[1::-1], data.shape[2], data=data.tobytes(),
                                     dtype="i4" if data.dtype.kind == "i" else "f4")
    values = dict(resources["uniforms"])
    for unit, (name, texture) in enumerate(textures.items()):
        texture.use(location=unit)
        values[name] = unit
    for name, value in values.items():
        if name in program:
            program[name] = value
    inputs = ctx.buffer(queries.tobytes())
    outputs = ctx.buffer(reserve=len(queries) * RESULT.itemsize)
    try:
        inputs.bind_to_storage_buffer(0)
        outputs.bind_to_storage_buffer(1)
        program.run(group_x=len(queries))
        return np.frombuffer(outputs.read(), RESULT).copy(), mips
    finally:
        for obj in (inputs, outputs, *textures.values(), program):
            obj.release()


def _level(ctx, atlas, level: int) -> np.ndarray:
    """Mip ``level`` of a GL RGBA32F texture array, (layers, rows, cols, 4) float32."""
    layers = atlas.size[2]
    width, height = (max(1, s >> level) for s in atlas.size[:2])
    program = ctx.compute_shader(sources.standalone("ports/probe_levels.glsl"))
    out = ctx.buffer(reserve=width * height * layers * 16)
    try:
        atlas.use(location=0)
        program["u_atlas"], program["u_level"] = 0, level
        out.bind_to_storage_buffer(0)
        program.run(group_x=-(-width // 16), group_y=-(-height // 16), group_z=layers)
        return np.frombuffer(out.read(), np.float32).reshape(layers, height, width, 4).copy()
    finally:
        out.release()
        program.release()


def _std140(members, values) -> bytes:
    """The uniform block's bytes: scalars at 4-byte, vec2 at 8, vec3/vec4 at 16."""
    out = bytearray()
    for typ, name in members:
        value = values[name]
        size = 4 if typ in ("uint", "int", "float") else int(typ[-1]) * 4
        align = 4 if size == 4 else (8 if size == 8 else 16)
        out += bytes(-len(out) % align)
        code = "I" if typ.startswith("u") else "f" if typ in ("float",) or typ[0] == "v" else "i"
        items = value if isinstance(value, tuple) else (value,)
        out += struct.pack(f"<{len(items)}{code}", *items)
    return bytes(out + bytes(-len(out) % 16))


@functools.cache
def _lavapipe():
    """wgpu and a device on lavapipe, made once.  wgpu may look at Vulkan only: its
    OpenGL backend makes its own EGL context current on this thread, and the session's
    moderngl context then creates no program ("cannot create program")."""
    import wgpu
    from wgpu.backends.wgpu_native.extras import set_instance_extras

    set_instance_extras(backends=["Vulkan"])
    adapters = [a for a in wgpu.gpu.enumerate_adapters_sync()
                if a.info["backend_type"] == "Vulkan" and a.info["adapter_type"] == "CPU"]
    assert adapters, "no lavapipe adapter: apt-get install mesa-vulkan-drivers"
    return wgpu, adapters[0].request_device_sync(required_features=["float32-filterable"])


def _wgpu_results(module_code, resources, mips, queries, bindings) -> np.ndarray:
    """A probe kernel (WGSL text or SPIR-V bytes) through wgpu on lavapipe, the atlas
    with the ``mips`` levels."""
    wgpu, device = _lavapipe()
    usage = wgpu.TextureUsage
    layers, height, width, _ = mips[0].shape
    atlas = device.create_texture(size=(width, height, layers), format="rgba32float",
                                  usage=usage.TEXTURE_BINDING | usage.COPY_DST,
                                  mip_level_count=MIP_LEVELS)
    for level, data in enumerate(mips):
        h, w = data.shape[1:3]
        device.queue.write_texture({"texture": atlas, "mip_level": level}, data.tobytes(),
                                   {"bytes_per_row": w * 16, "rows_per_image": h},
                                   (w, h, layers))

    def flat(array):
        fmt = {(4, "i"): "rgba32sint", (4, "f"): "rgba32float", (1, "f"): "r32float"}[
            array.shape[2], array.dtype.kind]
        texture = device.create_texture(size=(array.shape[1], array.shape[0], 1), format=fmt,
                                        usage=usage.TEXTURE_BINDING | usage.COPY_DST)
        device.queue.write_texture({"texture": texture}, array.tobytes(),
                                   {"bytes_per_row": array.shape[1] * array.itemsize
                                    * array.shape[2]}, texture.size)
        return texture.create_view()

    members = next(b.members for b in bindings if b.kind == "uniforms")
    uniform = device.create_buffer_with_data(
        data=_std140(members, resources["uniforms"]), usage=wgpu.BufferUsage.UNIFORM)
    sampler = device.create_sampler(mag_filter="linear", min_filter="linear",
                                    mipmap_filter="linear")
    views = {"caustics_atlas": atlas.create_view(dimension="2d-array"),
             **{name: flat(resources[name]) for name in FLAT}}
    inputs = device.create_buffer_with_data(data=queries.tobytes(),
                                            usage=wgpu.BufferUsage.STORAGE)
    size = len(queries) * RESULT.itemsize
    outputs = device.create_buffer(size=size, usage=wgpu.BufferUsage.STORAGE
                                   | wgpu.BufferUsage.COPY_SRC)
    probe = [{"binding": 0, "resource": {"buffer": inputs}},  # group 1: the probe's own
             {"binding": 1, "resource": {"buffer": outputs}}]
    entries = []
    for b in bindings:
        resource = ({"buffer": uniform} if b.kind == "uniforms" else
                    sampler if b.kind == "sampler" else views[b.name])
        entries.append({"binding": b.binding, "resource": resource})
    module = device.create_shader_module(label="probe.comp", code=module_code)
    pipeline = device.create_compute_pipeline(layout="auto",
                                              compute={"module": module, "entry_point": "main"})
    groups = [device.create_bind_group(layout=pipeline.get_bind_group_layout(k), entries=e)
              for k, e in enumerate((entries, probe))]
    encoder = device.create_command_encoder()
    compute = encoder.begin_compute_pass()
    compute.set_pipeline(pipeline)
    for k, group in enumerate(groups):
        compute.set_bind_group(k, group)
    compute.dispatch_workgroups(len(queries))
    compute.end()
    device.queue.submit([encoder.finish()])
    return np.frombuffer(device.queue.read_buffer(outputs), RESULT).copy()


@pytest.fixture(scope="module")
def reference(gl, library, resources):
    queries = _queries(resources)
    return (queries, *_glsl_results(gl, library, resources, queries))


def _bindings(library):
    return ports.prepared(library)[1]


def _compare(got, expected):
    """Exact lookups and tiles to the last bit; filtered ones within 1e-6 relative
    (of each value, or of the largest where a value is near 0)."""
    assert np.any(expected["exact"] > 0) and np.any(expected["filtered"] > 0)
    np.testing.assert_array_equal(got["tile"], expected["tile"])
    np.testing.assert_array_equal(got["exact"].view("<u4"), expected["exact"].view("<u4"))
    np.testing.assert_allclose(got["filtered"], expected["filtered"], rtol=1e-6,
                               atol=1e-6 * float(expected["filtered"].max()))


@pytest.mark.slow
def test_the_wgsl_equals_the_glsl_on_lavapipe(made, library, resources, reference):
    queries, expected, mips = reference
    code = made["wgsl"] + "\n" + (sources.glsl_dir() / "ports/probe.wgsl").read_text()
    _compare(_wgpu_results(code, resources, mips, queries, _bindings(library)), expected)


@pytest.mark.slow
def test_the_hlsl_equals_the_glsl_on_lavapipe(made, library, resources, reference, tmp_path):
    queries, expected, mips = reference
    source = tmp_path / "probe.hlsl"
    source.write_text(made["hlsl"] + "\n" + (sources.glsl_dir() / "ports/probe.hlsl").read_text())
    spirv = tmp_path / "probe.spv"
    done = subprocess.run(["glslangValidator", "-D", "-V", "-S", "comp", "-e", "main",
                           "-o", str(spirv), str(source)], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
    # Every 9th query (16 at each place): glslang's HLSL front end copies the constant
    # tables into local arrays at each use, which lavapipe runs about 100 times slower
    # than the WGSL (DXC and FXC keep them in a constant buffer).
    _compare(_wgpu_results(spirv.read_bytes(), resources, mips, queries[::HLSL_EVERY],
                           _bindings(library)), expected[::HLSL_EVERY])


def test_wgpu_leaves_the_sessions_gl_context_working(gl):
    """After wgpu's adapters are listed, the session's moderngl context still makes
    programs and draws with them (wgpu's OpenGL backend, left on, would make its own
    EGL context current and break every later GL test of the suite): a triangle over
    a small target, its colour read back exactly."""
    assert _lavapipe()[1] is not None
    ctx = gl.ctx
    program = ctx.program(
        vertex_shader="#version 330\nvoid main() { vec2 p = vec2(gl_VertexID & 1, "
                      "gl_VertexID >> 1); gl_Position = vec4(4.0 * p - 1.0, 0.0, 1.0); }",
        fragment_shader="#version 330\nuniform vec4 u_colour; out vec4 colour; "
                        "void main() { colour = u_colour; }")
    target = ctx.texture((4, 3), 4, dtype="f4")
    fbo = ctx.framebuffer([target])
    vao = ctx.vertex_array(program, [])
    try:
        program["u_colour"] = (0.25, 0.5, 0.75, 1.0)
        fbo.use()
        ctx.viewport = (0, 0, 4, 3)
        vao.render(moderngl.TRIANGLES, vertices=3)
        drawn = np.frombuffer(fbo.read(components=4, dtype="f4"), np.float32).reshape(3, 4, 4)
    finally:
        for obj in (vao, fbo, target, program):
            obj.release()
    np.testing.assert_array_equal(drawn, np.broadcast_to([0.25, 0.5, 0.75, 1.0], (3, 4, 4)))
