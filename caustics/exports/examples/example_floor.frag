// example_floor.frag: the floor view of example_floor.py and index.html, compiled after
// their #version (and ES precision) lines and caustics_mapping.glsl.  Screen pixel
// (x, y), y counted down from the top (row 0 north), looks at the floor position
// (x + 0.5, y + 0.5) * u_scale map pixels east and south of the north-west corner of
// cell u_first_cell.  FILTERED defined: caustics_irradiance_filtered, else the exact
// caustics_irradiance.  The colour is clamp(irradiance * u_exposure, 0, 1).
uniform ivec2 u_first_cell;    // (col0, row0)
uniform int u_height;          // the framebuffer's height in pixels
uniform float u_time;          // s
uniform float u_exposure;
uniform float u_scale;         // map pixels per screen pixel (1: exact)
uniform ivec2 u_floor;         // (cols, rows) drawn; beyond them black
out vec4 colour;

void main() {
    float tile_px = float(texelFetch(caustics_table, ivec2(0, CAUSTICS_ROW_HEADER), 0).y);
    vec2 pixel = vec2(floor(gl_FragCoord.x), float(u_height - 1) - floor(gl_FragCoord.y));
    vec2 local = (pixel + 0.5) * u_scale / tile_px;     // cells from u_first_cell
    ivec2 cell = ivec2(floor(local));
    vec3 value = vec3(0.0);
    if (cell.x < u_floor.x && cell.y < u_floor.y) {
#ifdef FILTERED
        value = caustics_irradiance_filtered(u_first_cell + cell, local - floor(local),
                                             u_time, vec2(u_scale, 0.0), vec2(0.0, u_scale));
#else
        value = caustics_irradiance(u_first_cell + cell, local - floor(local), u_time);
#endif
    }
    colour = vec4(clamp(value * u_exposure, 0.0, 1.0), 1.0);
}
