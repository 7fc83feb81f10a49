"""Tiny loader for the GLSL files in ``glsl/`` (shipped inside the package as caustics/glsl)."""

from __future__ import annotations

from collections.abc import Mapping
from functools import cache
from pathlib import Path

import moderngl

from .errors import CausticsError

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
    return path.read_text()


def program(ctx: moderngl.Context, vert: str, frag: str, geom: str | None = None,
            **kwargs: object) -> moderngl.Program:
    """Compile and link a program from shader file names in ``glsl/``.

    Raises :class:`CausticsError` naming the files, with the driver's log, when a
    shader does not compile or the program does not link.  The program keeps its
    file names in ``extra`` for :func:`set_uniforms`' errors.
    """
    stages = (("vertex_shader", vert), ("geometry_shader", geom), ("fragment_shader", frag))
    files = {stage: name for stage, name in stages if name}
    try:
        prog = ctx.program(**{stage: source(name) for stage, name in files.items()}, **kwargs)
    except moderngl.Error as err:
        raise CausticsError(f"shader program {' + '.join(files.values())} failed to build: "
                            f"{_one_line(str(err), files)}") from err
    prog.extra = tuple(files.values())
    return prog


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
