"""Tone mapping for people: linear irradiance or radiance to display values with an
exposure (automatic from a high percentile, or given), the sRGB transfer
function, and integer PNG arrays.  The data files (EXR) stay linear.

One curve for every picture (the bake's previews, the pool's PNGs, every render,
the web page through its GLSL twin glsl/common/tone.glsl): Khronos PBR Neutral
(its numbers in :mod:`caustics.core.shared`).  It leaves colours up to
TONE_START as they are, so an albedo lit by the unit light keeps its colour, and
rolls brighter ones off towards white without clipping at any finite value: a
caustic line or a glint stays a highlight with a shape instead of a flat patch.

Exposure, the linear multiplier applied first:

- scenes (``render pool``, ``render ocean``, the web page, the glTF's baked
  colour): :data:`SCENE_EXPOSURE`, one fixed rule, the photographer's "sunny 16":
  a white diffuse surface facing the sun (radiance 1/pi in the scenes' unit, the
  sun's irradiance) is exposed to 1, so pictures of every scene and camera compare.
  The one exception is a scene whose reflected sun would clip at that exposure
  (the open sea's glitter path under a low sun): it is lowered until the glint's
  analytic peak sits on the curve's shoulder
  (:func:`caustics.scenes.sea.exposure_for`).
- maps (a bake's contact sheet, a pool's floor and wall previews): automatic,
  :data:`AUTO_LEVEL` at the :data:`AUTO_PERCENTILE` of the map (a map has no
  camera, and its irradiance's scale is the water's).
"""

from __future__ import annotations

import math

import numpy as np

from caustics.core.shared import TONE_DESATURATION, TONE_START, TONE_TOE_OFFSET

SCENE_EXPOSURE = math.pi
# Auto exposure puts this percentile of a map at AUTO_LEVEL exposed units, which the
# curve shows at 0.94 (sRGB 0.97): the brightest half percent rolls off towards white,
# and only values over 6 times that percentile reach 255 in 8 bits.
AUTO_PERCENTILE = 99.5
AUTO_LEVEL = 2.0
_LARGE = 1e30   # exposed values are capped here: +inf is white, and no overflow


def tonemap(linear: np.ndarray, exposure: float | None = None) -> np.ndarray:
    """Map linear irradiance or radiance (>= 0) to sRGB-encoded values in [0, 1].

    ``exposure`` is a linear multiplier (not stops); None chooses
    :func:`auto_exposure`.  An array whose last axis has 3 entries (and at least 3
    axes) is RGB and is mapped as a colour (the curve's roll-off desaturates
    towards white); any other array is grey, mapped value by value.  Negative or
    NaN input maps to 0, +inf to 1.
    """
    values = np.nan_to_num(np.asarray(linear, dtype=np.float64), nan=0.0, posinf=_LARGE)
    values = np.maximum(values, 0.0)
    scale = auto_exposure(values) if exposure is None else float(exposure)
    if not (np.isfinite(scale) and scale > 0):
        raise ValueError(f"exposure must be a finite number > 0, got {exposure}")
    exposed = np.minimum(values * scale, _LARGE)
    colour = exposed.ndim >= 3 and exposed.shape[-1] == 3
    mapped = neutral(exposed) if colour else neutral(exposed[..., None])[..., 0]
    return srgb_oetf(np.clip(mapped, 0.0, 1.0))


def neutral(rgb: np.ndarray) -> np.ndarray:
    """Khronos PBR Neutral of exposed linear ``rgb`` (..., channels >= 0): display-linear
    values in [0, 1)."""
    low = rgb.min(axis=-1, keepdims=True)
    toe = 2.0 * TONE_TOE_OFFSET
    offset = np.where(low < toe, low - low * low / (4.0 * TONE_TOE_OFFSET), TONE_TOE_OFFSET)
    color = rgb - offset
    peak = color.max(axis=-1, keepdims=True)
    d = 1.0 - TONE_START
    rolled = 1.0 - d * d / (np.maximum(peak, TONE_START) + d - TONE_START)
    scaled = color * (rolled / np.maximum(peak, TONE_START))
    towards_white = 1.0 - 1.0 / (TONE_DESATURATION * (peak - rolled) + 1.0)
    compressed = scaled + (rolled - scaled) * towards_white
    return np.where(peak < TONE_START, color, compressed)


def neutral_grey_inverse(display: np.ndarray) -> np.ndarray:
    """The exposed grey value :func:`neutral` maps to ``display`` (display-linear, in
    [0, 1); 1 maps to +inf): the inverse of the curve on grey, for reading a PNG
    back as light."""
    d = np.asarray(display, dtype=np.float64)
    knee = 1.0 - TONE_START
    with np.errstate(divide="ignore"):
        color = np.where(d < TONE_START, d, knee * knee / (1.0 - d) - knee + TONE_START)
    return np.where(color < TONE_TOE_OFFSET, np.sqrt(4.0 * TONE_TOE_OFFSET *
                                                     np.maximum(color, 0.0)),
                    color + TONE_TOE_OFFSET)


def auto_exposure(linear: np.ndarray) -> float:
    """The exposure multiplier that puts the AUTO_PERCENTILE of finite ``linear`` at
    AUTO_LEVEL."""
    finite = linear[np.isfinite(linear) & (linear < _LARGE)]
    level = float(np.percentile(finite, AUTO_PERCENTILE)) if finite.size else 0.0
    # An all-black map has no level to expose for; leave it unscaled.
    return AUTO_LEVEL / level if level > 0 else 1.0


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
