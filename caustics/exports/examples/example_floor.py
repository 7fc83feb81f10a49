#!/usr/bin/env python3
"""Draw a caustic floor of any size from a ``caustics export tiles`` folder.

A standalone example for engine developers: moderngl and numpy (Pillow for the
PNG if it is installed, else a PGM/PPM), and nothing of the ``caustics``
package.  It reads only this folder: ``tiles.json``, the atlases as raw half
floats (``atlas.FFFF.f16``), the mapping table (``table.i32``), the shader
library ``caustics_mapping.glsl`` and the view's shader ``example_floor.frag``,
compiled in that order after a ``#version 330`` line.

Two views, both from above, tone mapped as gray = clamp(irradiance * exposure,
0, 1), exposure = 4 / tiles.json's atlas.png.scale (the loop's peak), 8 bits:

* exact (default): cells rows [row0, row0 + rows), columns [col0, col0 + cols)
  of the seed's infinite tiling, one screen pixel per map pixel, every cell lit,
  by ``caustics_irradiance`` (texelFetch).  index.html draws the same image.
* ``--floor WxH``: a floor of W x H cells from (row0, col0), alone lit, fitted
  into ``--screen WxH`` pixels, by ``caustics_irradiance_filtered`` (mipmapped
  atlas; far away each cell's mean).  Its memory is the atlas, the table and
  one framebuffer, whatever the floor's size.

Run it here: ``python example_floor.py --out floor.png`` or
``python example_floor.py --floor 1000x1000 --screen 1024x1024``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

import moderngl
import numpy as np

KIND = "caustics-tiles"
DOMAIN = 2**24          # cells within +-DOMAIN of the origin (the library's domain)
MAX_SIDE = 16384        # pixels: the largest framebuffer side asked for
EXPOSURE_PEAKS = 4.0    # exposure = EXPOSURE_PEAKS / the loop's peak irradiance

VERTEX = """#version 330
void main() {
    vec2 corner = vec2(float((gl_VertexID & 1) << 2), float((gl_VertexID & 2) << 1)) - 1.0;
    gl_Position = vec4(corner, 0.0, 1.0);
}
"""

FRAGMENT = "example_floor.frag"  # the view's shader main, beside this script


class ExampleError(Exception):
    """Bad input: one line for the user."""


def _size(text: str, what: str) -> tuple[int, int]:
    """``WxH`` as (W, H), both >= 1."""
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ExampleError(f"{what} {text!r} must be WIDTHxHEIGHT, e.g. 1000x1000") from None
    if width < 1 or height < 1:
        raise ExampleError(f"{what} {text!r} must be at least 1x1")
    return width, height


def load_manifest(folder: Path) -> dict:
    """tiles.json of ``folder``, checked to be a tiles export with the mapping files and
    every frame of the loop."""
    path = folder / "tiles.json"
    if not folder.is_dir():
        raise ExampleError(f"{folder} is not a folder: pass a caustics export tiles folder")
    try:
        manifest = json.loads(path.read_text())
    except (OSError, ValueError):
        raise ExampleError(f"{folder} has no readable tiles.json: pass a caustics export "
                           "tiles folder") from None
    if not isinstance(manifest, dict) or manifest.get("kind") != KIND:
        raise ExampleError(f"{path} is not a tiles export (kind {KIND!r}): pass a caustics "
                           "export tiles folder")
    if not manifest.get("mapping"):
        raise ExampleError(f"{folder} has no mapping table (its corner scheme or reach is "
                           "not read at render time): bake with --corners star")
    frames = manifest["frames"]
    if sorted(f["frame"] for f in frames) != list(range(manifest["loop_frames"])):
        raise ExampleError(f"{folder} holds {len(frames)} of the loop's "
                           f"{manifest['loop_frames']} frames: export them all")
    return manifest


def _read(path: Path, dtype: str, shape: tuple[int, ...]) -> np.ndarray:
    """A raw little-endian array of ``shape``; ExampleError if missing or of another size."""
    try:
        data = np.fromfile(path, dtype=dtype)
    except OSError:
        raise ExampleError(f"{path} is missing: export the tiles again") from None
    if data.size != int(np.prod(shape)):
        raise ExampleError(f"{path} holds {data.size} values, not {shape}: export again")
    return data.reshape(shape)


class Floor:
    """The export on the GPU: the atlas frames as layers (half floats, mipmapped),
    the table, each variant's mean per frame, and the two programs."""

    def __init__(self, ctx: moderngl.Context, folder: Path, seed: int,
                 exposure: float | None = None) -> None:
        self.ctx, self.folder = ctx, folder
        manifest = self.manifest = load_manifest(folder)
        mapping = manifest["mapping"]
        width, height = manifest["atlas"]["size_px"]
        channels, frames = len(manifest["channels"]), manifest["loop_frames"]
        self.tile_px = manifest["tile_pixels"]
        self.exposure = (EXPOSURE_PEAKS / manifest["atlas"]["png"]["scale"]
                         if exposure is None else exposure)
        self.atlas = ctx.texture_array((width, height, frames), channels, dtype="f2")
        means = np.zeros((frames, len(manifest["variants"]), 3), dtype=np.float32)
        for entry in sorted(manifest["frames"], key=lambda e: e["frame"]):
            layer = _read(folder / entry["atlas_f16"], "<f2", (height, width, channels))
            self.atlas.write(layer.tobytes(), viewport=(0, 0, entry["frame"], width, height, 1))
            for v in manifest["variants"]:  # each map's light spread over its own cell
                (x, y), (w, h) = v["slot_px"], v["map_px"]
                total = layer[y:y + h, x:x + w].reshape(h * w, channels).sum(0, dtype="f8")
                means[entry["frame"], v["id"], :channels] = total / self.tile_px**2
            del layer
        self.atlas.build_mipmaps()
        self.atlas.filter = moderngl.LINEAR_MIPMAP_LINEAR, moderngl.LINEAR
        table = _read(folder / mapping["table_i32"], "<i4", tuple(mapping["table_shape"]))
        self.table = ctx.texture((table.shape[1], table.shape[0]), 4, table.tobytes(),
                                 dtype="i4")
        self.means = ctx.texture((means.shape[1], frames), 3, means.tobytes(), dtype="f4")
        library = (folder / mapping["library"]).read_text()
        try:
            fragment = (folder / FRAGMENT).read_text()
        except OSError:
            raise ExampleError(f"{folder / FRAGMENT} is missing: export the tiles again") from None
        self.programs = {}
        for filtered in (False, True):
            defines = "#define FILTERED\n" if filtered else ""
            prog = ctx.program(vertex_shader=VERTEX, fragment_shader="#version 330\n"
                               + defines + library + fragment)
            for name, value in {"caustics_atlas": 0, "caustics_table": 1,
                                "caustics_means": 2, "caustics_seed": seed,
                                "caustics_frames": frames,
                                "caustics_loop_seconds": float(manifest["loop_seconds"]),
                                "u_exposure": self.exposure}.items():
                if name in prog:
                    prog[name].value = value
            self.programs[filtered] = prog

    def draw(self, first: tuple[int, int], screen: tuple[int, int], scale: float,
             cells: tuple[int, int], lit: tuple[int, int, int, int], time: float,
             filtered: bool) -> np.ndarray:
        """The view (see the module docstring) as uint8 (height, width, channels),
        row 0 at the top.  ``first`` = (col0, row0), ``cells`` = (cols, rows) drawn,
        ``lit`` = caustics_cells (columns [x, z), rows [y, w))."""
        width, height = screen
        prog = self.programs[filtered]
        for name, value in {"u_first_cell": first, "u_height": height, "u_time": float(time),
                            "u_scale": float(scale), "u_floor": cells,
                            "caustics_cells": lit}.items():
            if name in prog:
                prog[name].value = value
        channels = len(self.manifest["channels"])
        target = self.ctx.renderbuffer((width, height), 4)
        fbo = self.ctx.framebuffer(color_attachments=[target])
        fbo.use()
        self.ctx.viewport = (0, 0, width, height)
        for unit, texture in enumerate((self.atlas, self.table, self.means)):
            texture.use(location=unit)
        vao = self.ctx.vertex_array(prog, [])
        vao.render(moderngl.TRIANGLES, vertices=3)
        pixels = np.frombuffer(fbo.read(components=4), dtype=np.uint8)
        for obj in (vao, fbo, target):
            obj.release()
        image = pixels.reshape(height, width, 4)[::-1]       # GL's row 0 is the bottom
        return np.ascontiguousarray(image[..., :1] if channels == 1 else image[..., :3])


