#version 330
// One instance per tile of the pool: a quad covering that tile's oversized
// caustic map, on exact floor-pixel boundaries (whole-pixel origin and size).
// Floor pixels run east (x) and south (y, row-down, the map convention); the
// floor target is read back unflipped, so GL's y is simply the image row.

uniform vec2 u_floor_pixels;   // floor width, height in pixels (the target)

in ivec2 in_map_origin;        // map's top-left pixel on the floor (col, row); may be < 0
in ivec2 in_map_pixels;        // map width, height in pixels
in int in_layer;               // which layer of the map array holds this tile's map

flat out ivec2 v_map_origin;
flat out int v_layer;

void main() {
    // Triangle-strip corners 0..3 -> (0,0), (1,0), (0,1), (1,1).
    vec2 corner = vec2(gl_VertexID & 1, gl_VertexID >> 1);
    vec2 p = vec2(in_map_origin) + corner * vec2(in_map_pixels);
    gl_Position = vec4(2.0 * p / u_floor_pixels - 1.0, 0.0, 1.0);
    v_map_origin = in_map_origin;
    v_layer = in_layer;
}
