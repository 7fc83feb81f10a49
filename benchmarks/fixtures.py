"""What the benchmarks and the tests both make: a small bake's parameters, a looping
test picture sequence, and an export folder's bytes by kind of file.  Benchmarks stand
alone (they import no test); tests import these from here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from caustics.model.params import BakeParams
from caustics.water.surface import SurfaceParams
from caustics.water.waves import WaterParams

TILE_PX = 32     # map_res: floor pixels per tile
TILE_RES = 16    # surface lattice steps per tile
FRAMES = 32


def small_params(rgb: bool = False, frames: int = FRAMES) -> BakeParams:
    """A bake small enough for CPU GL, with real caustics (contrast ~0.7, folds),
    frames close enough in time (1/16 s) that consecutive ones are alike, and
    enough of them that border statistics average over many noise samples."""
    water = WaterParams(amplitude=0.008, loop_seconds=frames / 16, min_wavelength=0.15,
                        max_wavelength=0.6)
    surface = SurfaceParams(tile_size=1.0, tile_res=TILE_RES, kernel_half_width=4,
                            frames=frames, depth=0.75, water=water)
    return BakeParams(surface=surface, map_res=TILE_PX, rgb=rgb)


LOOP_FRAMES, LOOP_WIDTH, LOOP_HEIGHT = 24, 64, 48


def loop_frames(n: int = LOOP_FRAMES, width: int = LOOP_WIDTH,
                height: int = LOOP_HEIGHT) -> np.ndarray:
    """A smooth coloured pattern drifting one period over ``n`` frames: frame n would be
    frame 0, so the sequence loops.  uint8 (n, height, width, 3)."""
    y, x = np.mgrid[0:height, 0:width] / np.array([height, width])[:, None, None]
    t = 2 * np.pi * np.arange(n)[:, None, None] / n
    rgb = [0.5 + 0.4 * np.sin(2 * np.pi * x + t) * np.cos(2 * np.pi * y),
           0.5 + 0.4 * np.cos(2 * np.pi * (x + y) - t),
           0.5 + 0.3 * np.sin(t + 2 * np.pi * y)]
    return np.rint(np.stack(rgb, -1) * 255).astype(np.uint8)


def folder_bytes(folder: Path, rest: str | None = None) -> dict[str, int]:
    """Bytes per kind of file of ``folder``: ``atlas.*.png`` for per-frame files
    (NAME.FFFF.EXT), the others by name, or all under ``rest`` when given."""
    sizes: dict[str, int] = {}
    for path in sorted(Path(folder).iterdir()):
        parts = path.name.split(".")
        kind = f"{parts[0]}.*.{parts[-1]}" if len(parts) == 3 else rest or path.name
        sizes[kind] = sizes.get(kind, 0) + path.stat().st_size
    return sizes
