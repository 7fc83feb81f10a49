"""Reading a bake folder back: its manifest checked against its files.

:func:`load_bake` validates ``manifest.json`` (kind, version, parameters,
completeness; the format itself is :mod:`caustics.formats.bake`'s) and
:func:`check_maps` the header of every map a consumer will read, so a
missing, partial, foreign or inconsistent bake is one clear error before
anything is written.  Frame selections (``0``, ``0-15``, ``0,4,8``) are
parsed against the bake's loop here too.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import formats
from .bake import BakeParams
from .errors import CausticsError
from .formats.bake import BakeManifest, MapRecord, check_map, read_map
from .variants import VariantSet, variant_set


@dataclass(frozen=True)
class Bake:
    """A validated bake folder: its manifest, parameters and map records."""

    path: Path
    params: BakeParams
    manifest: BakeManifest
    records: dict[tuple[int, int], MapRecord]   # (tile, frame) -> record

    @property
    def params_hash(self) -> str:
        """The hash of the bake's parameters, in its manifest and every map."""
        return self.manifest.params_hash

    @property
    def frames(self) -> int:
        """Frames per loop."""
        return self.params.surface.frames

    @property
    def variants(self) -> VariantSet:
        """The tile variants of the bake's corner scheme (tile index = variant id)."""
        return variant_set(self.params.surface.corners)

    @property
    def channels(self) -> tuple[str, ...]:
        """EXR channel names of the maps ("Y" or "R", "G", "B")."""
        return self.params.channel_names

    def read(self, tile: int, frame: int) -> np.ndarray:
        """One map, float32 (rows, cols) or (rows, cols, 3) irradiance."""
        return read_map(self.path, self.records[tile, frame], self.channels)

    def describe(self) -> dict[str, object]:
        """Where a pool came from, for its manifest."""
        return {"path": str(self.path.resolve()), "params_hash": self.params_hash,
                "params": self.params.to_dict()}


def load_bake(path: str | Path) -> Bake:
    """Read and check ``path/manifest.json`` and that every map it lists exists.

    Any problem (missing folder, no or corrupt manifest, another kind or
    version, a partial bake) raises one CausticsError naming it and the fix.
    """
    path = Path(path)
    redo = f"re-run caustics bake --out {path} with the same options"
    if not path.is_dir():
        raise CausticsError(f"bake directory {path} not found: run caustics bake --out {path} "
                            "first, or point --bake at an existing bake")
    doc = formats.read_manifest(path, formats.BAKE, f"{redo} to complete it")
    try:
        manifest = BakeManifest.from_json(doc)
        params = BakeParams.from_dict(manifest.params)
    except (ValueError, CausticsError) as exc:
        raise CausticsError(f"{path / formats.MANIFEST} is corrupt ({exc}): {redo} "
                            "and --force") from exc
    if params.digest() != manifest.params_hash:
        raise CausticsError(f"{path / formats.MANIFEST} is inconsistent: its params do not "
                            f"give its params_hash {manifest.params_hash}; {redo} and --force")
    variants = variant_set(params.surface.corners)
    if (manifest.variants, manifest.corners) != (variants.variants, variants.corners):
        raise CausticsError(f"{path / formats.MANIFEST} lists other tile variants than its "
                            f"corner scheme {params.surface.corners!r} has: {redo} and --force")
    index = {(r.variant, r.frame): r for r in manifest.maps}
    _check_complete(path, params, index, redo)
    return Bake(path, params, manifest, index)


def _check_complete(path: Path, params: BakeParams, index: dict[tuple[int, int], MapRecord],
                    redo: str) -> None:
    for tile in params.tiles:
        for frame in range(params.surface.frames):
            record = index.get((tile, frame))
            if record is None:
                raise CausticsError(f"{path / formats.MANIFEST} has no map of tile variant "
                                    f"{tile} frame {frame} (a partial bake): {redo} to "
                                    "complete it")
            if not (path / record.file).is_file():
                raise CausticsError(f"bake {path} is partial: map {record.file} is missing; "
                                    f"{redo} to complete it")


def check_maps(bake: Bake, tiles: tuple[int, ...], frames: list[int]) -> None:
    """Check the header of every map a pool will read against the manifest (its
    parameter hash and pixel size), before anything is written."""
    fix = f"bake it again with caustics bake --out {bake.path} --force"
    for tile in tiles:
        for frame in frames:
            record = bake.records[tile, frame]
            check_map(bake.path / record.file, record, bake.params_hash, fix)


def parse_frames(text: str, count: int) -> list[int]:
    """Frames of a selection like ``0``, ``0-15``, ``0,4,8`` or ``0-3,8`` (inclusive
    ranges), sorted and unique; CausticsError if malformed or not in 0..count-1."""
    shown = text if len(text) <= 40 else text[:40] + "..."
    frames: set[int] = set()
    for part in text.split(","):
        if part.strip().startswith("-"):
            raise CausticsError(f"frame selection {shown!r} is malformed: frames are numbered "
                                f"0 to {count - 1}, none is negative")
        match = re.fullmatch(r"\s*(\d+)\s*(?:-\s*(\d+)\s*)?", part)
        if not match:
            raise CausticsError(f"frame selection {shown!r} is malformed: write frames like "
                                "0, 0-15 or 0,4,8")
        # Each end is checked before the range is expanded, so a huge range costs nothing.
        ends = [_frame_number(g, count) for g in match.groups() if g is not None]
        first, last = ends[0], ends[-1]
        if last < first:
            raise CausticsError(f"frame range {part.strip()!r} runs backwards: write "
                                f"{last}-{first}")
        frames.update(range(first, last + 1))
    return check_frames(sorted(frames), count)


def _frame_number(digits: str, count: int) -> int:
    """A frame number of a ``count``-frame bake, or a CausticsError naming the range."""
    frame = int(digits) if len(digits) <= 18 else count  # longer is out of range anyway
    if frame >= count:
        shown = digits if len(digits) <= 20 else digits[:20] + "..."
        raise CausticsError(f"frame {shown} is out of range: the bake has {count} frames "
                            f"(0-{count - 1})")
    return frame


def check_frames(frames: list[int], count: int) -> list[int]:
    """``frames`` if it is a non-empty list of frames of a ``count``-frame bake."""
    if not frames:
        raise CausticsError("no frames selected: give e.g. --frames 0-15, or leave it out "
                            "for all frames")
    for frame in frames:
        if isinstance(frame, bool) or not isinstance(frame, (int, np.integer)):
            raise CausticsError(f"frame {frame!r} is not a whole number: give frame numbers "
                                f"0 to {count - 1}")
        if not 0 <= frame < count:
            raise CausticsError(f"frame {frame} is out of range: the bake has {count} frames "
                                f"(0-{count - 1})")
    return frames
