"""The numbers Python and the shaders share, stated once.

Every value here that a shader uses reaches it as a ``#define`` of
:func:`glsl_defines`, which :mod:`caustics.gl.generated` writes into the
``// BEGIN GENERATED constants`` block of each shader that needs it (at load
time, and into the files in ``glsl/`` so that a reader sees the same numbers;
a test keeps those files current).  Change a value here and nothing else.
"""

from __future__ import annotations

WALLS = ("north", "east", "south", "west")
"""The pool's side walls in their one order: clockwise seen from above, each meeting
the next.  Wall k of a shader (``CAUSTICS_WALL_NORTH`` = 0, ...) is ``WALLS[k]``."""

# What refract.vert does with a ray the pool's walls shadow (``u_shade``).
SHADE_NONE = 0      # no walls: a bake's tile, every ray lands
SHADE_LIT = 1       # keep the light that clears the walls
SHADE_BLOCKED = 2   # keep only the light the walls (above the water) block

# caustics_table (glsl/library/caustics_mapping.glsl): an RGBA32I texture of
# TABLE_ROWS rows of TABLE_WIDTH texels.
TABLE_WIDTH = 256
TABLE_ROWS = 20
# rows 0-15: texel code, the corner id of the vertex whose star packs to code
TABLE_ROW_CODES = 16     # texel i: (code, id) of the i-th variant, sorted by code
TABLE_ROW_SLOTS = 17     # texel v: variant v's slot (x, y) and offset (x, y), pixels
TABLE_ROW_SIZES = 18     # texel v: variant v's map size (width, height), pixels
TABLE_ROW_HEADER = 19    # texel 0: (variants, pixels per tile, reach, channels); 1: reaches;
                         # 2: (the atlas's transfer curve, 0, 0, 0)
# How an atlas texel's value becomes irradiance over its slot's scale
# (caustics.formats.blocks): as it is, or squared (block-compressed sets store its root).
TRANSFERS = ("linear", "sqrt")
MAX_REACH = 2            # cells a map may reach beyond its own, each side
STAR_BASE = 8            # a vertex's star: its four edge colours (< 8) in base 8
VARIANT_BASE = 64        # a variant's code: its tile and four corner ids (< 64) in base 64

# The tone curve of every picture people look at (caustics.io.tone.tonemap and
# glsl/common/tone.glsl): Khronos PBR Neutral.  Below TONE_START (exposed, after the
# toe's offset) colours pass unchanged; above it the largest channel rolls off towards
# 1 and the colour towards white by TONE_DESATURATION.  The toe subtracts up to
# TONE_TOE_OFFSET from every channel, quadratically below 2 TONE_TOE_OFFSET.
TONE_START = 0.76
TONE_DESATURATION = 0.15
TONE_TOE_OFFSET = 0.04


def glsl_tone() -> dict[str, float]:
    """The tone curve's numbers by their shader name (float constants)."""
    return {"CAUSTICS_TONE_START": TONE_START,
            "CAUSTICS_TONE_DESATURATION": TONE_DESATURATION,
            "CAUSTICS_TONE_TOE_OFFSET": TONE_TOE_OFFSET}


def glsl_defines() -> dict[str, int]:
    """Every shared number by its shader name."""
    return {**{f"CAUSTICS_WALL_{name.upper()}": k for k, name in enumerate(WALLS)},
            "CAUSTICS_WALLS": len(WALLS),
            "CAUSTICS_SHADE_NONE": SHADE_NONE, "CAUSTICS_SHADE_LIT": SHADE_LIT,
            "CAUSTICS_SHADE_BLOCKED": SHADE_BLOCKED,
            "CAUSTICS_TABLE_WIDTH": TABLE_WIDTH, "CAUSTICS_TABLE_ROWS": TABLE_ROWS,
            "CAUSTICS_ROW_CODES": TABLE_ROW_CODES, "CAUSTICS_ROW_SLOTS": TABLE_ROW_SLOTS,
            "CAUSTICS_ROW_SIZES": TABLE_ROW_SIZES, "CAUSTICS_ROW_HEADER": TABLE_ROW_HEADER,
            "CAUSTICS_TRANSFER_LINEAR": TRANSFERS.index("linear"),
            "CAUSTICS_TRANSFER_SQRT": TRANSFERS.index("sqrt"),
            "CAUSTICS_MAX_REACH": MAX_REACH, "CAUSTICS_STAR_BASE": STAR_BASE,
            "CAUSTICS_VARIANT_BASE": VARIANT_BASE}
