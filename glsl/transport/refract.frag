#version 330
// Adds flux x (area of the refracted triangle inside this pixel / its area):
// the exact coverage of the piecewise-linear light transport.  The target is a
// float32 buffer with ONE, ONE blending (the alpha-buffer accumulation of Stam).
//
// The area comes from Green's theorem, edge by edge: for a closed polygon, its
// area inside the unit pixel is |sum over edges of the signed integral of
// clamp(y(x), 0, 1) over the edge's x-range limited to [0, 1]|.  Unlike clipping
// the polygon (a loop over a vertex array), this is a few branch-free lines per
// edge, which a SIMD rasteriser (llvmpipe) runs ~30x faster; outside pixels of
// the bounding box give exactly 0.

flat in vec2 g_anchor;
flat in vec2 g_a;
flat in vec2 g_b;
flat in vec2 g_c;
flat in float g_flux;
flat in float g_inv_area;

uniform int u_channel;         // which output channel this pass writes

out vec4 out_value;

// Mean of clamp(y, 0, 1) along a segment on which y runs linearly from y0 to y1:
// the parts below 0, inside [0, 1] (a trapezoid) and above 1, split without
// dividing by a small y1 - y0 where it matters.
float mean_clamped(float y0, float y1) {
    float lo = min(y0, y1);
    float d = max(y0, y1) - lo;
    float inv = 1.0 / max(d, 1e-30);
    float below0 = clamp(-lo * inv, 0.0, 1.0);
    float below1 = clamp((1.0 - lo) * inv, 0.0, 1.0);
    return (below1 - below0) * (lo + 0.5 * d * (below0 + below1)) + (1.0 - below1);
}

// Signed integral of clamp(y(x), 0, 1) dx along the edge p -> q, x limited to [0, 1].
float edge_integral(vec2 p, vec2 q) {
    float x0 = clamp(p.x, 0.0, 1.0), x1 = clamp(q.x, 0.0, 1.0);
    if (x0 == x1) return 0.0;  // outside the pixel's columns, or vertical
    float slope = (q.y - p.y) / (q.x - p.x);
    return (x1 - x0) * mean_clamped(p.y + (x0 - p.x) * slope, p.y + (x1 - p.x) * slope);
}

float covered_area(vec2 lo) {
    // Work relative to the pixel corner (lo, relative to the anchor): the sums
    // then add small numbers, which float32 does to ~1e-7 of a pixel.
    vec2 a = g_a - lo, b = g_b - lo, c = g_c - lo;
    return abs(edge_integral(a, b) + edge_integral(b, c) + edge_integral(c, a));
}

void main() {
    vec2 pixel = floor(gl_FragCoord.xy) - g_anchor;
    float fraction = g_inv_area > 0.0 ? covered_area(pixel) * g_inv_area : 1.0;
    out_value = vec4(0.0);
    out_value[u_channel] = g_flux * fraction;
}
