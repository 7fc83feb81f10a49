"""Measures of how a floor looks: numbers a user reads to judge a pool (numpy only)."""

from __future__ import annotations

import numpy as np

REPETITION = ("mean over frames of max(r_x, r_y), where r_d is the autocorrelation of "
              "the floor (channel mean for RGB) minus its mean at a lag of one tile "
              "(map_res pixels) along d, divided by its zero-lag value (the variance); "
              "1 = repeats every tile, about 0 = no repetition")


def repetition(image: np.ndarray, lag: int) -> float | None:
    """How much a floor repeats at a lag of ``lag`` pixels (one tile): see REPETITION.

    Returns max(r_x, r_y) for one image, None if the floor is not longer than
    the lag along either axis, 0 for a uniform image.
    """
    values = image if image.ndim == 2 else image.mean(axis=-1)
    centred = values.astype(np.float64) - values.mean()
    variance = float(np.mean(centred**2))
    lags = []
    if centred.shape[1] > lag:
        lags.append(float(np.mean(centred[:, :-lag] * centred[:, lag:])))
    if centred.shape[0] > lag:
        lags.append(float(np.mean(centred[:-lag] * centred[lag:])))
    if not lags:
        return None
    return max(lags) / variance if variance > 0 else 0.0


CORNERS = ("mean over frames of the mean pairwise correlation (Pearson, channel mean for "
           "RGB) of square floor patches of 3/16 tile side centred on: every interior tile "
           "corner ('corners'), every interior edge midpoint ('edges'), and the same point "
           "inside every tile, 0.3 tile east and 0.6 tile south of its north-west corner "
           "('inside', the baseline); corners or edges far above the baseline show a "
           "lattice of repeated features")


def _patch_correlation(values: np.ndarray, centres: list[tuple[int, int]], half: int
                       ) -> float | None:
    """Mean pairwise correlation of the (2 half)^2 patches at ``centres`` (row, col)."""
    patches = np.array([values[r - half: r + half, c - half: c + half].ravel()
                        for r, c in centres], dtype=np.float64)
    if len(patches) < 2:
        return None
    patches -= patches.mean(axis=1, keepdims=True)
    norms = np.linalg.norm(patches, axis=1)
    patches = patches[norms > 0] / norms[norms > 0, None]
    if len(patches) < 2:
        return 0.0
    gram = patches @ patches.T
    count = len(patches)
    return float((gram.sum() - np.trace(gram)) / (count * (count - 1)))


def corner_figures(image: np.ndarray, tiles_shape: tuple[int, int], tile_px: int
                   ) -> dict[str, float | None]:
    """The three figures of CORNERS for one floor frame of ``tiles_shape`` (rows,
    cols) tiles of ``tile_px`` pixels; None where the floor has fewer than two."""
    values = image if image.ndim == 2 else image.mean(axis=-1)
    rows, cols = tiles_shape
    t, half = tile_px, max(2, round(3 * tile_px / 32))
    corners = [(i * t, j * t) for i in range(1, rows) for j in range(1, cols)]
    edges = ([(i * t + t // 2, j * t) for i in range(rows) for j in range(1, cols)]
             + [(i * t, j * t + t // 2) for i in range(1, rows) for j in range(cols)])
    inside = [(i * t + round(0.6 * t), j * t + round(0.3 * t))
              for i in range(rows) for j in range(cols)]
    return {name: _patch_correlation(values, centres, half)
            for name, centres in (("corners", corners), ("edges", edges),
                                  ("inside", inside))}
