#version 330
// Raster floor of the benchmarks: a vertex already projected to the floor, in map
// pixels (row-down, as refract.vert leaves it), placed with no other work.
uniform vec2 u_map_pixels;     // map width, height in pixels

in vec2 in_floor;

void main() {
    gl_Position = vec4(2.0 * in_floor / u_map_pixels - 1.0, 0.0, 1.0);
}
