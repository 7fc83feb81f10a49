"""The pool's surface colour (albedo, linear, 0 to 1): square mosaic tiles with grout
lines, or an image of one's own.  numpy only.

Images follow the package conventions (row 0 north for a floor, the top for a
wall).  Each pixel holds the mean albedo over its square (exact box filtering
of the grout lines), so a picture of the tiles does not alias however it is
sampled.

An image of one's own (``--albedo``) is checked from its header before its
pixels are decoded (:func:`load_albedo`): a regular file, at most
:data:`caustics.core.limits.IMAGE_MAX_SIDE` a side and within the memory
budget, grey or RGB.
"""

from __future__ import annotations

import functools
import math
import warnings
from pathlib import Path

import numpy as np
from PIL import Image

from caustics.core.errors import CausticsError
from caustics.core.limits import IMAGE_MAX_SIDE, MEMORY_BUDGET, check_memory, regular_file
from caustics.io.exr import read_exr
from caustics.io.png import PNG_SIGNATURE
from caustics.io.tiled_exr import load_oiio, read_spec

TILE_M = 0.25        # m, side of one square pool tile (mosaic), centre to centre
GROUT_M = 0.012      # m, grout line width
TILE_ALBEDO = (0.30, 0.55, 0.65)    # linear RGB of a pale blue glazed tile
GROUT_ALBEDO = (0.10, 0.11, 0.11)   # linear RGB of dark grout

