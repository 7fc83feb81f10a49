"""Shared fixtures: one GL context per test session (the default platform)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from caustics.gl.context import create_context

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def gl():
    return create_context()


def run_caustics(*args: str, env: dict | None = None, cwd: Path | None = None,
                 timeout: float = 600) -> subprocess.CompletedProcess:
    """Run the CLI in a subprocess (as a user would) and capture its output."""
    return subprocess.run([sys.executable, "-m", "caustics", *args], capture_output=True,
                          text=True, env=env, cwd=cwd, timeout=timeout)
