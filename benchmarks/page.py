"""The web page of a pool: its folder's size, the time to its first picture, its
JavaScript heap, and its picture against ``render pool``, for each tiles set given.

    .venv/bin/python -m benchmarks.page --pool out/default-pool --tiles out/tiles
        [--tiles out/tiles16 ...] [--runs 3] [--size 960x540] [--json FILE]

For each ``--tiles`` set (of the pool's bake): ``export_web(pool, tiles, tmp)``
(timed once) and the folder's bytes (:func:`caustics.exports.web.folder_bytes`,
MB = 10^6 bytes).  Then ``--runs`` times headless Chromium
(:data:`caustics.exports.web.HEADLESS_CHROMIUM` without its virtual time budget, so
that the page's clock is the wall's, with ``--enable-precise-memory-info``) opens
``index.html?view=fig7&frame=0&size=WxH`` in a fresh profile; through the DevTools
protocol the script waits for ``document.title`` "ready" and reads
``window.caustics.readyMs`` (ms from the page's navigation start to its first picture
drawn and ``gl.finish()``-ed: files loaded, decoded, uploaded, shaders compiled),
``performance.memory.usedJSHeapSize`` then (the heap at ready) and again after the
protocol's ``HeapProfiler.collectGarbage`` (the heap the page keeps), then its
screenshot (``Page.captureScreenshot``).  Medians of the runs.  Last, the last
run's screenshot against ``render pool --pool P --tiles SET --preset fig7 --frames
0`` at the same size: PSNR of the two 8-bit pictures (peak 255).  (Chromium's
``--screenshot`` with its virtual time, as tests/test_web.py takes it, never
returned for the default bake's unorm16 page here.)
"""

from __future__ import annotations

import argparse
import asyncio
import base64
import io
import itertools
import json
import os
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

import numpy as np
from PIL import Image
from tornado.websocket import websocket_connect

from caustics.exports.web import HEADLESS_CHROMIUM, export_web, folder_bytes
from caustics.gl.context import create_context
from caustics.scenes.pool import render_pool
from caustics.scenes.pool_scene import PoolRenderOptions

READY_TIMEOUT_S = 600
LIVE = [f for f in HEADLESS_CHROMIUM if not f.startswith("--virtual-time-budget")]


def log(message: str) -> None:
    """A progress line on stderr (the table goes to stdout)."""
    print(f"[{time.strftime('%H:%M:%S')}] {message}", file=sys.stderr, flush=True)


async def _page_numbers(port: int, size: tuple[int, int]) -> tuple[dict[str, float], bytes]:
    """readyMs, the heap at ready and after a collection, of the page Chromium shows,
    and its screenshot then (PNG bytes)."""
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list") as answer:
        targets = json.loads(answer.read())
    page = next(t for t in targets if t["type"] == "page")
    socket = await websocket_connect(page["webSocketDebuggerUrl"], max_message_size=2**26)
    ids = itertools.count(1)

    async def call(method: str, **params: object) -> dict:
        n = next(ids)
        await socket.write_message(json.dumps({"id": n, "method": method, "params": params}))
        while True:
            message = json.loads(await socket.read_message())
            if message.get("id") == n:
                return message.get("result", {})

    async def value(expression: str) -> object:
        done = await call("Runtime.evaluate", expression=expression, returnByValue=True)
        return done.get("result", {}).get("value")

    start = time.monotonic()
    while (title := await value("document.title")) != "ready":
        if str(title).startswith("error") or time.monotonic() - start > READY_TIMEOUT_S:
            raise RuntimeError(f"the page's title is {title!r}")
        await asyncio.sleep(0.1)
    numbers = {"ready_ms": float(await value("window.caustics.readyMs")),
               "heap_ready": float(await value("performance.memory.usedJSHeapSize"))}
    await call("HeapProfiler.collectGarbage")
    numbers["heap_kept"] = float(await value("performance.memory.usedJSHeapSize"))
    shot = await call("Page.captureScreenshot", format="png", captureBeyondViewport=True,
                      clip={"x": 0, "y": 0, "width": size[0], "height": size[1], "scale": 1})
    socket.close()
    return numbers, base64.b64decode(shot["data"])


