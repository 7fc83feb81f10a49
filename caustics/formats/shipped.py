"""The text the standalone files caustics ships take from Python, so they cannot disagree.

The tiles export's examples (``caustics/exports/examples``: example_floor.py,
example.js) and the web export's page (``caustics/exports/web_page/pool.js``) are
copied into their folders and run without the caustics package, so what they share
with it is written into them, between two marker lines (``#`` comments in Python,
``//`` in JavaScript)::

    # BEGIN GENERATED tiles_py
    ...
    # END GENERATED tiles_py

:data:`BLOCKS` gives each block's text by name: the tiles folder's kind, version and
limits for the two examples (``tiles_py``, ``tiles_js``), the web folder's for the
page (``web_js``), and the Python example's 16-bit PNG decoder, which is
:func:`caustics.formats.unorm16.decode_png`'s own source (``png16_py``).  The
block mechanism is the shaders' (:mod:`caustics.gl.generated`): a test keeps the
files current and ``python -m caustics.gl.generated`` rewrites them.  No GL.
"""

from __future__ import annotations

import inspect
import json
from collections.abc import Callable

from caustics.core import limits, shared
from caustics.formats import ktx2, unorm16
from caustics.formats import tiles as tiles_format
from caustics.formats import web as web_format
from caustics.formats.tiles import TILES
from caustics.formats.web import WEB
from caustics.io import png
from caustics.tiling import ammann

# The examples' tone mapping: gray = clamp(irradiance * exposure, 0, 1) with
# exposure = EXPOSURE_PEAKS / the loop's peak irradiance (tiles.json's atlas.peak).
EXPOSURE_PEAKS = 4.0
REWRITE = "(python -m caustics.gl.generated rewrites this block)"

# (name, value, what it is: the comment beside it)
Constant = tuple[str, object, str]


def tiles_constants() -> list[Constant]:
    """What the two examples share with the package: the tiles folder's kind and
    version, the table's layout and the limits they check."""
    return [
        ("KIND", TILES.name, "tiles.json's kind"),
        ("VERSION", TILES.version, "the tiles.json version this reads, and no other"),
        ("ENCODINGS", tuple(e for e in tiles_format.ENCODINGS if e != "compressed"),
         "atlas.encoding: 16-bit PNGs, raw half floats"),
        ("UNORM16", unorm16.UNORM16, "the PNG sample that stands for its slot's scale"),
        ("EXPOSURE_PEAKS", EXPOSURE_PEAKS, "exposure = this / the loop's peak irradiance"),
        ("DOMAIN", ammann.DOMAIN, "cells each way from the origin (the library's domain)"),
        ("MAX_SIDE", limits.GL_MAX_SIDE, "pixels: the largest framebuffer side asked for"),
        ("MAX_REACH", shared.MAX_REACH, "cells a map may reach beyond its own"),
        ("TABLE_SHAPE", (shared.TABLE_ROWS, shared.TABLE_WIDTH, 4),
         "caustics_table: rows, texels a row, RGBA32I"),
        ("ROW_SLOTS", shared.TABLE_ROW_SLOTS, "texel v: (slot x, slot y, offset x, offset y)"),
        ("ROW_SIZES", shared.TABLE_ROW_SIZES, "texel v: (map width, map height, 0, 0)"),
        ("ROW_HEADER", shared.TABLE_ROW_HEADER,
         "texel 0: (variants, pixels per tile, reach, channels)"),
    ]


def web_constants() -> list[Constant]:
    """What the web page shares with the package: the web folder's kind and version
    and the names its manifest uses for what the page computes."""
    return [
        ("KIND", WEB.name, "manifest.json's kind"),
        ("VERSION", WEB.version, "the manifest version this page reads, and no other"),
        ("UNORM16", unorm16.UNORM16, "a 16-bit PNG's sample that stands for its scale"),
        ("VIEW", web_format.VIEW_QUANTITIES, "what the page computes from its camera"),
        ("RAYS", web_format.RAYS, "the texture name of the supersampled float target"),
        ("CODECS", {name: {"vk_format": ktx2.codec_of(name).vk_format,
                           "gl_format": ktx2.codec_of(name).gl_format,
                           "extension": ktx2.codec_of(name).webgl_extension,
                           "block_bytes": ktx2.codec_of(name).block_bytes}
                    for name in web_format.WEB_CODECS},
         "a ktx2 texture's codecs: KTX2 vkFormat, WebGL format and extension, 4x4 block bytes"),
        ("KTX2_ID", list(ktx2.IDENTIFIER), "a KTX 2.0 file's first 12 bytes"),
        ("KTX2_ZLIB", ktx2.SCHEME_ZLIB, "supercompressionScheme ZLIB, the page's"),
    ]


def python(constants: list[Constant]) -> str:
    """``constants`` as Python assignments, each with its comment."""
    return "\n".join([f"# from caustics.formats.shipped {REWRITE}",
                      *(f"{name} = {value!r}  # {why}" for name, value, why in constants)])


def javascript(constants: list[Constant]) -> str:
    """``constants`` as JavaScript ``const`` declarations (JSON values), each with its
    comment."""
    return "\n".join([f"// from caustics.formats.shipped {REWRITE}",
                      *(f"const {name} = {json.dumps(value)};  // {why}"
                        for name, value, why in constants)])


def png16_python() -> str:
    """The Python example's PNG decoder: :func:`caustics.formats.unorm16.decode_png`'s
    source and the one name it takes from :mod:`caustics.io.png`."""
    return "\n".join([f"# caustics.formats.unorm16.decode_png {REWRITE}",
                      f"PNG_SIGNATURE = {png.PNG_SIGNATURE!r}", "", "",
                      inspect.getsource(unorm16.decode_png).rstrip("\n")])


BLOCKS: dict[str, Callable[[], str]] = {
    "tiles_py": lambda: python(tiles_constants()),
    "tiles_js": lambda: javascript(tiles_constants()),
    "web_js": lambda: javascript(web_constants()),
    "png16_py": png16_python,
}
