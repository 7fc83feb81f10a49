"""The render-time mapping library for engines that cannot include GLSL: HLSL (Unity,
Unreal), WGSL (WebGPU) and MSL (Metal), each generated from the one GLSL source
(``glsl/library/caustics_mapping.glsl``) by the reference tools, never by hand.

The library has no entry point, so ``glsl/ports/ports_stub.glsl`` is appended: a
compute shader that calls the three entry points.  Then:

1. glslang's preprocessor (``glslangValidator -E``) resolves the ``#if`` blocks (the
   optional variant cache is left out) and drops the comments;
2. the declarations become Vulkan GLSL (:func:`vulkan_glsl`): the plain uniforms one
   uniform block, each texture a separate texture and, where the library samples it
   with filtering, a sampler (WGSL, HLSL and MSL have no combined samplers);
3. naga's GLSL front end writes the WGSL, keeping the functions' names, values as
   parameters and the named constants;
4. glslang compiles the Vulkan GLSL to SPIR-V, its functions' mangled debug names
   (``caustics_tile(vi2;u1;``) are cut to the GLSL names, and SPIRV-Cross writes the
   HLSL and the MSL from it;
5. the stub's entry point is cut from each, and a header saying how to bind the
   resources in that API is put on top.

Same input and same tools, same bytes: the header names the tools' versions.  The
ports depend on the library alone, so they are made once, beside it in
``glsl/library/`` (``python -m caustics.exports.ports`` remakes them;
``tests/test_ports.py`` fails while one is stale), and a tiles export copies them
(:func:`shipped`): exporting needs none of the tools.
"""

from __future__ import annotations

import re
import shutil
import struct
import subprocess
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from caustics.core.errors import CausticsError
from caustics.formats.tiles import LIBRARY, PORT_NAMES
from caustics.gl import sources

STUB = "ports/ports_stub.glsl"  # under glsl/
ENTRY_POINTS = ("caustics_tile", "caustics_irradiance", "caustics_irradiance_filtered")
PORTS = PORT_NAMES  # each language's port, named as in glsl/library/ and a tiles export
# Each tool, and how to install it (the versions the ports were checked with).
TOOLS = {
    "glslangValidator": "apt-get install glslang-tools (Debian 12: 12.0.0)",
    "spirv-cross": "apt-get install spirv-cross (Debian 12: 2021.01.15)",
    "naga": "cargo install naga-cli --version 30.0.1 --locked",
}
UNIFORM_BLOCK = "caustics_uniforms"  # the block of the plain uniforms, and its instance:
INSTANCE = "caustics"               # caustics.caustics_seed in WGSL and MSL
_SAMPLING = ("texture", "textureGrad", "textureLod", "textureOffset", "textureGather")
_DECLARATION = re.compile(
    r"^uniform\s+(?:(?:highp|mediump|lowp)\s+)?(\w+)\s+(\w+)\s*;[ \t]*$", re.M)


@dataclass(frozen=True)
class Binding:
    """One resource of the ports, in descriptor set (WGSL group) 0 at ``binding``:
    the uniform block (``kind`` "uniforms", its ``members`` (GLSL type, name) in
    std140 order), a texture (``kind`` its GLSL texture type, e.g. "texture2DArray")
    or the filtering sampler of texture ``of`` (``kind`` "sampler")."""

    binding: int
    name: str
    kind: str
    members: tuple[tuple[str, str], ...] = ()
    of: str = ""


def vulkan_glsl(preprocessed: str) -> tuple[str, tuple[Binding, ...]]:
    """The preprocessed library (with the stub, from ``#version`` on) as Vulkan
    GLSL, and its bindings: plain uniforms into one std140 block at binding 0,
    each ``uniform sampler*`` a ``texture*`` of the same name, and a
    ``sampler_<name>`` beside it if the library filters it (``textureGrad`` and
    the like); texelFetch and textureSize read the bare texture
    (GL_EXT_samplerless_texture_functions)."""
    declared = _DECLARATION.findall(preprocessed)
    if not declared:
        raise CausticsError("the mapping library declares no uniforms: is it the library?")
    body = _DECLARATION.sub("", preprocessed)
    plain = tuple((t, n) for t, n in declared if "sampler" not in t)
    for _, name in plain:
        body = re.sub(rf"\b{name}\b", f"{INSTANCE}.{name}", body)
    bindings = [Binding(0, INSTANCE, "uniforms", members=plain)]
    lines = [f"layout(std140, set = 0, binding = 0) uniform {UNIFORM_BLOCK} {{"]
    lines += [f"    {t} {n};" for t, n in plain] + [f"}} {INSTANCE};"]
    for typ, name in ((t, n) for t, n in declared if "sampler" in t):
        texture = typ.replace("sampler", "texture")
        sampled = re.compile(rf"\b({'|'.join(_SAMPLING)})\(\s*{name}\b")
        body, uses = sampled.subn(rf"\1({typ}({name}, sampler_{name})", body)
        bindings.append(Binding(len(bindings), name, texture))
        lines.append(f"layout(set = 0, binding = {bindings[-1].binding}) "
                     f"uniform {texture} {name};")
        if uses:
            bindings.append(Binding(len(bindings), f"sampler_{name}", "sampler", of=name))
            lines.append(f"layout(set = 0, binding = {bindings[-1].binding}) "
                         f"uniform sampler sampler_{name};")
    version, rest = body.split("\n", 1)
    text = "\n".join([version, "#extension GL_EXT_samplerless_texture_functions : require",
                      *lines, rest])
    # Precision qualifiers mean nothing in Vulkan GLSL and naga refuses them.
    return re.sub(r"\b(?:highp|mediump|lowp)\s+", "", text), tuple(bindings)


