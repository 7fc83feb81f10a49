"""Shared fixtures: one GL context per test session (the default platform), and each
small bake the suite needs made once per session (:func:`shared_bake`)."""

from __future__ import annotations

import ast
import contextlib
import io
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
from _pytest.mark.expression import Expression

from caustics.bake.run import bake
from caustics.cli import main
from caustics.gl.context import create_context
from caustics.model.params import BakeParams

REPO = Path(__file__).resolve().parents[1]


def pytest_ignore_collect(collection_path: Path, config: pytest.Config) -> bool | None:
    """Leave a module unimported when ``-m`` deselects its module-wide marks: the quick
    tier would import the fuzz and cluster modules (hypothesis, dask: seconds) only to
    deselect every test in them.  Exact for expressions that leave marks out, as the
    tiers' do (a test's own marks can only add to its module's)."""
    expression = config.getoption("markexpr")
    marks = _module_marks(collection_path) if expression else set()
    if marks and not Expression.compile(expression).evaluate(lambda name, **_: name in marks):
        return True
    return None


def _module_marks(path: Path) -> set[str]:
    """The marks of a test module's ``pytestmark = pytest.mark.X`` (or a list of them),
    read without importing it."""
    if path.suffix != ".py" or not path.name.startswith("test_"):
        return set()
    for node in ast.parse(path.read_text()).body:
        if isinstance(node, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id == "pytestmark" for t in node.targets):
            values = node.value.elts if isinstance(node.value, ast.List) else [node.value]
            return {v.attr for v in values if isinstance(v, ast.Attribute)}
    return set()


@pytest.fixture(scope="session")
def gl():
    return create_context()


@pytest.fixture(scope="session")
def shared_bake(gl, tmp_path_factory) -> Callable[[BakeParams], Path]:
    """``bake_of(params)``: the folder of a bake of ``params``, made once per session
    and shared by every module that asks for the same parameters (a bake is
    deterministic, so sharing changes no result).  Read it, never change it: a test
    that damages, resumes or replaces a bake copies it first; the session ends with
    an error if a shared bake's files changed."""
    made: dict[str, tuple[Path, dict]] = {}

    def bake_of(params: BakeParams) -> Path:
        key = params.digest()
        if key not in made:
            out = tmp_path_factory.mktemp("shared-bake") / "bake"
            bake(gl, params, out)
            made[key] = (out, _stamp(out))
        return made[key][0]

    yield bake_of
    changed = [str(out) for out, stamp in made.values() if _stamp(out) != stamp]
    assert not changed, f"a test changed the shared bakes {changed}: copy a bake to change it"


def _stamp(folder: Path) -> dict:
    """Each file's size and modification time: what a change to a bake would move."""
    return {p: (p.stat().st_size, p.stat().st_mtime_ns) for p in folder.rglob("*")}


def cli(*args: object) -> tuple[object, str]:
    """Exit status and stderr of the command line run in this process: the quick
    tier's way to run a command."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code: object = main([str(a) for a in args])
        except SystemExit as exc:   # argparse reports bad usage this way
            code = exc.code
    return code, err.getvalue()


_RUNNING: list[pytest.Item] = []  # the test now running (for run_caustics's check)


@pytest.fixture(autouse=True)
def _running_test(request):
    _RUNNING.append(request.node)
    yield
    _RUNNING.pop()


def run_caustics(*args: str, env: dict | None = None, cwd: Path | None = None,
                 timeout: float = 600) -> subprocess.CompletedProcess:
    """Run the CLI in a subprocess (as a user would) and capture its output.  Only a
    test marked ``subprocess`` may: a process costs about a second of start-up, which
    the quick tier leaves out."""
    test = _RUNNING[-1] if _RUNNING else None
    assert test is None or test.get_closest_marker("subprocess"), (
        f"{test.nodeid} runs the command line as a process: mark it "
        "@pytest.mark.subprocess")
    return subprocess.run([sys.executable, "-m", "caustics", *args], capture_output=True,
                          text=True, env=env, cwd=cwd, timeout=timeout)
