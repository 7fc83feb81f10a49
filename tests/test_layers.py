"""The house in layers: every import in caustics/ points down the declared order.

Read from the source (AST), so a lazy import inside a function counts too.  Each
subpackage's ``__init__`` says which layers it may import; this test holds the
code and those docstrings to the one order below, and to ARCHITECTURE.md.
"""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

from .conftest import REPO

PACKAGE = REPO / "caustics"
# Lowest first: a layer may import itself and the layers before it, never after.
ORDER = ("core", "tiling", "light", "water", "model", "io", "formats", "gl", "transport",
         "bake", "mapping", "pool", "scenes", "exports", "commands")
TOP = ("__init__", "__main__", "cli")          # the only modules at caustics/'s top
GL_FREE = ("core", "tiling", "light", "water", "model", "io", "formats")
GL_HOLDERS = ("gl", "transport", "mapping", "scenes")  # the layers that import moderngl
MAX_LINES = 600


def _modules() -> dict[str, Path]:
    """Every module of the package (the shipped examples are standalone scripts)."""
    found = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(REPO).with_suffix("").parts
        if "examples" not in parts:
            found[".".join(parts)] = path
    return found


def _layer(module: str) -> str:
    """``caustics.bake.run`` -> ``bake``; the top modules are above every layer."""
    parts = module.split(".")
    return parts[1] if len(parts) > 2 or parts[1] in ORDER else "top"


def _rank(layer: str) -> int:
    return len(ORDER) if layer == "top" else ORDER.index(layer)


def imports_of(source: str, module: str) -> set[str]:
    """The modules ``source`` (the text of ``module``) imports, relative ones resolved."""
    package = module.split(".") if module.endswith("__init__") else module.split(".")[:-1]
    package = [p for p in package if p != "__init__"]
    found = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = (package[:len(package) - node.level + 1] if node.level else [])
            name = ".".join(base + ([node.module] if node.module else []))
            found.add(name)
            found.update(f"{name}.{a.name}" for a in node.names)  # `from pkg import module`
    return found


def violations(module: str, imported: set[str]) -> list[str]:
    """The imports of ``module`` that point up or sideways in :data:`ORDER`."""
    own = _layer(module)
    bad = []
    for name in sorted(imported):
        parts = name.split(".")
        if parts[0] != "caustics" or len(parts) < 2 or parts[1] not in ORDER:
            continue
        if parts[1] != own and _rank(parts[1]) >= _rank(own):
            bad.append(f"{module} imports {name} ({parts[1]} is not below {own})")
    if own in GL_FREE and any(n.split(".")[0] in ("moderngl", "glcontext") for n in imported):
        bad.append(f"{module} imports moderngl, but {own} is a GL-free layer")
    if own not in GL_HOLDERS and "moderngl" in {n.split(".")[0] for n in imported}:
        bad.append(f"{module} holds GL objects, but only {', '.join(GL_HOLDERS)} may")
    return bad


def test_every_import_points_down():
    bad = [v for module, path in _modules().items()
           for v in violations(module, imports_of(path.read_text(), module))]
    assert bad == [], "\n".join(bad)


def test_an_upward_import_would_fail():
    """The check itself: formats importing GL, or water importing the bake, is caught."""
    assert violations("caustics.formats.pool", {"caustics.gl.context"})
    assert violations("caustics.water.surface", {"caustics.bake.run"})
    assert violations("caustics.io.png", {"moderngl"})
    assert violations("caustics.scenes.pool", {"caustics.exports.gltf"})  # siblings, not down
    assert not violations("caustics.pool.make", {"caustics.bake.maps", "caustics.core.errors"})


def test_there_is_no_import_cycle():
    modules = _modules()
    graph = {m: {i for i in imports_of(p.read_text(), m) if i in modules and i != m}
             for m, p in modules.items()}
    for m in graph:  # `from caustics.bake import maps` imports the package first
        graph[m] |= ({".".join(i.split(".")[:-1]) + ".__init__" for i in graph[m]}
                     & set(graph)) - {m}  # a package's __init__ may import its own modules
    state: dict[str, int] = {}

    def visit(node: str, path: list[str]) -> None:
        state[node] = 1
        for nxt in sorted(graph[node]):
            if state.get(nxt) == 1:
                pytest.fail("import cycle: " + " -> ".join(path[path.index(nxt):] + [nxt]))
            if nxt not in state:
                visit(nxt, path + [nxt])
        state[node] = 2

    for module in sorted(graph):
        if module not in state:
            visit(module, [module])


def test_the_top_of_the_package_holds_only_its_entry_points():
    top = {p.stem for p in PACKAGE.glob("*.py")}
    assert top == set(TOP)
    packages = {p.name for p in PACKAGE.iterdir() if (p / "__init__.py").is_file()}
    assert packages == set(ORDER)


@pytest.mark.parametrize("layer", ORDER)
def test_each_package_says_its_job_and_what_it_may_import(layer):
    doc = ast.get_docstring(ast.parse((PACKAGE / layer / "__init__.py").read_text()))
    assert doc and len(doc.split()) > 15, f"caustics/{layer}/__init__.py: say its job"
    said = re.search(r"May import: ([^.]*)\.", doc)
    assert said, f"caustics/{layer}/__init__.py: say what it may import"
    below = ORDER[:ORDER.index(layer)]
    expected = ", ".join(below) if below else "nothing from caustics"
    assert " ".join(said.group(1).split()) == expected
    assert ("No GL." in doc) == (layer in GL_FREE)


def test_no_module_is_over_600_lines():
    lines = {m: len(p.read_text().splitlines()) for m, p in _modules().items()}
    assert {m: n for m, n in lines.items() if n > MAX_LINES} == {}


