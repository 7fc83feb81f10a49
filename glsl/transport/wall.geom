#version 330
// One surface triangle near a wall: the part of its light that crosses this
// wall before it reaches the floor is put on the wall, where its rays meet it.
//
// The floor pass spreads the triangle's flux uniformly over its image on the
// floor plane and keeps the part inside the pool's footprint.  Here the same
// image is clipped to this wall's region of the floor plane: beyond the wall's
// line, and inside the sector bounded by the lines from the triangle's centre
// through the wall's two end corners (a ray that leaves through a neighbouring
// wall lands beyond that wall's end).  The four walls' regions and the
// footprint partition the plane, so floor + walls keep the triangle's flux.
// Every vertex of the clipped polygon carries its ray (start on the surface,
// end on the floor plane, interpolated along clipped edges) and moves to where
// that ray crosses the wall plane.  The polygon is cut into a fan; each fan
// triangle gets its floor-plane area share of the flux, attenuated over the
// path to the wall, and refract.frag adds its exact coverage.
//
// The crossing depth d_start / (d_start - d_end) is not linear across a
// triangle, least so for the near-vertical rays of triangles touching the wall
// (where overhead-sun wall light comes from), so there (compiled with SPLIT,
// for the cells next to the wall) each triangle is first split at its edge
// midpoints into four; the floor-plane image is affine, so the four pieces tile
// it exactly and the energy split is unchanged.  Elsewhere the triangle is one
// piece: llvmpipe's cost follows the declared output size, not the used one.
//
// Wall frame, in pixels: a along the wall, left to right as seen from inside
// the pool; d from the wall plane into the pool; v down from the still water
// line.  Floor pixel positions p = (col, row) map to a = dot(u_wall_along, p) +
// u_wall_origin.x and d = dot(u_wall_inward, p) + u_wall_origin.y.

layout(triangles) in;
#ifdef SPLIT
layout(triangle_strip, max_vertices = 64) out;  // 4 pieces x 4 fan triangles x 4
#else
layout(triangle_strip, max_vertices = 16) out;  // 4 fan triangles x 4
#endif

uniform vec3 u_sun_dir;
uniform float u_pixel_size;    // m
uniform float u_cell_size;     // lattice spacing (m)
uniform float u_depth;         // m
uniform float u_absorption;    // Beer-Lambert coefficient (1/m) for this channel
uniform vec2 u_wall_along;     // floor pixel -> a (whole numbers: a quarter turn)
uniform vec2 u_wall_inward;    // floor pixel -> d
uniform vec2 u_wall_origin;    // a, d of floor pixel (0, 0)
uniform float u_wall_length;   // pixels along the wall

in vec2 v_cell[];
in float v_height[];
in vec2 v_base[];
in vec2 v_shift[];
in float v_transmittance[];
in float v_path[];

#include "coverage.glsl"
#include "facet.glsl"

const int MAX_POLY = 8;        // a triangle clipped by three half-planes has <= 6
const float EDGE = 1e-3;       // pixels

// Polygon vertices: (floor hit a, d; surface start a, d) relative to the
// anchor, and (surface height (m), path to the floor plane (m)).
vec4 ray[MAX_POLY];
vec2 zp[MAX_POLY];
int count;

vec2 wall_frame(vec2 floor_px) {
    return vec2(dot(u_wall_along, floor_px), dot(u_wall_inward, floor_px));
}

// Keep the part of the polygon where h.x * a + h.y * d + h.z >= 0 (floor hits).
void clip(vec3 h) {
    vec4 kept_ray[MAX_POLY];
    vec2 kept_zp[MAX_POLY];
    int kept = 0;
    for (int i = 0; i < count; ++i) {
        int j = i + 1 == count ? 0 : i + 1;
        float fi = dot(h, vec3(ray[i].xy, 1.0)), fj = dot(h, vec3(ray[j].xy, 1.0));
        if (fi >= 0.0) {
            kept_ray[kept] = ray[i]; kept_zp[kept] = zp[i]; ++kept;
        }
        if ((fi >= 0.0) != (fj >= 0.0)) {
            float t = fi / (fi - fj);
            kept_ray[kept] = mix(ray[i], ray[j], t); kept_zp[kept] = mix(zp[i], zp[j], t);
            ++kept;
        }
    }
    for (int i = 0; i < kept; ++i) { ray[i] = kept_ray[i]; zp[i] = kept_zp[i]; }
    count = kept;
}

