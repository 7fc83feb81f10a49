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
uniform vec2 u_map_pixels;     // map width, height in pixels

in vec3 v_surface[];
in vec2 v_floor[];
in float v_weight[];

flat out vec2 g_a;             // refracted triangle, map pixels
flat out vec2 g_b;
flat out vec2 g_c;
flat out float g_flux;         // flux / pixel area (value of a fully covered pixel x area)
flat out float g_inv_area;     // 1 / image area in pixels^2, 0 for a degenerate image

const float DEGENERATE = 1e-7; // image area (pixels^2) below which it is a point

float cross2(vec2 u, vec2 v) { return u.x * v.y - u.y * v.x; }

void emit(vec2 p) {
    gl_Position = vec4(2.0 * p / u_map_pixels - 1.0, 0.0, 1.0);
    EmitVertex();
}

void main() {
    vec3 e1 = v_surface[1] - v_surface[0];
    vec3 e2 = v_surface[2] - v_surface[0];
    // Area projected perpendicular to the light; facets facing away get nothing.
    vec3 up = cross(e1, e2);
    up *= sign(up.z);
    float area_perp = 0.5 * max(-dot(up, u_sun_dir), 0.0);
    float flux = area_perp * (v_weight[0] + v_weight[1] + v_weight[2]) / 3.0;
    if (flux <= 0.0) return;

    vec2 a = v_floor[0], b = v_floor[1], c = v_floor[2];
    float area = 0.5 * abs(cross2(b - a, c - a));
    g_a = a; g_b = b; g_c = c;
    g_flux = flux / (u_pixel_size * u_pixel_size);
    vec2 lo, hi;
    if (area < DEGENERATE) {
        // A point: all its flux goes to the pixel holding its centroid.
        lo = floor((a + b + c) / 3.0);
        hi = lo + 1.0;
        g_inv_area = 0.0;
    } else {
        lo = floor(min(a, min(b, c)));
        hi = floor(max(a, max(b, c))) + 1.0;
        g_inv_area = 1.0 / area;
    }
    emit(vec2(lo.x, lo.y)); emit(vec2(hi.x, lo.y));
    emit(vec2(lo.x, hi.y)); emit(vec2(hi.x, hi.y));
    EndPrimitive();
}
