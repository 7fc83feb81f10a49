"""Block-compressed 2D array textures as DirectX DDS files with the DX10 header, for
Unreal and Direct3D: BC4_UNORM (DXGI_FORMAT 80) and BC5_UNORM (83) only, the
:class:`~caustics.formats.ktx2.Texture` that :mod:`.ktx2` writes.

Layout (Microsoft's "DDS file format" reference and DirectXTex, little-endian)::

    "DDS "                     magic
    DDS_HEADER                 124 bytes: flags CAPS | HEIGHT | WIDTH | PIXELFORMAT |
                               MIPMAPCOUNT | LINEARSIZE, height, width,
                               pitchOrLinearSize (bytes of level 0 of one layer),
                               depth 0, mipMapCount, pixel format FOURCC "DX10",
                               caps TEXTURE (| COMPLEX | MIPMAP with several levels)
    DDS_HEADER_DXT10           20 bytes: dxgiFormat, resourceDimension TEXTURE2D (3),
                               miscFlag 0, arraySize (layers), miscFlags2 0
    blocks                     element-major: layer 0's levels (level 0 first), then
                               layer 1's, ...; each level's 4x4 blocks row by row

A :class:`Texture` is level-major (``levels[k]`` holds level k of every layer), so
both directions reorder.  Any size is stored (whole blocks, as in KTX2), but Direct3D
11 and earlier load BCn textures only when level 0's sides are multiples of 4.
:func:`decode_dds` raises ValueError, with a short reason, for anything but such a
file.
"""

from __future__ import annotations

import struct

from caustics.formats.ktx2 import CODECS, Texture, codec_of, level_bytes, max_levels

MAGIC = b"DDS "
HEADER = struct.Struct("<7I44x8I4I4x")   # DDS_HEADER: 124 bytes
DX10 = struct.Struct("<5I")              # DDS_HEADER_DXT10: 20 bytes
DATA_AT = len(MAGIC) + HEADER.size + DX10.size   # 148
PIXELFORMAT_SIZE = 32

DDSD_CAPS, DDSD_HEIGHT, DDSD_WIDTH, DDSD_PITCH = 0x1, 0x2, 0x4, 0x8
DDSD_PIXELFORMAT, DDSD_MIPMAPCOUNT, DDSD_LINEARSIZE, DDSD_DEPTH = (
    0x1000, 0x20000, 0x80000, 0x800000)
DDSD_REQUIRED = DDSD_CAPS | DDSD_HEIGHT | DDSD_WIDTH | DDSD_PIXELFORMAT
DDPF_FOURCC = 0x4
FOURCC_DX10 = b"DX10"
DDSCAPS_COMPLEX, DDSCAPS_TEXTURE, DDSCAPS_MIPMAP = 0x8, 0x1000, 0x400000
DDSCAPS2_CUBEMAP, DDSCAPS2_VOLUME = 0x200, 0x200000
DIMENSION_TEXTURE2D = 3                  # D3D10_RESOURCE_DIMENSION_TEXTURE2D
ALPHA_MODES = 4                          # miscFlags2: DDS_ALPHA_MODE_UNKNOWN (0) to CUSTOM (4)
_BY_DXGI = {c.dxgi_format: c for c in CODECS.values() if c.dxgi_format is not None}


def _layer_level_bytes(texture: Texture, level: int) -> int:
    """Bytes of one layer of mip ``level``."""
    return level_bytes(texture.codec, texture.width, texture.height, 1, level)


def encode_dds(texture: Texture) -> bytes:
    """``texture`` (bc4 or bc5: ValueError otherwise) as a DDS file with the DX10
    header; the same texture gives the same bytes."""
    codec = codec_of(texture.codec)
    if codec.dxgi_format is None:
        raise ValueError(f"{codec.name} has no DXGI format: DDS holds "
                         f"{', '.join(sorted(c.name for c in _BY_DXGI.values()))} only")
    count = len(texture.levels)
    flags = DDSD_REQUIRED | DDSD_MIPMAPCOUNT | DDSD_LINEARSIZE
    caps = DDSCAPS_TEXTURE | (DDSCAPS_COMPLEX | DDSCAPS_MIPMAP if count > 1 else 0)
    header = HEADER.pack(HEADER.size, flags, texture.height, texture.width,
                         level_bytes(codec.name, texture.width, texture.height, 1, 0),
                         0, count,
                         PIXELFORMAT_SIZE, DDPF_FOURCC, int.from_bytes(FOURCC_DX10, "little"),
                         0, 0, 0, 0, 0,
                         caps, 0, 0, 0)
    dx10 = DX10.pack(codec.dxgi_format, DIMENSION_TEXTURE2D, 0, texture.layers, 0)
    body = bytearray()
    for layer in range(texture.layers):
        for k, level in enumerate(texture.levels):
            size = _layer_level_bytes(texture, k)
            body += level[layer * size:(layer + 1) * size]
    return MAGIC + header + dx10 + bytes(body)


