#version 330
// Adds flux x (area of the refracted triangle inside this pixel / its area):
// the exact coverage of the piecewise-linear light transport.  The target is a
// float32 buffer with ONE, ONE blending (the alpha-buffer accumulation of Stam).

flat in vec2 g_a;
flat in vec2 g_b;
flat in vec2 g_c;
flat in float g_flux;
flat in float g_inv_area;

uniform int u_channel;         // which output channel this pass writes

out vec4 out_value;

const int MAX_VERTS = 9;       // a triangle clipped by 4 half-planes has at most 7

// Clip polygon (p, n) against the half-plane s * (coord[axis] - bound) >= 0.
int clip(inout vec2 p[MAX_VERTS], int n, int axis, float bound, float s) {
    vec2 q[MAX_VERTS];
    int m = 0;
    for (int i = 0; i < n; ++i) {
        vec2 cur = p[i];
        vec2 nxt = p[(i + 1) % n];
        float dc = s * (cur[axis] - bound);
        float dn = s * (nxt[axis] - bound);
        if (dc >= 0.0) q[m++] = cur;
        if ((dc >= 0.0) != (dn >= 0.0)) q[m++] = mix(cur, nxt, dc / (dc - dn));
    }
    for (int i = 0; i < m; ++i) p[i] = q[i];
    return m;
}

float covered_area(vec2 lo) {
    // Work relative to the pixel corner: the shoelace sum then adds small
    // numbers, which float32 can do to ~1e-7 of a pixel instead of ~1e-4.
    vec2 p[MAX_VERTS];
    p[0] = g_a - lo; p[1] = g_b - lo; p[2] = g_c - lo;
    int n = 3;
    n = clip(p, n, 0, 0.0, 1.0);
    n = clip(p, n, 0, 1.0, -1.0);
    n = clip(p, n, 1, 0.0, 1.0);
    n = clip(p, n, 1, 1.0, -1.0);
    float twice = 0.0;
    for (int i = 0; i < n; ++i) {
        vec2 u = p[i], v = p[(i + 1) % n];
        twice += u.x * v.y - u.y * v.x;
    }
    return 0.5 * abs(twice);
}

void main() {
    float fraction = g_inv_area > 0.0 ? covered_area(floor(gl_FragCoord.xy)) * g_inv_area : 1.0;
    out_value = vec4(0.0);
    out_value[u_channel] = g_flux * fraction;
}
