"""A bake's maps on a coarser pixel grid: ``tile_pixels`` pixels a tile instead of
the bake's ``map_res``, for a tile set within a memory budget.

Each new pixel is the mean irradiance of the old pixels under it (area weights,
so a map keeps its light: the sum of irradiance x pixel area is unchanged), and a
map's new rectangle is the smallest whole-pixel one that holds the old.  The
weights are exact rationals: old pixel edges fall at multiples of
``tile_pixels`` and new ones at multiples of ``map_res`` in units of
1 / (map_res x tile_pixels) of a tile.  :func:`magnify` is the way back a
renderer takes (bilinear, zeros beyond the map), for the export's predicted error.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Axis:
    """One axis of a map on the coarser grid: its first pixel (from its cell's
    north-west pixel, new pixels) and the (new, old) area weights."""

    offset: int
    weights: np.ndarray


def axis(offset: int, size: int, old_px: int, new_px: int) -> Axis:
    """The new grid along one axis of a map of ``size`` old pixels from ``offset``
    (old pixels from its cell's edge), ``old_px`` and ``new_px`` pixels a tile."""
    first = (offset * new_px) // old_px
    end = -((-(offset + size) * new_px) // old_px)
    # edges in units of 1 / (old_px new_px) of a tile
    old_lo = (offset + np.arange(size)) * new_px
    new_lo = (first + np.arange(end - first)) * old_px
    overlap = (np.minimum(new_lo[:, None] + old_px, old_lo[None, :] + new_px)
               - np.maximum(new_lo[:, None], old_lo[None, :])).clip(0)
    return Axis(first, overlap / old_px)


def shrink(image: np.ndarray, offset_px: tuple[int, int], old_px: int, new_px: int
           ) -> tuple[np.ndarray, tuple[int, int]]:
    """``image`` ((rows, cols), irradiance) at ``old_px`` pixels a tile with its
    top-left at ``offset_px`` (x, y) as mean irradiance at ``new_px`` pixels a tile,
    and its new offset."""
    rows, cols = image.shape
    ax, ay = axis(offset_px[0], cols, old_px, new_px), axis(offset_px[1], rows, old_px, new_px)
    return ay.weights @ np.asarray(image, np.float64) @ ax.weights.T, (ax.offset, ay.offset)


def shrunk_size(offset_px: tuple[int, int], pixels: tuple[int, int], old_px: int,
                new_px: int) -> tuple[tuple[int, int], tuple[int, int]]:
    """The new (offset, size) of a map of ``pixels`` (cols, rows) at ``offset_px``."""
    out = []
    for start, size in zip(offset_px, pixels, strict=True):
        first = (start * new_px) // old_px
        out.append((first, -((-(start + size) * new_px) // old_px) - first))
    return (out[0][0], out[1][0]), (out[0][1], out[1][1])


def _bilinear(offset: int, size: int, old_px: int, new_px: int, small: Axis) -> np.ndarray:
    """(old, new) weights of linear interpolation at the old pixels' centres from
    the new ones', zero beyond the new map (as a GPU reads the atlas's gutter)."""
    centre = (offset + np.arange(size) + 0.5) * (new_px / old_px) - small.offset - 0.5
    low = np.floor(centre).astype(np.int64)
    w = centre - low
    out = np.zeros((size, small.weights.shape[0]))
    for index, weight in ((low, 1 - w), (low + 1, w)):
        inside = (index >= 0) & (index < out.shape[1])
        out[np.nonzero(inside)[0], index[inside]] += weight[inside]
    return out


def magnify(small: np.ndarray, offset_px: tuple[int, int], pixels: tuple[int, int],
            old_px: int, new_px: int) -> np.ndarray:
    """A map made by :func:`shrink` (``small``) back on its old grid of ``pixels``
    (cols, rows) at ``offset_px``, by bilinear interpolation."""
    ax = axis(offset_px[0], pixels[0], old_px, new_px)
    ay = axis(offset_px[1], pixels[1], old_px, new_px)
    wx = _bilinear(offset_px[0], pixels[0], old_px, new_px, ax)
    wy = _bilinear(offset_px[1], pixels[1], old_px, new_px, ay)
    return wy @ np.asarray(small, np.float64) @ wx.T