def translate(library: str) -> dict[str, str]:
    """The ports of ``library`` (the exported text of caustics_mapping.glsl,
    :func:`caustics.gl.sources.standalone`), by language ("hlsl", "wgsl",
    "metal"), each with its header.  Raises :class:`CausticsError` naming a
    missing tool and its install, or a tool's first error line."""
    tools = {name: _tool(name) for name in TOOLS}
    with tempfile.TemporaryDirectory(prefix="caustics-ports-") as scratch:
        folder = Path(scratch)
        source, bindings = prepared(library)
        vulkan = folder / "vulkan.comp"
        vulkan.write_text(source)
        _run(tools["naga"], "--input-kind", "glsl", "--shader-stage", "compute",
             str(vulkan), str(folder / "port.wgsl"))
        _run(tools["glslangValidator"], "-V", "-o", str(folder / "raw.spv"), str(vulkan))
        named = folder / "named.spv"
        named.write_bytes(glsl_names((folder / "raw.spv").read_bytes()))
        _run(tools["spirv-cross"], str(named), "--hlsl", "--shader-model", "50",
             "--output", str(folder / "port.hlsl"))
        _run(tools["spirv-cross"], str(named), "--msl", "--msl-version", "20000",
             "--output", str(folder / "port.metal"))
        made = {lang: (folder / f"port.{lang}").read_text() for lang in PORTS}
    # SPIRV-Cross's command line does not say its version.
    glslang = _run(tools["glslangValidator"], "--version").split("\n")[0].split(":")[-1]
    versions = (f"glslang {glslang.strip()}, SPIRV-Cross, "
                f"naga {_run(tools['naga'], '--version').strip()}")
    names = _const_arrays(library)
    ports = {"wgsl": _cut(made["wgsl"], r"^fn main(_\d+)?\("),
             "hlsl": re.sub(rf"\b{INSTANCE}_(caustics_\w+)", r"\1",
                            _renamed(_cut(made["hlsl"], r"^void comp_main\("), names)),
             "metal": _renamed(_cut(made["metal"], r"^kernel void main0\("), names)}
    for lang, text in ports.items():
        missing = [e for e in ENTRY_POINTS if not re.search(rf"\b{e}\(", text)]
        if missing:
            raise CausticsError(f"the {lang} port lost {', '.join(missing)}: check the "
                                f"tools ({versions}) against caustics.exports.ports.TOOLS")
    return {lang: _header(lang, bindings, versions) + text for lang, text in ports.items()}


def prepared(library: str) -> tuple[str, tuple[Binding, ...]]:
    """``library`` with the stub, preprocessed by glslang (its ``#if`` blocks
    resolved), as Vulkan GLSL (:func:`vulkan_glsl`), and its bindings."""
    with tempfile.TemporaryDirectory(prefix="caustics-ports-") as scratch:
        whole = Path(scratch) / "library.comp"
        whole.write_text("#version 450\n" + library + "\n" + sources.standalone(STUB))
        return vulkan_glsl(_run(_tool("glslangValidator"), "-E", str(whole)))


def shipped() -> dict[str, bytes]:
    """The ports made from the installed library (``glsl/library/``), by language."""
    folder = sources.glsl_dir() / "library"
    missing = [name for name in PORTS.values() if not (folder / name).is_file()]
    if missing:
        raise CausticsError(f"{', '.join(missing)} missing from {folder}: reinstall caustics")
    return {lang: (folder / name).read_bytes() for lang, name in PORTS.items()}


def main() -> None:
    """Remake the ports in ``glsl/library/`` from the library there."""
    folder = sources.glsl_dir() / "library"
    for lang, text in translate(sources.standalone(LIBRARY)).items():
        (folder / PORTS[lang]).write_text(text)
        print(f"wrote {folder / PORTS[lang]}")



