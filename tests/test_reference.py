"""The CPU reference caustic model against analytic cases."""

import math

import numpy as np
import pytest

from caustics.model.reference import (
    deposit_triangles,
    fresnel_transmittance,
    reference_map,
    refract,
)

IOR = 1.333
T_NORMAL = 1.0 - ((IOR - 1.0) / (IOR + 1.0)) ** 2


def fresnel_trig(theta_i: float, ior: float) -> float:
    """Transmittance from the sine/tangent form of the Fresnel equations (independent)."""
    theta_t = math.asin(math.sin(theta_i) / ior)
    r_s = math.sin(theta_i - theta_t) ** 2 / math.sin(theta_i + theta_t) ** 2
    r_p = math.tan(theta_i - theta_t) ** 2 / math.tan(theta_i + theta_t) ** 2
    return 1.0 - 0.5 * (r_s + r_p)


def flat(n):
    zero = np.zeros((n + 1, n + 1))
    return zero, zero, zero


def wavy(n, amplitude=0.03):
    """A smooth periodic surface over the unit tile with its exact gradients."""
    x = np.linspace(0.0, 1.0, n + 1)
    xx, yy = np.meshgrid(x, x[::-1])
    kx, ky = 2 * np.pi * 3, 2 * np.pi * 2
    h = amplitude * np.sin(kx * xx) * np.cos(ky * yy)
    gx = amplitude * kx * np.cos(kx * xx) * np.cos(ky * yy)
    gy = -amplitude * ky * np.sin(kx * xx) * np.sin(ky * yy)
    return h, gx, gy


def test_fresnel_normal_incidence():
    assert fresnel_transmittance(np.array(1.0), IOR) == pytest.approx(T_NORMAL, abs=1e-15)


def test_fresnel_brewster_angle_has_no_p_reflection():
    brewster = math.atan(IOR)
    theta_t = math.asin(math.sin(brewster) / IOR)
    r_s = math.sin(brewster - theta_t) ** 2 / math.sin(brewster + theta_t) ** 2
    # Rp = 0 at Brewster's angle, so only the s half reflects.
    expected = 1.0 - 0.5 * r_s
    assert fresnel_transmittance(np.cos(brewster), IOR) == pytest.approx(expected, abs=1e-12)


def test_fresnel_matches_trig_form_and_grazing_is_zero():
    angles = np.radians([5.0, 20.0, 45.0, 70.0, 85.0])
    got = fresnel_transmittance(np.cos(angles), IOR)
    assert got == pytest.approx([fresnel_trig(a, IOR) for a in angles], abs=1e-12)
    assert fresnel_transmittance(np.array([0.0, -0.3]), IOR) == pytest.approx([0.0, 0.0])


def test_refract_obeys_snell():
    rng = np.random.default_rng(3)
    n = rng.normal(size=(200, 3)) * [0.4, 0.4, 0.0] + [0, 0, 1]
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    d = rng.normal(size=(200, 3)) * [0.5, 0.5, 0.0] + [0, 0, -1]
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    t = refract(d, n, IOR)
    sin_i = np.linalg.norm(np.cross(d, n), axis=1)
    sin_t = np.linalg.norm(np.cross(t, n), axis=1)
    assert np.linalg.norm(t, axis=1) == pytest.approx(np.ones(200), abs=1e-12)
    assert sin_i == pytest.approx(IOR * sin_t, abs=1e-12)
    assert np.einsum("ij,ij->i", t, np.cross(d, n)) == pytest.approx(np.zeros(200), abs=1e-12)
    assert np.all(np.einsum("ij,ij->i", t, n) < 0)  # it goes into the water


def test_flat_water_vertical_sun_gives_normal_transmittance():
    result = reference_map(*flat(8), (0, 0, 1, 1), (-0.25, -0.25, 1.25, 1.25), (12, 12), depth=2)
    lit = np.zeros((12, 12), dtype=bool)
    lit[2:10, 2:10] = True
    assert result.irradiance[lit] == pytest.approx(np.full(64, T_NORMAL), abs=1e-9)
    assert np.all(result.irradiance[~lit] == 0)
    assert result.flux_in == pytest.approx(T_NORMAL, abs=1e-12)
    assert result.irradiance.sum() * 0.125**2 == pytest.approx(result.flux_in, abs=1e-12)
    assert result.flux_lost == 0


