"""GLSL programs: shader files (:mod:`caustics.gl.sources`) compiled and linked with
errors that name file and line, and the strict uniform setter.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path

import moderngl

from caustics.core.errors import CausticsError
from caustics.core.interrupts import deferred
from caustics.gl.sources import file_of, source, with_defines


def program(ctx: moderngl.Context, vert: str | Path, frag: str | Path | None,
            geom: str | Path | None = None,
            defines: Mapping[str, object] | None = None, **kwargs: object) -> moderngl.Program:
    """Compile and link a program from shader files (paths under ``glsl/``, or Paths).

    ``frag`` None makes a program that only captures its vertex outputs
    (transform feedback, ``varyings=[...]`` in ``kwargs``).  ``defines`` become
    ``#define NAME VALUE`` lines after each stage's ``#version`` line.

    Raises :class:`CausticsError` naming the files, with the driver's log, when a
    shader does not compile or the program does not link.  The program keeps its
    file names in ``extra`` for :func:`set_uniforms`' errors.
    """
    stages = (("vertex_shader", vert), ("geometry_shader", geom), ("fragment_shader", frag))
    files = {stage: name for stage, name in stages if name}
    sources = {stage: with_defines(source(name), defines or {}) for stage, name in files.items()}
    try:
        # moderngl builds the program's Python objects without checking for errors: a
        # Ctrl-C landing in there crashed the interpreter (SIGSEGV), so it waits.
        with deferred():
            prog = ctx.program(**sources, **kwargs)
    except moderngl.Error as err:
        raise CausticsError(f"shader program {' + '.join(map(str, files.values()))} failed to "
                            f"build: "
                            f"{_one_line(str(err), files)}") from err
    prog.extra = tuple(str(name) for name in files.values())
    return prog


_LOCATION = re.compile(r"\b\d+:(\d+)\((\d+)\)")  # Mesa's "string:line(column)"


def _one_line(log: str, files: dict[str, str | Path]) -> str:
    """moderngl's multi-line log on one line, its stage headers replaced by file names
    and its source-string numbers by the files they stand for."""
    for stage, name in files.items():
        log = log.replace(stage, str(name))
    log = _LOCATION.sub(lambda m: f"{file_of(int(m.group(1)))}({m.group(2)})", log)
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
