"""The block-compressed texture containers (caustics.formats.ktx2 and .dds): round
trips, the header bytes field by field, hostile bytes (every truncation, byte flips:
ValueError and nothing else), the metadata rules, an independent reader (ktx-parse,
npm's build run by node) and an independent block decoder (texture2ddecoder) of
blocks from etcpak and rgbcx carried through both containers."""

from __future__ import annotations

import importlib.metadata
import json
import os
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest
import texture2ddecoder
import zstandard
from hypothesis import given, settings
from hypothesis import strategies as st

from caustics.formats import blocks, ktx2
from caustics.formats.dds import decode_dds, encode_dds
from caustics.formats.ktx2 import Texture, decode_ktx2, encode_ktx2, level_bytes

IDENTIFIER = b"\xabKTX 20\xbb\r\n\x1a\n"
# ktx-parse (npm), pinned, installed into the venv by scripts/test.sh; skipped where it
# is missing, but never in CI.
KTX_PARSE = Path(sys.prefix) / "ktx-parse" / "node_modules" / "ktx-parse"
needs_ktx_parse = pytest.mark.skipif(not KTX_PARSE.is_dir() and not os.environ.get("CI"),
                                     reason="ktx-parse is not installed "
                                            "(scripts/test.sh installs it)")
# (codec, width, height, layers, levels): one and several layers and levels, sides
# that are and are not multiples of 4, full pyramids down to 1x1.
CASES = [("bc4", 16, 16, 1, 1), ("bc4", 13, 7, 3, 4), ("bc5", 64, 32, 2, 7),
         ("bc5", 5, 9, 1, 2), ("eac_r11", 30, 18, 4, 5), ("eac_rg11", 1, 1, 1, 1),
         ("eac_rg11", 17, 3, 2, 5)]
METADATA = {"caustics.scales": "[1.5, 2.25]", "caustics.frame": "3"}


def texture(codec: str, width: int, height: int, layers: int, levels: int,
            seed: int = 0) -> Texture:
    """A texture of random blocks."""
    rng = np.random.default_rng(seed)
    return Texture(codec, width, height, layers, tuple(
        rng.integers(0, 256, level_bytes(codec, width, height, layers, k), np.uint8).tobytes()
        for k in range(levels)))


def writer() -> bytes:
    return f"caustics {importlib.metadata.version('caustics')}".encode()


# -- round trips ---------------------------------------------------------------------

@pytest.mark.parametrize("zstd_level", [None, 19, 1])
@pytest.mark.parametrize("case", CASES)
def test_ktx2_round_trips(case, zstd_level):
    made = texture(*case)
    data = encode_ktx2(made, METADATA, zstd_level)
    assert decode_ktx2(data) == (made, METADATA)
    assert encode_ktx2(made, METADATA, zstd_level) == data   # the same bytes again


@pytest.mark.parametrize("case", CASES)
def test_ktx2_round_trips_with_zlib(case):
    """Scheme 3 (what the web page inflates with DecompressionStream): one RFC 1950
    stream a level, read back; a stream cut short or with bytes after it refused."""
    made = texture(*case)
    data = encode_ktx2(made, METADATA, None, zlib_level=9)
    assert struct.unpack_from("<I", data, 44)[0] == ktx2.SCHEME_ZLIB
    assert decode_ktx2(data) == (made, METADATA)
    offset, length, _ = ktx2.LEVEL.unpack_from(data, ktx2.LEVELS_AT)
    assert zlib.decompress(data[offset:offset + length]) == made.levels[0]
    with pytest.raises(ValueError, match="zlib_level"):
        encode_ktx2(made, METADATA, 19, zlib_level=9)


