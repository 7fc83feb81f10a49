"""Independent CPU reference of the caustic bake (numpy only; tests and benchmarks).

It evaluates the same piecewise-linear model as the GL bake but shares no code
with it beyond plain geometry inputs, so agreement between the two is evidence
that both are right.

Model, for one frame of one surface tile
----------------------------------------
* Vertices: sample (i, j) of the (n+1) x (n+1) grid sits at
  x = x0 + j*(x1-x0)/n, y = y1 - i*(y1-y0)/n, z = heights[i, j] (metres), with
  upward normal normalize(-grad_x, -grad_y, 1).
* Each vertex refracts the sun direction (unit vector of the light's travel) by
  Snell's law from air (index 1) into water (index ``ior``) and follows the
  refracted ray to the floor plane z = -depth.  Its weight is the unpolarised
  Fresnel transmittance T = 1 - (Rs + Rp)/2 (1 when ``fresnel`` is off) times
  the Beer-Lambert attenuation exp(-absorption * in-water path length).
  A vertex facing away from the sun gets T = 0, the grazing limit.
* Grid cell (i, j) splits into the triangles (i,j),(i+1,j),(i,j+1) and
  (i+1,j),(i+1,j+1),(i,j+1); both are counter-clockwise seen from above.
* A triangle's flux is the area of its 3-D surface triangle projected onto the
  plane perpendicular to the sun (zero for triangles facing away from the sun;
  shadowing by other parts of the surface is ignored) times the mean weight of
  its three vertices.  Flux is in units of sun irradiance x m^2.
* That flux is spread uniformly over the floor triangle of the three floor
  points (folded triangles by absolute area): a pixel receives
  flux * area(floor triangle intersect pixel) / area(floor triangle), found by
  exact polygon clipping.  A floor triangle with area below 1e-12 pixel areas
  puts all its flux in the pixel holding its centroid.  Flux falling outside the
  map is lost and reported.  The map stores irradiance = flux / pixel area, in
  units of the sun's perpendicular irradiance.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from caustics.light.optics import fresnel_transmittance, refract
from caustics.light.optics import normals as surface_normals
from caustics.water.surface import vertex_xy

DEGENERATE_AREA = 1e-12  # in pixel areas
_MAX_PAIRS = 1 << 20  # (triangle, pixel) pairs clipped per batch, bounds memory


@dataclass(frozen=True)
class ReferenceResult:
    """A reference caustic map and its flux budget (flux in sun irradiance x m^2)."""

    irradiance: np.ndarray  # (rows, cols) float64, row 0 = north
    flux_in: float  # total flux of all surface triangles
    flux_lost: float  # part of flux_in that fell outside the map


def reference_map(
    heights: np.ndarray,
    grad_x: np.ndarray,
    grad_y: np.ndarray,
    rect: Sequence[float],
    map_rect: Sequence[float],
    map_shape: tuple[int, int],
    *,
    depth: float,
    ior: float = 1.333,
    sun: Sequence[float] = (0.0, 0.0, -1.0),
    fresnel: bool = True,
    absorption: float = 0.0,
) -> ReferenceResult:
    """Bake the floor irradiance map of one surface tile frame (see the module docstring).

    ``heights``, ``grad_x``, ``grad_y``: (n+1, n+1) vertex samples (metres,
    dimensionless) over ``rect`` = (x0, y0, x1, y1) metres.  ``map_rect`` and
    ``map_shape`` = (rows, cols) give the floor map (square pixels).  ``depth``:
    floor at z = -depth (m); ``sun``: direction of travel, pointing down;
    ``absorption``: 1/m.
    """
    sun_dir = unit_sun(sun)
    heights, grad_x, grad_y = (np.asarray(a, dtype=np.float64) for a in (heights, grad_x, grad_y))
    _check_inputs(heights, grad_x, grad_y, depth, ior)
    points = np.dstack([vertex_xy(rect, heights.shape[0] - 1), heights])
    normals = surface_normals(grad_x, grad_y)
    floor_xy, weight = _trace_vertices(points, normals, sun_dir, ior, depth, fresnel, absorption)
    tris = triangles(heights.shape[0] - 1)
    flux = projected_area(points.reshape(-1, 3)[tris], sun_dir) * weight.ravel()[tris].mean(1)
    irradiance, lost = deposit_triangles(floor_xy.reshape(-1, 2)[tris], flux, map_rect, map_shape)
    return ReferenceResult(irradiance, float(flux.sum()), lost)


def unit_sun(sun: Sequence[float]) -> np.ndarray:
    """The sun's travel direction as a unit vector; ValueError unless it points down."""
    s = np.asarray(sun, dtype=np.float64)
    s = s / np.linalg.norm(s)
    if not s[2] < 0:
        raise ValueError(f"sun direction {tuple(sun)} must point downwards (negative z)")
    return s


