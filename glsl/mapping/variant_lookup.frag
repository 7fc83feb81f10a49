#version 330
// The tile variant of the cell under each pixel (caustics_block_variant: its tile and
// the corner blocks of its four corners), pixel (x, y) being cell u_first_cell +
// (x, y): the cache caustics_mapping.glsl reads with CAUSTICS_VARIANT_CACHE.

#include "library/caustics_mapping.glsl"

uniform ivec2 u_first_cell;    // (col, row) of the window's north-west cell

out int out_variant;

void main() {
    caustics_fill_block(u_first_cell + ivec2(gl_FragCoord.xy), 0);  // the cell's 3x3
    int variants = texelFetch(caustics_table, ivec2(0, CAUSTICS_ROW_HEADER), 0).x;
    out_variant = caustics_block_variant(ivec2(0), variants);
}
