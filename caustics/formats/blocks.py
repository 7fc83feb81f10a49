"""Block compression of caustic atlases: the 4x4 blocks of BC4 (desktop GPUs) and
EAC R11 (every WebGL 2 and GLES 3 device), made by well-kept encoders and read back
by the decoders here (for the export's predicted error; GPUs decode them in
hardware).

Transfer curve: a texel holds ``sqrt(irradiance / scale)`` with one scale per slot
and frame (the slot's largest value at that mip level), so irradiance = value^2 x
scale.  Measured on the 45-degree bake's maps (peak 102 times the mean), after a
1-pixel blur: linear 8-bit samples alone miss 4.4 % relative L1 and linear EAC
5.5 %, the square root 0.6 % and 1.7 % (BC4 with rgbcx: 5.3 % linear, 1.7 %
square root).  The encoders take 8-bit samples, so the curve decides the dark
end, where most of the floor is.  The library squares each texel before it
filters (``caustics_trilinear`` in glsl/library/caustics_mapping.glsl): filtering
square roots would darken every edge, most visibly where two cells' maps meet.

Encoders: EAC R11 with etcpak (``compress_eac_r``: its buffer is twice the
blocks' bytes, the first half the blocks), BC4 with rgbcx (bc7enc_rdo, through
bc7enc-py: a BC5 block is two BC4 blocks, the first of channel 0; etcpak's own
BC4 measured 13.7 % against rgbcx's 5.3 %, linear).
"""

from __future__ import annotations

import ctypes

import numpy as np

BLOCK = 4                  # texels a block side
BLOCK_BYTES = 8            # bytes a BC4 or EAC R11 block
CODECS = ("bc4", "eac_r11")

# EAC's modifier table (Khronos Data Format Specification, "ETC2 alpha"/"EAC").
_EAC_MODIFIERS = np.array([
    [-3, -6, -9, -15, 2, 5, 8, 14], [-3, -7, -10, -13, 2, 6, 9, 12],
    [-2, -5, -8, -13, 1, 4, 7, 12], [-2, -4, -6, -13, 1, 3, 5, 12],
    [-3, -6, -8, -12, 2, 5, 7, 11], [-3, -7, -9, -11, 2, 6, 8, 10],
    [-4, -7, -8, -11, 3, 6, 7, 10], [-3, -5, -8, -11, 2, 4, 7, 10],
    [-2, -6, -8, -10, 1, 5, 7, 9], [-2, -5, -8, -10, 1, 4, 7, 9],
    [-2, -4, -8, -10, 1, 3, 7, 9], [-2, -5, -7, -10, 1, 4, 6, 9],
    [-3, -4, -7, -10, 2, 3, 6, 9], [-1, -2, -3, -10, 0, 1, 2, 9],
    [-4, -6, -8, -9, 3, 5, 7, 8], [-3, -5, -7, -9, 2, 4, 6, 8]], dtype=np.int32)


def encode_values(values: np.ndarray) -> np.ndarray:
    """Irradiance over its scale (in [0, 1]) as the stored value, sqrt (see above)."""
    return np.sqrt(np.clip(values, 0.0, 1.0))


def decode_values(stored: np.ndarray) -> np.ndarray:
    """The stored value (in [0, 1]) as irradiance over its scale: its square."""
    return np.square(stored)


