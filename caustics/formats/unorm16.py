"""The tiles export's default atlas encoding, unorm16: each slot's map over its
largest value, in 16 bits, linear, as a PNG (see :mod:`caustics.formats.tiles`).

A map within half a level of its scale: 0.012 % relative L1 against the float32
maps on the default bake, whose peaks are ~55 times their mean (so 8 bits of
any curve miss 0.5 %).  Linear within a slot, one scale a slot: a GPU filters
and mipmaps the stored values and scales after.  Slots are given as regions,
``((x, y), (width, height))`` by variant id.
"""

from __future__ import annotations

import struct
import zlib
from collections.abc import Sequence

import numpy as np

from caustics.io import png
from caustics.io.png import PNG_SIGNATURE

UNORM16 = 65535        # the sample that stands for a slot's scale
ZLIB_LEVEL = 6         # 1 % larger PNGs than level 9, three times faster

Region = tuple[tuple[int, int], tuple[int, int]]


def encode_png(atlas: np.ndarray, regions: Sequence[Region]) -> tuple[bytes, tuple[float, ...]]:
    """The 16-bit PNG of ``atlas`` (float32 irradiance, (rows, cols[, 3])) and each
    region's scale: its largest value (1 for a map of zeros or none)."""
    values = np.zeros(atlas.shape, dtype=np.uint16)
    scales = []
    for (x, y), (w, h) in regions:
        image = np.asarray(atlas[y:y + h, x:x + w], np.float64)
        peak = float(image.max()) if image.size else 0.0
        scales.append(peak if peak > 0 else 1.0)
        values[y:y + h, x:x + w] = np.round(image / scales[-1] * UNORM16).astype(np.uint16)
    return png.encode_png(values, 16, ZLIB_LEVEL, colour="linear"), tuple(scales)


def decode(values: np.ndarray, regions: Sequence[Region],
           scales: Sequence[float]) -> np.ndarray:
    """unorm16 samples as float32 irradiance: each region's samples / 65535 x its
    scale, in float32 as a GPU does (zeros outside the regions)."""
    out = np.zeros(values.shape, dtype=np.float32)
    for ((x, y), (w, h)), scale in zip(regions, scales, strict=True):
        out[y:y + h, x:x + w] = (values[y:y + h, x:x + w].astype(np.float32)
                                 / np.float32(UNORM16) * np.float32(scale))
    return out


def decode_png(data: bytes, width: int, height: int, channels: int) -> np.ndarray:
    """A 16-bit grey or RGB PNG as caustics writes it (no interlace, every row
    Up-filtered) as (height, width, channels) uint16; ValueError otherwise.

    Its source is also the exported example_floor.py's decoder (a generated block,
    :mod:`caustics.formats.shipped`): it uses only struct, zlib, numpy and
    PNG_SIGNATURE."""
    if data[:8] != PNG_SIGNATURE:
        raise ValueError("no PNG signature")
    at, header, idat = 8, None, []
    while at + 8 <= len(data):
        length, kind = struct.unpack(">I4s", data[at:at + 8])
        body, crc = data[at + 8:at + 8 + length], data[at + 8 + length:at + 12 + length]
        if len(crc) != 4 or zlib.crc32(kind + body) != struct.unpack(">I", crc)[0]:
            raise ValueError(f"its {kind.decode('latin-1')} chunk is cut short or damaged")
        if kind == b"IHDR":
            header = struct.unpack(">IIBBBBB", body)
        idat += [body] if kind == b"IDAT" else []
        at += 12 + length
    if header != (width, height, 16, 0 if channels == 1 else 2, 0, 0, 0):
        raise ValueError(f"its header is {header}")
    row = width * channels * 2
    try:
        raw = np.frombuffer(zlib.decompress(b"".join(idat)), np.uint8)
    except zlib.error as exc:
        raise ValueError(f"its pixels do not inflate: {exc}") from None
    if raw.size != height * (row + 1):
        raise ValueError(f"it holds {raw.size} bytes of rows, not {height * (row + 1)}")
    rows = raw.reshape(height, row + 1)
    if not (rows[1:, 0] == 2).all() or rows[0, 0] not in (0, 2):
        raise ValueError("a row is filtered other than Up")
    # Up adds the row above, byte by byte mod 256 (above the first row: zeros).
    decoded = np.cumsum(rows[:, 1:], axis=0, dtype=np.uint8)
    return decoded.view(">u2").astype(np.uint16).reshape(height, width, channels)
