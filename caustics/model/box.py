"""The pool's box, GL-free: its four side walls as lines of the floor's pixel grid
(:class:`Wall`, :func:`pool_walls`), where each lies in the world, and how many
pixel rows a wall has (:func:`wall_rows`).  The walls' light is
:mod:`caustics.transport.walls`'; a pool's manifest records these places
(:mod:`caustics.formats.pool`) and the CPU reference bins onto the same rows.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Wall:
    """One side wall of a pool of ``floor_px`` (columns, rows) floor pixels.

    ``along`` and ``inward`` take a floor pixel position (col, row) to the wall
    frame: ``a`` = along . p + origin[0] pixels from the wall's left end,
    ``d`` = inward . p + origin[1] pixels from the wall into the pool.
    """

    name: str
    along: tuple[int, int]
    inward: tuple[int, int]
    origin: tuple[int, int]
    length_px: int

    def world(self, pixel_size: float, floor_px: tuple[int, int], depth: float) -> dict:
        """Where the wall is (metres, z up): its left and right ends at the water
        line, the unit vectors of its columns (u) and rows (v), its inward normal."""
        _, rows = floor_px

        def xy(col: float, row: float) -> list[float]:
            return [col * pixel_size, (rows - row) * pixel_size]

        # The pixel (col, row) at a = 0 and at a = length on the wall's line d = 0.
        ends = []
        for a in (0, self.length_px):
            col, row = np.linalg.solve(np.array([self.along, self.inward], dtype=float),
                                       np.array([a - self.origin[0], -self.origin[1]]))
            ends.append(xy(col, row) + [0.0])
        u = [self.along[0], -self.along[1], 0]
        normal = [self.inward[0], -self.inward[1], 0]
        return {"left": ends[0], "right": ends[1], "u": u, "v": [0, 0, -1], "normal": normal,
                "z": [-depth, 0.0], "length_m": self.length_px * pixel_size}


def pool_walls(floor_px: tuple[int, int]) -> tuple[Wall, ...]:
    """The four walls of a floor of (columns, rows) pixels, in
    :data:`caustics.core.shared.WALLS` order."""
    cols, rows = floor_px
    return (Wall("north", (1, 0), (0, 1), (0, 0), cols),
            Wall("east", (0, 1), (-1, 0), (0, cols), rows),
            Wall("south", (-1, 0), (0, -1), (cols, rows), cols),
            Wall("west", (0, -1), (1, 0), (rows, 0), rows))


def wall_rows(depth: float, pixel_size: float) -> int:
    """Pixel rows of a wall from the water line to the floor (the last may be partial)."""
    return max(1, math.ceil(depth / pixel_size - 1e-6))