def create_context() -> moderngl.Context:
    """A headless OpenGL 3.3 context: EGL (no display needed), else the platform's."""
    try:
        return moderngl.create_standalone_context(backend="egl", require=330)
    except Exception:  # noqa: BLE001 - any failure: try the platform's default
        return moderngl.create_standalone_context(require=330)


def write_image(path: Path, image: np.ndarray) -> None:
    """``image`` (uint8, (h, w, 1 or 3)) as PNG (Pillow), or PGM/PPM without it;
    written under a temporary name and renamed, so a failed run leaves no half file."""
    partial = path.with_name(f".{path.name}.partial")
    try:
        from PIL import Image
    except ImportError:
        height, width, channels = image.shape
        magic = b"P5" if channels == 1 else b"P6"
        partial.write_bytes(magic + f"\n{width} {height}\n255\n".encode() + image.tobytes())
    else:
        Image.fromarray(image[..., 0] if image.shape[2] == 1 else image).save(
            partial, format="PNG")
    os.replace(partial, path)


def main(argv: list[str] | None = None) -> int:
    """Parse the command line, draw, write the image; 2 and one line on bad input."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("folder", nargs="?", default=str(Path(__file__).resolve().parent),
                        help="the tiles export (default: this script's folder)")
    parser.add_argument("--seed", type=int, default=0, help="tiling seed, 0 to 2^32-1")
    parser.add_argument("--row0", type=int, default=0)
    parser.add_argument("--col0", type=int, default=0)
    parser.add_argument("--rows", type=int, default=3, help="exact view: rows of cells")
    parser.add_argument("--cols", type=int, default=4, help="exact view: columns of cells")
    parser.add_argument("--time", type=float, default=0.0, help="seconds into the loop")
    parser.add_argument("--floor", help="WxH cells: draw a whole floor into --screen")
    parser.add_argument("--screen", default="1024x1024", help="WxH pixels, with --floor")
    parser.add_argument("--out", default="floor.png", help="the image written")
    parser.add_argument("--exposure", type=float, default=None,
                        help="gray = irradiance x this (default: 4 / the loop's peak)")
    args = parser.parse_args(argv)
    try:
        if not 0 <= args.seed < 2**32:
            raise ExampleError(f"--seed {args.seed} must be within 0 to 2^32-1")
        folder = Path(args.folder)
        manifest = load_manifest(folder)
        px = manifest["tile_pixels"]
        if args.floor is None:
            cols, rows = args.cols, args.rows
            if min(cols, rows) < 1 or max(cols, rows) * px > MAX_SIDE:
                raise ExampleError(f"--rows {rows} --cols {cols} must be 1 to "
                                   f"{MAX_SIDE // px} (the image is {px} pixels a cell)")
            screen, scale = (cols * px, rows * px), 1.0
            lit = (-DOMAIN, -DOMAIN, DOMAIN, DOMAIN)
        else:
            cols, rows = _size(args.floor, "--floor")
            screen = _size(args.screen, "--screen")
            if max(screen) > MAX_SIDE:
                raise ExampleError(f"--screen {args.screen} must be at most {MAX_SIDE} a side")
            scale = max(cols * px / screen[0], rows * px / screen[1])
            lit = (args.col0, args.row0, args.col0 + cols, args.row0 + rows)
        for start, count, what in ((args.row0, rows, "--row0"), (args.col0, cols, "--col0")):
            if start < -DOMAIN or start + count > DOMAIN:
                raise ExampleError(f"{what} {start} with {count} cells leaves the tiling's "
                                   f"domain of +-2^24 cells")
        if args.exposure is not None and not args.exposure > 0:
            raise ExampleError(f"--exposure {args.exposure} must be a positive number")
        ctx = create_context()
        floor = Floor(ctx, folder, args.seed, args.exposure)
        image = floor.draw((args.col0, args.row0), screen, scale, (cols, rows), lit,
                           args.time, filtered=args.floor is not None)
        write_image(Path(args.out), image)
    except ExampleError as exc:
        print(f"example_floor.py: {exc}", file=sys.stderr)
        return 2
    print(f"{args.out}: {screen[0]}x{screen[1]} pixels, {cols}x{rows} cells, "
          f"{scale:g} map pixels a pixel")
    return 0


if __name__ == "__main__":
    sys.exit(main())
