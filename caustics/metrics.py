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
