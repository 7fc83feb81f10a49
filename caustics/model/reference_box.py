"""Independent CPU reference for the pool's walls: a numpy ray caster of the box.

It shares nothing with the GL wall pass (``glsl/transport/wall.geom``) but the optics
formulas: instead of moving triangles of light, it casts rays.  Each surface
triangle of the pool's vertex grid (the split of :mod:`caustics.model.reference`) is
cut into ``m`` x ``m`` equal sub-triangles and one ray starts at each one's
centroid, where the height and gradients are interpolated linearly.  The ray is
refracted there (Snell, Fresnel transmittance of its own normal) and followed
to the first face of the pool's box it meets, floor or wall; it carries the
triangle's sun-facing area / m^2 times its transmittance times exp(-absorption
x its own path) and is added to the pixel it hits.  Walls use the layout of
:mod:`caustics.transport.walls` (row 0 at the still water line, columns left to right as
seen from inside), so results compare pixel for pixel once both are averaged
over small blocks (a ray lands in one pixel; the GL pass spreads its light).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from caustics.core.shared import WALLS
from caustics.light.optics import fresnel_transmittance, refract
from caustics.light.optics import normals as surface_normals
from caustics.model.reference import projected_area, triangles, unit_sun


def _sub_centroids(m: int) -> np.ndarray:
    """Barycentric weights (m*m, 3) of the centroids of the m x m equal sub-triangles."""
    points = []
    for i in range(m):
        for j in range(m - i):
            # The upright sub-triangle with corner (i, j), then the inverted one beside it.
            points.append(((i + 1 / 3) / m, (j + 1 / 3) / m))
            if i + j < m - 1:
                points.append(((i + 2 / 3) / m, (j + 2 / 3) / m))
    ab = np.array(points)
    return np.column_stack([1 - ab.sum(1), ab])


def cast_walls(heights: np.ndarray, grad_x: np.ndarray, grad_y: np.ndarray,
               size: tuple[float, float], pixel_size: float, *, depth: float,
               ior: float = 1.333, sun: Sequence[float] = (0.0, 0.0, -1.0),
               absorption: float = 0.0, fresnel: bool = True, m: int = 8
               ) -> dict[str, np.ndarray]:
    """Irradiance (float64) on each wall and on the floor ("floor", row 0 north) of
    a pool of ``size`` = (width, height) metres whose whole surface is the vertex
    grid ``heights`` (rows+1, cols+1, metres, row 0 north) with its world
    gradients, cast with m^2 rays per surface triangle; ``absorption`` in 1/m."""
    sun_dir = unit_sun(sun)
    width, length = size
    rows, cols = np.shape(heights)[0] - 1, np.shape(heights)[1] - 1
    x, y = np.meshgrid(np.linspace(0.0, width, cols + 1), np.linspace(length, 0.0, rows + 1))
    verts = np.dstack([x, y, heights, grad_x, grad_y]).reshape(-1, 5).astype(np.float64)
    tris = triangles(rows, cols)
    flux = projected_area(verts[:, :3][tris], sun_dir)
    weights = _sub_centroids(m)
    samples = np.einsum("sk,tkc->tsc", weights, verts[tris]).reshape(-1, 5)
    share = np.repeat(flux / len(weights), len(weights))
    normal = surface_normals(samples[:, 3], samples[:, 4])
    ray = refract(np.broadcast_to(sun_dir, normal.shape), normal, ior)
    carried = share * (fresnel_transmittance(-normal @ sun_dir, ior) if fresnel else 1.0)
    return _deposit(samples[:, :3], ray, carried, size, pixel_size, depth, absorption)


def _deposit(start: np.ndarray, ray: np.ndarray, flux: np.ndarray, size: tuple[float, float],
             p: float, depth: float, absorption: float) -> dict[str, np.ndarray]:
    """Follow each ray to the first face of the box and add its flux there."""
    width, length = size
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.stack([(-depth - start[:, 2]) / ray[:, 2],                      # floor
                      np.where(ray[:, 1] > 0, (length - start[:, 1]) / ray[:, 1], np.inf),
                      np.where(ray[:, 0] > 0, (width - start[:, 0]) / ray[:, 0], np.inf),
                      np.where(ray[:, 1] < 0, -start[:, 1] / ray[:, 1], np.inf),
                      np.where(ray[:, 0] < 0, -start[:, 0] / ray[:, 0], np.inf)], 1)
    face = np.argmin(t, 1)
    path = t[np.arange(len(t)), face]
    hit = start + path[:, None] * ray
    flux = flux * np.exp(-absorption * path)
    wall_rows = max(1, int(np.ceil(depth / p - 1e-6)))
    v = np.clip((-hit[:, 2] / p).astype(int), 0, wall_rows - 1)
    along = {"north": hit[:, 0], "east": length - hit[:, 1], "south": width - hit[:, 0],
             "west": hit[:, 1]}
    out = {}
    for k, name in enumerate(WALLS, start=1):
        cols = round((width if name in ("north", "south") else length) / p)
        on = face == k
        u = np.clip((along[name][on] / p).astype(int), 0, cols - 1)
        out[name] = _binned(v[on], u, flux[on], (wall_rows, cols)) / p**2
    on = face == 0
    shape = (round(length / p), round(width / p))
    row = np.clip(((length - hit[on, 1]) / p).astype(int), 0, shape[0] - 1)
    col = np.clip((hit[on, 0] / p).astype(int), 0, shape[1] - 1)
    out["floor"] = _binned(row, col, flux[on], shape) / p**2
    return out


def _binned(rows: np.ndarray, cols: np.ndarray, flux: np.ndarray, shape: tuple[int, int]
            ) -> np.ndarray:
    return np.bincount(rows * shape[1] + cols, weights=flux,
                       minlength=shape[0] * shape[1]).reshape(shape)
