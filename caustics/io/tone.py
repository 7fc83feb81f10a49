"""Tone mapping for people: linear irradiance or radiance to display values with an
exposure (automatic from a high percentile, or given), the sRGB transfer
function, and integer PNG arrays.  The data files (EXR) stay linear.
"""

from __future__ import annotations

import numpy as np

# Tone curve: auto exposure puts this percentile of the irradiance at white.
AUTO_PERCENTILE = 99.5
# White point of the extended Reinhard curve, in exposed units: the curve reaches
# 1 here, so with auto exposure the mean (~1 relative irradiance) sits mid-grey
# while bright caustic lines roll off smoothly instead of clipping early.
WHITE = 4.0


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
    return srgb_oetf(np.clip(curve, 0.0, 1.0))


def auto_exposure(linear: np.ndarray) -> float:
    """The exposure multiplier that puts the AUTO_PERCENTILE of finite ``linear`` at WHITE."""
    finite = linear[np.isfinite(linear)]
    level = float(np.percentile(finite, AUTO_PERCENTILE)) if finite.size else 0.0
    # An all-black map has no level to expose for; leave it unscaled.
    return WHITE / level if level > 0 else 1.0


def srgb_oetf(v: np.ndarray) -> np.ndarray:
    """The sRGB transfer function of linear values in [0, 1]."""
    # 1.055 v^(1/2.4) - 0.055, arranged so that white maps to exactly 1.0.
    return np.where(v <= 0.0031308, 12.92 * v, 1.0 + 1.055 * (np.power(v, 1 / 2.4) - 1.0))


def to_png_array(tonemapped: np.ndarray, bits: int = 8) -> np.ndarray:
    """Quantise values in [0, 1] to uint8 (``bits`` 8) or uint16 (16), rounding to nearest."""
    if bits not in (8, 16):
        raise ValueError(f"PNG bit depth must be 8 or 16, got {bits}")
    top = (1 << bits) - 1
    scaled = np.rint(np.clip(tonemapped, 0.0, 1.0) * top)
    return scaled.astype(np.uint8 if bits == 8 else np.uint16)
