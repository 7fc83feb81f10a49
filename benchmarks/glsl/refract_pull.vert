#version 330
// Benchmark variant of refract.geom by vertex pulling (benchmarks/coverage.py):
// an instanced draw of 4-vertex strips, one instance per surface triangle, or
// (u_instanced false) one indexed draw of 4 vertices per triangle.
// Each corner reads the triangle's three refracted vertices (refract.vert's
// outputs, captured by transform feedback) with texelFetch, computes the same
// flux and pixel bounding box as refract.geom + coverage.glsl, and feeds the
// same flat outputs to refract.frag.  Kept as a measurement: on llvmpipe the
// geometry shader is faster (BENCHMARKS.md, "Coverage pass").

uniform sampler2D u_rays;      // per vertex 3 RG texels: v_base, v_shift (pixels), (v_weight, v_height)
uniform int u_cells;           // lattice cells per row
uniform bool u_instanced;      // triangle = gl_InstanceID, else gl_VertexID / 4
uniform vec3 u_sun_dir;
uniform float u_pixel_size;    // m
uniform float u_cell_size;     // lattice spacing (m)
uniform vec2 u_map_pixels;     // map width, height in pixels

flat out vec2 g_anchor;
flat out vec2 g_a;
flat out vec2 g_b;
flat out vec2 g_c;
flat out float g_flux;
flat out float g_inv_area;

const float DEGENERATE = 1e-7; // as coverage.glsl
const float GUARD = 1e-3;

float cross2(vec2 u, vec2 v) { return u.x * v.y - u.y * v.x; }

vec2 v_cell[3];                // what facet.glsl reads, filled per corner
float v_height[3];

#include "transport/facet.glsl"

// Vertex (row, col) of corner k of triangle t, in grid_triangles' order.
ivec2 corner_vertex(int t, int k) {
    int cell = t / 2, i = cell / u_cells, j = cell - i * u_cells;
    ivec2 first[3] = ivec2[3](ivec2(0, 0), ivec2(1, 0), ivec2(0, 1));
    ivec2 second[3] = ivec2[3](ivec2(1, 0), ivec2(1, 1), ivec2(0, 1));
    return ivec2(i, j) + ((t & 1) == 0 ? first[k] : second[k]);
}

void main() {
    int triangle = u_instanced ? gl_InstanceID : gl_VertexID >> 2;
    int quad_corner = u_instanced ? gl_VertexID : gl_VertexID & 3;
    vec2 base[3], shift[3];
    float weight = 0.0;
    for (int k = 0; k < 3; ++k) {
        ivec2 v = corner_vertex(triangle, k);
        base[k] = texelFetch(u_rays, ivec2(3 * v.y, v.x), 0).xy;
        shift[k] = texelFetch(u_rays, ivec2(3 * v.y + 1, v.x), 0).xy;
        vec2 wh = texelFetch(u_rays, ivec2(3 * v.y + 2, v.x), 0).xy;
        weight += wh.x;
        v_height[k] = wh.y;
        v_cell[k] = vec2(v.y, v.x);
    }
    float flux = sun_facing_area() * weight / 3.0;
    vec2 a = shift[0], b = (base[1] - base[0]) + shift[1], c = (base[2] - base[0]) + shift[2];
    float area = 0.5 * abs(cross2(b - a, c - a));
    g_anchor = base[0];
    g_a = a; g_b = b; g_c = c;
    g_flux = flux / (u_pixel_size * u_pixel_size);
    vec2 lo, hi;
    if (area < DEGENERATE) {
        lo = floor(g_anchor + (a + b + c) / 3.0);
        hi = lo + 1.0;
        g_inv_area = 0.0;
    } else {
        lo = floor(g_anchor + min(a, min(b, c)) - GUARD);
        hi = floor(g_anchor + max(a, max(b, c)) + GUARD) + 1.0;
        g_inv_area = 1.0 / area;
    }
    vec2 corner = vec2(quad_corner & 1, quad_corner >> 1);  // strip order of refract.geom
    vec2 p = flux > 0.0 ? mix(lo, hi, corner) : vec2(-1.0);  // no light: an empty quad
    gl_Position = vec4(2.0 * p / u_map_pixels - 1.0, 0.0, 1.0);
}
