"""A compressed tiles export's sets (:mod:`caustics.formats.tiles`): the KTX2 and
DDS files that hold every frame's caustic atlas as a layer, their tiles.json
entries, what the budget chose, and reading them back checked.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from caustics.core.errors import CausticsError
from caustics.formats import blocks, dds, ktx2
from caustics.formats.schema import FileName
from caustics.io.atomic import write_bytes_atomic

REDO_TILES = "re-run caustics export tiles --out DIR"

CODEC_FILES = {("bc4", "ktx2"): "atlas.bc4.ktx2", ("eac_r11", "ktx2"): "atlas.eac_r11.ktx2",
               ("bc4", "dds"): "atlas.bc4.dds"}   # a compressed export's sets


def file_checksum(data: bytes, scales: tuple[float, ...]) -> str:
    """An atlas's checksum in tiles.json: SHA-256 (32 hex digits) of the file's bytes
    and of its frame's ``scales`` (float64, little-endian): what a renderer uploads and
    what it multiplies by, so neither can be edited unseen."""
    return hashlib.sha256(data + np.asarray(scales, "<f8").tobytes()).hexdigest()[:32]


@dataclass(frozen=True)
class AtlasSet:
    """One file of a compressed export's caustic atlas (tiles.json's ``sets``): every
    frame a layer, in ``codec`` blocks, in a KTX2 or DDS ``container``, its checksum
    (with every frame's scales) and the bytes a GPU holds for it."""

    codec: Literal["bc4", "eac_r11"]
    container: Literal["ktx2", "dds"]
    file: FileName
    checksum: str
    gpu_bytes: int

    def check(self) -> None:
        if CODEC_FILES.get((self.codec, self.container)) != self.file:
            raise ValueError(f"set {self.file!r} is not the {self.codec} {self.container} file")


@dataclass(frozen=True)
class Budget:
    """What a budget chose (tiles.json's ``budget``): bytes asked (None: full), the
    pixels a tile kept of the bake's, the bytes a renderer uploads for the loop from
    one codec's set (every upload: atlas levels, table, scales, means) and the
    error predicted on frame 0 by codec (relative L1 against the bake's maps after
    a 1-pixel blur, the maps decoded and magnified back bilinearly)."""

    asked_bytes: int | None
    tile_pixels: int
    bake_tile_pixels: int
    gpu_bytes: int
    predicted_rel_l1: dict[str, float]
    counts: str

    def check(self) -> None:
        if not 0 < self.tile_pixels <= self.bake_tile_pixels or self.gpu_bytes < 1 \
                or (self.asked_bytes is not None and self.gpu_bytes > self.asked_bytes):
            raise ValueError(f"budget: {self.tile_pixels} of {self.bake_tile_pixels} pixels "
                             f"a tile in {self.gpu_bytes} of {self.asked_bytes} bytes is not "
                             "a budget's choice")


def write_set(folder: Path, entry: AtlasSet, data: bytes) -> None:
    """A compressed set's file (its ``entry`` made by :func:`set_entry`)."""
    write_bytes_atomic(folder / entry.file, data)


def set_entry(codec: str, container: str, data: bytes, scales: list[tuple[float, ...]],
              gpu_bytes: int) -> AtlasSet:
    """tiles.json's entry of a compressed set's file ``data``, whose frames have
    ``scales`` (in frame order)."""
    every = tuple(s for frame in scales for s in frame)
    return AtlasSet(codec, container, CODEC_FILES[codec, container],
                    file_checksum(data, every), gpu_bytes)


def read_set(folder: Path, sets: tuple[AtlasSet, ...], codec: str, container: str,
             scales: list[tuple[float, ...]], levels: int,
             size_px: tuple[int, int]) -> ktx2.Texture:
    """The ``codec`` ``container`` file of a compressed export's ``sets``, checked
    against its checksum (with every frame's ``scales``, in frame order) and the
    atlas's ``size_px``, layers (one a frame) and ``levels``."""
    found = [s for s in sets if (s.codec, s.container) == (codec, container)]
    if not found:
        raise CausticsError(f"{Path(folder) / 'tiles.json'} has no {codec} {container} set "
                            f"(its sets: {', '.join(s.file for s in sets) or 'none'})"
                            f": {REDO_TILES}")
    entry, path = found[0], Path(folder) / found[0].file
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise CausticsError(f"{path} cannot be read ({exc.strerror or exc}): {REDO_TILES}") \
            from None
    if file_checksum(data, tuple(s for frame in scales for s in frame)) != entry.checksum:
        raise CausticsError(f"{path} and its frames' scales are not the set its tiles.json "
                            f"records (their checksum differs): {REDO_TILES}")
    try:
        texture = ktx2.decode_ktx2(data)[0] if container == "ktx2" else dds.decode_dds(data)
    except ValueError as exc:
        raise CausticsError(f"{path} is not a caustics {container.upper()} file ({exc}): "
                            f"{REDO_TILES}") from None
    want = (codec, *size_px, len(scales), levels)
    have = (texture.codec, texture.width, texture.height, texture.layers, len(texture.levels))
    if have != want:
        raise CausticsError(f"{path} holds {have[0]} {have[1]}x{have[2]} x {have[3]} layers, "
                            f"{have[4]} levels, not the {want[0]} {want[1]}x{want[2]} x "
                            f"{want[3]} layers, {want[4]} levels tiles.json gives: {REDO_TILES}")
    return texture


def layer_values(texture: ktx2.Texture, layer: int, level: int = 0) -> np.ndarray:
    """The decoded values (in [0, 1], float64 (rows, cols)) of one layer and level of a
    compressed set (:func:`caustics.formats.blocks.decode`)."""
    width, height = ktx2.level_size(texture.width, texture.height, level)
    size = blocks.blocks_bytes(width, height)
    data = texture.levels[level][layer * size:(layer + 1) * size]
    return blocks.decode(texture.codec, data, width, height)


Region = tuple[tuple[int, int], tuple[int, int]]   # a map's ((x, y), (width, height))


def decode_layer(texture: ktx2.Texture, layer: int, regions: list[Region],
                 scales: tuple[float, ...]) -> np.ndarray:
    """The float32 irradiance (rows, cols, 1) of one layer of a compressed set: each
    region's decoded value squared times its scale (regions and scales by variant id)."""
    stored = layer_values(texture, layer)
    out = np.zeros(stored.shape + (1,), dtype=np.float32)
    for ((x, y), (w, h)), scale in zip(regions, scales, strict=True):
        out[y:y + h, x:x + w, 0] = (blocks.decode_values(stored[y:y + h, x:x + w])
                                    * scale).astype(np.float32)
    return out
