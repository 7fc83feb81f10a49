"""Tiny loader for the GLSL files in ``glsl/`` (shipped inside the package as caustics/glsl)."""

from __future__ import annotations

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
    """Compile and link a program from shader file names in ``glsl/``."""
    return ctx.program(
        vertex_shader=source(vert),
        fragment_shader=source(frag),
        geometry_shader=source(geom) if geom else None,
        **kwargs,
    )