def test_a_damaged_zlib_level_is_refused():
    made = texture(*CASES[1])
    data = bytearray(encode_ktx2(made, METADATA, None, zlib_level=9))
    offset, length, _ = ktx2.LEVEL.unpack_from(data, ktx2.LEVELS_AT)
    data[offset + length // 2] ^= 0xFF
    with pytest.raises(ValueError, match="level 0"):
        decode_ktx2(bytes(data))


@pytest.mark.parametrize("case", [c for c in CASES if c[0] in ("bc4", "bc5")])
def test_dds_round_trips(case):
    made = texture(*case)
    data = encode_dds(made)
    assert decode_dds(data) == made
    assert encode_dds(decode_dds(data)) == data


def test_level_sizes_are_whole_blocks_of_halved_sides():
    assert ktx2.level_size(13, 7, 0) == (13, 7)
    assert ktx2.level_size(13, 7, 2) == (3, 1)
    assert ktx2.level_size(13, 7, 3) == (1, 1)
    assert level_bytes("bc5", 13, 7, 3, 0) == 4 * 2 * 16 * 3
    assert level_bytes("bc5", 13, 7, 3, 1) == 2 * 1 * 16 * 3
    assert level_bytes("eac_r11", 1, 1, 1, 0) == 8
    assert level_bytes("bc4", 13, 7, 3, 3) == 8 * 3


# -- the bytes, field by field -------------------------------------------------------

def _key_values(data: bytes, at: int, length: int) -> list[tuple[bytes, bytes]]:
    found, end = [], at + length
    while at < end:
        (size,) = struct.unpack_from("<I", data, at)
        key, _, value = data[at + 4:at + 4 + size].partition(b"\0")
        found.append((key, value))
        padding = data[at + 4 + size:at + 4 + size + -size % 4]
        assert padding == bytes(-size % 4) and (at + 4 + size + len(padding)) % 4 == 0
        at += 4 + size + len(padding)
    assert at == end
    return found


def test_the_ktx2_header_index_descriptor_and_key_values():
    made = texture("bc5", 13, 7, 3, 3)
    data = encode_ktx2(made, {"caustics.scale": "2.5"}, zstd_level=None)
    assert data[:12] == IDENTIFIER
    # vkFormat BC5_UNORM_BLOCK, typeSize, 13x7, pixelDepth, layerCount, faceCount,
    # levelCount, no supercompression
    assert struct.unpack_from("<9I", data, 12) == (141, 1, 13, 7, 0, 3, 1, 3, 0)
    dfd_at, dfd_length, kvd_at, kvd_length, sgd_at, sgd_length = struct.unpack_from(
        "<4I2Q", data, 48)
    assert (dfd_at, dfd_length, kvd_at, sgd_at, sgd_length) == (80 + 3 * 24, 60, 212, 0, 0)
    assert struct.unpack_from("<15I", data, dfd_at) == (
        60,                            # dfdTotalSize
        0,                             # vendorId Khronos, descriptorType basic
        2 | 56 << 16,                  # version 1.3, block of 24 + 2 samples x 16 bytes
        132 | 1 << 8 | 1 << 16,        # KHR_DF_MODEL_BC5, BT709, LINEAR, flags 0
        3 | 3 << 8,                    # texel block 4x4x1x1 (each minus 1)
        16, 0,                         # bytesPlane0 16
        0 | 63 << 16 | 0 << 24, 0, 0, 0xFFFFFFFF,   # red: bits 0-63, BC5_RED
        64 | 63 << 16 | 1 << 24, 0, 0, 0xFFFFFFFF)  # green: bits 64-127, BC5_GREEN
    assert _key_values(data, kvd_at, kvd_length) == [
        (b"KTXorientation", b"rd\0"), (b"KTXwriter", writer() + b"\0"),
        (b"caustics.scale", b"2.5\0")]
    levels = [struct.unpack_from("<3Q", data, 80 + 24 * k) for k in range(3)]
    sizes = [384, 96, 48]   # 4x2, 2x1, 1x1 blocks of 16 bytes, 3 layers
    assert [(length, full) for _, length, full in levels] == [(s, s) for s in sizes]
    kvd_end = kvd_at + kvd_length
    assert levels[2][0] == kvd_end + -kvd_end % 16   # smallest first, at lcm(16, 4)
    assert levels[1][0] == levels[2][0] + 48 and levels[0][0] == levels[1][0] + 96
    assert levels[0][0] + 384 == len(data)
    assert data[kvd_end:levels[2][0]] == bytes(levels[2][0] - kvd_end)
    for k, (offset, length, _) in enumerate(levels):
        assert data[offset:offset + length] == made.levels[k]


def test_an_8_byte_codec_aligns_its_levels_to_8():
    made = texture("eac_r11", 9, 9, 1, 4)
    data = encode_ktx2(made, {"k": "vvvvv"}, zstd_level=None)
    assert struct.unpack_from("<I", data, 12)[0] == 153   # VK_FORMAT_EAC_R11_UNORM_BLOCK
    dfd = struct.unpack_from("<11I", data, 80 + 4 * 24)
    assert dfd == (44, 0, 2 | 40 << 16, 161 | 1 << 8 | 1 << 16, 3 | 3 << 8, 8, 0,
                   63 << 16, 0, 0, 0xFFFFFFFF)   # KHR_DF_MODEL_ETC2, one ETC2_RED sample
    offsets = [struct.unpack_from("<Q", data, 80 + 24 * k)[0] for k in range(4)]
    assert all(o % 8 == 0 for o in offsets) and offsets == sorted(offsets, reverse=True)


def test_zstd_levels_are_one_checksummed_frame_each_back_to_back():
    made = texture("bc4", 13, 7, 3, 3)
    data = encode_ktx2(made, {}, zstd_level=19)
    assert struct.unpack_from("<9I", data, 12) == (139, 1, 13, 7, 0, 3, 1, 3, 2)
    _, _, kvd_at, kvd_length, _, _ = struct.unpack_from("<4I2Q", data, 48)
    assert [k for k, _ in _key_values(data, kvd_at, kvd_length)] == [b"KTXorientation",
                                                                     b"KTXwriter"]
    levels = [struct.unpack_from("<3Q", data, 80 + 24 * k) for k in range(3)]
    assert [full for _, _, full in levels] == [192, 48, 24]
    assert levels[2][0] == kvd_at + kvd_length            # alignment 1: no padding
    assert levels[1][0] == levels[2][0] + levels[2][1]
    assert levels[0][0] == levels[1][0] + levels[1][1]
    assert levels[0][0] + levels[0][1] == len(data)
    for k, (offset, length, full) in enumerate(levels):
        frame = data[offset:offset + length]
        assert zstandard.get_frame_parameters(frame).has_checksum
        assert zstandard.frame_content_size(frame) == full
        assert zstandard.ZstdDecompressor().decompress(frame) == made.levels[k]


def test_the_dds_headers_and_element_major_blocks():
    made = texture("bc4", 13, 7, 2, 3)
    data = encode_dds(made)
    assert data[:4] == b"DDS "
    flags = 0x1 | 0x2 | 0x4 | 0x1000 | 0x20000 | 0x80000
    # size, flags, height, width, linear size (4x2 blocks of 8), depth, mipMapCount
    assert struct.unpack_from("<7I", data, 4) == (124, flags, 7, 13, 64, 0, 3)
    assert data[32:76] == bytes(44)
    assert struct.unpack_from("<2I4s5I", data, 76) == (32, 0x4, b"DX10", 0, 0, 0, 0, 0)
    assert struct.unpack_from("<4I", data, 108) == (0x1000 | 0x8 | 0x400000, 0, 0, 0)
    assert data[124:128] == bytes(4)
    # BC4_UNORM, TEXTURE2D, miscFlag, arraySize, miscFlags2
    assert struct.unpack_from("<5I", data, 128) == (80, 3, 0, 2, 0)
    sizes = [64, 16, 8]
    expected = b"".join(made.levels[k][layer * s:(layer + 1) * s]
                        for layer in range(2) for k, s in enumerate(sizes))
    assert data[148:] == expected


def test_a_single_level_dds_says_so():
    data = encode_dds(texture("bc5", 8, 4, 1, 1))
    assert struct.unpack_from("<7I", data, 4)[4:] == (32, 0, 1)
    assert struct.unpack_from("<I", data, 108)[0] == 0x1000   # TEXTURE only
    assert struct.unpack_from("<5I", data, 128) == (83, 3, 0, 1, 0)


# -- hostile bytes -------------------------------------------------------------------

SMALL = texture("bc5", 5, 5, 2, 2, seed=1)
SMALL_FILES = {"ktx2": (encode_ktx2(SMALL, {"a": "1"}, None), decode_ktx2),
               "ktx2-zstd": (encode_ktx2(SMALL, {"a": "1"}, 19), decode_ktx2),
               "dds": (encode_dds(SMALL), decode_dds)}


@pytest.mark.parametrize("name", SMALL_FILES)
def test_every_truncation_is_a_value_error(name):
    data, decode = SMALL_FILES[name]
    for length in range(len(data)):
        with pytest.raises(ValueError):
            decode(data[:length])
    with pytest.raises(ValueError):
        decode(data + b"\0")


def _survives(decode, data: bytes) -> None:
    """``decode`` reads ``data`` or raises ValueError, and nothing else."""
    try:
        decode(data)
    except ValueError as exc:
        assert str(exc)


@pytest.mark.parametrize("name", SMALL_FILES)
def test_every_single_byte_flip_reads_or_is_a_value_error(name):
    data, decode = SMALL_FILES[name]
    for at in range(len(data)):
        for mask in (0x01, 0x80, 0xFF):
            flipped = bytearray(data)
            flipped[at] ^= mask
            _survives(decode, bytes(flipped))


@pytest.mark.fuzz
@pytest.mark.parametrize("name", SMALL_FILES)
def test_random_byte_flips_read_or_are_value_errors(name):
    data, decode = SMALL_FILES[name]

    @settings(max_examples=300, deadline=None, derandomize=True, database=None)
    @given(st.lists(st.tuples(st.integers(0, len(data) - 1), st.integers(1, 255)),
                    min_size=1, max_size=6))
    def check(flips):
        flipped = bytearray(data)
        for at, mask in flips:
            flipped[at] ^= mask
        _survives(decode, bytes(flipped))

    check()


def _patched(data: bytes, at: int, fmt: str, *values: int) -> bytes:
    out = bytearray(data)
    struct.pack_into(fmt, out, at, *values)
    return bytes(out)


BC5 = encode_ktx2(texture("bc5", 13, 7, 3, 3), {"a": "1", "b": "2", "kzzfoo": "x"}, None)
_LEVEL1 = 80 + 24


@pytest.mark.parametrize("damaged,reason", [
    (b"\xab" + b"ktx" + BC5[4:], "not a KTX2 file (identifier)"),
    (BC5[:40], "cut short: the header ends at byte 80 of 40"),
    (_patched(BC5, 12, "<I", 37), "vkFormat 37 is not a codec caustics writes"),
    (_patched(BC5, 12, "<I", 139), "data format descriptor does not match vkFormat 139"),
    (_patched(BC5, 16, "<I", 4), "typeSize is 4"),
    (_patched(BC5, 20, "<I", 0), "it is 0x7 texels"),
    (_patched(BC5, 28, "<I", 1), "faceCount 1 and pixelDepth 1"),
    (_patched(BC5, 36, "<I", 6), "faceCount 6 and pixelDepth 0"),
    (_patched(BC5, 40, "<I", 0), "levelCount is 0"),
    (_patched(BC5, 40, "<I", 5), "levelCount is 5"),
    (_patched(BC5, 44, "<I", 1), "supercompressionScheme 1"),
    (_patched(BC5, 48, "<I", 4), "data format descriptor is at byte 4"),
    (_patched(BC5, 152 + 12, "<B", 131), "data format descriptor does not match vkFormat"),
    (_patched(BC5, 56, "<I", 216), "key/value data is at byte 216"),
    (_patched(BC5, 64, "<Q", 8), "supercompression global data"),
    (_patched(BC5, 72, "<Q", 8), "supercompression global data"),
    (_patched(BC5, _LEVEL1 + 16, "<Q", 95), "level 1 is 95 bytes, not the 96 of 3 layers "
                                            "of 6x3 bc5"),
    (_patched(BC5, _LEVEL1 + 8, "<Q", 95), "level 1 stores 95 bytes of its 96"),
    (_patched(BC5, 80, "<Q", 10**6), "level 0 is at byte 1000000"),
    (_patched(BC5, 80, "<Q", struct.unpack_from("<Q", BC5, _LEVEL1)[0]), "level 0 is at"),
    (_patched(BC5, 80, "<Q", 2**64 - 1), "level 0 is at"),
    (BC5[:-1], f"cut short: level 0 ends at byte {len(BC5)} of {len(BC5) - 1}"),
    (BC5 + b"\0\0", "2 bytes follow its last level"),
    (BC5.replace(b"a\x001\x00", b"c\x001\x00"), "key 'b' is out of order"),
    (BC5.replace(b"a\x001\x00", b"b\x001\x00"), "key 'b' is repeated"),
    (BC5.replace(b"kzzfoo", b"ktxfoo"), "its key 'ktxfoo' is not one caustics reads"),
    (BC5.replace(b"KTXorientation\x00rd", b"KTXorientation\x00ru"), "orientation is 'ru'"),
    (BC5.replace(b"a\x001\x00", b"a\x00\xff\x00"), "is not UTF-8"),
    (BC5.replace(b"a\x001\x00", b"a\x0011"), "NUL-terminated"),
])
def test_a_damaged_ktx2_file_says_what_is_wrong(damaged, reason):
    with pytest.raises(ValueError) as caught:
        decode_ktx2(damaged)
    assert reason in str(caught.value)


def test_a_damaged_zstd_level_is_a_value_error():
    made = texture("bc4", 32, 32, 2, 1)
    data = bytearray(encode_ktx2(made, {}, 19))
    offset, length, _ = struct.unpack_from("<3Q", data, 80)
    data[offset + length // 2] ^= 0x55
    with pytest.raises(ValueError, match="level 0 (does not inflate|inflates to)"):
        decode_ktx2(bytes(data))
    with pytest.raises(ValueError, match=r"level 0 does not inflate \(zstd"):
        decode_ktx2(bytes(data[:offset] + bytes(length)))


def test_layer_count_0_reads_as_one_layer():
    made = texture("bc4", 8, 8, 1, 2)
    data = encode_ktx2(made, {}, None)
    assert struct.unpack_from("<I", data, 32)[0] == 1   # written as an array of one
    assert decode_ktx2(_patched(data, 32, "<I", 0)) == (made, {})


DDS = encode_dds(texture("bc4", 13, 7, 2, 3))


@pytest.mark.parametrize("damaged,reason", [
    (b"DDX " + DDS[4:], "not a DDS file (magic)"),
    (DDS[:100], "cut short: the DDS header ends at byte 128 of 100"),
    (_patched(DDS, 4, "<I", 100), "header sizes are 100 and 32"),
    (_patched(DDS, 8, "<I", 0xA0007), "lack one of CAPS"),
    (_patched(DDS, 84, "<4s", b"DXT5"), "not FOURCC DX10"),
    (DDS[:140], "cut short: the DX10 header ends at byte 148 of 140"),
    (_patched(DDS, 128, "<I", 71), "DXGI format 71 is not a codec caustics writes"),
    (_patched(DDS, 132, "<I", 4), "resource dimension 4"),
    (_patched(DDS, 136, "<I", 4), "miscFlag 0x4"),
    (_patched(DDS, 112, "<I", 0x200 | 0xFE00), "not a 2D array texture"),
    (_patched(DDS, 108, "<I", 0), "lack TEXTURE"),
    (_patched(DDS, 140, "<I", 0), "0 layers"),
    (_patched(DDS, 144, "<I", 9), "miscFlags2 is 0x9"),
    (_patched(DDS, 28, "<I", 5), "mipMapCount is 5"),
    (_patched(DDS, 20, "<I", 65), "pitchOrLinearSize is 65"),
    (DDS[:-1], f"cut short: its blocks end at byte {len(DDS)} of {len(DDS) - 1}"),
    (DDS + b"\0", "too long"),
])
def test_a_damaged_dds_file_says_what_is_wrong(damaged, reason):
    with pytest.raises(ValueError) as caught:
        decode_dds(damaged)
    assert reason in str(caught.value)


def test_a_dds_file_without_a_mip_count_has_one_level():
    made = texture("bc5", 8, 8, 3, 1)
    data = encode_dds(made)
    flags = struct.unpack_from("<I", data, 8)[0]
    unflagged = _patched(_patched(data, 8, "<I", flags & ~0x20000), 28, "<I", 0)
    assert decode_dds(unflagged) == made


# -- what a caller may write ---------------------------------------------------------

@pytest.mark.parametrize("metadata", [{"KTXfoo": "1"}, {"ktxfoo": "1"}, {"KTXwriter": "me"},
                                      {"": "1"}, {"a\0b": "1"}, {"a": "1\0"}, {1: "1"},
                                      {"a": 1}])
def test_reserved_empty_or_non_text_metadata_is_refused(metadata):
    with pytest.raises(ValueError, match="metadata"):
        encode_ktx2(texture("bc4", 4, 4, 1, 1), metadata)


def test_metadata_is_stored_sorted_by_code_point_and_read_back():
    metadata = {"\u00e9": "\u00fc", "z": "", "A": "3", "caustics x": "a b"}
    data = encode_ktx2(texture("bc4", 4, 4, 1, 1), metadata, None)
    _, _, kvd_at, kvd_length, _, _ = struct.unpack_from("<4I2Q", data, 48)
    keys = [k.decode() for k, _ in _key_values(data, kvd_at, kvd_length)]
    assert keys == ["A", "KTXorientation", "KTXwriter", "caustics x", "z", "\u00e9"]
    assert decode_ktx2(data)[1] == metadata


@pytest.mark.parametrize("args,reason", [
    (("bc7", 4, 4, 1, (bytes(16),)), "codec 'bc7' is not one of bc4, bc5, eac_r11, eac_rg11"),
    (("bc4", 0, 4, 1, (bytes(8),)), "width is 0"),
    (("bc4", 4, 4, True, (bytes(8),)), "layers is True"),
    (("bc4", 4, 4, 1, ()), "0 levels: a 4x4 texture has from 1 to 3"),
    (("bc4", 4, 4, 1, (bytes(8),) * 4), "4 levels"),
    (("bc4", 4, 4, 1, (8,)), "levels must be a tuple of bytes"),
    (("bc5", 13, 7, 3, (bytes(384), bytes(10))), "level 1 is 10 bytes, not the 96 of 3 "
                                                 "layers of 6x3 bc5"),
])
def test_a_texture_checks_itself(args, reason):
    with pytest.raises(ValueError) as caught:
        Texture(*args)
    assert reason in str(caught.value)


@pytest.mark.parametrize("level", [0, 23, "19", 1.5])
def test_a_zstd_level_is_1_to_22_or_none(level):
    with pytest.raises(ValueError, match="zstd_level"):
        encode_ktx2(texture("bc4", 4, 4, 1, 1), {}, level)


@pytest.mark.parametrize("codec", ["eac_r11", "eac_rg11"])
def test_dds_refuses_eac(codec):
    with pytest.raises(ValueError, match="no DXGI format"):
        encode_dds(texture(codec, 4, 4, 1, 1))


# -- independent readers -------------------------------------------------------------

KTX_PARSE_SCRIPT = """
const fs = require('fs');
import(require('url').pathToFileURL(require.resolve(process.argv[1])).href).then(({read}) => {
  const hex = (a) => Buffer.from(a.buffer, a.byteOffset, a.byteLength).toString('hex');
  const out = process.argv.slice(2).map((path) => {
    const c = read(new Uint8Array(fs.readFileSync(path)));
    const keyValue = {};
    for (const [k, v] of Object.entries(c.keyValue)) keyValue[k] = typeof v === 'string'
      ? {text: v} : {hex: hex(v)};
    return {vkFormat: c.vkFormat, typeSize: c.typeSize, pixelWidth: c.pixelWidth,
            pixelHeight: c.pixelHeight, pixelDepth: c.pixelDepth, layerCount: c.layerCount,
            faceCount: c.faceCount, levelCount: c.levelCount,
            supercompressionScheme: c.supercompressionScheme,
            levels: c.levels.map((l) => ({data: hex(l.levelData),
                                          uncompressedByteLength: l.uncompressedByteLength})),
            dfd: c.dataFormatDescriptor, keyValue};
  });
  console.log(JSON.stringify(out));
});
"""


@needs_ktx_parse
def test_ktx_parse_reads_what_we_write(tmp_path):
    """ktx-parse 2.0.0 (npm, run by node) reads every field back: the header, each
    level's bytes (inflated here where zstd), the descriptor and the key/values."""
    cases = [(c, z) for c in CASES[1:5] for z in (None, 19, "zlib")] + [(CASES[5], None),
                                                                        (CASES[6], 19)]
    paths, made = [], []
    for n, (case, zstd_level) in enumerate(cases):
        made.append((texture(*case), zstd_level))
        paths.append(tmp_path / f"{n}.ktx2")
        paths[-1].write_bytes(encode_ktx2(made[-1][0], METADATA, None, zlib_level=9)
                              if zstd_level == "zlib" else
                              encode_ktx2(made[-1][0], METADATA, zstd_level))
    done = subprocess.run(["node", "-e", KTX_PARSE_SCRIPT, str(KTX_PARSE), *map(str, paths)],
                          capture_output=True, text=True, timeout=60, check=True)
    for (tex, zstd_level), parsed in zip(made, json.loads(done.stdout), strict=True):
        codec = ktx2.CODECS[tex.codec]
        assert {k: parsed[k] for k in ("vkFormat", "typeSize", "pixelWidth", "pixelHeight",
                                       "pixelDepth", "layerCount", "faceCount",
                                       "levelCount", "supercompressionScheme")} == {
            "vkFormat": codec.vk_format, "typeSize": 1, "pixelWidth": tex.width,
            "pixelHeight": tex.height, "pixelDepth": 0, "layerCount": tex.layers,
            "faceCount": 1, "levelCount": len(tex.levels),
            "supercompressionScheme": {None: 0, "zlib": 3}.get(zstd_level, 2)}
        for level, read in zip(tex.levels, parsed["levels"], strict=True):
            stored = bytes.fromhex(read["data"])
            if zstd_level == "zlib":
                stored = zlib.decompress(stored)
            elif zstd_level is not None:
                stored = zstandard.ZstdDecompressor().decompress(stored)
            assert stored == level and read["uncompressedByteLength"] == len(level)
        assert parsed["dfd"] == [{
            "vendorId": 0, "descriptorType": 0, "versionNumber": 2,
            "colorModel": codec.df_model, "colorPrimaries": 1, "transferFunction": 1,
            "flags": 0, "texelBlockDimension": [3, 3, 0, 0],
            "bytesPlane": [codec.block_bytes, 0, 0, 0, 0, 0, 0, 0],
            "samples": [{"bitOffset": 64 * c, "bitLength": 63, "channelType": c,
                         "samplePosition": [0, 0, 0, 0], "sampleLower": 0,
                         "sampleUpper": 0xFFFFFFFF} for c in range(codec.channels)]}]
        assert parsed["dfd"][0]["colorModel"] == {"bc4": 131, "bc5": 132}.get(tex.codec, 161)
        assert parsed["keyValue"] == {
            "KTXorientation": {"text": "rd"}, "KTXwriter": {"text": writer().decode()},
            **{k: {"hex": (v.encode() + b"\0").hex()} for k, v in METADATA.items()}}


def _source(w: int, h: int, phase: float) -> np.ndarray:
    """A smooth 8-bit image, (h, w)."""
    y, x = np.mgrid[0:h, 0:w]
    return np.round(127.5 + 127.5 * np.sin(x / 5.0 + phase) * np.cos(y / 3.0 - phase)
                    ).astype(np.uint8)


TOLERANCE = (12, 4.0)   # 8-bit steps: the largest and the mean error of either codec


@pytest.mark.parametrize("codec,container", [("bc4", "ktx2"), ("bc4", "ktx2-zstd"),
                                             ("bc4", "dds"), ("eac_r11", "ktx2"),
                                             ("eac_r11", "ktx2-zstd")])
def test_texture2ddecoder_decodes_blocks_carried_through_the_container(codec, container):
    """Two layers of two levels of etcpak/rgbcx blocks (the export's own encoder,
    :func:`caustics.formats.blocks.encode`), through the container and back,
    decode with texture2ddecoder (BGRA8: the value is channel 2) to within
    :data:`TOLERANCE` of their source images, each layer and level its own."""
    sizes = [(32, 16), (16, 8)]
    images = [[_source(w, h, layer + 2 * k) for layer in range(2)]
              for k, (w, h) in enumerate(sizes)]
    made = Texture(codec, 32, 16, 2, tuple(b"".join(blocks.encode(codec, i / 255.0)
                                                    for i in level) for level in images))
    if container == "dds":
        back = decode_dds(encode_dds(made))
    else:
        back = decode_ktx2(encode_ktx2(made, {}, 19 if container == "ktx2-zstd" else None))[0]
    decode = texture2ddecoder.decode_bc4 if codec == "bc4" else texture2ddecoder.decode_eacr
    for k, (w, h) in enumerate(sizes):
        per_layer = level_bytes(codec, 32, 16, 1, k)
        for layer in range(2):
            stored = back.levels[k][layer * per_layer:(layer + 1) * per_layer]
            bgra = np.frombuffer(decode(stored, w, h), np.uint8).reshape(h, w, 4)
            error = np.abs(bgra[..., 2].astype(int) - images[k][layer])
            assert error.max() <= TOLERANCE[0] and error.mean() <= TOLERANCE[1], (k, layer)
            other = images[k][1 - layer]
            assert np.abs(bgra[..., 2].astype(int) - other).mean() > 4 * TOLERANCE[1]