def open_page(url: str, size: tuple[int, int]) -> tuple[dict[str, float], bytes]:
    """One fresh Chromium's numbers and screenshot for ``url`` (see the module's
    docstring)."""
    browser = shutil.which("chromium")
    if browser is None:
        sys.exit("chromium is missing: apt-get install -y chromium")
    with tempfile.TemporaryDirectory(ignore_cleanup_errors=True) as profile:
        process = subprocess.Popen(
            [browser, *LIVE, "--enable-precise-memory-info", "--remote-debugging-port=0",
             # a window taller than the picture: its viewport is smaller than the window
             f"--user-data-dir={profile}", f"--window-size={size[0]},{size[1] + 400}", url],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        try:
            active = Path(profile) / "DevToolsActivePort"
            for _ in range(600):
                if active.is_file() and active.read_text().strip():
                    break
                time.sleep(0.1)
            port = int(active.read_text().split()[0])
            return asyncio.run(_page_numbers(port, size))
        finally:   # the browser and every process it started
            os.killpg(process.pid, signal.SIGTERM)
            process.wait(timeout=30)


def psnr(shot: bytes, expected: Path) -> float:
    """PSNR (dB, peak 255) of a screenshot (PNG bytes) against ``expected`` (a PNG)."""
    with Image.open(io.BytesIO(shot)) as a, Image.open(expected) as b:
        x = np.asarray(a.convert("RGB"), np.float64)
        y = np.asarray(b.convert("RGB"), np.float64)
    return float(10 * np.log10(255.0**2 / np.mean((x - y) ** 2)))


def measure(pool: Path, tiles: Path, runs: int, size: tuple[int, int], root: Path) -> dict:
    """Every number of one tiles set's page."""
    web = root / f"web-{tiles.name}"
    log(f"export web --tiles {tiles}")
    start = time.perf_counter()
    export_web(pool, tiles, web)
    row: dict[str, object] = {"tiles": str(tiles), "export_s": time.perf_counter() - start,
                              "folder_mb": folder_bytes(web) / 1e6}
    url = web.resolve().joinpath("index.html").as_uri() + \
        f"?view=fig7&frame=0&size={size[0]}x{size[1]}"
    opened, shots = [], []
    for k in range(runs):
        log(f"page {tiles.name}, run {k + 1} of {runs}")
        numbers, shot = open_page(url, size)
        opened.append(numbers)
        shots.append(shot)
    for key in ("ready_ms", "heap_ready", "heap_kept"):
        row[key] = statistics.median(o[key] for o in opened)
        row[f"{key}_runs"] = [o[key] for o in opened]
    log(f"render pool --tiles {tiles} at {size[0]}x{size[1]}")
    gl = create_context()
    render_pool(gl, pool, root / f"render-{tiles.name}", PoolRenderOptions(
        size=size, frames=[0], preset="fig7", video=False, tiles=tiles))
    row["psnr_db"] = psnr(shots[-1], root / f"render-{tiles.name}" / "frame.0000.png")
    print(json.dumps(row), file=sys.stderr, flush=True)
    return row


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--pool", type=Path, required=True)
    parser.add_argument("--tiles", type=Path, action="append", required=True)
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--size", default="960x540")
    parser.add_argument("--json", type=Path)
    args = parser.parse_args(argv)
    size = tuple(int(v) for v in args.size.split("x"))
    with tempfile.TemporaryDirectory(dir=Path.cwd()) as tmp:
        rows = [measure(args.pool, tiles, args.runs, size, Path(tmp)) for tiles in args.tiles]
    print(f"| tiles | folder MB | export s | ready s (median of {args.runs}) | "
          "heap at ready MB | heap kept MB | PSNR fig7 |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        print(f"| {r['tiles']} | {r['folder_mb']:.1f} | {r['export_s']:.1f} | "
              f"{r['ready_ms'] / 1000:.1f} | {r['heap_ready'] / 1e6:.0f} | "
              f"{r['heap_kept'] / 1e6:.0f} | {r['psnr_db']:.1f} dB |")
    for r in rows:
        print(f"{r['tiles']}: ready s {[round(v / 1000, 1) for v in r['ready_ms_runs']]}, "
              f"heap at ready MB {[round(v / 1e6) for v in r['heap_ready_runs']]}")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
