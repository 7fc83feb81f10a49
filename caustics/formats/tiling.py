"""The tiling file of ``caustics tiling --json``: a tiling's tile indices, row 0 north."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from caustics.core.errors import CausticsError
from caustics.formats import _json, folder_kind, schema
from caustics.formats.schema import decode, encode
from caustics.io.atomic import write_json_atomic

KIND = "caustics-tiling"
VERSION = 3  # 2: variants; 3: one infinite tiling per seed, the window's origin


@dataclass(frozen=True)
class TilingDocument:
    """The tiling file (besides kind and version): ``tiles[row][col]`` (height rows of
    width cells) whose north-west cell is ``origin`` = (row, col) of the seed's
    infinite tiling, and each cell's tile variant of ``corner_scheme`` if asked."""

    width: int
    height: int
    seed: int
    origin: tuple[int, int]
    periodic: bool
    tiles: tuple[tuple[int, ...], ...]
    corner_scheme: str | None = None
    variants: tuple[tuple[int, ...], ...] | None = None

    def check(self) -> None:
        for name, grid in (("tiles", self.tiles), ("variants", self.variants)):
            if grid is not None and (len(grid) != self.height
                                     or any(len(row) != self.width for row in grid)):
                raise ValueError(f"{name} is not {self.height} rows of {self.width} cells")
        if (self.variants is None) != (self.corner_scheme is None):
            raise ValueError("variants and corner_scheme come together")


def document(tiles: np.ndarray, seed: int, periodic: bool,
             variants: np.ndarray | None = None, scheme: str | None = None,
             origin: tuple[int, int] = (0, 0)) -> TilingDocument:
    """The document of a tiling ``tiles[row, col]`` (H x W) whose north-west cell is
    ``origin`` = (row, col) of the seed's infinite tiling, with each cell's tile
    variant id of corner ``scheme`` if ``variants`` is given."""
    height, width = tiles.shape
    return TilingDocument(width, height, seed, tuple(origin), periodic,
                          tuple(map(tuple, tiles.tolist())), scheme if variants is not None
                          else None,
                          None if variants is None else tuple(map(tuple, variants.tolist())))


def _body(doc: TilingDocument) -> dict:
    return {"kind": KIND, "version": VERSION, **encode(doc)}


def check_target(path: Path) -> None:
    """CausticsError if writing ``path`` would change a folder caustics wrote (its
    manifest no longer saying what the folder holds)."""
    found = folder_kind(path.parent) if path.parent.is_dir() else None
    if found is not None:
        raise CausticsError(f"{path} is inside {path.parent}, a {found} folder caustics "
                            "wrote: write the tiling outside it")


def write(path: Path, doc: TilingDocument) -> Path:
    """Write the document atomically (after :func:`check_target`)."""
    check_target(path)
    return write_json_atomic(path, _body(doc))


def dumps(doc: TilingDocument) -> str:
    """The document as one line of JSON (for standard output)."""
    return json.dumps(_body(doc))


def read(path: Path) -> TilingDocument:
    """A tiling file, checked; CausticsError if it is not one this caustics reads."""
    return _checked(_json(Path(path)), str(path))


def loads(text: str) -> TilingDocument:
    """The document ``caustics tiling`` printed, checked as :func:`read` checks a file."""
    try:
        body = schema.loads(text)
    except ValueError:
        body = None
    return _checked(body, "the printed tiling")


def _checked(body: object, where: str) -> TilingDocument:
    if not isinstance(body, dict) or body.get("kind") != KIND:
        raise CausticsError(f"{where} is not a {KIND} document: write one with caustics "
                            "tiling --json FILE")
    if body.get("version") != VERSION:
        raise CausticsError(f"{where} is {KIND} version {body.get('version')!r}, but this "
                            f"caustics reads version {VERSION}: write it again")
    try:
        return decode(TilingDocument, {k: v for k, v in body.items()
                                       if k not in ("kind", "version")}, where)
    except ValueError as exc:
        raise CausticsError(f"{where} is corrupt ({exc}): write it again with caustics "
                            "tiling --json FILE") from None
