#version 330
// caustics_tile of the cell under each pixel: pixel (x, y) is cell u_first_cell + (x, y),
// x the column and y the row, so the read-back image is tiles[row, col].

#include "library/caustics_mapping.glsl"

uniform ivec2 u_first_cell;    // (col, row) of the window's north-west cell
uniform uint u_seed;           // the tiling seed

out int out_tile;

void main() {
    out_tile = caustics_tile(u_first_cell + ivec2(gl_FragCoord.xy), u_seed);
}
