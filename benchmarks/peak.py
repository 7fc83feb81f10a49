"""Child process of the memory benchmark: bake some tiles, print peak memory as JSON.

Run as ``python -m benchmarks.peak '{"surface": {...}, "map_res": 128, "tiles": [0]}'``
(``tiles`` null = the whole bake through :func:`caustics.bake.run.bake`).  A fresh
process, so its high-water mark (VmHWM) belongs to this bake alone.
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

from caustics.bake.run import bake
from caustics.gl.context import create_context
from caustics.model.params import BakeParams


def peak_rss_mib() -> float:
    """This process's peak resident memory (VmHWM) in MiB."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
    raise RuntimeError("no VmHWM in /proc/self/status")


def run(spec: dict) -> dict:
    """Bake ``spec``'s tiles into a temporary folder; seconds and peak memory."""
    params = BakeParams.from_dict(spec["params"])
    gl = create_context()
    start = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        # One tile at a time is how bake() streams, so a tile's peak is the bake's.
        bake(gl, params, Path(tmp), tiles=tuple(spec["tiles"] or params.tiles))
    return {"seconds": time.perf_counter() - start, "peak_rss_mib": peak_rss_mib()}


if __name__ == "__main__":
    print(json.dumps(run(json.loads(sys.argv[1]))))