def _check_inputs(
    heights: np.ndarray, grad_x: np.ndarray, grad_y: np.ndarray, depth: float, ior: float
) -> None:
    shape = np.shape(heights)
    if len(shape) != 2 or shape[0] != shape[1] or shape[0] < 2:
        raise ValueError(f"heights must be an (n+1, n+1) grid with n >= 1, got {shape}")
    if np.shape(grad_x) != shape or np.shape(grad_y) != shape:
        raise ValueError("grad_x and grad_y must have the shape of heights")
    if not depth > 0 or not ior >= 1:
        raise ValueError(f"need depth > 0 and ior >= 1, got depth={depth}, ior={ior}")
    if np.min(heights) <= -depth:
        raise ValueError("the water surface dips below the floor: increase depth")


def _trace_vertices(
    points: np.ndarray,
    normals: np.ndarray,
    sun: np.ndarray,
    ior: float,
    depth: float,
    fresnel: bool,
    absorption: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Floor points (..., 2) and weights T * attenuation (...) of the vertices."""
    t = refract(np.broadcast_to(sun, normals.shape), normals, ior)
    path = (points[..., 2] + depth) / -t[..., 2]  # metres travelled in water
    floor_xy = points[..., :2] + path[..., None] * t[..., :2]
    transmit = fresnel_transmittance(-normals @ sun, ior) if fresnel else 1.0
    return floor_xy, transmit * np.exp(-absorption * path)


def triangles(n: int, cols: int | None = None) -> np.ndarray:
    """Vertex indices (2 n cols, 3) of the triangles of an n x cols cell grid
    (cols = n by default), in the split stated above."""
    cols = n if cols is None else cols
    idx = np.arange((n + 1) * (cols + 1)).reshape(n + 1, cols + 1)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[:-1, 1:], idx[1:, 1:]
    first = np.stack([a, b, c], axis=-1).reshape(-1, 3)
    second = np.stack([b, d, c], axis=-1).reshape(-1, 3)
    return np.concatenate([first, second])


def projected_area(tri_points: np.ndarray, sun: np.ndarray) -> np.ndarray:
    """Area (m^2) of each 3-D triangle (T, 3, 3) seen along the sun, 0 if facing away."""
    e1 = tri_points[:, 1] - tri_points[:, 0]
    e2 = tri_points[:, 2] - tri_points[:, 0]
    facing = -0.5 * (np.cross(e1, e2) @ sun)
    return np.maximum(facing, 0.0)


def deposit_triangles(
    floor_xy: np.ndarray,
    flux: np.ndarray,
    map_rect: Sequence[float],
    map_shape: tuple[int, int],
) -> tuple[np.ndarray, float]:
    """Spread each floor triangle's flux uniformly over it; return (irradiance, lost flux).

    ``floor_xy``: (T, 3, 2) triangle corners (metres, world x/y); ``flux``: (T,).
    Irradiance (rows, cols) is flux per m^2; lost is the flux outside the map,
    found by clipping each triangle to the map rectangle (independently of the
    per-pixel clipping, so the two can be checked against each other).
    """
    rows, cols = map_shape
    pixel = _pixel_size(map_rect, map_shape)
    mx0, _, _, my1 = map(float, map_rect)
    # Pixel units: u east from the west edge, v south from the north edge, so
    # pixel (i, j) is the unit square [j, j+1] x [i, i+1].
    uv = np.stack([(floor_xy[..., 0] - mx0) / pixel, (my1 - floor_xy[..., 1]) / pixel], axis=-1)
    area = np.abs(_signed_area(uv))
    flux = np.asarray(flux, dtype=np.float64)
    degenerate = area < DEGENERATE_AREA
    deposited = np.zeros(rows * cols)
    lost = _deposit_centroids(uv[degenerate], flux[degenerate], deposited, map_shape)
    uv, flux, area = uv[~degenerate], flux[~degenerate], area[~degenerate]
    inside = _clipped_area(uv, np.zeros(2), np.array([cols, rows], dtype=np.float64))
    lost += float(np.sum(flux * (1.0 - inside / area)))
    _deposit_coverage(uv, flux / area, deposited, map_shape)
    return deposited.reshape(rows, cols) / pixel**2, lost


def _pixel_size(map_rect: Sequence[float], map_shape: tuple[int, int]) -> float:
    mx0, my0, mx1, my1 = map(float, map_rect)
    rows, cols = map_shape
    px, py = (mx1 - mx0) / cols, (my1 - my0) / rows
    if not px > 0 or abs(px - py) > 1e-9 * px:
        raise ValueError(f"map {map_rect} with shape {map_shape} does not have square pixels")
    return px


def _signed_area(tri: np.ndarray) -> np.ndarray:
    e1 = tri[:, 1] - tri[:, 0]
    e2 = tri[:, 2] - tri[:, 0]
    return 0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])


def _deposit_centroids(
    uv: np.ndarray, flux: np.ndarray, deposited: np.ndarray, map_shape: tuple[int, int]
) -> float:
    """Add each degenerate triangle's flux to its centroid pixel; return the flux lost."""
    rows, cols = map_shape
    centre = np.floor(uv.mean(axis=1)).astype(np.int64)
    j, i = centre[:, 0], centre[:, 1]
    hit = (j >= 0) & (j < cols) & (i >= 0) & (i < rows)
    deposited += np.bincount(i[hit] * cols + j[hit], flux[hit], minlength=rows * cols)
    return float(flux[~hit].sum())


def _deposit_coverage(
    uv: np.ndarray, density: np.ndarray, deposited: np.ndarray, map_shape: tuple[int, int]
) -> None:
    """Add density * area(triangle intersect pixel) for every pixel in each bounding box."""
    rows, cols = map_shape
    lo = np.floor(uv.min(axis=1)).astype(np.int64)
    hi = np.floor(uv.max(axis=1)).astype(np.int64)
    lo = np.maximum(lo, 0)
    hi = np.minimum(hi, [cols - 1, rows - 1])
    extent = np.maximum(hi - lo + 1, 0)  # (T, 2): pixel columns, rows in the box
    pairs = extent[:, 0] * extent[:, 1]
    for batch in _batches(pairs):
        tri, j, i = _pixel_pairs(batch, lo[batch], extent[batch, 0], pairs[batch])
        corner = np.stack([j, i], axis=-1).astype(np.float64)
        # Clip in coordinates local to each pixel so round-off stays small.
        overlap = _clipped_area(uv[tri] - corner[:, None, :], np.zeros(2), np.ones(2))
        deposited += np.bincount(i * cols + j, density[tri] * overlap, minlength=rows * cols)


def _batches(pairs: np.ndarray) -> list[np.ndarray]:
    """Split triangle indices into runs of about _MAX_PAIRS (triangle, pixel) pairs."""
    ends = np.cumsum(pairs)
    cuts = np.searchsorted(ends, np.arange(_MAX_PAIRS, ends[-1] if ends.size else 0, _MAX_PAIRS))
    return [b for b in np.split(np.arange(pairs.size), np.unique(cuts)) if b.size]


def _pixel_pairs(
    tris: np.ndarray, lo: np.ndarray, width: np.ndarray, pairs: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(triangle, col, row) for every pixel of every triangle's bounding box."""
    tri = np.repeat(tris, pairs)
    start = np.repeat(np.cumsum(pairs) - pairs, pairs)
    local = np.arange(tri.size) - start
    w = np.repeat(width, pairs)
    j = np.repeat(lo[:, 0], pairs) + local % w
    i = np.repeat(lo[:, 1], pairs) + local // w
    return tri, j, i


def _clipped_area(tri: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Area of each triangle (P, 3, 2) inside the box [lo, hi] (Sutherland-Hodgman)."""
    poly = tri
    count = np.full(tri.shape[0], 3)
    for axis in (0, 1):
        poly, count = _clip_half_plane(poly, count, poly[..., axis] - lo[axis])
        poly, count = _clip_half_plane(poly, count, hi[axis] - poly[..., axis])
    return _polygon_area(poly, count)


def _clip_half_plane(
    poly: np.ndarray, count: np.ndarray, dist: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Clip polygons (P, M, 2) with ``count`` live vertices to the side where dist >= 0."""
    m = poly.shape[1]
    k = np.arange(m)[None, :]
    live = k < count[:, None]
    prev_idx = np.where(k == 0, np.maximum(count[:, None] - 1, 0), k - 1)
    prev = np.take_along_axis(poly, prev_idx[..., None], axis=1)
    d_prev = np.take_along_axis(dist, prev_idx, axis=1)
    inside, inside_prev = dist >= 0, d_prev >= 0
    crossing = live & (inside != inside_prev)
    keep = live & inside
    # Where the edge prev -> current crosses the line; only used on crossing edges.
    denom = np.where(crossing, d_prev - dist, 1.0)
    cut = prev + (d_prev / denom)[..., None] * (poly - prev)
    # Each edge emits its crossing point (if any), then its end vertex (if inside).
    emitted = crossing.astype(np.int64) + keep
    offset = np.cumsum(emitted, axis=1) - emitted
    new_count = emitted.sum(axis=1)
    out = np.zeros((poly.shape[0], max(int(new_count.max(initial=0)), 1), 2))
    p, e = np.nonzero(crossing)
    out[p, offset[p, e]] = cut[p, e]
    p, e = np.nonzero(keep)
    out[p, offset[p, e] + crossing[p, e]] = poly[p, e]
    return out, new_count


def _polygon_area(poly: np.ndarray, count: np.ndarray) -> np.ndarray:
    """Absolute shoelace area of polygons (P, M, 2) with ``count`` live vertices."""
    k = np.arange(poly.shape[1])[None, :]
    nxt = np.where(k + 1 < count[:, None], k + 1, 0)
    following = np.take_along_axis(poly, nxt[..., None], axis=1)
    cross = poly[..., 0] * following[..., 1] - following[..., 0] * poly[..., 1]
    return 0.5 * np.abs(np.sum(np.where(k < count[:, None], cross, 0.0), axis=1))


def overlap_add(cells: np.ndarray, maps: Mapping[int, np.ndarray],
                offsets: Mapping[int, tuple[int, int]], tile_px: int, pad: int) -> np.ndarray:
    """Stam's sum, in numpy: each cell's map (``maps[variant]``) added at its place,
    ``offsets[variant]`` = (col, row) of its top-left pixel minus its cell's, onto
    a floor of ``cells`` (variant ids, H x W) widened by ``pad`` pixels each side
    (at least the maps' reach).
    float64 (rows, cols[, C]); the floor itself is ``[pad:-pad, pad:-pad]``."""
    rows, cols = cells.shape
    first = maps[int(cells.flat[0])]
    canvas = np.zeros((rows * tile_px + 2 * pad, cols * tile_px + 2 * pad) + first.shape[2:])
    for (r, c), v in np.ndenumerate(cells):
        image, (ox, oy) = maps[int(v)], offsets[int(v)]
        y, x = pad + r * tile_px + oy, pad + c * tile_px + ox
        canvas[y: y + image.shape[0], x: x + image.shape[1]] += image
    return canvas
