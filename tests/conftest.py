"""Shared fixtures: one GL context per test session (the default platform), and each
small bake the suite needs made once per session (:func:`shared_bake`)."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from caustics.bake.run import bake
from caustics.gl.context import create_context
from caustics.model.params import BakeParams

REPO = Path(__file__).resolve().parents[1]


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


def run_caustics(*args: str, env: dict | None = None, cwd: Path | None = None,
                 timeout: float = 600) -> subprocess.CompletedProcess:
    """Run the CLI in a subprocess (as a user would) and capture its output."""
    return subprocess.run([sys.executable, "-m", "caustics", *args], capture_output=True,
                          text=True, env=env, cwd=cwd, timeout=timeout)
