"""ARCHITECTURE.md names only what exists: its repo paths and its ``caustics.`` names.

Read from the page's inline code spans (text in single backticks, outside fenced
blocks, whose diagrams are not checked):

* a span that looks like a repo path (no spaces or quotes; it holds a ``/`` or
  ends with .py, .glsl, .vert, .frag, .geom, .json, .md or .sh) must exist
  relative to the repository root, e.g. ``caustics/bake/run.py``,
  ``glsl/library/caustics_mapping.glsl``, ``tests/test_layers.py``.  Spans with a
  wildcard or a placeholder (``*``, ``NAME`` or ``{``, as in
  ``caustics/commands/NAME.py``) are skipped;
* a span that is a dotted name starting with ``caustics.`` (a trailing ``()``
  allowed) must be a module, or an attribute of the longest importable prefix
  (``caustics.bake.run.bake``: module ``caustics.bake.run``, attribute ``bake``).
  Names under ``caustics.__main__`` are skipped: importing it holds Ctrl-C for
  the rest of the process.
"""

from __future__ import annotations

import importlib
import re

import pytest

from .conftest import REPO

PAGE = REPO / "ARCHITECTURE.md"
SUFFIXES = (".py", ".glsl", ".vert", ".frag", ".geom", ".json", ".md", ".sh")
PATH_CHARS = re.compile(r"[\w.\-/*{}]+")
DOTTED = re.compile(r"caustics(?:\.\w+)+")


def spans() -> list[str]:
    """The page's inline code spans, in order (fenced blocks left out)."""
    text = re.sub(r"^```.*?^```", "", PAGE.read_text(), flags=re.MULTILINE | re.DOTALL)
    return re.findall(r"`([^`\n]+)`", text)


def paths() -> list[str]:
    """The spans that look like repo paths and hold no wildcard or placeholder."""
    found = [s for s in spans() if PATH_CHARS.fullmatch(s) and ("/" in s or s.endswith(SUFFIXES))]
    return sorted({s for s in found if not any(mark in s for mark in ("*", "NAME", "{"))})


def dotted_names() -> list[str]:
    """The spans that are ``caustics.`` dotted names (``()`` stripped)."""
    names = {s.removesuffix("()") for s in spans()}
    return sorted(n for n in names if DOTTED.fullmatch(n)
                  and not n.startswith("caustics.__main__"))


def resolve(name: str) -> object:
    """The module or attribute ``name`` names; AttributeError or ImportError if none."""
    parts = name.split(".")
    for split in range(len(parts), 0, -1):
        module_name = ".".join(parts[:split])
        try:
            found = importlib.import_module(module_name)
        except ModuleNotFoundError as exc:
            # Only a missing prefix means "try a shorter one"; a module that fails to
            # import something else of its own is an error to report.
            if exc.name is not None and module_name.startswith(exc.name):
                continue
            raise
        for attribute in parts[split:]:
            found = getattr(found, attribute)
        return found
    raise ImportError(f"no module of {name} can be imported")


def test_the_page_names_paths_and_modules():
    """The checks below are not empty: the page uses both kinds of names."""
    assert len(paths()) > 50
    assert len(dotted_names()) > 30


def test_every_path_in_architecture_exists():
    missing = [p for p in paths() if not (REPO / p).exists()]
    assert missing == [], f"ARCHITECTURE.md names paths that do not exist: {missing}"


def test_every_caustics_name_in_architecture_resolves():
    unresolved = []
    for name in dotted_names():
        try:
            resolve(name)
        except (ImportError, AttributeError) as exc:
            unresolved.append(f"{name} ({type(exc).__name__}: {exc})")
    assert unresolved == [], "ARCHITECTURE.md names what is not there:\n" + "\n".join(unresolved)


@pytest.mark.parametrize(("name", "resolves"), [
    ("caustics.bake.run.bake", True),
    ("caustics.formats", True),
    ("caustics.formats.FolderKind.manifest", True),
    ("caustics.bake.run.no_such_function", False),
    ("caustics.no_such_layer.module", False),
])
def test_resolve_tells_names_that_exist_from_those_that_do_not(name, resolves):
    try:
        resolve(name)
    except (ImportError, AttributeError):
        assert not resolves
    else:
        assert resolves


def test_the_format_versions_name_every_folder_kind():
    """Every FolderKind of caustics.formats' modules is named in "Format versions", and
    only those."""
    import pkgutil

    from caustics import formats

    kinds = set()
    for info in pkgutil.iter_modules(formats.__path__):
        module = importlib.import_module(f"caustics.formats.{info.name}")
        kinds |= {f"{info.name}.{n}" for n, v in vars(module).items()
                  if isinstance(v, formats.FolderKind) and v.schema.__module__ == module.__name__}
    section = PAGE.read_text().split("## Format versions", 1)[1].split("\n## ", 1)[0]
    named = set(re.findall(r"`caustics\.formats\.(\w+\.[A-Z]+)`", section)) - {"tiling.VERSION"}
    assert len(kinds) == 8 and named == kinds


def test_the_entry_points_name_every_command():
    """The command list under "Entry points" is the command line's."""
    from caustics.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == "_SubParsersAction")
    commands = set()
    for name, command in sub.choices.items():
        inner = [a for a in command._actions if a.__class__.__name__ == "_SubParsersAction"]
        commands |= {f"{name} {what}" for what in inner[0].choices} if inner else {name}
    section = PAGE.read_text().split("## Entry points", 1)[1].split("\n## ", 1)[0]
    listed = section.split("The commands, one module each", 1)[1]
    named = {" ".join(n.split()) for n in re.findall(r"`([a-z][a-z ]*)`", listed)}
    assert named == commands
