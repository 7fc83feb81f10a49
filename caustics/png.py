"""PNG previews of caustic maps: a tone curve and a small hand-written encoder.

The encoder is written with zlib and struct (rather than Pillow) so that 16-bit
RGB works and the bytes are deterministic: no time or text chunks, one fixed
row filter, one fixed zlib level.  Images are ``[row, col]`` with row 0 at the
top (north), which is also PNG's first scanline.
"""

from __future__ import annotations

import os
import struct
import zlib
from pathlib import Path

import numpy as np

from .atomic import write_bytes_atomic

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_COLOUR_TYPE = {2: 0, 3: 2}  # image ndim -> PNG colour type (0 grey, 2 RGB)
_FILTER_UP = 2  # each row minus the row above: good for smooth caustic images
_ZLIB_LEVEL = 9

# Tone curve: auto exposure puts this percentile of the irradiance at white.
AUTO_PERCENTILE = 99.5
# White point of the extended Reinhard curve, in exposed units: the curve reaches
# 1 here, so with auto exposure the mean (~1 relative irradiance) sits mid-grey
# while bright caustic lines roll off smoothly instead of clipping early.
WHITE = 4.0


def write_png(path: str | os.PathLike[str], image: np.ndarray, bits: int = 8) -> Path:
    """Write an already quantised grey (H, W) or RGB (H, W, 3) image as PNG, atomically.

    ``bits`` is 8 (``image`` must be uint8) or 16 (uint16).  Returns the path.
    """
    return write_bytes_atomic(path, encode_png(image, bits))


def encode_png(image: np.ndarray, bits: int = 8) -> bytes:
    """The PNG file bytes for ``image`` (see :func:`write_png`)."""
    pixels = _check_image(image, bits)
    height, width = pixels.shape[:2]
    header = struct.pack(">IIBBBBB", width, height, bits, _COLOUR_TYPE[pixels.ndim], 0, 0, 0)
    data = zlib.compress(_filtered_rows(pixels, bits), _ZLIB_LEVEL)
    return PNG_SIGNATURE + _chunk(b"IHDR", header) + _chunk(b"IDAT", data) + _chunk(b"IEND", b"")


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


def _filtered_rows(pixels: np.ndarray, bits: int) -> bytes:
    # PNG samples are big-endian; view every row as its raw bytes.
    raw = pixels.astype(">u2" if bits == 16 else np.uint8).reshape(pixels.shape[0], -1)
    rows = raw.view(np.uint8).reshape(pixels.shape[0], -1)
    above = np.vstack([np.zeros_like(rows[:1]), rows[:-1]])
    filtered = rows - above  # uint8 arithmetic wraps modulo 256, as the Up filter requires
    tagged = np.hstack([np.full((rows.shape[0], 1), _FILTER_UP, np.uint8), filtered])
    return tagged.tobytes()


def _chunk(kind: bytes, data: bytes) -> bytes:
    crc = zlib.crc32(kind + data)
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", crc)


def tonemap(linear: np.ndarray, exposure: float | None = None) -> np.ndarray:
    """Map linear irradiance (relative to the sun, >= 0) to sRGB-encoded values in [0, 1].

    ``exposure`` is a linear multiplier on irradiance (not stops); None chooses
    ``WHITE / percentile(AUTO_PERCENTILE)`` so the brightest half percent clips
    to white.  The curve is an extended Reinhard ``x (1 + x/W^2) / (1 + x)``
    (monotonic, 1 at ``x = W``), followed by the sRGB transfer function.
    Negative or NaN input maps to 0, +inf to 1.
    """
    values = np.nan_to_num(np.asarray(linear, dtype=np.float64), nan=0.0, posinf=np.inf)
    values = np.maximum(values, 0.0)
    scale = auto_exposure(values) if exposure is None else float(exposure)
    if not (np.isfinite(scale) and scale > 0):
        raise ValueError(f"exposure must be a finite number > 0, got {exposure}")
    x = np.minimum(values * scale, WHITE)  # the curve is 1 from WHITE on; also tames inf
    curve = x * (1.0 + x / WHITE**2) / (1.0 + x)
    return _srgb_oetf(np.clip(curve, 0.0, 1.0))


def auto_exposure(linear: np.ndarray) -> float:
    """The exposure multiplier that puts the AUTO_PERCENTILE of finite ``linear`` at WHITE."""
    finite = linear[np.isfinite(linear)]
    level = float(np.percentile(finite, AUTO_PERCENTILE)) if finite.size else 0.0
    # An all-black map has no level to expose for; leave it unscaled.
    return WHITE / level if level > 0 else 1.0


def _srgb_oetf(v: np.ndarray) -> np.ndarray:
    # 1.055 v^(1/2.4) - 0.055, arranged so that white maps to exactly 1.0.
    return np.where(v <= 0.0031308, 12.92 * v, 1.0 + 1.055 * (np.power(v, 1 / 2.4) - 1.0))


def to_png_array(tonemapped: np.ndarray, bits: int = 8) -> np.ndarray:
    """Quantise values in [0, 1] to uint8 (``bits`` 8) or uint16 (16), rounding to nearest."""
    if bits not in (8, 16):
        raise ValueError(f"PNG bit depth must be 8 or 16, got {bits}")
    top = (1 << bits) - 1
    scaled = np.rint(np.clip(tonemapped, 0.0, 1.0) * top)
    return scaled.astype(np.uint8 if bits == 8 else np.uint16)
