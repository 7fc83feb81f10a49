#version 330
// A window of a floor of any size lit by caustics_irradiance: pixel (x, y) lies in
// cell u_first_cell + (x, y) / tile pixels, at the centre of its pixel there.

#include "caustics_mapping.glsl"

uniform ivec2 u_first_cell;    // (col, row) of the window's north-west cell
uniform float u_time;          // s

out vec4 out_value;

void main() {
    int tile_px = texelFetch(caustics_table, ivec2(0, 19), 0).y;
    ivec2 pixel = ivec2(gl_FragCoord.xy);
    ivec2 inside = pixel % tile_px;
    vec2 frac = (vec2(inside) + 0.5) / float(tile_px);
    out_value = vec4(caustics_irradiance(u_first_cell + pixel / tile_px, frac, u_time), 0.0);
}