def test_absorption_follows_beer_lambert():
    result = reference_map(
        *flat(4), (0, 0, 1, 1), (0, 0, 1, 1), (4, 4), depth=3.0, fresnel=False, absorption=0.2
    )
    assert result.irradiance == pytest.approx(np.full((4, 4), math.exp(-0.6)), abs=1e-12)


def test_oblique_sun_on_flat_water_is_shifted_and_dimmed():
    theta, depth = math.radians(30.0), 1.0
    sun = (math.sin(theta), 0.0, -math.cos(theta))  # travelling east and down
    map_rect, shape = (-0.5, -0.5, 2.5, 1.5), (20, 30)
    result = reference_map(*flat(8), (0, 0, 1, 1), map_rect, shape, depth=depth, sun=sun)
    shift = depth * math.tan(math.asin(math.sin(theta) / IOR))
    # Fraction of each pixel inside the lit rectangle [shift, 1 + shift] x [0, 1].
    edges_x = np.linspace(-0.5, 2.5, 31)
    edges_y = np.linspace(1.5, -0.5, 21)
    fx = np.clip(np.minimum(edges_x[1:], 1 + shift) - np.maximum(edges_x[:-1], shift), 0, None)
    fy = np.clip(np.minimum(edges_y[:-1], 1.0) - np.maximum(edges_y[1:], 0.0), 0, None)
    expected = fresnel_trig(theta, IOR) * math.cos(theta) * np.outer(fy, fx) / 0.1**2
    assert result.irradiance == pytest.approx(expected, abs=1e-9)


def test_energy_is_conserved_on_a_wavy_surface():
    result = reference_map(
        *wavy(24), (0, 0, 1, 1), (0.1, 0.0, 0.9, 0.8), (40, 40),
        depth=1.5, sun=(0.2, -0.1, -1.0), absorption=0.1,
    )  # fmt: skip
    pixel_area = 0.02**2
    assert 0 < result.flux_lost < result.flux_in
    total = result.irradiance.sum() * pixel_area + result.flux_lost
    assert total == pytest.approx(result.flux_in, rel=1e-9)
    assert result.irradiance.min() >= 0


def test_cell_split_uses_the_stated_diagonal():
    # Only the south-east vertex refracts sideways, so only the triangle
    # (i+1,j),(i+1,j+1),(i,j+1) moves; the north-west half keeps irradiance 1.
    heights, grad_x, grad_y = flat(1)
    grad_x = grad_x.copy()
    grad_x[1, 1] = 1.0
    result = reference_map(
        heights, grad_x, grad_y, (0, 0, 1, 1), (0, 0, 1, 1), (2, 2), depth=2.0, fresnel=False
    )
    assert result.irradiance[0, 0] == pytest.approx(1.0, abs=1e-12)
    assert result.irradiance[1, 1] < 0.9  # the moved triangle is spread thinner


def test_single_triangle_known_overlaps():
    tri = np.array([[[0.0, 0.0], [2.0, 0.0], [0.0, 2.0]]])
    irradiance, lost = deposit_triangles(tri, np.array([2.0]), (0, 0, 2, 2), (2, 2))
    # Row 0 is north (y in [1, 2]); the triangle is x + y <= 2.
    assert irradiance == pytest.approx(np.array([[0.5, 0.0], [1.0, 0.5]]), abs=1e-15)
    assert lost == 0