def decode_dds(data: bytes) -> Texture:
    """The texture of a DDS file as :func:`encode_dds` writes it: a 2D array (DX10
    header) of BC4_UNORM or BC5_UNORM blocks, mip levels complete from level 0.
    ValueError, with a short reason, for anything else."""
    data = bytes(data)
    if not data or data[:len(MAGIC)] != MAGIC[:len(data)]:
        raise ValueError("not a DDS file (magic)")
    if len(data) < len(MAGIC) + HEADER.size:
        raise ValueError(f"cut short: the DDS header ends at byte "
                         f"{len(MAGIC) + HEADER.size} of {len(data)}")
    (size, flags, height, width, linear_size, depth, mip_count,
     pf_size, pf_flags, fourcc, *masks, caps, caps2, _caps3, _caps4) = HEADER.unpack_from(
        data, len(MAGIC))
    fourcc_bytes = fourcc.to_bytes(4, "little")
    if size != HEADER.size or pf_size != PIXELFORMAT_SIZE:
        raise ValueError(f"its header sizes are {size} and {pf_size}, not "
                         f"{HEADER.size} and {PIXELFORMAT_SIZE}")
    if flags & DDSD_REQUIRED != DDSD_REQUIRED:
        raise ValueError(f"its header flags {flags:#x} lack one of CAPS, HEIGHT, WIDTH "
                         "and PIXELFORMAT")
    if not pf_flags & DDPF_FOURCC or fourcc_bytes != FOURCC_DX10 or any(masks):
        raise ValueError(f"its pixel format is not FOURCC DX10 (flags {pf_flags:#x}, "
                         f"fourCC {fourcc_bytes!r}): caustics writes DX10 headers only")
    if len(data) < DATA_AT:
        raise ValueError(f"cut short: the DX10 header ends at byte {DATA_AT} of {len(data)}")
    dxgi, dimension, misc, layers, misc2 = DX10.unpack_from(data, len(MAGIC) + HEADER.size)
    codec = _BY_DXGI.get(dxgi)
    if codec is None:
        raise ValueError(f"DXGI format {dxgi} is not a codec caustics writes")
    if (dimension != DIMENSION_TEXTURE2D or misc or flags & DDSD_DEPTH or depth > 1
            or caps2 & (DDSCAPS2_CUBEMAP | DDSCAPS2_VOLUME)):
        raise ValueError(f"resource dimension {dimension}, miscFlag {misc:#x}, depth "
                         f"{depth}, caps2 {caps2:#x}: not a 2D array texture")
    if not caps & DDSCAPS_TEXTURE:
        raise ValueError(f"its caps {caps:#x} lack TEXTURE")
    if misc2 > ALPHA_MODES:
        raise ValueError(f"miscFlags2 is {misc2:#x}, not an alpha mode")
    if width == 0 or height == 0 or layers == 0:
        raise ValueError(f"it is {width}x{height} texels, {layers} layers: none is empty")
    count = max(1, mip_count) if flags & DDSD_MIPMAPCOUNT else 1
    if count > max_levels(width, height):
        raise ValueError(f"mipMapCount is {mip_count}; a {width}x{height} texture has "
                         f"from 1 to {max_levels(width, height)}")
    top = level_bytes(codec.name, width, height, 1, 0)
    if flags & DDSD_PITCH or (flags & DDSD_LINEARSIZE and linear_size != top):
        raise ValueError(f"its pitchOrLinearSize is {linear_size} (flags {flags:#x}), not "
                         f"the linear size {top} of level 0")
    sizes = [level_bytes(codec.name, width, height, 1, k) for k in range(count)]
    total = DATA_AT + layers * sum(sizes)
    if len(data) != total:
        what = "cut short: its blocks end" if len(data) < total else "too long: its blocks end"
        raise ValueError(f"{what} at byte {total} of {len(data)} ({layers} layers of "
                         f"{count} levels of {width}x{height} {codec.name})")
    levels = [bytearray() for _ in range(count)]
    at = DATA_AT
    for _layer in range(layers):
        for k, size in enumerate(sizes):
            levels[k] += data[at:at + size]
            at += size
    return Texture(codec.name, width, height, layers, tuple(bytes(level) for level in levels))
