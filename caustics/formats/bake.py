"""The bake folder: one caustic map per tile and frame, and the manifest listing them.

::

    BAKEDIR/.caustics-kind               "caustics-bake"
    BAKEDIR/maps/caustic_vVVV.FFFF.exr   tile variant VVV, frame FFFF (a sequence per variant)
    BAKEDIR/contact_sheet.png            frame 0 of one variant of each Ammann tile, for people
    BAKEDIR/manifest.json                written last: the bake is complete

Each map is an EXR of floor irradiance (channel Y, or R, G, B; see the package
docstring for the unit) whose header repeats its :class:`MapRecord` and the
hash of the bake's parameters, so a map can be recognised on its own.  The
manifest's ``variants`` table says, for every variant id, its Ammann tile and
the corner ids at its (nw, ne, se, sw) corners, and ``corners`` the key of every
corner id (see :mod:`caustics.tiling.variants`): what a renderer needs to pick the
variant of a cell.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from caustics import formats
from caustics.core.errors import CausticsError
from caustics.formats.schema import FileName, Json, decode, encode, loads
from caustics.io import exr
from caustics.model.params import BakeParams
from caustics.tiling.variants import VariantSet, variant_set

PARAMS_ATTR = "caustics:params"   # EXR header: hash of the bake's parameters
RECORD_ATTR = "caustics:record"   # EXR header: the map's MapRecord as JSON
CONTACT_SHEET = "contact_sheet.png"


def map_name(variant: int, frame: int) -> str:
    """The map of tile ``variant`` at ``frame``, relative to the bake folder (VFX
    sequence naming)."""
    return f"maps/caustic_v{variant:03d}.{frame:04d}.exr"


MAP_GLOB = "maps/caustic_v*.exr"  # every name map_name gives


@dataclass(frozen=True)
class MapRecord:
    """One baked map: which tile variant and frame, its file and the floor it covers."""

    variant: int                       # tile variant id (caustics.tiling.variants)
    frame: int
    file: FileName                     # relative to the bake folder
    rect: tuple[float, float, float, float]  # x0, y0, x1, y1 (m), tile at (0,0,L,L)
    pixels: tuple[int, int]            # cols, rows
    margin_px: int                     # pixels beyond the tile on each side
    offset_px: tuple[int, int]         # map's top-left pixel minus the tile's (col, row)
    flux: float                        # total light in the map (sun irradiance x m^2)
    checksum: str                      # of the stored pixels (:func:`checksum`)


@dataclass(frozen=True)
class BakeManifest:
    """What ``manifest.json`` of a bake holds (besides kind and version)."""

    params: Json                 # BakeParams.to_dict(): enough to reproduce the bake
    params_hash: str             # BakeParams.digest(), also in every map's header
    tile_size: float             # m
    pixel_size: float            # m
    frames: int                  # per loop
    channels: tuple[str, ...]    # EXR channel names
    tiles: tuple[int, ...]       # baked variant ids
    variants: tuple[tuple[int, int, int, int, int], ...]  # id -> (tile, nw, ne, se, sw)
    corners: tuple[tuple[int, ...], ...]                  # corner id -> its key
    maps: tuple[MapRecord, ...]


# 3: kind, focus gain, checksums, variants; 4: frames summed on the GPU in float32,
# margins from a bound (maps differ from 3's)
BAKE = formats.FolderKind(
    "caustics-bake", 4, "bake", BakeManifest,
    "re-run caustics bake --out {folder} with the same options to complete it, or with "
    "--force to make it anew", remade=(MAP_GLOB,))


@dataclass(frozen=True)
class BakeSource:
    """The bake a folder was made from: its folder, parameter hash and parameters
    (:meth:`caustics.model.params.BakeParams.to_dict`, read by
    :meth:`caustics.model.params.BakeParams.from_dict`)."""

    path: str
    params_hash: str
    params: Json

    def bake_params(self) -> BakeParams:
        """The parameters; ValueError if they do not make a BakeParams or its hash."""
        if not isinstance(self.params, dict):
            raise ValueError("bake.params is not an object")
        try:
            params = BakeParams.from_dict(self.params)
        except (CausticsError, KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"bake.params: {exc}") from None
        if params.digest() != self.params_hash:
            raise ValueError("bake.params do not match bake.params_hash")
        return params


def stored_pixels(image: np.ndarray, half: bool) -> np.ndarray:
    """The float32 values a map file will hold (rounded through float16 if ``half``)."""
    image = np.asarray(image, dtype=np.float32)
    return image.astype(np.float16).astype(np.float32) if half else image


def checksum(pixels: np.ndarray) -> str:
    """A map's checksum: SHA-256 (32 hex digits) of its float32 values, row-major,
    channels interleaved, as :func:`read_map` returns them."""
    data = np.ascontiguousarray(pixels, dtype=np.float32).tobytes()
    return hashlib.sha256(data).hexdigest()[:32]


def write_map(folder: Path, record: MapRecord, pixels: np.ndarray, channels: tuple[str, ...],
              params_hash: str, half: bool) -> None:
    """Write one map's :func:`stored_pixels` (float32 (rows, cols) or (rows, cols, 3))
    atomically, its record and the bake's parameter hash in the header."""
    exr.write_exr(folder / record.file, exr.named_planes(pixels, channels), half=half,
                  attributes={PARAMS_ATTR: params_hash,
                              RECORD_ATTR: json.dumps(encode(record))})


