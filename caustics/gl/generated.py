"""The GLSL text generated from Python, so that shaders and code cannot disagree.

A shader marks a generated block with two lines::

    // BEGIN GENERATED constants
    ...
    // END GENERATED constants

and :func:`caustics.gl.sources.source` replaces what lies between them with
:data:`BLOCKS`' text of that name every time it loads the file: the shared
numbers of :mod:`caustics.core.shared` as ``#define`` lines ("constants"),
the tone curve's as float constants ("tone"), the sun's solid angle and the
sky's colour matrix (:data:`caustics.light.sky.XYZ_TO_RGB`, "sky"), and the tiling's substitution
tables of :mod:`caustics.tiling.ammann` ("tables").  The files in ``glsl/``
hold the same text for people and for hosts that take a shader as it is (the
exported mapping library); a test keeps them current, and
``python -m caustics.gl.generated`` rewrites them.

The standalone files the exports ship (``caustics/exports/examples``,
``caustics/exports/web_page``) have blocks of the same form, ``#`` comments in
Python: their text is :data:`caustics.formats.shipped.BLOCKS`' (GL-free), and the
same test and command keep them current.
"""

from __future__ import annotations

import re
import sys
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from caustics.core import shared
from caustics.formats import shipped
from caustics.light.sky import SUN_SOLID_ANGLE, XYZ_TO_RGB
from caustics.tiling import ammann as tiling

BEGIN = "// BEGIN GENERATED "
END = "// END GENERATED "
_MARK = re.compile(r"^(?://|#) (BEGIN|END) GENERATED (\w+)")   # "#": in Python
# The files that may hold blocks: shaders, and the exports' standalone Python and JS.
SUFFIXES = (".glsl", ".vert", ".frag", ".geom", ".py", ".js")
SHIPPED = Path(__file__).resolve().parents[1] / "exports"   # the shipped files' folders


def constants() -> str:
    """``#define`` lines of every shared number (guarded: two files may both have it)."""
    return "\n".join(["#ifndef CAUSTICS_SHARED", "#define CAUSTICS_SHARED",
                      *(f"#define {k} {v}" for k, v in shared.glsl_defines().items()),
                      "#endif"])


def _array(name: str, values: np.ndarray) -> str:
    flat = [str(int(v)) for v in np.asarray(values).ravel()]
    lines = [", ".join(flat[i:i + 16]) for i in range(0, len(flat), 16)]
    return (f"const int {name}[{len(flat)}] = int[{len(flat)}](\n    "
            + ",\n    ".join(lines) + ");")


def fibonacci(count: int) -> np.ndarray:
    """1, 1, 2, 3, 5, ...: ``count`` Fibonacci numbers (int64)."""
    out = [1, 1]
    while len(out) < count:
        out.append(out[-1] + out[-2])
    return np.array(out[:count], dtype=np.int64)