def blocks_bytes(width: int, height: int) -> int:
    """Bytes of one image of width x height texels in 4x4 blocks of 8 bytes."""
    return -(-width // BLOCK) * -(-height // BLOCK) * BLOCK_BYTES


def _rgba8(stored: np.ndarray) -> tuple[np.ndarray, int, int]:
    """Values in [0, 1] ((rows, cols)) as RGBA8 with the value in R, padded to whole
    blocks by repeating the edge (padding texels are never sampled)."""
    rows, cols = stored.shape
    h, w = -(-rows // BLOCK) * BLOCK, -(-cols // BLOCK) * BLOCK
    padded = np.pad(stored, ((0, h - rows), (0, w - cols)), mode="edge")
    rgba = np.zeros((h, w, 4), np.uint8)
    rgba[..., 0] = np.round(np.clip(padded, 0.0, 1.0) * 255.0).astype(np.uint8)
    rgba[..., 3] = 255
    return rgba, w, h


def encode(codec: str, stored: np.ndarray) -> bytes:
    """The blocks of ``stored`` (values in [0, 1], (rows, cols)) in ``codec``, block
    rows north first."""
    rgba, w, h = _rgba8(stored)
    size = blocks_bytes(w, h)
    if codec == "eac_r11":
        import etcpak  # only the export needs the encoders

        return etcpak.compress_eac_r(rgba.tobytes(), w, h)[:size]
    if codec == "bc4":
        from bc7enc import bc7

        src = ctypes.create_string_buffer(rgba.tobytes(), rgba.nbytes)
        dst = ctypes.create_string_buffer(2 * size)
        bc7.compress_image_bc5(src, w, h, dst, 0, 0)
        return np.frombuffer(dst.raw, np.uint8).reshape(-1, 16)[:, :8].tobytes()
    raise ValueError(f"codec {codec!r} is not one of {', '.join(CODECS)}")


def decode(codec: str, data: bytes, width: int, height: int) -> np.ndarray:
    """The values in [0, 1] (float64, (height, width)) that a GPU decodes from
    ``codec`` blocks of a width x height image (BC4 in floats, as D3D specifies; EAC
    R11 as 11-bit values / 2047)."""
    bw, bh = -(-width // BLOCK), -(-height // BLOCK)
    raw = np.frombuffer(data, np.uint8)
    if raw.size != bw * bh * BLOCK_BYTES:
        raise ValueError(f"{raw.size} bytes are not the {bw * bh * BLOCK_BYTES} of "
                         f"{width}x{height} texels of {codec}")
    raw = raw.reshape(bh * bw, BLOCK_BYTES)
    if codec == "bc4":
        texels = _decode_bc4(raw)
    elif codec == "eac_r11":
        texels = _decode_eac_r11(raw)
    else:
        raise ValueError(f"codec {codec!r} is not one of {', '.join(CODECS)}")
    image = texels.reshape(bh, bw, BLOCK, BLOCK).transpose(0, 2, 1, 3)
    return image.reshape(bh * BLOCK, bw * BLOCK)[:height, :width]


def _decode_bc4(raw: np.ndarray) -> np.ndarray:
    """BC4 UNORM blocks ((n, 8) bytes) as (n, 16) values, texels row by row."""
    r0, r1 = raw[:, 0].astype(np.float64), raw[:, 1].astype(np.float64)
    bits = np.zeros(len(raw), np.uint64)
    for k in range(6):  # 48 bits of 3-bit indices, little-endian, texel 0 lowest
        bits |= raw[:, 2 + k].astype(np.uint64) << np.uint64(8 * k)
    index = ((bits[:, None] >> (np.uint64(3) * np.arange(16, dtype=np.uint64))) & np.uint64(7)
             ).astype(np.int64)
    eight = r0 > r1
    table = np.zeros((len(raw), 8))
    table[:, 0], table[:, 1] = r0, r1
    for k in range(1, 7):  # six interpolated values, or four and then 0 and 255
        table[:, k + 1] = np.where(eight, ((7 - k) * r0 + k * r1) / 7,
                                   ((5 - k) * r0 + k * r1) / 5 if k < 5 else 0.0)
    table[:, 7] = np.where(eight, table[:, 7], 255.0)
    return np.take_along_axis(table, index, 1) / 255.0


def _decode_eac_r11(raw: np.ndarray) -> np.ndarray:
    """EAC R11 UNORM blocks ((n, 8) bytes) as (n, 16) values, texels row by row
    (a block's indices go down its columns)."""
    base = raw[:, 0].astype(np.int64) * 8 + 4
    multiplier = (raw[:, 1] >> 4).astype(np.int64)
    modifiers = _EAC_MODIFIERS[raw[:, 1] & 15]
    bits = np.zeros(len(raw), np.uint64)
    for k in range(6):  # 48 bits big-endian, the first texel's index highest
        bits = (bits << np.uint64(8)) | raw[:, 2 + k].astype(np.uint64)
    shifts = np.uint64(45) - np.uint64(3) * np.arange(16, dtype=np.uint64)
    index = ((bits[:, None] >> shifts) & np.uint64(7)).astype(np.int64)
    step = np.where(multiplier == 0, 1, multiplier * 8)  # multiplier 0: 1/8 of a step
    value = np.clip(base[:, None] + np.take_along_axis(modifiers, index, 1) * step[:, None],
                    0, 2047) / 2047.0
    return value.reshape(-1, BLOCK, BLOCK).transpose(0, 2, 1).reshape(-1, 16)
