"""The pool's surface colour (albedo, linear, 0 to 1): square mosaic tiles with grout
lines, or an image of one's own.  numpy only.

Images follow the package conventions (row 0 north for a floor, the top for a
wall).  Each pixel holds the mean albedo over its square (exact box filtering
of the grout lines), so a picture of the tiles does not alias however it is
sampled.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image, UnidentifiedImageError

from caustics.core.errors import CausticsError
from caustics.io.exr import read_exr

TILE_M = 0.25        # m, side of one square pool tile (mosaic), centre to centre
GROUT_M = 0.012      # m, grout line width
TILE_ALBEDO = (0.30, 0.55, 0.65)    # linear RGB of a pale blue glazed tile
GROUT_ALBEDO = (0.10, 0.11, 0.11)   # linear RGB of dark grout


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


def load_albedo(path: Path) -> np.ndarray:
    """An image file as linear float32 (rows, cols, 3) albedo in [0, 1]: PNG, JPEG
    and the like are sRGB-decoded (8 bits), an EXR's R, G, B (or Y) are taken as linear."""
    path = Path(path)
    if path.suffix.lower() == ".exr":
        planes, _ = read_exr(path)
        keys = [k for k in ("R", "G", "B") if k in planes] or ["Y"]
        if any(k not in planes for k in keys):
            raise CausticsError(f"albedo image {path} has no R, G, B or Y channel: give an "
                                "RGB image")
        image = np.stack([planes[k] for k in keys], axis=-1)
        return np.clip(np.broadcast_to(image, image.shape[:2] + (3,)), 0, 1).astype(np.float32)
    try:
        with Image.open(path) as img:
            pixels = np.asarray(img.convert("RGB"), dtype=np.float64) / 255.0
    except (OSError, UnidentifiedImageError, ValueError) as exc:
        raise CausticsError(f"albedo image {path} cannot be read ({exc}): give a PNG, JPEG "
                            "or EXR file") from exc
    return srgb_to_linear(pixels).astype(np.float32)
