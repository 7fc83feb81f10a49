"""Pictures for people: a contact sheet of baked maps (tone-mapped, labelled with tile
numbers), and numbers drawn on the cells of a tiling's picture."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw

from caustics.io.png import write_png
from caustics.io.tone import auto_exposure, to_png_array, tonemap

GAP = 4  # pixels between maps


def contact_sheet(maps: list[np.ndarray], labels: list[str], columns: int = 4) -> np.ndarray:
    """Lay maps (2-D mono or (h, w, 3) RGB irradiance) in a grid, one common exposure,
    each labelled in its top-left corner; returns an (H, W, 3) uint8 image."""
    h = max(m.shape[0] for m in maps)
    w = max(m.shape[1] for m in maps)
    rows = -(-len(maps) // columns)
    exposure = auto_exposure(np.concatenate([m.ravel() for m in maps]))
    sheet = np.full((rows * (h + GAP) + GAP, columns * (w + GAP) + GAP, 3), 32, np.uint8)
    for k, m in enumerate(maps):
        rgb = to_png_array(tonemap(m, exposure))
        if rgb.ndim == 2:
            rgb = np.repeat(rgb[..., None], 3, axis=-1)
        r, c = divmod(k, columns)
        y, x = GAP + r * (h + GAP), GAP + c * (w + GAP)
        sheet[y: y + m.shape[0], x: x + m.shape[1]] = rgb
    image = Image.fromarray(sheet)
    draw = ImageDraw.Draw(image)
    for k, label in enumerate(labels):
        r, c = divmod(k, columns)
        xy = (GAP + c * (w + GAP) + 3, GAP + r * (h + GAP) + 2)
        draw.text(xy, label, fill=(255, 200, 0), stroke_width=1, stroke_fill=(0, 0, 0))
    return np.asarray(image)


def write_contact_sheet(path: Path, maps: list[np.ndarray], labels: list[str]) -> Path:
    """Write :func:`contact_sheet` as an 8-bit PNG (atomically)."""
    return write_png(path, contact_sheet(maps, labels), colour="srgb")


def label_cells(image: np.ndarray, labels: np.ndarray, pixels_per_tile: int) -> np.ndarray:
    """``image`` (H*p, W*p, 3) uint8 with ``labels[row, col]`` written in each cell."""
    picture = Image.fromarray(image)
    draw = ImageDraw.Draw(picture)
    for (r, c), label in np.ndenumerate(labels):
        half = pixels_per_tile // 2
        xy = (c * pixels_per_tile + half, r * pixels_per_tile + half)
        draw.text(xy, str(label), fill=(255, 255, 255), anchor="mm", stroke_width=1,
                  stroke_fill=(0, 0, 0))
    return np.asarray(picture)
