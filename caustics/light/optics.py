"""Air-to-water optics in numpy: sun direction, Snell refraction, Fresnel, floor hits,
and focusing: where a surface's curvature first brings light to a focus.

This module owns what the light does; the water's own statistics (the Hessian
covariance of a surface) are :mod:`caustics.water`'s, and
:func:`amplitude_for_focus` turns them into the RMS height of amplitude "auto".
The GL bake evaluates the same refraction formulas in glsl/transport/refract.vert; these
serve the CPU side (map margins, the CPU reference, amplitude "auto").
Directions are unit 3-vectors in the world frame (z up); the sun vector is the
direction its light travels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from caustics.core.errors import CausticsError

WATER_IOR = 1.333
# Dispersion of water at 656 / 589 / 486 nm (red, yellow sodium, blue).
WATER_IOR_RGB = (1.3312, 1.3330, 1.3371)
AUTO_SAMPLES = 200_000  # Hessians drawn for amplitude 'auto' (median error ~0.3 %)
MIN_ELEVATION = 1.0     # degrees: a lower sun is on the horizon
IOR_RANGE = (1.1, 2.5)  # refractive indices of water-like media, low to high
MAX_ABSORPTION = 100.0  # 1/m: a centimetre of water is then opaque


def sun_direction(elevation_deg: float, azimuth_deg: float = 0.0) -> tuple[float, float, float]:
    """Travel direction of sunlight from the sun's elevation above the horizon and
    its azimuth (the compass direction the sun stands in: 0 north, 90 east), degrees."""
    if not (MIN_ELEVATION <= elevation_deg <= 90.0):
        raise CausticsError(f"sun elevation {elevation_deg} deg is not in "
                            f"[{MIN_ELEVATION:g}, 90]: use 90 for a sun straight overhead "
                            f"(below {MIN_ELEVATION:g} deg the sun is on the horizon and "
                            "the water reflects almost all of its light)")
    if not math.isfinite(azimuth_deg):
        raise CausticsError(f"sun azimuth {azimuth_deg} deg is not a finite number: give "
                            "a compass direction, 0 north, 90 east")
    # Azimuths beyond one turn are reduced (within a turn they are used as given).
    e = math.radians(elevation_deg)
    a = math.radians(azimuth_deg if abs(azimuth_deg) <= 360.0 else azimuth_deg % 360.0)
    if elevation_deg == 90.0:
        return (0.0, 0.0, -1.0)
    # Rounding leaves ~1e-16 where an axis direction has 0 (cos 270 deg); that would
    # make light exactly along a wall cross it, so such residues are zero.
    return tuple(0.0 if abs(c) < 1e-12 else c  # type: ignore[return-value]
                 for c in (-math.cos(e) * math.sin(a), -math.cos(e) * math.cos(a),
                           -math.sin(e)))


def normals(grad_x: np.ndarray, grad_y: np.ndarray) -> np.ndarray:
    """Unit surface normals (..., 3) of a height field from its world gradients."""
    n = np.stack([-grad_x, -grad_y, np.ones_like(grad_x)], axis=-1).astype(np.float64)
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def refract(d: np.ndarray, n: np.ndarray, ior: float) -> np.ndarray:
    """Refract unit travel directions ``d`` (..., 3) at unit normals ``n`` (..., 3).

    ``n`` points back towards the incoming light (against ``d``); the light goes
    from index 1 into index ``ior`` >= 1, so total internal reflection cannot
    occur.  Returns unit transmitted directions (vector form of Snell's law).
    """
    eta = 1.0 / ior
    cos_i = -np.sum(d * n, axis=-1, keepdims=True)
    cos_t = np.sqrt(1.0 - eta**2 * (1.0 - cos_i**2))
    return eta * d + (eta * cos_i - cos_t) * n


def fresnel_transmittance(cos_i: np.ndarray, ior: float) -> np.ndarray:
    """Unpolarised Fresnel transmittance 1 - (Rs + Rp)/2 from air into index ``ior``.

    ``cos_i`` is the cosine of the angle of incidence; values <= 0 (grazing or
    from behind) transmit nothing.
    """
    c_i = np.clip(np.asarray(cos_i, dtype=np.float64), 0.0, 1.0)
    c_t = np.sqrt(1.0 - (1.0 - c_i**2) / ior**2)
    with np.errstate(invalid="ignore", divide="ignore"):
        r_s = (c_i - ior * c_t) / (c_i + ior * c_t)
        r_p = (ior * c_i - c_t) / (ior * c_i + c_t)
    return np.where(c_i > 0.0, 1.0 - 0.5 * (r_s**2 + r_p**2), 0.0)


def floor_hits(xy: np.ndarray, height: np.ndarray, grad_x: np.ndarray, grad_y: np.ndarray,
               sun: tuple[float, float, float], ior: float, depth: float
               ) -> tuple[np.ndarray, np.ndarray]:
    """Where each surface point's refracted sun ray meets the floor z = -depth.

    Returns floor (x, y) (..., 2) in metres and the in-water path length (m)."""
    t = refract(np.asarray(sun, dtype=np.float64), normals(grad_x, grad_y), ior)
    path = (-depth - height) / t[..., 2]
    return xy + path[..., None] * t[..., :2], path


def focusing_gain(sun: tuple[float, float, float], ior: float) -> float:
    """How much more a small surface slope moves the light on the floor than under
    a vertical sun, in the plane of incidence (where it is largest).

    A slope s tilts the normal by s: the ray's angle from vertical becomes
    theta_t(phi - s) + s, which changes at the rate 1 - cos(phi)/(n cos theta_t),
    and the floor is reached at depth / cos^2(theta_t) per unit angle.  Divided by
    the vertical sun's 1 - 1/n; 1 for a vertical sun.
    """
    cos_i = -float(sun[2])
    cos_t = math.sqrt(1.0 - (1.0 - cos_i**2) / ior**2)
    return (1.0 - cos_i / (ior * cos_t)) / ((1.0 - 1.0 / ior) * cos_t**2)


def mean_shift(sun: tuple[float, float, float], ior: float, depth: float) -> np.ndarray:
    """Horizontal shift (m) of the light from a flat surface onto the floor."""
    t = refract(np.asarray(sun, dtype=np.float64), np.array([0.0, 0.0, 1.0]), ior)
    return depth * t[:2] / -t[2]


def first_focus(hxx: np.ndarray, hyy: np.ndarray, hxy: np.ndarray, ior: float = WATER_IOR
                ) -> np.ndarray:
    """Depth (m) of the first focus under a vertical sun, inf where the surface is convex.

    Curvatures in 1/m.  The floor at depth D sees x + D c grad h (c = 1 - 1/ior);
    the Jacobian I + D c H first becomes singular at D = 1 / (c |lambda_min|) for
    lambda_min < 0.
    """
    c = 1.0 - 1.0 / ior
    lam = 0.5 * (hxx + hyy) - np.sqrt(0.25 * (hxx - hyy) ** 2 + hxy**2)
    with np.errstate(divide="ignore"):
        return np.where(lam < 0, 1.0 / (c * np.abs(lam)), np.inf)


def amplitude_for_focus(covariance: np.ndarray, depth: float, ior: float = WATER_IOR
                        ) -> float:
    """RMS height (m) that puts the median first focus of a Gaussian surface at ``depth`` (m).

    ``covariance`` is the 3x3 covariance (1/m^2) of the surface's (hxx, hyy, hxy)
    at RMS height 1 m, e.g. :func:`caustics.water.kernel.hessian_covariance`.  Focus
    depth goes as 1 / amplitude, so the unit surface's median focus is scaled.
    """
    if not (math.isfinite(depth) and depth > 0):
        raise CausticsError(f"depth {depth} must be finite and > 0: give the pool depth "
                            "in metres")
    if not (math.isfinite(ior) and ior > 1):
        raise CausticsError(f"ior {ior} must be finite and exceed 1 for refraction to "
                            "focus light")
    return _median_focus(tuple(np.ravel(covariance).tolist()), ior) / depth


@lru_cache(maxsize=64)
def _median_focus(covariance: tuple[float, ...], ior: float) -> float:
    """Median :func:`first_focus` (m) of AUTO_SAMPLES Hessians drawn (fixed RNG) from
    the row-major 3x3 ``covariance``.

    Keyed on the values (a tuple, as arrays cannot be): a bake reads its amplitude
    more than once, and each read would cost the draws again.
    """
    values, vectors = np.linalg.eigh(np.reshape(covariance, (3, 3)))
    rng = np.random.default_rng(np.random.SeedSequence(0xF0C05))
    draws = (rng.standard_normal((AUTO_SAMPLES, 3)) * np.sqrt(np.clip(values, 0, None))
             ) @ vectors.T
    return float(np.median(first_focus(draws[:, 0], draws[:, 1], draws[:, 2], ior)))


def offset_bound(sun: tuple[float, float, float], ior: float, depth: float,
                 height: float, slope: float) -> float:
    """The largest distance (m, per axis) of a floor hit from its surface point moved
    by :func:`mean_shift`, over every height |h| <= ``height`` (m) and slope
    |grad h| <= ``slope``.

    A hit moves affinely with h, so the two extreme heights suffice; slopes are
    sampled over the disk (32 radii, the rim included, x 256 directions).  The
    largest offset lies on the rim or at a critical point, where sampling errs by
    a second-order amount (well under 1e-3 of the offset for slopes below 1).
    """
    radius = np.linspace(0.0, slope, 33)[:, None]
    azimuth = np.linspace(0.0, 2 * np.pi, 256, endpoint=False)
    gx, gy = (radius * np.cos(azimuth)).ravel(), (radius * np.sin(azimuth)).ravel()
    expected = mean_shift(sun, ior, depth)
    reach = 0.0
    for h in (-height, height):
        hits, _ = floor_hits(np.zeros((gx.size, 2)), np.full(gx.size, h), gx, gy, sun,
                             ior, depth)
        reach = max(reach, float(np.abs(hits - expected).max()))
    return reach


@dataclass(frozen=True)
class Optics:
    """The light path: one (ior, absorption) pair per output channel."""

    depth: float                        # floor depth below the still surface (m)
    ior: tuple[float, ...] = (1.333,)   # refractive index per channel
    absorption: tuple[float, ...] = (0.0,)  # Beer-Lambert coefficient per channel (1/m)
    sun: tuple[float, float, float] = (0.0, 0.0, -1.0)  # unit travel direction
    fresnel: bool = True

    @property
    def channels(self) -> int:
        """Number of output channels (1 mono, 3 RGB)."""
        return len(self.ior)


def map_flux(image: np.ndarray, pixel_size: float) -> float:
    """Total light in a map (sun irradiance x m^2; the channel mean for RGB)."""
    channels = 1 if image.ndim == 2 else image.shape[-1]
    return float(image.sum(dtype=np.float64)) * pixel_size**2 / channels
