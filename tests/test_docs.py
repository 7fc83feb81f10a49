"""Every Python block of the README and docs/ runs as a user would paste it."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

from .conftest import REPO

DOCS = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
BLOCK = re.compile(r"^```python\n(.*?)^```$", re.M | re.S)


def python_blocks() -> list[tuple[str, str]]:
    """(``file:line``, code) of every fenced Python block of the docs."""
    found = []
    for doc in DOCS:
        text = doc.read_text()
        for match in BLOCK.finditer(text):
            line = text[:match.start()].count("\n") + 1
            found.append((f"{doc.relative_to(REPO)}:{line}", match.group(1)))
    return found


def test_the_docs_have_python_blocks():
    """The README's own example at least: the test below is not vacuous."""
    assert any(where.startswith("README.md") for where, _ in python_blocks())


@pytest.mark.slow
@pytest.mark.subprocess
@pytest.mark.parametrize("where,code", python_blocks(), ids=[w for w, _ in python_blocks()])
def test_a_python_block_runs_as_written(tmp_path, where, code):
    """In a fresh folder and interpreter, exit 0 and no traceback; what it prints is
    its own (the README's prints the maps and the pool's figures)."""
    done = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                          text=True, timeout=900)
    assert done.returncode == 0 and "Traceback" not in done.stderr, (where, done.stderr)
    assert done.stdout.strip(), f"{where} printed nothing"
