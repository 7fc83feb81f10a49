"""The GLSL files in ``glsl/`` (shipped inside the package as caustics/glsl) as text,
GL-free: what a program compiles, and what an export writes for another host.

A line ``#include "name.glsl"`` is replaced by that file's text, so passes that
share a stage's code (the exact-coverage emission, the refraction of a ray) keep
one copy of it, and a generated block (:mod:`caustics.gl.generated`: the numbers
Python and GLSL share) by Python's text of it.  ``#line`` directives keep every
line's file and number, so a driver's error names them (:func:`file_of`).
:func:`standalone` is a file for hosts without the includes, :func:`es_source`
its GLSL ES 3.00 form for WebGL 2; :mod:`caustics.gl.shaders` compiles them.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from functools import cache
from pathlib import Path

from caustics.core.errors import CausticsError
from caustics.gl import generated

_PACKAGE = Path(__file__).resolve().parents[1]

# Installed: caustics/glsl; source checkout: <repo>/glsl next to caustics/.
_GLSL_DIRS = (_PACKAGE / "glsl", _PACKAGE.parent / "glsl")


def glsl_dir() -> Path:
    """The folder holding the shader sources."""
    for folder in _GLSL_DIRS:
        if folder.is_dir():
            return folder
    raise CausticsError(f"shader folder not found in {', '.join(map(str, _GLSL_DIRS))}: "
                        "reinstall caustics")


def _find(name: str, near: Path | None = None) -> Path:
    """The file ``name`` (a path under ``glsl/``, e.g. ``transport/refract.vert``),
    looked for first beside the file that includes it (``near``)."""
    for folder in (near, glsl_dir()):
        if folder is not None and (folder / name).is_file():
            return folder / name
    raise CausticsError(f"shader {name} missing from {glsl_dir()}: reinstall caustics")


# Each file's number, from 1.  Mesa reports every error at source string 0 whatever
# a #line directive says, but keeps its line numbers: so file n's line k is given
# the line number n * LINES + k, which names both in any driver's log.
_NUMBERS: dict[Path, int] = {}
LINES = 100_000  # more lines than any shader file has


def _number(path: Path) -> int:
    return _NUMBERS.setdefault(path, len(_NUMBERS) + 1)


def _line(row: int, number: int) -> str:
    """The directive that makes the next line ``row`` of file ``number``."""
    return f"#line {number * LINES + row} {number}"


def file_of(line: int) -> str:
    """``file:line`` of a line number in a log of :func:`source`'s text."""
    number, row = divmod(line, LINES)
    for path, n in _NUMBERS.items():
        if n == number:
            return f"{_shown(path)}:{row}"
    return str(line)


def _shown(path: Path) -> str:
    try:
        return f"glsl/{path.relative_to(glsl_dir()).as_posix()}"
    except ValueError:  # a file outside glsl/ (the benchmarks' own shaders)
        return path.name


def source(name: str | Path) -> str:
    """The text of one shader file, its ``#include "x"`` lines replaced by those files'
    text, with ``#line`` directives so that a driver's error names the file and the
    line (:func:`file_of`).  ``name`` is a path under ``glsl/``, e.g.
    ``source("transport/refract.vert")``, or a Path to a file elsewhere."""
    return _expanded(Path(name) if isinstance(name, Path) else _find(name))


@cache
def _expanded(path: Path) -> str:
    number = _number(path)
    lines = path.read_text().split("\n")
    try:
        spans = {begin: (end, name) for begin, end, name in generated.blocks(lines)}
    except ValueError as exc:
        raise CausticsError(f"shader {_shown(path)}: {exc}") from None
    out, skip = [], 0
    for row, line in enumerate(lines, 1):
        if row <= skip:
            continue
        included = _INCLUDE.match(line)
        if row - 1 in spans:  # the block's text as Python has it now, then the file's rows
            end, name = spans[row - 1]
            out += [line, generated.BLOCKS[name](), _line(end + 1, number), lines[end]]
            skip = end + 1
        elif included is None:
            out.append(line)
        else:  # the included file's lines, then this file's line numbers again
            out += [_expanded(_find(included.group(1), path.parent)), _line(row + 1, number)]
    if out and out[0].startswith("#version"):
        return "\n".join([out[0], _line(2, number), *out[1:]])
    return "\n".join([_line(1, number), *out])


def standalone(name: str) -> str:
    """The text of one shader file under ``glsl/`` as a host takes it (the exported
    mapping library): its generated blocks current, no ``#line`` directives."""
    path = _find(name)
    try:
        return generated.filled(path.read_text())
    except ValueError as exc:
        raise CausticsError(f"shader {_shown(path)}: {exc}") from None


_INCLUDE = re.compile(r'^#include "([\w./]+)"$')

# GLSL ES 3.00 gives fragment shaders no default float precision and the array and
# integer samplers none in either stage: a host of :func:`es_source` needs all four.
ES_HEADER = ("#version 300 es", "precision highp float;", "precision highp int;",
             "precision highp sampler2DArray;", "precision highp isampler2D;")
_LINE = re.compile(r"^#line (\d+) (\d+)$", re.M)


def es_source(name: str, defines: Mapping[str, object] | None = None) -> str:
    """The text of one shader file under ``glsl/`` (a ``#version 330`` stage) for GLSL
    ES 3.00 (WebGL 2): :func:`source`'s text with :data:`ES_HEADER` for its
    ``#version`` line, ``#define NAME VALUE`` lines of ``defines`` after it (as
    :func:`program` puts them), and its ``#line`` directives numbered by the order
    the files appear in it (1, 2, ...: the same text whatever this process loaded
    before), a comment naming each number's file.  Line ``n * LINES + k`` of a
    browser's log is line ``k`` of file ``n``."""
    version, _, rest = source(name).partition("\n")
    if version != "#version 330":
        raise CausticsError(f"shader {name} starts with {version!r}, not #version 330: it is "
                            "not a stage (an included file has no #version)")
    local: dict[int, int] = {}

    def renumber(match: re.Match) -> str:
        number = local.setdefault(int(match.group(2)), len(local) + 1)
        return _line(int(match.group(1)) % LINES, number)

    body = _LINE.sub(renumber, rest)
    files = {n: file_of(g * LINES).rsplit(":", 1)[0] for g, n in local.items()}
    named = "// #line files: " + ", ".join(f"{n} {f}" for n, f in sorted(files.items()))
    return with_defines("\n".join([*ES_HEADER, named, body]), defines or {})


def with_defines(text: str, defines: Mapping[str, object]) -> str:
    """``text`` with ``#define NAME VALUE`` lines after its ``#version`` line."""
    version, _, rest = text.partition("\n")
    return "\n".join([version, *(f"#define {k} {v}" for k, v in defines.items()), rest])