def tables() -> str:
    """The mapping library's tables: constants and arrays derived from ammann16.json.

    A row whose first tile t has a block b rows tall spans Fibonacci(k + b)
    finest rows after k levels (columns likewise), so one Fibonacci table and the
    block shapes stand for :func:`caustics.tiling.ammann.expansion`; checked here.
    """
    ts = tiling.ammann()
    rows, cols = tiling.expansion()
    levels = rows.shape[1] - 1
    fib = fibonacci(levels + 2)
    for axis, table in enumerate((rows, cols)):
        shift = ts.shape[:, axis, None] - 1 + np.arange(levels + 1)[None, :]
        if not np.array_equal(table, fib[shift]):
            raise RuntimeError("the tile set's expansions are not Fibonacci numbers")
    return "\n".join([
        f"const int CAUSTICS_DOMAIN = {tiling.DOMAIN};",
        f"const int CAUSTICS_LEVELS = {levels};",
        f"const int CAUSTICS_ROOT = {tiling.ROOT};",
        f"const uint CAUSTICS_OFFSET_MASK = {(1 << tiling.OFFSET_BITS) - 1}u;",
        f"const int CAUSTICS_ORIGIN_STEPS = {tiling.ORIGIN_STEPS};",
        "// children[t][i][j] at 4 t + 2 i + j (-1: none); block rows, columns of tile t",
        _array("CAUSTICS_CHILDREN", ts.children),
        "// edge colours [west, north, east, south] of tile t at 4 t + side",
        _array("CAUSTICS_EDGES", ts.edges[:ts.count]),
        _array("CAUSTICS_BLOCK_ROWS", ts.shape[:, 0]),
        _array("CAUSTICS_BLOCK_COLS", ts.shape[:, 1]),
        "// a row starting with tile t spans CAUSTICS_FIB[k + CAUSTICS_BLOCK_ROWS[t] - 1] rows",
        "// after k levels, and a column CAUSTICS_FIB[k + CAUSTICS_BLOCK_COLS[t] - 1] columns",
        _array("CAUSTICS_FIB", fib)])


def tone() -> str:
    """The tone curve's constants (glsl/common/tone.glsl)."""
    return "\n".join(f"const float {k} = {v!r};" for k, v in shared.glsl_tone().items())


def sky() -> str:
    """The sky's numbers (glsl/scenes/sky.glsl): the sun's solid angle and linear sRGB
    from CIE XYZ."""
    columns = ", ".join(repr(float(v)) for v in XYZ_TO_RGB.T.ravel())   # GLSL: by column
    return "\n".join([f"const float SUN_SOLID_ANGLE = {SUN_SOLID_ANGLE!r};   // sr",
                      f"const mat3 CAUSTICS_XYZ_TO_RGB = mat3({columns});"])


BLOCKS: dict[str, Callable[[], str]] = {"constants": constants, "tables": tables,
                                        "tone": tone, "sky": sky, **shipped.BLOCKS}


def blocks(lines: list[str]) -> Iterator[tuple[int, int, str]]:
    """Each generated block of a file's ``lines``: (row of its BEGIN line, row of its
    END line, name), rows counted from 0; ValueError for an unknown or unclosed one."""
    start = None
    for row, line in enumerate(lines):
        mark = _MARK.match(line)
        if mark is None:
            continue
        kind, name = mark.groups()
        if name not in BLOCKS:
            raise ValueError(f"line {row + 1}: no generated block {name!r} "
                             f"(there are {', '.join(BLOCKS)})")
        if kind == "BEGIN" and start is None:
            start = (row, name)
        elif kind == "END" and start is not None and start[1] == name:
            yield start[0], row, name
            start = None
        else:
            raise ValueError(f"line {row + 1}: {line.strip()} does not close a block")
    if start is not None:
        raise ValueError(f"line {start[0] + 1}: block {start[1]!r} is never closed")


def filled(text: str) -> str:
    """``text`` with every generated block's lines replaced by their current text."""
    lines = text.split("\n")
    out, last = [], 0
    for begin, end, name in blocks(lines):
        out += [*lines[last:begin + 1], BLOCKS[name](), lines[end]]
        last = end + 1
    return "\n".join(out + lines[last:])


def main(folder: Path) -> int:
    """Rewrite the generated blocks of every file under ``folder`` that may hold some
    (:data:`SUFFIXES`); the number of files changed."""
    changed = 0
    for path in sorted(p for p in folder.rglob("*") if p.suffix in SUFFIXES):
        text = path.read_text()
        if filled(text) != text:
            path.write_text(filled(text))
            print(f"rewrote {path}")
            changed += 1
    return changed


if __name__ == "__main__":  # in a source checkout: rewrite <repo>/glsl and the shipped files
    for top in ([Path(sys.argv[1])] if len(sys.argv) > 1
                else [Path(__file__).resolve().parents[2] / "glsl", SHIPPED]):
        main(top)
