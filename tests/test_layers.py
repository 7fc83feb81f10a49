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


def test_the_gl_free_layers_do_not_load_moderngl():
    """Transitively, as Python loads them: importing every module of the GL-free
    layers (a reader of a bake folder, say) must not pull in moderngl."""
    names = [m for m in _modules() if _layer(m) in GL_FREE and not m.endswith("__init__")]
    code = ("import sys\n" + "".join(f"import {m}\n" for m in names) +
            "print(sorted(n for n in sys.modules if n.split('.')[0] in "
            "('moderngl', 'glcontext')))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=REPO, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"


def test_architecture_names_every_layer_in_order():
    text = (REPO / "ARCHITECTURE.md").read_text()
    assert " < ".join(ORDER) in text, "ARCHITECTURE.md states the layer order"
