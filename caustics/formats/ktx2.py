"""Block-compressed 2D array textures in the Khronos KTX 2.0 container, written and
read back here (KTX File Format Specification 2.0, github.com/KhronosGroup/KTX-Specification).

A file holds one :class:`Texture`: a 2D array (``layerCount`` = its layers, written
even for one layer: caustics' textures are arrays) of one of :data:`CODECS`, with
``levelCount`` mip levels, each level's images optionally supercompressed with
Zstandard (scheme 2, one frame a level, content size and checksum in each frame)
or, for web pages, whose browsers inflate it themselves, ZLIB (scheme 3, one RFC
1950 stream a level).
Layout, as the specification orders it::

    identifier, header (vkFormat, typeSize 1, pixelWidth/Height, pixelDepth 0,
    layerCount, faceCount 1, levelCount, supercompressionScheme 0, 2 or 3), index,
    level index (level 0 first), data format descriptor (one basic block),
    key/value data (sorted by key: the caller's metadata, KTXorientation "rd",
    KTXwriter "caustics VERSION"; each entry NUL-terminated UTF-8 and padded to 4),
    then the levels, the smallest first, each at a multiple of lcm(block bytes, 4)
    (1 when supercompressed).

Within a level the layers follow one another, layer 0 first; within a layer the
4x4 blocks go row by row, row 0 at the top (``KTXorientation`` ``rd``).

:func:`decode_ktx2` reads exactly that back and raises ValueError, with a short
reason, for anything else.  :mod:`.dds` writes the same textures for DirectX.
"""

from __future__ import annotations

import importlib.metadata
import math
import struct
import zlib
from dataclasses import dataclass

import zstandard

IDENTIFIER = b"\xabKTX 20\xbb\r\n\x1a\n"
BLOCK = 4                      # texels a block side, every codec here
HEADER = struct.Struct("<9I")  # vkFormat ... supercompressionScheme
INDEX = struct.Struct("<4I2Q")  # dfd offset, length; kvd offset, length; sgd offset, length
LEVEL = struct.Struct("<3Q")   # byteOffset, byteLength, uncompressedByteLength
LEVELS_AT = len(IDENTIFIER) + HEADER.size + INDEX.size  # 80: the level index
SCHEME_NONE, SCHEME_ZSTD, SCHEME_ZLIB = 0, 2, 3   # ZLIB: RFC 1950 streams
ORIENTATION = "rd"             # first texel top-left: s to the right, t down
_READ_KEYS = ("KTXorientation", "KTXwriter", "KTXwriterScParams")  # KTX keys understood

# Khronos Data Format Specification 1.3 (khr_df.h): the basic descriptor block.
DF_VERSION = 2                 # KHR_DF_VERSIONNUMBER_1_3
DF_PRIMARIES_BT709 = 1
DF_TRANSFER_LINEAR = 1
DF_MODEL_BC4, DF_MODEL_BC5, DF_MODEL_ETC2 = 131, 132, 161
SAMPLE_UPPER_UNORM = 0xFFFFFFFF  # sampleUpper of an unsigned normalised channel


@dataclass(frozen=True)
class Codec:
    """A block codec: its name, bytes per 4x4 block, VkFormat, DXGI_FORMAT (None where
    Direct3D has none), KTX2 data format descriptor colour model, channels (1: R,
    2: RG; each channel is one 64-bit half of a block, channel id = its index:
    KHR_DF_CHANNEL_BC4_DATA, BC5_RED/GREEN, ETC2_RED/GREEN), and OpenGL's (and
    WebGL 2's) internal format with the WebGL extension that offers it."""

    name: str
    block_bytes: int
    vk_format: int
    dxgi_format: int | None
    df_model: int
    channels: int
    gl_format: int
    webgl_extension: str


_RGTC, _ETC = "EXT_texture_compression_rgtc", "WEBGL_compressed_texture_etc"
CODECS = {c.name: c for c in (
    # VK_FORMAT_BC4_UNORM_BLOCK, GL_COMPRESSED_RED_RGTC1
    Codec("bc4", 8, 139, 80, DF_MODEL_BC4, 1, 0x8DBB, _RGTC),
    # VK_FORMAT_BC5_UNORM_BLOCK, GL_COMPRESSED_RG_RGTC2
    Codec("bc5", 16, 141, 83, DF_MODEL_BC5, 2, 0x8DBD, _RGTC),
    # VK_FORMAT_EAC_R11_UNORM_BLOCK, GL_COMPRESSED_R11_EAC
    Codec("eac_r11", 8, 153, None, DF_MODEL_ETC2, 1, 0x9270, _ETC),
    # VK_FORMAT_EAC_R11G11_UNORM_BLOCK, GL_COMPRESSED_RG11_EAC
    Codec("eac_rg11", 16, 155, None, DF_MODEL_ETC2, 2, 0x9272, _ETC),
)}
_BY_VK = {c.vk_format: c for c in CODECS.values()}


