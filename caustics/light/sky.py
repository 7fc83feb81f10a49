"""The clear sky of every scene: Preetham, Shirley and Smits, "A Practical Analytic
Model for Daylight" (SIGGRAPH 1999), in numpy, and the uniforms that give it to
glsl/scenes/sky.glsl, which evaluates the same formulas per pixel.

Units: radiance in the scenes' unit, the sun's irradiance on a plane facing it per
steradian (the caustic maps' unit, so sky light and caustic light add).  So the
sky's luminance (cd/m^2) is divided by the sun's illuminance at the ground (lux),
and the sun is white (1 in every channel: the bake's light).  World frame z up;
``to_sun`` is the unit vector towards the sun, the bake's ``--sun``.

The model: the luminance Y and the CIE chromaticities x, y of a direction at
zenith angle theta and angle gamma from the sun are each the zenith's value times
F(theta, gamma) / F(0, theta_s), with Perez's F = (1 + A exp(B / cos theta)) (1 + C
exp(D gamma) + E cos^2 gamma), whose five coefficients are linear in the
atmosphere's turbidity (Preetham's Appendix A.2), as are the zenith's
chromaticities (cubic in theta_s) and luminance (kcd/m^2).  xyY is then linear
sRGB (Rec. 709 primaries, D65).  The sun's illuminance at the ground: an
extraterrestrial 128 klux through the air mass m (Kasten and Young 1989) of
Rayleigh and Angstrom aerosol optical depths at 550 nm (Preetham's Appendix A.1,
the aerosol's beta from the turbidity), exp(-(tau_R + tau_a) m).

Preetham's sky is brighter than measured skies near an overhead sun: at the
default turbidity 2 its diffuse light on a horizontal plane is 0.26 of the sun's
irradiance with the sun overhead and 0.40 at 12 degrees (integrated in
:func:`sky_irradiance`).  Below the horizon the sky is the horizon's radiance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

SUN_SOLID_ANGLE = 6.8e-5   # sr: the sun's disc, 0.267 degrees in radius
TURBIDITY = 2.0            # a very clear day (Preetham's range is 2 to 10)
SUN_LUX_OUTSIDE = 128_000.0   # lx: the sun's illuminance above the atmosphere
_WAVELENGTH_UM = 0.55      # the optical depths' wavelength, where the eye peaks

# Linear sRGB from CIE XYZ (D65); glsl/scenes/sky.glsl gets it generated.
XYZ_TO_RGB = np.array([[3.2406, -1.5372, -0.4986],
                       [-0.9689, 1.8758, 0.0415],
                       [0.0557, -0.2040, 1.0570]])

_PEREZ = np.array([   # rows A..E; columns (slope, intercept) in T for Y, x, y
    [[0.1787, -1.4630], [-0.0193, -0.2592], [-0.0167, -0.2608]],
    [[-0.3554, 0.4275], [-0.0665, 0.0008], [-0.0950, 0.0092]],
    [[-0.0227, 5.3251], [-0.0004, 0.2125], [-0.0079, 0.2102]],
    [[0.1206, -2.5771], [-0.0641, -0.8989], [-0.0441, -1.6537]],
    [[-0.0670, 0.3703], [-0.0033, 0.0452], [-0.0109, 0.0529]]])
# The zenith's chromaticity: (T^2, T, 1) x (theta_s^3, theta_s^2, theta_s, 1).
_ZENITH_X = np.array([[0.00166, -0.00375, 0.00209, 0.0],
                      [-0.02903, 0.06377, -0.03202, 0.00394],
                      [0.11693, -0.21196, 0.06052, 0.25886]])
_ZENITH_Y = np.array([[0.00275, -0.00610, 0.00317, 0.0],
                      [-0.04214, 0.08970, -0.04153, 0.00516],
                      [0.15346, -0.26756, 0.06670, 0.26688]])
_MIN_COS = 1e-4            # cos theta at and below the horizon (F's B / cos theta)


@dataclass(frozen=True)
class Sky:
    """The sky for a sun: ``to_sun`` (unit, z > 0), ``perez`` (5, 3) coefficients
    A..E for (Y, x, y), ``zenith`` (3,) the zenith's (Y, x, y) over F(0, theta_s)
    (Y in the scenes' unit), ``irradiance`` (3,) RGB on a horizontal plane from the
    whole sky (the sun's disc not included)."""

    to_sun: tuple[float, float, float]
    perez: np.ndarray
    zenith: np.ndarray
    irradiance: np.ndarray

    def radiance(self, directions: np.ndarray) -> np.ndarray:
        """Linear RGB radiance (..., 3) of unit ``directions`` (..., 3): what
        sky.glsl's sky_radiance computes."""
        d = np.array(directions, dtype=np.float64)
        d[..., 2] = np.maximum(d[..., 2], 0.0)   # below the horizon: the horizon there
        length = np.linalg.norm(d, axis=-1, keepdims=True)
        d = np.where(length > 0, d / np.where(length > 0, length, 1.0), [1.0, 0.0, 0.0])
        cos_theta = np.maximum(d[..., 2], _MIN_COS)
        gamma = np.arccos(np.clip(d @ np.asarray(self.to_sun), -1.0, 1.0))
        yxy = self.zenith * _perez(self.perez, cos_theta[..., None], gamma[..., None])
        return _rgb(yxy)

    def uniforms(self, radiance: bool = True, irradiance: bool = True) -> dict[str, object]:
        """sky.glsl's uniforms: ``u_to_sun`` always, the Perez model if the program
        uses sky_radiance, the plane's irradiance if it uses sky_irradiance (a GL
        linker drops a uniform no function uses, and caustics sets only what is
        there)."""
        values: dict[str, object] = {"u_to_sun": tuple(self.to_sun)}
        if radiance:
            values["u_sky_perez"] = [tuple(row) for row in self.perez]
            values["u_sky_zenith"] = tuple(self.zenith)
        if irradiance:
            values["u_sky_irradiance"] = tuple(self.irradiance)
        return values


def clear_sky(to_sun: tuple[float, float, float], turbidity: float = TURBIDITY) -> Sky:
    """Preetham's sky for the sun at ``to_sun`` (unit vector towards it, z > 0)."""
    s = np.asarray(to_sun, dtype=np.float64)
    if not (np.all(np.isfinite(s)) and abs(np.linalg.norm(s) - 1.0) < 1e-6 and s[2] > 0):
        raise ValueError(f"to_sun {to_sun} must be a unit vector above the horizon")
    t = float(turbidity)
    theta_s = math.acos(min(s[2], 1.0))
    perez = _PEREZ[..., 0] * t + _PEREZ[..., 1]
    chi = (4.0 / 9.0 - t / 120.0) * (math.pi - 2.0 * theta_s)
    luminance = 1000.0 * ((4.0453 * t - 4.9710) * math.tan(chi) - 0.2155 * t + 2.4192)
    powers = np.array([theta_s**3, theta_s**2, theta_s, 1.0])
    turb = np.array([t * t, t, 1.0])
    zenith = np.array([luminance / sun_illuminance(s[2], t),
                       turb @ _ZENITH_X @ powers, turb @ _ZENITH_Y @ powers])
    zenith = zenith / _perez(perez, 1.0, theta_s)
    sky = Sky(tuple(float(c) for c in s), perez, zenith, np.zeros(3))   # its radiance only
    return replace(sky, irradiance=sky_irradiance(sky))


def sun_illuminance(cos_zenith: float, turbidity: float = TURBIDITY) -> float:
    """lx: the sun's illuminance on a plane facing it at the ground, for a sun at
    zenith angle arccos(``cos_zenith``)."""
    zenith_deg = math.degrees(math.acos(min(max(cos_zenith, 0.0), 1.0)))
    air_mass = 1.0 / (cos_zenith + 0.50572 * (96.07995 - zenith_deg) ** -1.6364)
    beta = 0.04608 * turbidity - 0.04586
    tau = 0.008735 * _WAVELENGTH_UM ** -4.08 + beta * _WAVELENGTH_UM ** -1.3
    return SUN_LUX_OUTSIDE * math.exp(-tau * air_mass)


def sky_irradiance(sky: Sky, samples: int = 128) -> np.ndarray:
    """RGB irradiance on a horizontal plane from the sky (midpoint rule in the zenith
    angle and azimuth, ``samples`` x 4 ``samples``; 1e-4 relative at 128)."""
    theta = (np.arange(samples) + 0.5) * (math.pi / 2) / samples
    phi = (np.arange(4 * samples) + 0.5) * (2 * math.pi) / (4 * samples)
    t, p = np.meshgrid(theta, phi, indexing="ij")
    dirs = np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], axis=-1)
    weight = np.cos(t) * np.sin(t) * (math.pi / 2 / samples) * (2 * math.pi / (4 * samples))
    return (sky.radiance(dirs) * weight[..., None]).sum(axis=(0, 1))


def _perez(c: np.ndarray, cos_theta: np.ndarray | float, gamma: np.ndarray | float
           ) -> np.ndarray:
    a, b, cc, d, e = c
    return (1.0 + a * np.exp(b / cos_theta)) * (1.0 + cc * np.exp(d * gamma)
                                                 + e * np.cos(gamma) ** 2)


def _rgb(yxy: np.ndarray) -> np.ndarray:
    """Linear sRGB of CIE (Y, x, y) (..., 3)."""
    big_y, x, y = yxy[..., 0], yxy[..., 1], yxy[..., 2]
    xyz = np.stack([x * big_y / y, big_y, (1.0 - x - y) * big_y / y], axis=-1)
    return xyz @ XYZ_TO_RGB.T
