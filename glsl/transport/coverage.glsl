// The exact-coverage emission shared by the geometry shaders (refract.geom for
// the floor, wall.geom for the walls): a triangle of light, given relative to a
// whole-ish pixel anchor, is emitted as the quad of its pixel bounding box, and
// refract.frag adds each pixel's exact share of its flux.

uniform vec2 u_map_pixels;     // target map width, height in pixels

flat out vec2 g_anchor;        // a whole-ish pixel position near the image (exact)
flat out vec2 g_a;             // the triangle, pixels relative to g_anchor
flat out vec2 g_b;
flat out vec2 g_c;
flat out float g_flux;         // flux / pixel area (value of a fully covered pixel x area)
flat out float g_inv_area;     // 1 / image area in pixels^2, 0 for a degenerate image

const float DEGENERATE = 1e-7; // image area (pixels^2) below which it is a point
const float GUARD = 1e-3;      // pixels: covers rounding of anchor + offset at box edges

float cross2(vec2 u, vec2 v) { return u.x * v.y - u.y * v.x; }

void emit_corner(vec2 p) {
    gl_Position = vec4(2.0 * p / u_map_pixels - 1.0, 0.0, 1.0);
    EmitVertex();
}

// Spread ``flux_density`` (flux / pixel area) uniformly over the triangle
// anchor + (a, b, c); a degenerate one puts it all in the pixel of its centroid.
void emit_image(vec2 anchor, vec2 a, vec2 b, vec2 c, float flux_density) {
    float area = 0.5 * abs(cross2(b - a, c - a));
    g_anchor = anchor;
    g_a = a; g_b = b; g_c = c;
    g_flux = flux_density;
    vec2 lo, hi;
    if (area < DEGENERATE) {
        lo = floor(anchor + (a + b + c) / 3.0);
        hi = lo + 1.0;
        g_inv_area = 0.0;
    } else {
        lo = floor(anchor + min(a, min(b, c)) - GUARD);
        hi = floor(anchor + max(a, max(b, c)) + GUARD) + 1.0;
        g_inv_area = 1.0 / area;
    }
    emit_corner(vec2(lo.x, lo.y)); emit_corner(vec2(hi.x, lo.y));
    emit_corner(vec2(lo.x, hi.y)); emit_corner(vec2(hi.x, hi.y));
    EndPrimitive();
}
