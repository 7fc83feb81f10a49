"""``caustics info``: which GL platform is in use and what it can do."""

from __future__ import annotations

import argparse

from caustics.commands._args import result
from caustics.gl.context import create_context
from caustics.gl.info import describe


def register(sub: argparse._SubParsersAction, parents: list[argparse.ArgumentParser]) -> None:
    """Add the ``info`` subcommand."""
    p = sub.add_parser("info", parents=parents, help="show the OpenGL platform and a draw probe",
                       description="Print backend, renderer, GL version, max texture size "
                       "and whether float32 targets with additive blending work (by drawing).")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Print one ``key: value`` line per fact; exit 1 if the draw probe fails."""
    facts = describe(create_context(args.gl))
    for key, value in facts.items():
        result(f"{key}: {value}")
    return 0 if facts["float32_additive_blending"] else 1
