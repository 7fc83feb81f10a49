"""The tiling file of ``caustics tiling --json``: a tiling's tile indices, row 0 north."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..atomic import write_json_atomic

KIND = "caustics-tiling"
VERSION = 1


def document(tiles: np.ndarray, seed: int, periodic: bool) -> dict:
    """The JSON document of a tiling ``tiles[row, col]`` (H x W)."""
    height, width = tiles.shape
    return {"kind": KIND, "version": VERSION, "width": width, "height": height,
            "seed": seed, "periodic": periodic, "tiles": tiles.tolist()}


def write(path: Path, doc: dict) -> Path:
    """Write :func:`document`'s result atomically."""
    return write_json_atomic(path, doc)


def dumps(doc: dict) -> str:
    """The document as one line of JSON (for standard output)."""
    return json.dumps(doc)
