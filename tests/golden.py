"""Golden images: stored references in assets/golden and the comparison that checks them.

Regenerate (only after a deliberate change of the model, and say why in the
commit):  .venv/bin/python -m tests.golden [SCHEME ...]   (default: star)
"""

from __future__ import annotations

import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from caustics.bake.run import bake
from caustics.formats.bake import read_map
from caustics.gl.context import create_context
from caustics.io import exr
from caustics.io.png import write_png
from caustics.io.tone import to_png_array, tonemap
from caustics.model.params import BakeParams
from caustics.water.surface import SurfaceParams
from caustics.water.waves import WaterParams

GOLDEN = Path(__file__).resolve().parents[1] / "assets" / "golden"
# A small bake: every stage (noise, kernel, refraction, coverage) shapes its maps.
SMALL_BAKE = BakeParams(
    surface=SurfaceParams(tile_res=24, kernel_half_width=6, frames=7, seed=11, depth=1.0,
                          water=WaterParams(amplitude=0.004, min_wavelength=0.1,
                                            max_wavelength=0.45, loop_seconds=1.0)),
    map_res=32)
# The same bake with the paper's one shared corner block: its golden maps date from
# before tile variants existed, so they show that scheme is unchanged.
SMALL_SHARED = replace(SMALL_BAKE, surface=replace(SMALL_BAKE.surface, corners="shared"))
# (scheme, variant, frame): Ammann tile 5 and the periodic tile in both schemes.
GOLDEN_MAPS = (("shared", 5, 1), ("shared", 16, 4), ("star", 20, 1), ("star", 72, 4))
GOLDEN_BAKES = {"shared": SMALL_SHARED, "star": SMALL_BAKE}


def golden_path(scheme: str, variant: int, frame: int) -> Path:
    if scheme == "shared":
        return GOLDEN / f"bake_small_t{variant:02d}.{frame:04d}.exr"
    return GOLDEN / f"bake_{scheme}_v{variant:03d}.{frame:04d}.exr"


def compare(actual: np.ndarray, golden: Path, rel_l1: float, rel_max: float) -> None:
    """Assert ``actual`` matches the stored image; on failure write actual, expected
    and diff images (EXR and PNG) and name them in the assertion message."""
    planes, _ = exr.read_exr(golden)
    expected = planes["Y"]
    scale = float(np.abs(expected).max())
    l1 = float(np.abs(actual - expected).sum() / np.abs(expected).sum()) \
        if actual.shape == expected.shape else np.inf
    worst = float(np.abs(actual - expected).max() / scale) if np.isfinite(l1) else np.inf
    if l1 <= rel_l1 and worst <= rel_max:
        return
    folder = Path(tempfile.mkdtemp(prefix="caustics-golden-"))
    paths = []
    for name, image in (("actual", actual), ("expected", expected),
                        ("diff", np.abs(actual - expected) if np.isfinite(l1) else actual)):
        paths.append(exr.write_exr(folder / f"{name}.exr", {"Y": image}))
        paths.append(write_png(folder / f"{name}.png", to_png_array(tonemap(image)),
                                   colour="srgb"))
    raise AssertionError(f"{golden.name}: relative L1 {l1:.3g} (limit {rel_l1}), max "
                         f"{worst:.3g} of peak (limit {rel_max}); images: "
                         + ", ".join(map(str, paths)))


def regenerate(schemes: tuple[str, ...] = ("star",)) -> None:
    """Bake the small bakes of ``schemes`` and store their golden maps."""
    for scheme in schemes:
        with tempfile.TemporaryDirectory() as tmp:
            manifest = bake(create_context(), GOLDEN_BAKES[scheme], Path(tmp))
            for key in (k for k in GOLDEN_MAPS if k[0] == scheme):
                record = next(r for r in manifest.maps if (r.variant, r.frame) == key[1:])
                exr.write_exr(golden_path(*key), {"Y": read_map(Path(tmp), record, ("Y",))})
                print(golden_path(*key))


if __name__ == "__main__":
    regenerate(tuple(sys.argv[1:]) or ("star",))
