"""Reading a bake directory back: its manifest checked against its files.

:func:`load_bake` validates ``manifest.json`` (format, version, parameters,
completeness) and :func:`check_maps` the header of every map a consumer will
read, so a missing, partial, foreign or inconsistent bake is one clear error
before anything is written.  Frame selections (``0``, ``0-15``, ``0,4,8``) are
parsed against the bake's loop here too.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import bake as bake_mod
from . import exr
from .bake import BakeParams, MapRecord
from .errors import CausticsError


@dataclass(frozen=True)
class Bake:
    """A validated bake directory: its manifest, parameters and map records."""

    path: Path
    params: BakeParams
    params_hash: str
    records: dict[tuple[int, int], MapRecord]   # (tile, frame) -> record

    @property
    def frames(self) -> int:
        """Frames per loop."""
        return self.params.surface.frames

    @property
    def channels(self) -> tuple[str, ...]:
        """EXR channel names of the maps ("Y" or "R", "G", "B")."""
        return self.params.channel_names

    def read(self, tile: int, frame: int) -> np.ndarray:
        """One map, float32 (rows, cols) or (rows, cols, 3) irradiance."""
        return bake_mod.read_map(self.path, self.records[tile, frame], self.channels)

    def describe(self) -> dict[str, object]:
        """Where a pool came from, for its manifest."""
        return {"path": str(self.path.resolve()), "params_hash": self.params_hash,
                "params": self.params.to_dict()}


def load_bake(path: str | Path) -> Bake:
    """Read and check ``path/manifest.json`` and that every map it lists exists.

    Any problem (missing folder, no or corrupt manifest, another format or
    version, a partial bake) raises one CausticsError naming it and the fix.
    """
    path = Path(path)
    redo = f"re-run caustics bake --out {path} with the same options"
    if not path.is_dir():
        raise CausticsError(f"bake directory {path} not found: run caustics bake --out {path} "
                            "first, or point --bake at an existing bake")
    doc = _read_manifest(path, redo)
    try:
        params = BakeParams.from_dict(doc["params"])
        records = [MapRecord(**{**r, "rect": tuple(r["rect"]), "pixels": tuple(r["pixels"]),
                                "offset_px": tuple(r["offset_px"])}) for r in doc["maps"]]
        digest = str(doc["params_hash"])
    except (KeyError, TypeError, ValueError, CausticsError) as exc:
        raise CausticsError(f"{path / 'manifest.json'} is corrupt ({exc}): {redo} "
                            "and --force") from exc
    if params.digest() != digest:
        raise CausticsError(f"{path / 'manifest.json'} is inconsistent: its params do not "
                            f"give its params_hash {digest}; {redo} and --force")
    index = {(r.tile, r.frame): r for r in records}
    _check_complete(path, params, index, redo)
    return Bake(path, params, digest, index)


def _read_manifest(path: Path, redo: str) -> dict:
    manifest = path / "manifest.json"
    if not manifest.is_file():
        raise CausticsError(f"{path} has no manifest.json, so it is not a finished bake: "
                            f"{redo} to complete it")
    try:
        doc = json.loads(manifest.read_text())
    except (OSError, UnicodeDecodeError, ValueError) as exc:
        raise CausticsError(f"{manifest} is unreadable or corrupt ({exc}): {redo} and "
                            "--force") from exc
    if not isinstance(doc, dict) or doc.get("format") != bake_mod.FORMAT:
        found = doc.get("format") if isinstance(doc, dict) else None
        raise CausticsError(f"{manifest} is not a caustics bake (format {found!r}): point "
                            "--bake at a folder made by caustics bake")
    if doc.get("version") != bake_mod.FORMAT_VERSION:
        raise CausticsError(f"{manifest} is bake format version {doc.get('version')!r} but "
                            f"this caustics reads version {bake_mod.FORMAT_VERSION}: bake it "
                            "again with this version (caustics bake ... --force)")
    return doc


def _check_complete(path: Path, params: BakeParams, index: dict[tuple[int, int], MapRecord],
                    redo: str) -> None:
    for tile in bake_mod.BAKED_TILES:
        for frame in range(params.surface.frames):
            record = index.get((tile, frame))
            if record is None:
                raise CausticsError(f"{path / 'manifest.json'} has no map of tile {tile} "
                                    f"frame {frame} (a partial bake): {redo} to complete it")
            if not (path / record.file).is_file():
                raise CausticsError(f"bake {path} is partial: map {record.file} is missing; "
                                    f"{redo} to complete it")


def check_maps(bake: Bake, tiles: tuple[int, ...], frames: list[int]) -> None:
    """Check the header of every map a pool will read against the manifest (its
    ``caustics:params`` hash and pixel size), before anything is written."""
    for tile in tiles:
        for frame in frames:
            record = bake.records[tile, frame]
            file = bake.path / record.file
            size, header = exr.read_header(file)
            disagree = (f"(the manifest disagrees with its files): bake it again with "
                        f"caustics bake --out {bake.path} --force")
            if header.get("caustics:params") != bake.params_hash:
                raise CausticsError(f"{file} comes from a bake with other parameters than "
                                    f"{bake.path / 'manifest.json'} {disagree}")
            if size != tuple(record.pixels):
                raise CausticsError(f"{file} is {size[0]}x{size[1]} pixels but the manifest "
                                    f"says {record.pixels[0]}x{record.pixels[1]} {disagree}")


def parse_frames(text: str, count: int) -> list[int]:
    """Frames of a selection like ``0``, ``0-15``, ``0,4,8`` or ``0-3,8`` (inclusive
    ranges), sorted and unique; CausticsError if malformed or not in 0..count-1."""
    frames: set[int] = set()
    for part in text.split(","):
        match = re.fullmatch(r"\s*(\d+)\s*(?:-\s*(\d+)\s*)?", part)
        if not match:
            raise CausticsError(f"frame selection {text!r} is malformed: write frames like "
                                "0, 0-15 or 0,4,8")
        first = int(match.group(1))
        last = int(match.group(2)) if match.group(2) is not None else first
        if last < first:
            raise CausticsError(f"frame range {part.strip()!r} runs backwards: write "
                                f"{last}-{first}")
        frames.update(range(first, last + 1))
    return check_frames(sorted(frames), count)


def check_frames(frames: list[int], count: int) -> list[int]:
    """``frames`` if it is a non-empty list of frames of a ``count``-frame bake."""
    if not frames:
        raise CausticsError("no frames selected: give e.g. --frames 0-15, or leave it out "
                            "for all frames")
    for frame in frames:
        if not 0 <= frame < count:
            raise CausticsError(f"frame {frame} is out of range: the bake has {count} frames "
                                f"(0-{count - 1})")
    return frames