def test_general_triangle_matches_supersampling():
    tri = np.array([[0.3, 0.25], [3.6, 1.1], [1.2, 3.7]])
    irradiance, _ = deposit_triangles(tri[None], np.array([1.0]), (0, 0, 4, 4), (4, 4))
    samples = (np.arange(1600) + 0.5) / 400
    xx, yy = np.meshgrid(samples, samples[::-1])
    e = np.roll(tri, -1, axis=0) - tri
    inside = np.all(
        [e[k, 0] * (yy - tri[k, 1]) - e[k, 1] * (xx - tri[k, 0]) >= 0 for k in range(3)], axis=0
    )
    (ax, ay), (bx, by) = tri[1] - tri[0], tri[2] - tri[0]
    area = 0.5 * abs(ax * by - ay * bx)
    expected = inside.reshape(4, 400, 4, 400).mean(axis=(1, 3)) / area
    assert irradiance == pytest.approx(expected, abs=3e-3)
    assert irradiance.sum() == pytest.approx(1.0, abs=1e-12)


def test_folded_triangle_counts_by_absolute_area():
    ccw = np.array([[[0.2, 0.1], [1.7, 0.4], [0.6, 1.9]]])
    cw = ccw[:, ::-1]
    a, _ = deposit_triangles(ccw, np.array([1.0]), (0, 0, 2, 2), (2, 2))
    b, _ = deposit_triangles(cw, np.array([1.0]), (0, 0, 2, 2), (2, 2))
    assert b == pytest.approx(a, abs=1e-15)
    assert b.sum() == pytest.approx(1.0, abs=1e-12)


def test_triangle_partly_outside_loses_that_part():
    tri = np.array([[[-1.0, 0.0], [1.0, 0.0], [-1.0, 2.0]]])  # area 2, half at x < 0
    irradiance, lost = deposit_triangles(tri, np.array([1.0]), (0, 0, 2, 2), (2, 2))
    assert lost == pytest.approx(0.75, abs=1e-12)
    assert irradiance.sum() == pytest.approx(0.25, abs=1e-12)


def test_degenerate_triangle_deposits_at_centroid():
    line = np.array([[[0.2, 0.2], [0.8, 0.8], [1.4, 1.4]], [[3.0, 3.0], [3.1, 3.1], [3.2, 3.2]]])
    irradiance, lost = deposit_triangles(line, np.array([0.7, 0.4]), (0, 0, 2, 2), (2, 2))
    # Centroid (0.8, 0.8): west column, south row; the second lies off the map.
    assert irradiance == pytest.approx(np.array([[0.0, 0.0], [0.7, 0.0]]), abs=1e-15)
    assert lost == pytest.approx(0.4)


@pytest.mark.slow
def test_convex_bump_focuses_at_the_paraxial_focal_length():
    n, a, radius, centre = 64, 0.5, 0.25, (0.4, 0.6)
    x = np.linspace(0.0, 1.0, n + 1)
    xx, yy = np.meshgrid(x, x[::-1])
    dx, dy = xx - centre[0], yy - centre[1]
    bump = dx**2 + dy**2 < radius**2
    # A convex-upward paraboloid cap h = a (R^2 - r^2): a lens of radius 1/(2a).
    h = np.where(bump, a * (radius**2 - dx**2 - dy**2), 0.0)
    gx, gy = np.where(bump, -2 * a * dx, 0.0), np.where(bump, -2 * a * dy, 0.0)
    focal = IOR / (2 * a * (IOR - 1))  # single refracting surface, below its apex
    ratios = np.array([0.8, 0.9, 0.95, 1.0, 1.05, 1.1, 1.2])
    peaks = []
    for ratio in ratios:
        apex_depth = ratio * focal - a * radius**2
        result = reference_map(h, gx, gy, (0, 0, 1, 1), (0, 0, 1, 1), (64, 64), depth=apex_depth)
        row, col = np.unravel_index(result.irradiance.argmax(), (64, 64))
        assert abs(row + 0.5 - (1 - centre[1]) * 64) <= 1.0
        assert abs(col + 0.5 - centre[0] * 64) <= 1.0
        peaks.append(result.irradiance.max())
    assert abs(ratios[int(np.argmax(peaks))] - 1.0) <= 0.05
    assert max(peaks) > 100 * T_NORMAL


def test_rejects_a_surface_below_the_floor():
    h = np.full((3, 3), -2.0)
    with pytest.raises(ValueError, match="below the floor"):
        reference_map(h, h * 0, h * 0, (0, 0, 1, 1), (0, 0, 1, 1), (4, 4), depth=1.0)