# The layers whose every module may load GL, and the modules elsewhere that draw with it
# or make a context; every other module loads without moderngl (test below).
GL_LAYERS = ("gl", "transport", "bake")
GL_MODULES = ("caustics.mapping.lookup", "caustics.pool.floor", "caustics.pool.make",
              "caustics.scenes.ocean", "caustics.scenes.pool", "caustics.scenes.sea",
              "caustics.commands.bake", "caustics.commands.info", "caustics.commands.pool",
              "caustics.commands.render")
# Loading these in a fresh interpreter: moderngl cannot be imported at all, so a module
# that reaches it, however indirectly, fails to load.
_WITHOUT_GL = """
import importlib, sys
class NoGL:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("moderngl", "glcontext"):
            raise ImportError(f"{name} is not importable here")
sys.meta_path.insert(0, NoGL())
failed = []
for name in sys.argv[1:]:
    try:
        importlib.import_module(name)
    except ImportError as exc:
        failed.append(f"not loaded: {name}: {exc}")
print("\\n".join(failed))  # bpy prints too: only these lines count
"""


def _gl_free_modules() -> list[str]:
    return [m.removesuffix(".__init__") for m in _modules()
            if _layer(m) not in GL_LAYERS and m not in GL_MODULES]


def _load_without_gl(names: list[str]) -> list[str]:
    done = subprocess.run([sys.executable, "-c", _WITHOUT_GL, *names], capture_output=True,
                          text=True, cwd=REPO, timeout=300)
    assert done.returncode == 0, done.stderr
    return [line for line in done.stdout.splitlines() if line.startswith("not loaded: ")]


def test_no_module_outside_the_gl_layers_loads_moderngl():
    """Every module but those of :data:`GL_LAYERS` and :data:`GL_MODULES` loads in an
    interpreter where moderngl cannot be imported: a module called GL-free (an export,
    a reader, the scene's draw) reaches no GL, even through another module."""
    assert _load_without_gl(_gl_free_modules()) == []


def test_the_gl_module_list_holds_only_modules_that_need_gl():
    """The check itself: each listed module does reach moderngl (a module that no
    longer needs GL leaves the list), and a GL-free module reaching GL is caught."""
    failed = _load_without_gl(list(GL_MODULES))
    assert len(failed) == len(GL_MODULES), failed
    assert _load_without_gl(["caustics.gl.shaders"]), "moderngl is really blocked"


# Raw writers: bytes to a file, bypassing the formats' names and io's typed, atomic
# writers (an io encoder such as io.exr.write_exr writes through io.atomic itself).
RAW_WRITERS = {"write_bytes_atomic", "write_json_atomic", "atomic_path", "write_text",
               "write_bytes", "copyfile", "copy", "copy2", "copytree", "tofile", "link"}
# Writes that are no command's output, each with its reason.
WRITES_ALLOWED = {
    "caustics.bake.maps": "a verified map of the bake being replaced, linked or copied "
                          "into the staging folder (ARCHITECTURE.md's known exception)",
    "caustics.exports.ports": "the tools' scratch files in a TemporaryDirectory, and main() "
                              "rewriting the repository's own ports",
    "caustics.gl.generated": "main() rewriting the repository's generated blocks",
    "caustics.commands._args": "standard output pointed at /dev/null once writing it failed, "
                               "so that the interpreter's last flush does not fail again",
}


def raw_writes(source: str) -> list[str]:
    """The raw file writes in ``source``: calls of :data:`RAW_WRITERS` (``os.link``,
    ``shutil.copy``; any ``.write_text`` ...) and ``open`` for writing, as line: name."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if not isinstance(node, ast.Call):
            continue
        f = node.func
        name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", None)
        owner = getattr(f.value, "id", None) if isinstance(f, ast.Attribute) else None
        if name in ("link", "copy") and owner not in ("os", "shutil"):
            continue  # bpy's node links, a dict's copy
        mode = node.args[1] if name == "open" and len(node.args) > 1 else None
        if name in RAW_WRITERS or (isinstance(mode, ast.Constant)
                                   and set(str(mode.value)) & set("wax")):
            found.append(f"{node.lineno}: {name}")
    return found


def test_every_file_is_written_by_formats_or_io():
    """A module outside caustics/formats and caustics/io writes no file itself: a
    folder's names and encodings are its format's, every write atomic."""
    bad = {m: w for m, p in _modules().items()
           if _layer(m) not in ("formats", "io") and m not in WRITES_ALLOWED
           and (w := raw_writes(p.read_text()))}
    assert bad == {}, bad


def test_a_raw_write_would_be_caught():
    assert raw_writes("import shutil\nshutil.copyfile(a, b)") == ["2: copyfile"]
    assert raw_writes("with open(p, 'wb') as f: pass") == ["1: open"]
    assert raw_writes("Path(p).write_bytes(b'x')") == ["1: write_bytes"]
    assert raw_writes("links.link(a, b); d.copy(); open(p)") == []


def test_benchmarks_stand_alone():
    """No benchmark imports a test module: what both need is in benchmarks/fixtures.py."""
    bad = {path.name: sorted(n for n in imports_of(path.read_text(), f"benchmarks.{path.stem}")
                             if n.split(".")[0] == "tests")
           for path in sorted((REPO / "benchmarks").glob("*.py"))}
    assert {name: found for name, found in bad.items() if found} == {}


def test_architecture_names_every_layer_in_order():
    text = (REPO / "ARCHITECTURE.md").read_text()
    assert " < ".join(ORDER) in text, "ARCHITECTURE.md states the layer order"