def codec_of(name: str) -> Codec:
    """The :class:`Codec` named ``name``; ValueError if caustics writes no such codec."""
    if not isinstance(name, str) or name not in CODECS:
        raise ValueError(f"codec {name!r} is not one of {', '.join(CODECS)}")
    return CODECS[name]


def level_size(width: int, height: int, level: int) -> tuple[int, int]:
    """The (width, height) in texels of mip ``level`` of a ``width`` x ``height``
    level 0: each side halved per level, rounded down, at least 1."""
    return max(1, width >> level), max(1, height >> level)


def max_levels(width: int, height: int) -> int:
    """The most mip levels a ``width`` x ``height`` texture has (down to 1x1)."""
    return max(width, height).bit_length()


def level_bytes(codec: str, width: int, height: int, layers: int, level: int) -> int:
    """Bytes of mip ``level`` of every layer: whole 4x4 blocks, rounded up, per layer."""
    w, h = level_size(width, height, level)
    return -(-w // BLOCK) * -(-h // BLOCK) * codec_of(codec).block_bytes * layers


def _level_error(codec: str, width: int, height: int, layers: int, level: int,
                 found: int) -> str | None:
    """The reason a level of ``found`` bytes is not mip ``level``'s, None if it is."""
    want = level_bytes(codec, width, height, layers, level)
    if found == want:
        return None
    w, h = level_size(width, height, level)
    return (f"level {level} is {found} bytes, not the {want} of {layers} "
            f"layer{'s' * (layers != 1)} of {w}x{h} {codec}")


def _positive_u32(value: object, what: str) -> None:
    if type(value) is not int or not 0 < value < 2**32:
        raise ValueError(f"{what} is {value!r}, not a whole number from 1 to 2^32 - 1")


@dataclass(frozen=True)
class Texture:
    """A block-compressed 2D array texture: ``levels[k]`` holds mip level k of
    every layer, layer 0 first (each layer's blocks row by row).

    ``codec`` is a key of :data:`CODECS`; ``width`` and ``height`` are level 0's, in
    texels (any, not only multiples of 4: the last blocks are partly padding).  Level
    k is ``level_size(width, height, k)`` texels a layer and ``level_bytes(codec,
    width, height, layers, k)`` bytes.  Checked on construction (ValueError);
    bytes-like levels are kept as bytes."""

    codec: str
    width: int
    height: int
    layers: int
    levels: tuple[bytes, ...]

    def __post_init__(self) -> None:
        codec_of(self.codec)
        _positive_u32(self.width, "width")
        _positive_u32(self.height, "height")
        _positive_u32(self.layers, "layers")
        levels = tuple(self.levels) if isinstance(self.levels, (tuple, list)) else None
        if levels is None or not all(isinstance(level, (bytes, bytearray, memoryview))
                                     for level in levels):
            raise ValueError("levels must be a tuple of bytes, one a mip level")
        levels = tuple(bytes(level) for level in levels)
        most = max_levels(self.width, self.height)
        if not 1 <= len(levels) <= most:
            raise ValueError(f"{len(levels)} levels: a {self.width}x{self.height} texture "
                             f"has from 1 to {most}")
        for k, level in enumerate(levels):
            error = _level_error(self.codec, self.width, self.height, self.layers, k,
                                 len(level))
            if error:
                raise ValueError(error)
        object.__setattr__(self, "levels", levels)

    def layer(self, index: int) -> Texture:
        """Layer ``index`` alone, every mip level of it (a one-layer texture)."""
        if not 0 <= index < self.layers:
            raise ValueError(f"layer {index} of a {self.layers}-layer texture")
        parts = []
        for k, level in enumerate(self.levels):
            size = level_bytes(self.codec, self.width, self.height, 1, k)
            parts.append(level[index * size:(index + 1) * size])
        return Texture(self.codec, self.width, self.height, 1, tuple(parts))


def _writer() -> str:
    """KTXwriter's value: this caustics and its version."""
    try:
        version = importlib.metadata.version("caustics")
    except importlib.metadata.PackageNotFoundError:
        from caustics import __version__ as version
    return f"caustics {version}"


def data_format_descriptor(codec: Codec) -> bytes:
    """The data format descriptor (dfdTotalSize, then one basic block) of ``codec``:
    4x4x1 texel blocks of ``block_bytes`` in plane 0, one 64-bit sample per channel
    (channel id = index, bit offset 64 x index, unsigned normalised: sampleLower 0,
    sampleUpper 2^32 - 1), straight alpha, linear transfer, BT.709 primaries."""
    block_size = 24 + 16 * codec.channels
    words = [
        0,                                    # vendorId 0 (Khronos), descriptorType 0 (basic)
        DF_VERSION | block_size << 16,        # versionNumber, descriptorBlockSize
        codec.df_model | DF_PRIMARIES_BT709 << 8 | DF_TRANSFER_LINEAR << 16,  # flags 0
        (BLOCK - 1) | (BLOCK - 1) << 8,       # texelBlockDimension0..3 (minus 1): 4, 4, 1, 1
        codec.block_bytes,                    # bytesPlane0 = block bytes, planes 1-3 none
        0,                                    # bytesPlane4..7
    ]
    for channel in range(codec.channels):
        # bitOffset, bitLength - 1, channelType (id in the low 4 bits, no qualifiers)
        words += [64 * channel | 63 << 16 | channel << 24, 0, 0, SAMPLE_UPPER_UNORM]
    return struct.pack(f"<I{len(words)}I", 4 + block_size, *words)


def _check_key(key: object, value: object) -> None:
    if not isinstance(key, str) or not isinstance(value, str):
        raise ValueError(f"metadata {key!r}: keys and values must be strings")
    if not key or "\0" in key or "\0" in value:
        raise ValueError(f"metadata key {key!r}: keys must be non-empty, and neither key "
                         "nor value may hold a NUL")
    if key[:3] in ("KTX", "ktx"):
        raise ValueError(f"metadata key {key!r}: keys starting with KTX or ktx are the "
                         "KTX specification's")


def _key_value_data(metadata: dict[str, str]) -> bytes:
    """The key/value data: every entry (length, key NUL value NUL) padded to 4 bytes,
    sorted by the keys' code points."""
    for key, value in metadata.items():
        _check_key(key, value)
    entries = {**metadata, "KTXorientation": ORIENTATION, "KTXwriter": _writer()}
    out = bytearray()
    for key in sorted(entries):
        body = key.encode() + b"\0" + entries[key].encode() + b"\0"
        out += struct.pack("<I", len(body)) + body + bytes(-len(body) % 4)
    return bytes(out)


def _alignment(codec: Codec, scheme: int) -> int:
    """Where levels start: multiples of lcm(texel block size, 4), or of 1 when
    supercompressed."""
    return math.lcm(codec.block_bytes, 4) if scheme == SCHEME_NONE else 1


def encode_ktx2(texture: Texture, metadata: dict[str, str],
                zstd_level: int | None = 19, *, zlib_level: int | None = None) -> bytes:
    """``texture`` as a KTX 2.0 file, with ``metadata`` (string keys and values; no key
    may start with KTX or ktx: ValueError) in its key/value data.

    ``zstd_level`` (1 to 22) supercompresses each level with Zstandard; ``zlib_level``
    (1 to 9, with ``zstd_level`` None) with ZLIB instead, which a browser inflates
    itself (``DecompressionStream("deflate")``); both None store the blocks as they
    are.  The same arguments give the same bytes."""
    codec = codec_of(texture.codec)
    if zstd_level is not None and (type(zstd_level) is not int
                                   or not 1 <= zstd_level <= zstandard.MAX_COMPRESSION_LEVEL):
        raise ValueError(f"zstd_level {zstd_level!r} is not None or 1 to "
                         f"{zstandard.MAX_COMPRESSION_LEVEL}")
    if zlib_level is not None and (type(zlib_level) is not int or not 1 <= zlib_level <= 9
                                   or zstd_level is not None):
        raise ValueError(f"zlib_level {zlib_level!r} is not 1 to 9 with zstd_level None")
    scheme = (SCHEME_ZSTD if zstd_level is not None else
              SCHEME_ZLIB if zlib_level is not None else SCHEME_NONE)
    stored = list(texture.levels)
    if scheme == SCHEME_ZSTD:
        compressor = zstandard.ZstdCompressor(level=zstd_level, write_checksum=True,
                                              write_content_size=True)
        stored = [compressor.compress(level) for level in texture.levels]
    elif scheme == SCHEME_ZLIB:
        stored = [zlib.compress(level, zlib_level) for level in texture.levels]
    dfd = data_format_descriptor(codec)
    kvd = _key_value_data(metadata)
    count = len(stored)
    dfd_at = LEVELS_AT + LEVEL.size * count
    kvd_at = dfd_at + len(dfd)
    align = _alignment(codec, scheme)
    at, offsets, body = kvd_at + len(kvd), [0] * count, bytearray()
    for k in reversed(range(count)):   # the smallest level first
        pad = -at % align
        body += bytes(pad) + stored[k]
        offsets[k] = at + pad
        at = offsets[k] + len(stored[k])
    header = HEADER.pack(codec.vk_format, 1, texture.width, texture.height, 0,
                         texture.layers, 1, count, scheme)
    index = INDEX.pack(dfd_at, len(dfd), kvd_at, len(kvd), 0, 0)
    levels = b"".join(LEVEL.pack(offsets[k], len(stored[k]), len(texture.levels[k]))
                      for k in range(count))
    return IDENTIFIER + header + index + levels + dfd + kvd + bytes(body)


def _within(data: bytes, end: int, what: str) -> None:
    if end > len(data):
        raise ValueError(f"cut short: {what} ends at byte {end} of {len(data)}")


def _read_key_values(data: bytes, at: int, length: int) -> dict[str, str]:
    """The key/value data at ``at`` as text, every rule of the specification checked."""
    found: dict[str, str] = {}
    end, last = at + length, None
    while at < end:
        if at + 4 > end:
            raise ValueError("its key/value data ends inside an entry's length")
        (size,) = struct.unpack_from("<I", data, at)
        stop = at + 4 + size
        if size < 2 or stop > end:
            raise ValueError(f"a key/value entry of {size} bytes at byte {at} does not fit "
                             "its key/value data")
        raw = data[at + 4:stop]
        key_bytes, nul, value = raw.partition(b"\0")
        if not nul or not key_bytes or value[-1:] != b"\0":
            raise ValueError(f"the key/value entry at byte {at} is not a NUL-terminated "
                             "key and NUL-terminated text")
        try:
            key, text = key_bytes.decode(), value[:-1].decode()
        except UnicodeDecodeError:
            raise ValueError(f"the key/value entry at byte {at} is not UTF-8") from None
        if last is not None and key <= last:
            raise ValueError(f"key {key!r} is {'repeated' if key == last else 'out of order'}"
                             ": keys must be unique and sorted")
        if any(data[stop:stop + -size % 4]):
            raise ValueError(f"the key/value entry at byte {at} has non-zero padding")
        found[key], last = text, key
        at = stop + -size % 4
    if at != end:
        raise ValueError("its last key/value entry's padding runs past its key/value data")
    return found


def _metadata(entries: dict[str, str]) -> dict[str, str]:
    """The caller's metadata among ``entries``; ValueError for KTX keys that would change
    how the texels read (an orientation but ``rd``, or keys caustics does not read)."""
    for key, value in entries.items():
        if key[:3] in ("KTX", "ktx") and key not in _READ_KEYS:
            raise ValueError(f"its key {key!r} is not one caustics reads")
        if key == "KTXorientation" and value != ORIENTATION:
            raise ValueError(f"its orientation is {value!r}, not {ORIENTATION!r}")
    return {k: v for k, v in entries.items() if k[:3] not in ("KTX", "ktx")}


def _inflate(stored: bytes, want: int, level: int, scheme: int) -> bytes:
    """A level's one Zstandard frame or ZLIB stream inflated, checked to be ``want``
    bytes."""
    if scheme == SCHEME_ZLIB:
        inflater = zlib.decompressobj()
        try:
            out = inflater.decompress(stored, want)
        except zlib.error as exc:
            raise ValueError(f"level {level} does not inflate (zlib: {exc})") from None
        if not inflater.eof or inflater.unconsumed_tail or inflater.unused_data:
            raise ValueError(f"level {level}'s zlib stream is not {want} bytes, whole")
        if len(out) != want:
            raise ValueError(f"level {level} inflates to {len(out)} bytes, not {want}")
        return out
    try:
        size = zstandard.frame_content_size(stored)
        if size not in (-1, want):
            raise ValueError(f"level {level}'s zstd frame holds {size} bytes, not {want}")
        out = zstandard.ZstdDecompressor().decompress(stored, max_output_size=want,
                                                      allow_extra_data=False)
    except zstandard.ZstdError as exc:
        raise ValueError(f"level {level} does not inflate (zstd: {exc})") from None
    if len(out) != want:
        raise ValueError(f"level {level} inflates to {len(out)} bytes, not {want}")
    return out


def decode_ktx2(data: bytes) -> tuple[Texture, dict[str, str]]:
    """The texture and the caller's metadata (the keys not starting with KTX) of a
    KTX 2.0 file as :func:`encode_ktx2` writes it: a 2D array (layerCount 0 reads as
    one layer) of one of :data:`CODECS`, mip levels complete from level 0, laid out
    and padded as the specification says, with no supercompression, Zstandard or ZLIB.
    ValueError, with a short reason, for anything else."""
    data = bytes(data)
    if data[:len(IDENTIFIER)] != IDENTIFIER[:len(data)] or not data:
        raise ValueError("not a KTX2 file (identifier)")
    _within(data, LEVELS_AT, "the header")
    (vk_format, type_size, width, height, depth, layer_count, faces, count,
     scheme) = HEADER.unpack_from(data, len(IDENTIFIER))
    dfd_at, dfd_length, kvd_at, kvd_length, sgd_at, sgd_length = INDEX.unpack_from(
        data, len(IDENTIFIER) + HEADER.size)
    codec = _BY_VK.get(vk_format)
    if codec is None:
        raise ValueError(f"vkFormat {vk_format} is not a codec caustics writes")
    if type_size != 1:
        raise ValueError(f"typeSize is {type_size}, not 1 (block-compressed)")
    if width == 0 or height == 0:
        raise ValueError(f"it is {width}x{height} texels: a 2D texture has both sides")
    if faces != 1 or depth != 0:
        raise ValueError(f"faceCount {faces} and pixelDepth {depth}, not 1 and 0: not a "
                         "2D array texture")
    layers = max(1, layer_count)
    if not 1 <= count <= max_levels(width, height):
        raise ValueError(f"levelCount is {count}; a {width}x{height} block-compressed "
                         f"texture has from 1 to {max_levels(width, height)}")
    if scheme not in (SCHEME_NONE, SCHEME_ZSTD, SCHEME_ZLIB):
        raise ValueError(f"supercompressionScheme {scheme} is none of none (0), "
                         "Zstandard (2) and ZLIB (3)")
    levels_end = LEVELS_AT + LEVEL.size * count
    _within(data, levels_end, "the level index")
    index = [LEVEL.unpack_from(data, LEVELS_AT + LEVEL.size * k) for k in range(count)]
    dfd = data_format_descriptor(codec)
    if dfd_at != levels_end:
        raise ValueError(f"its data format descriptor is at byte {dfd_at}, not right after "
                         f"the level index ({levels_end})")
    _within(data, dfd_at + dfd_length, "the data format descriptor")
    if data[dfd_at:dfd_at + dfd_length] != dfd:
        raise ValueError("its data format descriptor does not match vkFormat "
                         f"{vk_format} ({codec.name})")
    kvd_end = dfd_at + dfd_length
    if kvd_at != (kvd_end if kvd_length else 0):
        raise ValueError(f"its key/value data is at byte {kvd_at}, not right after the "
                         "data format descriptor")
    if kvd_length:
        _within(data, kvd_end + kvd_length, "the key/value data")
        metadata = _metadata(_read_key_values(data, kvd_end, kvd_length))
        kvd_end += kvd_length
    else:
        metadata = {}
    if sgd_at or sgd_length:
        raise ValueError("it has supercompression global data, which none of its schemes "
                         "uses")
    align, at, levels = _alignment(codec, scheme), kvd_end, [b""] * count
    for k in reversed(range(count)):   # stored smallest first
        offset, length, uncompressed = index[k]
        error = _level_error(codec.name, width, height, layers, k, uncompressed)
        if error:
            raise ValueError(error)
        if scheme == SCHEME_NONE and length != uncompressed:
            raise ValueError(f"level {k} stores {length} bytes of its {uncompressed}, "
                             "though not supercompressed")
        if offset != at + -at % align:
            raise ValueError(f"level {k} is at byte {offset}, not {at + -at % align}: "
                             f"levels follow one another, the smallest first, at multiples "
                             f"of {align}")
        if any(data[at:offset]):
            raise ValueError(f"the padding before level {k} is not zeros")
        _within(data, offset + length, f"level {k}")
        stored = data[offset:offset + length]
        levels[k] = (stored if scheme == SCHEME_NONE else
                     _inflate(stored, uncompressed, k, scheme))
        at = offset + length
    if at != len(data):
        extra = len(data) - at
        raise ValueError(f"{extra} byte{'s' * (extra != 1)} follow{'s' * (extra == 1)} "
                         "its last level")
    return Texture(codec.name, width, height, layers, tuple(levels)), metadata
