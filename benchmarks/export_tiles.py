"""The tiles export's bytes, time and error: the float form against the default unorm16.

    .venv/bin/python -m benchmarks.export_tiles [--bake DIR] [--runs N]

Exports one bake (by default tests.test_pool's small bake, 73 variants x 4 frames,
made in a temporary folder; ``--bake out/bake`` for the default bake) twice in
each run, ``--encoding float`` (what every export wrote before unorm16) and the
default ``unorm16``, into a temporary folder, and prints side by side: the
bytes of each kind of file, the median export time of ``runs``, the bytes a GPU
holds for the caustic atlas (every frame as one layer, level 0), and the
unorm16 atlas's error against the float32 maps (the float export's EXRs):
relative L1 (sum |decoded - exact| / sum exact, over every frame) and the
largest error in 16-bit levels of its slot's scale.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from caustics import formats
from caustics.exports.tiles import export_tiles
from caustics.formats import tiles as tiles_format
from caustics.formats import unorm16
from caustics.formats.bake import load_bake
from caustics.formats.tiles import TILES

from .fixtures import folder_bytes, small_params
from .run import median_time

ENCODINGS = ("float", "unorm16")  # old, new


def atlas_error(encoded: Path, floats: Path) -> tuple[float, float]:
    """The unorm16 atlases' relative L1 against the float export's, and their largest
    error in levels of the slot's scale (1 level = scale / 65535)."""
    new, old = formats.read_typed(encoded, TILES), formats.read_typed(floats, TILES)
    error = total = levels = 0.0
    for entry, exact_entry in zip(new.frames, old.frames, strict=True):
        decoded = tiles_format.read_atlas(encoded, new, entry).astype(np.float64)
        exact = tiles_format.read_atlas(floats, old, exact_entry).astype(np.float64)
        error += np.abs(decoded - exact).sum()
        total += exact.sum()
        for v in new.variants:
            (x, y), (w, h) = v.slot_px, v.map_px
            if w and h:
                diff = np.abs(decoded[y:y + h, x:x + w] - exact[y:y + h, x:x + w]).max()
                levels = max(levels, diff / entry.scales[v.id] * unorm16.UNORM16)
    return error / total, levels


def main(argv: list[str] | None = None) -> int:
    """Measure and print the table."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks.export_tiles",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--bake", type=Path, default=None,
                        help="a bake folder (default: a small test bake)")
    parser.add_argument("--runs", type=int, default=1)
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        if args.bake is None:
            from caustics.bake.run import bake
            from caustics.gl.context import create_context

            bake(create_context(), small_params(frames=4), root / "bake")
        source = load_bake(args.bake or root / "bake")
        times, sizes = {}, {}
        for encoding in ENCODINGS:
            out = root / encoding
            times[encoding] = median_time(
                lambda out=out, encoding=encoding: export_tiles(source, out, encoding=encoding),
                args.runs)
            sizes[encoding] = folder_bytes(out, "table, library, examples, json")
        relative, levels = atlas_error(root / "unorm16", root / "float")
        manifest = formats.read_typed(root / "unorm16", TILES)
        width, height = manifest.atlas.size_px
        gpu = width * height * len(manifest.channels) * 2 * len(manifest.frames)
    old, new = ENCODINGS
    print(f"tiles export of {source.path}: {len(source.params.tiles)} variants x "
          f"{source.frames} frames, {width}x{height} atlases; medians of {args.runs}")
    print(f"  {'':<32} {old + ' (old)':>16} {new + ' (new)':>16} {'new/old':>8}")
    kinds = sorted(set(sizes[old]) | set(sizes[new]))
    rows = [(kind, sizes[old].get(kind, 0) / 1e6, sizes[new].get(kind, 0) / 1e6, "MB")
            for kind in kinds]
    rows += [("total", sum(sizes[old].values()) / 1e6, sum(sizes[new].values()) / 1e6, "MB"),
             ("export time", times[old], times[new], "s"),
             ("GPU atlas (f16 / R16), level 0", gpu / 1e6, gpu / 1e6, "MB")]
    for name, a, b, unit in rows:
        ratio = f"{b / a:8.3f}" if a else f"{'-':>8}"
        print(f"  {name:<32} {a:13.2f} {unit:<2} {b:13.2f} {unit:<2} {ratio}")
    print(f"  unorm16 atlas vs float32 maps: relative L1 {relative:.3e} ({relative * 100:.4f} %), "
          f"largest error {levels:.3f} levels of its slot's scale")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