def read_map(folder: Path, record: MapRecord, channels: tuple[str, ...]) -> np.ndarray:
    """A baked map as float32 (rows, cols) or (rows, cols, 3), checked against the
    checksum in ``record``: a damaged map is a CausticsError, never silent garbage."""
    planes, _ = exr.read_exr(folder / record.file, expect=channels)
    return _checked_pixels(folder, record, planes, channels)


def read_own_map(folder: Path, name: str, channels: tuple[str, ...]
                 ) -> tuple[str | None, MapRecord]:
    """The parameter hash and record that map ``name`` carries in its header, after
    checking its pixels against that record's checksum, from one read of the file.
    CausticsError if it is unreadable, has no record, or is damaged."""
    planes, attrs = exr.read_exr(folder / name, expect=channels)
    digest, record = _header_fields(attrs)
    if record is None:
        raise CausticsError(f"{folder / name} has no readable map record in its header")
    _checked_pixels(folder, record, planes, channels)
    return digest, record


def _checked_pixels(folder: Path, record: MapRecord, planes: dict[str, np.ndarray],
                    channels: tuple[str, ...]) -> np.ndarray:
    image = np.stack([planes[c] for c in channels], -1)
    image = image[..., 0] if len(channels) == 1 else image
    if checksum(image) != record.checksum:
        raise CausticsError(f"{folder / record.file} is damaged: its pixels do not match the "
                            f"checksum recorded when it was baked; re-run caustics bake --out "
                            f"{folder} with the same options to re-make it")
    return image


def _header_fields(attrs: dict[str, object]) -> tuple[str | None, MapRecord | None]:
    """The parameter hash and record of a map's header attributes (None if absent)."""
    try:
        record = decode(MapRecord, loads(attrs[RECORD_ATTR]), "map record")
    except (KeyError, TypeError, ValueError):
        record = None
    digest = attrs.get(PARAMS_ATTR)
    return digest if isinstance(digest, str) else None, record


def read_map_header(path: Path) -> tuple[tuple[int, int], str | None, MapRecord | None]:
    """A map's size (cols, rows), parameter hash and record, from its header alone.

    CausticsError if the file is not a readable EXR; None for a missing attribute.
    """
    size, attrs = exr.read_header(path)
    return (size, *_header_fields(attrs))


def check_map(path: Path, record: MapRecord, params_hash: str, fix: str) -> None:
    """CausticsError unless the map at ``path`` has this bake's hash and, in its
    header, exactly ``record`` (so an edited manifest cannot misplace a map)."""
    size, digest, stored = read_map_header(path)
    if digest != params_hash:
        raise CausticsError(f"{path} comes from a bake with other parameters than its "
                            f"manifest (the manifest disagrees with its files): {fix}")
    if size != tuple(record.pixels):
        raise CausticsError(f"{path} is {size[0]}x{size[1]} pixels but the manifest says "
                            f"{record.pixels[0]}x{record.pixels[1]}: {fix}")
    if stored != record:
        raise CausticsError(f"{path}: the manifest's record of this map differs from the "
                            f"one in the map itself (an edited manifest?): {fix}")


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

    def describe(self) -> BakeSource:
        """This bake, for the manifests of what is made from it."""
        return BakeSource(str(self.path.resolve()), self.params_hash, self.params.to_dict())


def load_bake(path: str | Path) -> Bake:
    """Read and check ``path/manifest.json`` and that every map it lists exists.

    Any problem (missing folder, no or corrupt manifest, another kind or
    version, a partial bake) raises one CausticsError naming it and the fix.
    """
    path = Path(path)
    redo = f"re-run caustics bake --out {path} with the same options"
    if path.exists() and not path.is_dir():
        raise CausticsError(f"--bake {path} is a file, not a folder: point --bake at a folder "
                            "made by caustics bake")
    if not path.is_dir():
        raise CausticsError(f"bake directory {path} not found: run caustics bake --out {path} "
                            "first, or point --bake at an existing bake")
    manifest = formats.read_typed(path, BAKE, names=lambda m: ())  # maps: below
    try:
        params = BakeParams.from_dict(manifest.params)
    except (ValueError, TypeError, KeyError, CausticsError) as exc:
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
            if not (path / record.file).exists():
                raise CausticsError(f"bake {path} is partial: map {record.file} is missing; "
                                    f"{redo} to complete it")
            formats.member(path, record.file, redo)


def check_maps(bake: Bake, tiles: tuple[int, ...], frames: list[int]) -> None:
    """Check the header of every map a pool will read against the manifest (its
    parameter hash and pixel size), before anything is written."""
    fix = f"bake it again with caustics bake --out {bake.path} --force"
    for tile in tiles:
        for frame in frames:
            record = bake.records[tile, frame]
            check_map(bake.path / record.file, record, bake.params_hash, fix)