// Where vertex i's ray crosses the wall plane: (a relative to anchor_a, v) in
// wall pixels, clamped to the wall, and the in-water path length (m) to it.
vec3 on_wall(int i, vec2 anchor, float anchor_a) {
    float d_end = anchor.y + ray[i].y, d_start = anchor.y + ray[i].w;
    float s = clamp(d_start / max(d_start - d_end, 1e-6), 0.0, 1.0);
    float a = (anchor.x - anchor_a) + mix(ray[i].z, ray[i].x, s);
    float z = zp[i].x;
    float v = (-z + s * (u_depth + z)) / u_pixel_size;
    // Kept a hair inside the map, so that light squeezed onto an edge (a point
    // deposit in the pixel holding it) is not dropped past the last pixel.
    return vec3(clamp(a, -anchor_a, u_wall_length - anchor_a - EDGE),
                clamp(v, 0.0, u_depth / u_pixel_size - EDGE), s * zp[i].y);
}

// Per triangle: the anchor's wall frame position, the whole-pixel anchor on the
// wall map, the three clipping half-planes, flux density, floor-plane image area.
vec2 anchor;
float anchor_a;
vec3 planes[3];
float density;
float image;

// One piece (a, b, c) of the triangle: clip it to the wall's region, put it on the wall.
void piece(vec4 a, vec4 b, vec4 c, vec2 qa, vec2 qb, vec2 qc) {
    ray[0] = a; ray[1] = b; ray[2] = c;
    zp[0] = qa; zp[1] = qb; zp[2] = qc;
    count = 3;
    for (int k = 0; k < 3; ++k) clip(planes[k]);
    if (count == 0) return;
    vec2 wall_anchor = vec2(anchor_a, 0.0);
    vec3 p0 = on_wall(0, anchor, anchor_a);
    for (int k = 1; k + 1 < count; ++k) {
        float share = 0.5 * abs(cross2(ray[k].xy - ray[0].xy, ray[k + 1].xy - ray[0].xy))
                    / image;
        vec3 p1 = on_wall(k, anchor, anchor_a), p2 = on_wall(k + 1, anchor, anchor_a);
        float kept = (exp(-u_absorption * p0.z) + exp(-u_absorption * p1.z)
                      + exp(-u_absorption * p2.z)) / 3.0;
        emit_image(wall_anchor, p0.xy, p1.xy, p2.xy, density * share * kept);
    }
}

void main() {
    anchor = wall_frame(v_base[0]) + u_wall_origin;
    vec4 r[3];
    vec2 q[3];
    for (int i = 0; i < 3; ++i) {
        vec2 start = wall_frame(v_base[i] - v_base[0]);
        r[i] = vec4(start + wall_frame(v_shift[i]), start);
        q[i] = vec2(v_height[i], v_path[i]);
    }
    // No floor hit beyond the wall's line: all of this light stays on the floor.
    if (anchor.y + min(r[0].y, min(r[1].y, r[2].y)) >= 0.0) return;
    float flux = sun_facing_area()
               * (v_transmittance[0] + v_transmittance[1] + v_transmittance[2]) / 3.0;
    if (flux <= 0.0) return;
    image = 0.5 * abs(cross2(r[1].xy - r[0].xy, r[2].xy - r[0].xy));
    density = flux / (u_pixel_size * u_pixel_size);
    anchor_a = floor(anchor.x);

    // The sector through the wall's ends, seen from the triangle's centre S.
    vec2 centre = (r[0].zw + r[1].zw + r[2].zw) / 3.0;             // relative to anchor
    vec2 s_abs = anchor + centre;
    float rest = u_wall_length - s_abs.x;
    planes[0] = vec3(0.0, -1.0, -anchor.y);                            // beyond the wall
    planes[1] = vec3(s_abs.y, -s_abs.x, anchor.x * centre.y - centre.x * anchor.y);  // a* >= 0
    planes[2] = vec3(-s_abs.y, -rest, rest * centre.y + centre.x * s_abs.y);  // a* <= length

    if (image < DEGENERATE) {  // a point: all of it or none, as on the floor
        ray[0] = (r[0] + r[1] + r[2]) / 3.0;
        zp[0] = (q[0] + q[1] + q[2]) / 3.0;
        count = 1;
        for (int k = 0; k < 3; ++k) clip(planes[k]);
        if (count == 1) {
            vec3 p = on_wall(0, anchor, anchor_a);
            emit_image(vec2(anchor_a, 0.0), p.xy, p.xy, p.xy, density * exp(-u_absorption * p.z));
        }
        return;
    }
#ifdef SPLIT
    vec4 r01 = 0.5 * (r[0] + r[1]), r12 = 0.5 * (r[1] + r[2]), r20 = 0.5 * (r[2] + r[0]);
    vec2 q01 = 0.5 * (q[0] + q[1]), q12 = 0.5 * (q[1] + q[2]), q20 = 0.5 * (q[2] + q[0]);
    piece(r[0], r01, r20, q[0], q01, q20);
    piece(r01, r[1], r12, q01, q[1], q12);
    piece(r20, r12, r[2], q20, q12, q[2]);
    piece(r01, r12, r20, q01, q12, q20);
#else
    piece(r[0], r[1], r[2], q[0], q[1], q[2]);
#endif
}
