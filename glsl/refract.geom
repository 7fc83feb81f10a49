#version 330
// One surface triangle: its flux (area seen by the sun x mean transmittance) is
// spread uniformly over its refracted image on the floor.  The image's pixel
// bounding box is emitted as a quad; the fragment shader computes each pixel's
// exact overlap with the image, so energy is conserved for images of any size,
// sub-pixel and folded ones included (where caustics are brightest).

layout(triangles) in;
layout(triangle_strip, max_vertices = 4) out;

uniform vec3 u_sun_dir;
uniform float u_pixel_size;    // m
uniform float u_cell_size;     // lattice spacing (m)
uniform vec2 u_map_pixels;     // map width, height in pixels

in vec2 v_cell[];
in float v_height[];
in vec2 v_base[];
in vec2 v_shift[];
in float v_weight[];

flat out vec2 g_anchor;        // a whole-ish pixel position near the image (exact)
flat out vec2 g_a;             // refracted triangle, pixels relative to g_anchor
flat out vec2 g_b;
flat out vec2 g_c;
flat out float g_flux;         // flux / pixel area (value of a fully covered pixel x area)
flat out float g_inv_area;     // 1 / image area in pixels^2, 0 for a degenerate image

const float DEGENERATE = 1e-7; // image area (pixels^2) below which it is a point
const float GUARD = 1e-3;      // pixels: covers rounding of anchor + offset at box edges

float cross2(vec2 u, vec2 v) { return u.x * v.y - u.y * v.x; }

vec3 surface_edge(int i) {
    vec2 d = (v_cell[i] - v_cell[0]) * u_cell_size;
    return vec3(d.x, -d.y, v_height[i] - v_height[0]);  // rows run south
}

void emit(vec2 p) {
    gl_Position = vec4(2.0 * p / u_map_pixels - 1.0, 0.0, 1.0);
    EmitVertex();
}

void main() {
    // Area projected perpendicular to the light; facets facing away get nothing.
    vec3 up = cross(surface_edge(1), surface_edge(2));
    up *= sign(up.z);
    float area_perp = 0.5 * max(-dot(up, u_sun_dir), 0.0);
    float flux = area_perp * (v_weight[0] + v_weight[1] + v_weight[2]) / 3.0;
    if (flux <= 0.0) return;

    vec2 a = v_shift[0];
    vec2 b = (v_base[1] - v_base[0]) + v_shift[1];
    vec2 c = (v_base[2] - v_base[0]) + v_shift[2];
    float area = 0.5 * abs(cross2(b - a, c - a));
    g_anchor = v_base[0];
    g_a = a; g_b = b; g_c = c;
    g_flux = flux / (u_pixel_size * u_pixel_size);
    vec2 lo, hi;
    if (area < DEGENERATE) {
        // A point: all its flux goes to the pixel holding its centroid.
        lo = floor(g_anchor + (a + b + c) / 3.0);
        hi = lo + 1.0;
        g_inv_area = 0.0;
    } else {
        lo = floor(g_anchor + min(a, min(b, c)) - GUARD);
        hi = floor(g_anchor + max(a, max(b, c)) + GUARD) + 1.0;
        g_inv_area = 1.0 / area;
    }
    emit(vec2(lo.x, lo.y)); emit(vec2(hi.x, lo.y));
    emit(vec2(lo.x, hi.y)); emit(vec2(hi.x, hi.y));
    EndPrimitive();
}
