"""PNG previews of caustic maps: a tone curve and a small hand-written encoder.

The encoder is written with zlib and struct (rather than Pillow) so that 16-bit
RGB works and the bytes are deterministic: no time or text chunks, one fixed
row filter, and a zlib level that each output states (:data:`ZLIB_LEVEL` unless
its writer chooses another, as the pool does); the same pixels at the same level
give the same bytes, and any level gives the same pixels.  Images are
``[row, col]`` with row 0 at the top (north), which is also PNG's first scanline.

Every PNG says what it holds (:data:`COLOURS`), so that a viewer, OpenImageIO or a
browser reads it as what it is: a picture for people is "srgb" (an ``sRGB`` chunk,
with the ``gAMA`` of 1/2.2 the PNG specification pairs with it), a file of data
such as a linear atlas is "linear" (``gAMA`` 1.0 and a ``cICP`` chunk: BT.709
primaries, linear transfer, full range).
"""

from __future__ import annotations

import itertools
import os
import struct
import zlib
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np

from caustics.io.atomic import atomic_path, write_bytes_atomic

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_COLOUR_TYPE = {2: 0, 3: 2}  # image ndim -> PNG colour type (0 grey, 2 RGB)
_FILTER_UP = 2  # each row minus the row above: good for smooth caustic images
ZLIB_LEVEL = 9  # the default: the smallest files, and the slowest (see BENCHMARKS.md)
IDAT_BYTES = 1 << 20  # compressed bytes per IDAT chunk: streamed images need not fit one
COLOURS = ("srgb", "linear")  # what a PNG's samples are: display sRGB, or linear data
_GAMMA = {"srgb": 45455, "linear": 100000}  # gAMA: the file's gamma x 100000
_CICP_LINEAR = bytes((1, 8, 0, 1))  # BT.709 primaries, linear transfer, RGB, full range


def write_png(path: str | os.PathLike[str], image: np.ndarray, bits: int = 8,
              level: int = ZLIB_LEVEL, *, colour: str) -> Path:
    """Write an already quantised grey (H, W) or RGB (H, W, 3) image as PNG, atomically.

    ``bits`` is 8 (``image`` must be uint8) or 16 (uint16); ``level`` is zlib's
    compression level, 1 (fastest) to 9 (smallest); ``colour`` one of
    :data:`COLOURS`, what the samples are.  Returns the path.
    """
    return write_bytes_atomic(path, encode_png(image, bits, level, colour=colour))


def encode_png(image: np.ndarray, bits: int = 8, level: int = ZLIB_LEVEL, *,
               colour: str) -> bytes:
    """The PNG file bytes for ``image`` (see :func:`write_png`)."""
    pixels = _check_image(image, bits)
    return b"".join(_stream(pixels.shape[1], pixels.shape[0], pixels.ndim, bits, [pixels],
                            level, colour))


def write_png_bands(path: str | os.PathLike[str], width: int, height: int,
                    bands: Iterable[np.ndarray], bits: int = 8,
                    level: int = ZLIB_LEVEL, *, colour: str) -> Path:
    """Write a PNG from bands of rows (top first, quantised as for :func:`write_png`),
    holding one band at a time; the same bytes as :func:`write_png` of the whole."""
    first = iter(bands)
    head = next(first)
    parts = _stream(width, height, head.ndim, bits, itertools.chain([head], first), level,
                    colour)
    with atomic_path(path) as tmp, open(tmp, "wb") as out:
        for part in parts:
            out.write(part)
    return Path(path)


def _stream(width: int, height: int, ndim: int, bits: int,
            bands: Iterable[np.ndarray], level: int, colour: str) -> Iterator[bytes]:
    """PNG signature, header, colour chunks, IDAT chunks of at most IDAT_BYTES, end."""
    if isinstance(level, bool) or level not in range(1, 10):
        raise ValueError(f"PNG zlib level must be 1 to 9, got {level!r}")
    if colour not in COLOURS:
        raise ValueError(f"PNG colour must be one of {COLOURS}, got {colour!r}")
    header = struct.pack(">IIBBBBB", width, height, bits, _COLOUR_TYPE[ndim], 0, 0, 0)
    yield PNG_SIGNATURE + _chunk(b"IHDR", header)
    yield _chunk(b"gAMA", struct.pack(">I", _GAMMA[colour]))
    # sRGB: rendering intent 0, perceptual; cICP says linear where gAMA alone is vague.
    yield _chunk(b"sRGB", b"\x00") if colour == "srgb" else _chunk(b"cICP", _CICP_LINEAR)
    deflate, pending, above, rows = zlib.compressobj(level), b"", None, 0
    for band in bands:
        pixels = _check_image(band, bits)
        if pixels.shape[1] != width or pixels.ndim != ndim:
            raise ValueError(f"PNG band of shape {pixels.shape} does not fit {width} columns")
        filtered, above = _filtered_rows(pixels, bits, above)
        rows += pixels.shape[0]
        pending += deflate.compress(filtered)
        while len(pending) >= IDAT_BYTES:
            yield _chunk(b"IDAT", pending[:IDAT_BYTES])
            pending = pending[IDAT_BYTES:]
    if rows != height:
        raise ValueError(f"PNG bands hold {rows} rows, not {height}")
    pending += deflate.flush()
    for start in range(0, len(pending), IDAT_BYTES):
        yield _chunk(b"IDAT", pending[start:start + IDAT_BYTES])
    yield _chunk(b"IEND", b"")


def _check_image(image: np.ndarray, bits: int) -> np.ndarray:
    dtypes = {8: np.uint8, 16: np.uint16}
    if bits not in dtypes:
        raise ValueError(f"PNG bit depth must be 8 or 16, got {bits}")
    pixels = np.asarray(image)
    if pixels.dtype != dtypes[bits]:
        need = np.dtype(dtypes[bits])
        raise ValueError(f"a {bits}-bit PNG needs a {need} image, got {pixels.dtype}")
    grey = pixels.ndim == 2
    rgb = pixels.ndim == 3 and pixels.shape[2] == 3
    if not (grey or rgb) or pixels.shape[0] == 0 or pixels.shape[1] == 0:
        raise ValueError(f"PNG image must be (H, W) or (H, W, 3) and non-empty, got {pixels.shape}")
    return pixels


def _filtered_rows(pixels: np.ndarray, bits: int,
                   above: np.ndarray | None = None) -> tuple[bytes, np.ndarray]:
    """The rows, each tagged and Up-filtered against the one before (``above``: the
    previous band's last row), and this band's last row."""
    # PNG samples are big-endian; view every row as its raw bytes.
    raw = pixels.astype(">u2" if bits == 16 else np.uint8).reshape(pixels.shape[0], -1)
    rows = raw.view(np.uint8).reshape(pixels.shape[0], -1)
    first = np.zeros_like(rows[:1]) if above is None else above[None]
    filtered = rows - np.vstack([first, rows[:-1]])  # uint8 wraps modulo 256, as Up requires
    tagged = np.hstack([np.full((rows.shape[0], 1), _FILTER_UP, np.uint8), filtered])
    return tagged.tobytes(), rows[-1]


def _chunk(kind: bytes, data: bytes) -> bytes:
    crc = zlib.crc32(kind + data)
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", crc)
