"""The ocean's levels of detail (:mod:`caustics.scenes.ocean`): the grid steps a tile
may be drawn with, and the height error (m) of each against the full grid."""

from __future__ import annotations

import numpy as np


def lod_steps(tile_res: int) -> list[int]:
    """The grid steps, in the bake's vertices, a tile of ``tile_res`` N may be drawn
    with: 1, 2, 4 ... while they divide N (N = 128: 1 to 128, the last 2 triangles)."""
    steps = [1]
    while tile_res % (2 * steps[-1]) == 0:
        steps.append(2 * steps[-1])
    return steps


def level_errors(heights: np.ndarray, steps: list[int]) -> np.ndarray:
    """Each step's height error (m): the largest |difference|, over every vertex and
    variant, between the water ``heights`` (variants, N+1, N+1) and the same water
    drawn with the grid of every step-th vertex, whose cells split into two
    triangles as :func:`caustics.water.surface.grid_triangles` splits them
    (both surfaces are linear between the fine vertices, so the difference is
    largest at one of them).  float64 (len(steps),); 0 for step 1."""
    variants, n = heights.shape[0], heights.shape[1] - 1
    errors = np.zeros(len(steps))
    for k, step in enumerate(steps[1:], 1):
        m = n // step
        t = np.arange(step, dtype=np.float32) / step   # a fine vertex's place in its cell
        coarse = heights[:, ::step, ::step]             # (variants, m + 1, m + 1)
        h00, h10 = coarse[:, :-1, None, :-1, None], coarse[:, 1:, None, :-1, None]
        h01, h11 = coarse[:, :-1, None, 1:, None], coarse[:, 1:, None, 1:, None]
        v, u = t[:, None, None], t   # along i (rows) and j (columns) of a cell
        # The triangle (i, j), (i+1, j), (i, j+1) below the diagonal u + v = 1, and above
        # it the other, which differs from the first's plane by (u + v - 1) times this:
        bend = (h00 + h11 - h10 - h01) * np.maximum(u + v - 1.0, 0.0)
        inside = h00 + v * (h10 - h00) + u * (h01 - h00) + bend
        fine = heights[:, :n, :n].reshape(variants, m, step, m, step)
        # The last row and column lie on the south and east edges of the last cells,
        # where both triangles' surface is linear between the edge's two vertices.
        last = [(heights[:, n, :], coarse[:, m, :]), (heights[:, :, n], coarse[:, :, m])]
        edges = [np.abs(line[:, :n].reshape(variants, m, step) - (
            ends[:, :-1, None] + t * (ends[:, 1:, None] - ends[:, :-1, None]))).max()
            for line, ends in last]
        errors[k] = float(max(np.abs(fine - inside).max(), *edges))
    return errors