def glsl_names(spirv: bytes) -> bytes:
    """SPIR-V with glslang's mangled function names (``caustics_tile(vi2;u1;``) cut to
    the source's (``caustics_tile``): OpName strings end at their first "(" (GLSL
    has no overloads in this library, so the names stay unique)."""
    words = struct.unpack(f"<{len(spirv) // 4}I", spirv)
    out, at = list(words[:5]), 5  # the header: magic, version, generator, bound, schema
    while at < len(words):
        count, opcode = words[at] >> 16, words[at] & 0xFFFF
        instruction = list(words[at:at + count])
        if opcode == 5:  # OpName %target "name"
            raw = struct.pack(f"<{count - 2}I", *instruction[2:]).split(b"\0")[0]
            name = raw.split(b"(")[0]
            padded = name + b"\0" * (4 - len(name) % 4)
            instruction = [((2 + len(padded) // 4) << 16) | 5, instruction[1],
                           *struct.unpack(f"<{len(padded) // 4}I", padded)]
        out += instruction
        at += count
    return struct.pack(f"<{len(out)}I", *out)


def _tool(name: str) -> str:
    path = shutil.which(name)
    if path is None:
        raise CausticsError(f"{name} is missing (the shader ports need it): {TOOLS[name]}")
    return path


def _run(tool: str, *args: str) -> str:
    done = subprocess.run([tool, *args], capture_output=True, text=True, check=False)
    if done.returncode != 0:
        log = (done.stderr.strip() or done.stdout.strip()).splitlines()
        first = next((line for line in log if "ERROR" in line or "error" in line),
                     log[0] if log else f"exit {done.returncode}")
        raise CausticsError(f"{Path(tool).name} {' '.join(Path(a).name for a in args)} "
                            f"failed: {first.strip()}")
    return done.stdout


def _cut(text: str, entry: str) -> str:
    """``text`` up to the stub's entry point, without the stub's sink variable and
    the workgroup size that only a compute entry point needs."""
    found = re.search(entry, text, re.M)
    if found is None:
        raise CausticsError(f"no entry point {entry!r} in a tool's output: check the tools "
                            "against caustics.exports.ports.TOOLS")
    kept = [line for line in text[:found.start()].split("\n")
            if "caustics_port_sink" not in line and "gl_WorkGroupSize" not in line]
    return "\n".join(kept).rstrip() + "\n"


def _const_arrays(library: str) -> dict[str, str]:
    """The library's constant integer arrays, values ("1, 2, ...") to name."""
    found = re.findall(r"const\s+int\s+(\w+)\[\d+\]\s*=\s*int\[\d+\]\(([^)]*)\);", library)
    return {", ".join(x.strip() for x in v.split(",")): name for name, v in found}


def _renamed(text: str, arrays: dict[str, str]) -> str:
    """SPIRV-Cross's output with the constant arrays it numbered (``_264``) named
    as in the GLSL (``CAUSTICS_CHILDREN``), found by their values."""
    for values, name in arrays.items():
        found = re.search(rf"(_\d+)\b[^\n]*\{{\s*{re.escape(values)}\s*\}}", text)
        if found:
            text = re.sub(rf"\b{found.group(1)}\b", name, text)
    return text


_WGSL_TYPES = {"texture2DArray": "texture_2d_array<f32>", "texture2D": "texture_2d<f32>",
               "itexture2D": "texture_2d<i32>", "sampler": "sampler"}
_HLSL_TYPES = {"texture2DArray": "Texture2DArray<float4>", "texture2D": "Texture2D<float4>",
               "itexture2D": "Texture2D<int4>", "sampler": "SamplerState"}
_HOW = {
    "wgsl": ("WebGPU (WGSL): paste it before your shader's code (WGSL has no #include).",
             "@group(0) @binding(N) in your pipeline layout"),
    "hlsl": ("HLSL (Unity, Unreal): #include it; the plain uniforms are the members of "
             f"cbuffer {UNIFORM_BLOCK}.", "register t/s/b N, space 0"),
    "metal": ("Metal (MSL 2.0): #include it; Metal has no global resources, so the "
              "entry points take them as trailing arguments (see each signature), passed "
              "on from your function's [[buffer]] and [[texture]] arguments, "
              "and caustics_block, a local spvUnsafeArray of your function.",
              "the SPIR-V bindings the port was made from; in Metal, your function's "
              "argument indices"),
}


def _header(lang: str, bindings: Sequence[Binding], versions: str) -> str:
    """The port's leading comment: what it is, how it was made, how to bind."""
    intro, where = _HOW[lang]
    lines = [f"caustics_mapping.{lang}: the render-time mapping library "
             "(caustics_mapping.glsl) for", intro,
             f"Generated by caustics (caustics.exports.ports) with {versions};",
             "do not edit: the GLSL is the source, and its comments document every function.",
             f"Entry points: {', '.join(ENTRY_POINTS)} (same arguments as in GLSL).",
             f"Resources ({where}):"]
    types = _WGSL_TYPES if lang == "wgsl" else _HLSL_TYPES
    for b in bindings:
        if b.kind == "uniforms":
            members = ", ".join(f"{t} {n}" for t, n in b.members)
            lines.append(f"  {b.binding}: uniform buffer {UNIFORM_BLOCK} (std140): {members}")
        elif b.kind == "sampler":
            lines.append(f"  {b.binding}: {b.name}: {types[b.kind]}, linear, mipmap linear "
                         f"(for {b.of})")
        else:
            lines.append(f"  {b.binding}: {b.name}: {types.get(b.kind, b.kind)}")
    lines.append("Texture formats and the table's layout: docs/engine-ports.md and "
                 "caustics_mapping.glsl.")
    return "".join(f"// {line}\n" for line in lines) + "\n"


if __name__ == "__main__":
    main()