WHAT = "albedo image"   # what messages call an --albedo file
# Bytes per pixel an albedo image holds at its peak, in the render: the float32 RGB
# image (12), the copy uploaded to GL (12) and the mip-mapped texture (16).  Decoding
# a picture holds less (Pillow's image and a copy, 4 + 4, beside the image's 12); an
# EXR's decoding is counted apart (_load_exr).
BYTES_PER_PIXEL = 40
# The largest square image the budget takes, for the messages' fix (10362 pixels).
MAX_SQUARE_SIDE = min(IMAGE_MAX_SIDE, math.isqrt(MEMORY_BUDGET // BYTES_PER_PIXEL))
# Pillow modes taken, by how they are decoded; alpha (LA, RGBA, PA) is ignored.
_GREY8 = frozenset({"1", "L", "LA"})
_GREY16 = frozenset({"I;16", "I;16L", "I;16B", "I;16N"})
_RGB = frozenset({"RGB", "RGBA", "RGBX"})
_TO_RGB = frozenset({"P", "PA", "CMYK", "YCbCr"})   # converted to RGB by Pillow


def grout_coverage(start_m: np.ndarray, pixel_m: float) -> np.ndarray:
    """The fraction of each interval [start, start + pixel_m) (m) covered by grout
    lines of width GROUT_M centred on the multiples of TILE_M."""
    def covered_below(x: np.ndarray) -> np.ndarray:  # grout length in [0, x], x >= 0
        whole, rest = np.divmod(x + GROUT_M / 2, TILE_M)
        return whole * GROUT_M + np.minimum(rest, GROUT_M)

    lo = np.asarray(start_m, np.float64)
    return (covered_below(lo + pixel_m) - covered_below(lo)) / pixel_m


def pool_tiles(width_m: float, height_m: float, pixels_per_m: int) -> np.ndarray:
    """float32 (rows, cols, 3) linear albedo of a ``width_m`` x ``height_m`` floor or
    wall at ``pixels_per_m``; row 0 north/top, grout lines centred on multiples of
    TILE_M from the (west, north) corner."""
    if not (width_m > 0 and height_m > 0 and pixels_per_m >= 1):
        raise CausticsError(f"tiled surface {width_m} x {height_m} m at {pixels_per_m} "
                            "pixels/m: sides must be > 0 m and at least 1 pixel per metre")
    p = 1.0 / pixels_per_m
    cols, rows = max(1, round(width_m * pixels_per_m)), max(1, round(height_m * pixels_per_m))
    across = grout_coverage(np.arange(cols) * p, p)
    down = grout_coverage(np.arange(rows) * p, p)
    tile = ((1.0 - down)[:, None] * (1.0 - across)[None, :]).astype(np.float32)
    grout = np.array(GROUT_ALBEDO, np.float32)
    return grout + tile[..., None] * (np.array(TILE_ALBEDO, np.float32) - grout)


def srgb_to_linear(v: np.ndarray) -> np.ndarray:
    """The sRGB decoding (EOTF) of values in [0, 1]."""
    return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)


@functools.cache
def _srgb_table(levels: int) -> np.ndarray:
    """float32 linear albedo of each of the ``levels`` codes of an sRGB image (256 for
    8 bits): decoding by table lookup holds 4 bytes a channel, not float64's 8 twice."""
    return srgb_to_linear(np.arange(levels) / (levels - 1)).astype(np.float32)


def load_albedo(path: Path) -> np.ndarray:
    """An image file as linear float32 (rows, cols, 3) albedo in [0, 1].

    An EXR (by its ``.exr`` suffix) is taken as linear: its R, G, B channels, or
    its one grey channel (Y, or a single channel of any name, copied to R, G and
    B); an A beside them is ignored and any other set of channels refused.  Its
    values are clamped to [0, 1] (an albedo is a fraction of the light: resampling
    filters overshoot a little, and renderers clamp alike); NaN or infinity is
    refused.  Any other file is decoded by Pillow as sRGB (PNG, JPEG and the like):
    8-bit grey, RGB or palette, or 16-bit grey; alpha is ignored (the pool's
    surfaces are opaque), and other modes (float, 32-bit) are refused.

    Before a pixel is decoded the file is checked, each problem one
    :class:`CausticsError` line (exit 2) naming the file and the fix: it must be a
    regular file (:func:`caustics.core.limits.regular_file`: a FIFO would block
    forever), at most :data:`caustics.core.limits.IMAGE_MAX_SIDE` pixels a side,
    and within :data:`caustics.core.limits.MEMORY_BUDGET` at
    :data:`BYTES_PER_PIXEL` (about :data:`MAX_SQUARE_SIDE` pixels square), whatever
    its header claims.
    """
    path = regular_file(path, WHAT)
    if path.suffix.lower() == ".exr":
        return _load_exr(path)
    return _load_picture(path)


def _check_size(path: Path, width: int, height: int, decoding: float = 0.0) -> None:
    """Refuse a ``width`` x ``height`` image too large a side or for the memory
    budget (``decoding``: bytes its decoding holds at once, if more than the render)."""
    fix = f"scale it down to at most {MAX_SQUARE_SIDE} x {MAX_SQUARE_SIDE} pixels"
    if min(width, height) < 1:
        raise CausticsError(f"{WHAT} {path} is {width} x {height} pixels, an empty image: "
                            "give an image of at least 1 x 1 pixel")
    if max(width, height) > IMAGE_MAX_SIDE:
        raise CausticsError(f"{WHAT} {path} is {width} x {height} pixels, more than the "
                            f"{IMAGE_MAX_SIDE} a side a texture may have: {fix}")
    check_memory(f"{WHAT} {path} ({width} x {height} pixels)",
                 max(decoding, width * height * BYTES_PER_PIXEL), fix)


def _exr_colour(path: Path, names: tuple[str, ...]) -> tuple[str, ...]:
    """The channels that hold an EXR's albedo: R, G, B or one grey channel."""
    have = set(names) - {"A"}
    if have == {"R", "G", "B"}:
        return ("R", "G", "B")
    if len(have) == 1 and (len(names) == 1 or have == {"Y"}):
        return tuple(have)
    raise CausticsError(f"{WHAT} {path} has channels {', '.join(sorted(names)) or 'none'}: give "
                        "an EXR with R, G and B, or one grey channel (Y); A is ignored")


ALBEDO_SLACK = 1e-3  # how far a linear EXR albedo may stray past 0 or 1 (half rounding)


def _load_exr(path: Path) -> np.ndarray:
    width, height, names = read_spec(path, WHAT)   # the header only: nothing decoded
    keys = _exr_colour(path, names)
    # read_exr holds the file's bytes and every channel as float32 (a half channel
    # also as itself: 6 bytes a pixel) while the RGB image (12) is filled.
    _check_size(path, width, height,
                path.stat().st_size + width * height * (6 * len(names) + 12))
    try:
        planes, _ = read_exr(path)
    except CausticsError:  # a user's file, which no caustics command would make again
        raise CausticsError(f"{WHAT} {path} is truncated or corrupt: give a complete EXR "
                            "file") from None
    image = np.empty((height, width, 3), np.float32)
    for k, key in enumerate(keys * (3 // len(keys))):
        plane = planes[key]
        if plane.shape != (height, width):  # a subsampled (chroma) channel
            raise CausticsError(f"{WHAT} {path} channel {key} is {plane.shape[1]} x "
                                f"{plane.shape[0]} pixels, not the image's {width} x "
                                f"{height}: give full-resolution R, G, B or Y channels")
        bad = ~np.isfinite(plane)
        if bad.any():
            row, col = divmod(int(bad.argmax()), width)
            raise CausticsError(f"{WHAT} {path} channel {key} has {int(bad.sum())} NaN or "
                                f"infinite pixels (the first at row {row}, column {col}): "
                                "give an albedo of finite values 0 to 1")
        # An albedo is a fraction of the light: rounding may cross 0 or 1 a little, an
        # albedo of -0.2 or 1e30 is another image (a radiance, a height), not a colour.
        low, high = float(plane.min()), float(plane.max())
        if low < -ALBEDO_SLACK or high > 1.0 + ALBEDO_SLACK:
            raise CausticsError(f"{WHAT} {path} channel {key} holds {low:.4g} to {high:.4g}, "
                                "but an albedo is a fraction 0 to 1 of the light: give an "
                                "albedo image (linear values 0 to 1)")
        image[..., k] = plane
    del planes
    return np.clip(image, 0.0, 1.0, out=image)


def _load_picture(path: Path) -> np.ndarray:
    fix = "give a PNG, JPEG or EXR file"
    try:
        with warnings.catch_warnings():
            # Pillow warns of a "decompression bomb" above 89 M pixels: the size is
            # checked below, against this package's limits, before anything is decoded.
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(path) as img:   # reads the header only
                _check_size(path, *img.size)
                if _is_rgb16_png(path):       # Pillow would keep only the high bytes
                    return _srgb_table(65536)[_rgb16(path)]
                return _decode(path, img)
    except Image.DecompressionBombError:  # above 179 M pixels Pillow refuses to open it
        raise CausticsError(f"{WHAT} {path} claims more than {2 * Image.MAX_IMAGE_PIXELS} "
                            f"pixels in its header, more than a texture may have: scale it "
                            f"down to at most {MAX_SQUARE_SIDE} x {MAX_SQUARE_SIDE} "
                            "pixels") from None
    except (OSError, ValueError, EOFError, SyntaxError) as exc:  # not an image, truncated
        raise CausticsError(f"{WHAT} {path} cannot be read ({exc}): {fix}") from exc


def _is_rgb16_png(path: Path) -> bool:
    """Whether ``path`` is a PNG of 16-bit RGB (or RGBA) samples, from its header."""
    with path.open("rb") as stream:
        head = stream.read(26)
    return head[:8] == PNG_SIGNATURE and head[12:16] == b"IHDR" and head[24] == 16 \
        and head[25] in (2, 6)


def _rgb16(path: Path) -> np.ndarray:
    """A 16-bit RGB(A) PNG's R, G, B samples, uint16 (rows, cols, 3), by OpenImageIO."""
    oiio = load_oiio()
    image = oiio.ImageInput.open(str(path))
    if image is None:
        raise OSError(oiio.geterror().strip() or "unreadable")
    try:
        pixels = image.read_image(format="uint16")
    finally:
        image.close()
    if pixels is None or pixels.ndim != 3 or pixels.shape[2] < 3:
        raise OSError("no RGB samples")
    return np.ascontiguousarray(pixels[..., :3])


def _decode(path: Path, img: Image.Image) -> np.ndarray:
    """The pixels of an opened image as float32 (rows, cols, 3) linear albedo."""
    if img.mode in _GREY8 or img.mode in _GREY16:
        grey = np.asarray(img if img.mode in _GREY16 or img.mode == "L" else img.convert("L"))
        table = _srgb_table(65536 if img.mode in _GREY16 else 256)
        return table[np.repeat(grey[..., None], 3, axis=2)]
    if img.mode in _RGB:
        return _srgb_table(256)[np.asarray(img)[..., :3]]
    if img.mode in _TO_RGB:
        return _srgb_table(256)[np.asarray(img.convert("RGB"))]
    raise CausticsError(f"{WHAT} {path} is a Pillow {img.mode!r} image, which is not "
                        "grey or colour at 8 bits (or grey at 16): save it as an 8-bit "
                        "RGB PNG, or as an EXR")
