#version 330
// A window of a floor of any size lit by the mapping library, seen from above:
// screen pixel (x, y) looks at the floor position u_first_cell * tile pixels +
// (x + 0.5, y + 0.5) * u_scale, in map pixels (east, south).  Positions are kept
// relative to the window's first cell, so precision does not depend on where the
// window lies.  u_filtered picks caustics_irradiance_filtered (footprint u_scale
// map pixels); otherwise caustics_irradiance, exact at u_scale = 1.

#include "library/caustics_mapping.glsl"

uniform ivec2 u_first_cell;    // (col, row) of the window's north-west cell
uniform float u_time;          // s
uniform float u_scale;         // map pixels per screen pixel
uniform bool u_filtered;

out vec4 out_value;

void main() {
    float tile_px = float(texelFetch(caustics_table, ivec2(0, CAUSTICS_ROW_HEADER), 0).y);
    vec2 local = (floor(gl_FragCoord.xy) + 0.5) * u_scale / tile_px;   // cells
    ivec2 cell = u_first_cell + ivec2(floor(local));
    vec2 frac = local - floor(local);
    vec3 value = u_filtered
        ? caustics_irradiance_filtered(cell, frac, u_time, vec2(u_scale, 0.0),
                                       vec2(0.0, u_scale))
        : caustics_irradiance(cell, frac, u_time);
    out_value = vec4(value, 0.0);
}
