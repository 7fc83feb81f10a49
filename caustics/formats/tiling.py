"""The tiling file of ``caustics tiling --json``: a tiling's tile indices, row 0 north."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from caustics.io.atomic import write_json_atomic

KIND = "caustics-tiling"
VERSION = 3  # 2: variants; 3: one infinite tiling per seed, the window's origin


def document(tiles: np.ndarray, seed: int, periodic: bool,
             variants: np.ndarray | None = None, scheme: str | None = None,
             origin: tuple[int, int] = (0, 0)) -> dict:
    """The JSON document of a tiling ``tiles[row, col]`` (H x W) whose north-west
    cell is ``origin`` = (row, col) of the seed's infinite tiling, with each cell's
    tile variant id of corner ``scheme`` if ``variants`` is given."""
    height, width = tiles.shape
    doc = {"kind": KIND, "version": VERSION, "width": width, "height": height,
           "seed": seed, "origin": list(origin), "periodic": periodic,
           "tiles": tiles.tolist()}
    if variants is not None:
        doc.update(corner_scheme=scheme, variants=variants.tolist())
    return doc


def write(path: Path, doc: dict) -> Path:
    """Write :func:`document`'s result atomically."""
    return write_json_atomic(path, doc)


def dumps(doc: dict) -> str:
    """The document as one line of JSON (for standard output)."""
    return json.dumps(doc)
