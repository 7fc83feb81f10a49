"""Tiny loader for the GLSL files in ``glsl/`` (shipped inside the package as caustics/glsl).

A line ``#include "name.glsl"`` is replaced by that file's text, so passes that
share a stage's code (the exact-coverage emission, the refraction of a ray) keep
one copy of it.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from functools import cache
from pathlib import Path

import moderngl

from .errors import CausticsError
from .interrupts import deferred

_HERE = Path(__file__).resolve().parent
# Installed: caustics/glsl; source checkout: <repo>/glsl next to caustics/.
_GLSL_DIRS = (_HERE / "glsl", _HERE.parent / "glsl")


def glsl_dir() -> Path:
    """The folder holding the shader sources."""
    for folder in _GLSL_DIRS:
        if folder.is_dir():
            return folder
    raise CausticsError(f"shader folder not found in {', '.join(map(str, _GLSL_DIRS))}: "
                        "reinstall caustics")


@cache
def source(name: str) -> str:
    """The text of one shader file, e.g. ``source("refract.vert")``."""
    path = glsl_dir() / name
    if not path.is_file():
        raise CausticsError(f"shader {name} missing from {glsl_dir()}: reinstall caustics")
    return _INCLUDE.sub(lambda m: source(m.group(1)), path.read_text())


_INCLUDE = re.compile(r'^#include "([\w.]+)"$', re.MULTILINE)


def program(ctx: moderngl.Context, vert: str, frag: str | None, geom: str | None = None,
            defines: Mapping[str, object] | None = None, **kwargs: object) -> moderngl.Program:
    """Compile and link a program from shader file names in ``glsl/``.

    ``frag`` None makes a program that only captures its vertex outputs
    (transform feedback, ``varyings=[...]`` in ``kwargs``).  ``defines`` become
    ``#define NAME VALUE`` lines after each stage's ``#version`` line.

    Raises :class:`CausticsError` naming the files, with the driver's log, when a
    shader does not compile or the program does not link.  The program keeps its
    file names in ``extra`` for :func:`set_uniforms`' errors.
    """
    stages = (("vertex_shader", vert), ("geometry_shader", geom), ("fragment_shader", frag))
    files = {stage: name for stage, name in stages if name}
    sources = {stage: _defined(source(name), defines or {}) for stage, name in files.items()}
    try:
        # moderngl builds the program's Python objects without checking for errors: a
        # Ctrl-C landing in there crashed the interpreter (SIGSEGV), so it waits.
        with deferred():
            prog = ctx.program(**sources, **kwargs)
    except moderngl.Error as err:
        raise CausticsError(f"shader program {' + '.join(files.values())} failed to build: "
                            f"{_one_line(str(err), files)}") from err
    prog.extra = tuple(files.values())
    return prog


def _defined(text: str, defines: Mapping[str, object]) -> str:
    version, _, rest = text.partition("\n")
    return "\n".join([version, *(f"#define {k} {v}" for k, v in defines.items()), rest])


def _one_line(log: str, files: dict[str, str]) -> str:
    """moderngl's multi-line log on one line, its stage headers replaced by file names."""
    for stage, name in files.items():
        log = log.replace(stage, name)
    return "; ".join(line.strip() for line in log.splitlines() if line.strip(" ="))


def set_uniforms(prog: moderngl.Program, values: Mapping[str, object]) -> None:
    """Set each named uniform of a program made by :func:`program`.

    A name the linked program lacks is an error, not a skip: a uniform renamed in
    glsl/ would otherwise keep its default of 0 and the output would be silently
    wrong, and one the linker dropped (no stage uses it) is code to remove.
    """
    for name, value in values.items():
        if not isinstance(prog.get(name, None), moderngl.Uniform):
            raise CausticsError(f"uniform {name} is not in shader program "
                                f"{' + '.join(prog.extra)}: the code and glsl/ disagree")
        prog[name].value = value
