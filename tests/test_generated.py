"""The numbers Python and GLSL share come from Python: the generated blocks of the
shaders in glsl/ are current, the loader fills them from caustics.core.shared
whatever a file says, and a driver's error still names the file's own line.  The
standalone files the exports ship (the tiles examples, the web page) hold their
copies of the package's constants, and the script its PNG decoder, as generated
blocks too, current on disk."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from caustics.core import shared
from caustics.core.errors import CausticsError
from caustics.formats import shipped
from caustics.gl import generated, shaders, sources

SHADERS = sorted(p for p in sources.glsl_dir().rglob("*")
                 if p.suffix in (".glsl", ".vert", ".frag", ".geom"))


@pytest.mark.parametrize("path", SHADERS,
                         ids=lambda p: p.relative_to(sources.glsl_dir()).as_posix())
def test_every_generated_block_in_glsl_is_current(path):
    """What a reader (or a host taking the file as it is) sees is what Python
    generates: rerun python -m caustics.gl.generated if this fails."""
    text = path.read_text()
    assert generated.filled(text) == text


# The shipped files (under caustics/exports) and the blocks each holds.
SHIPPED = {"examples/example_floor.py": ("tiles_py", "png16_py"),
           "examples/example.js": ("tiles_js",), "web_page/pool.js": ("web_js",)}


@pytest.mark.parametrize("name", sorted(SHIPPED))
def test_every_shipped_files_blocks_are_current(name):
    """example_floor.py, example.js and pool.js run without caustics, so what they share
    with it is written into them: each holds its blocks, current (rerun python -m
    caustics.gl.generated if this fails), and defines none of their names again."""
    text = (generated.SHIPPED / name).read_text()
    assert tuple(n for _, _, n in generated.blocks(text.split("\n"))) == SHIPPED[name]
    assert generated.filled(text) == text
    defined = re.compile(r"^(?:const |def )?(\w+)(?: = |\()", re.M)
    names = [m.group(1) for m in defined.finditer(text)]
    for block in SHIPPED[name]:
        for own in defined.finditer(shipped.BLOCKS[block]()):
            assert names.count(own.group(1)) == 1, (name, own.group(1))


def test_a_changed_number_makes_a_shipped_block_stale(monkeypatch):
    """The blocks are Python's numbers now: a changed one is a stale file."""
    text = (generated.SHIPPED / "examples/example.js").read_text()
    monkeypatch.setattr(shipped, "EXPOSURE_PEAKS", 5.0)
    assert "const EXPOSURE_PEAKS = 5.0;" in generated.filled(text) != text


def test_the_shaders_that_use_shared_numbers_have_the_block():
    """A shader naming a CAUSTICS_ define has it from a generated block (its own, or
    the library's it includes), never from a hand-written copy."""
    names = set(shared.glsl_defines())
    for path in SHADERS:
        text = path.read_text()
        used = {n for n in names if re.search(rf"\b{n}\b", text)}
        if not used:
            continue
        own = any(name == "constants" for _, _, name in generated.blocks(text.split("\n")))
        includes_library = '#include "../library/caustics_mapping.glsl"' in text \
            or "caustics_mapping.glsl" in text
        assert own or includes_library, path
        assert not re.search(r"const\s+\w+\s+CAUSTICS_(TABLE|MAX_REACH|WALL|SHADE)", text), path


def test_the_loader_fills_a_stale_block_with_pythons_numbers(tmp_path, monkeypatch):
    """A block whose text is stale (or empty) is replaced by the current defines when
    loaded, so a shader cannot run on numbers Python no longer has."""
    stale = tmp_path / "stale.frag"
    stale.write_text("#version 330\n// BEGIN GENERATED constants\n#define CAUSTICS_MAX_REACH 9\n"
                     "// END GENERATED constants\nvoid main() {}\n")
    monkeypatch.setattr(shared, "MAX_REACH", 3)
    text = sources.source(stale)
    assert "#define CAUSTICS_MAX_REACH 3" in text and "CAUSTICS_MAX_REACH 9" not in text


def test_a_driver_error_after_a_block_names_the_files_own_line(gl, tmp_path):
    """The block's generated text has another length than the file's; #line directives
    keep the lines after it numbered as in the file."""
    path = tmp_path / "broken.frag"
    path.write_text("#version 330\n// BEGIN GENERATED constants\n// END GENERATED constants\n"
                    "out vec4 colour;\nvoid main() {\n    colour = vec4(not_declared);\n}\n")
    with pytest.raises(CausticsError) as caught:
        shaders.program(gl.ctx, "common/fullscreen.vert", path)
    assert "broken.frag:6(" in str(caught.value)


def test_a_driver_error_in_an_included_file_names_that_file(gl, tmp_path):
    """Mesa reports every error at source string 0, so the file is told by the line
    numbers the #line directives give each file's lines."""
    (tmp_path / "part.glsl").write_text("float half_of(float x) {\n    return x / two;\n}\n")
    path = tmp_path / "whole.frag"
    path.write_text('#version 330\n#include "part.glsl"\nout vec4 colour;\n'
                    "void main() {\n    colour = vec4(half_of(1.0), missing, 0.0, 1.0);\n}\n")
    with pytest.raises(CausticsError) as caught:
        shaders.program(gl.ctx, "common/fullscreen.vert", path)
    assert "part.glsl:2(" in str(caught.value) and "whole.frag:5(" in str(caught.value)


@pytest.mark.parametrize("text, problem", [
    ("// BEGIN GENERATED colours\n// END GENERATED colours\n", "no generated block 'colours'"),
    ("// BEGIN GENERATED constants\nvoid main() {}\n", "never closed"),
    ("// END GENERATED tables\n", "does not close a block"),
])
def test_a_malformed_block_is_one_line_naming_file_and_line(tmp_path, text, problem):
    path = tmp_path / "bad.frag"
    path.write_text("#version 330\n" + text)
    with pytest.raises(CausticsError, match=f"bad.frag.*line .*{problem}"):
        sources.source(path)


def test_generate_rewrites_only_stale_files(tmp_path):
    """python -m caustics.gl.generated rewrites a stale file and leaves a current one."""
    current = tmp_path / "a.glsl"
    current.write_text(generated.filled("// BEGIN GENERATED tables\n// END GENERATED tables\n"))
    stale = tmp_path / "b.glsl"
    stale.write_text("// BEGIN GENERATED constants\n// END GENERATED constants\n")
    before = current.stat().st_mtime_ns
    assert generated.main(tmp_path) == 1
    assert current.stat().st_mtime_ns == before
    assert generated.filled(stale.read_text()) == stale.read_text()
    assert Path(stale).read_text().count("#define CAUSTICS_WALL_NORTH 0") == 1


def test_generate_rewrites_a_stale_python_block(tmp_path):
    """A Python file's block is marked with # comments and filled as a shader's."""
    script = tmp_path / "example.py"
    script.write_text("import zlib\n# BEGIN GENERATED tiles_py\nDOMAIN = 1\n"
                      "# END GENERATED tiles_py\n")
    assert generated.main(tmp_path) == 1
    assert "\nDOMAIN = 16777216  # " in script.read_text()
    assert script.read_text().startswith("import zlib\n# BEGIN GENERATED tiles_py\n")
