#version 330
// The instanced water tiles: each fragment's mean normal from its variant's
// normals, filtered to the pixel's footprint (mipmaps), and the variance of the
// slopes the pixel averages, then shaded as the sea.
#include "sky.glsl"
#include "underwater.glsl"
uniform sampler2DArray u_water;   // as in ocean.vert
uniform vec4 u_patch;             // the instanced tiles' (x0, y0, x1, y1), m
uniform float u_fade_m;           // m: the border strip that blends into the sea beyond
uniform float u_tile_size;        // L, m
#include "ocean_sea.glsl"
#ifdef OCEAN_SHALLOW
// The floor under cell (col, row) takes the light of that cell's tile variant
// (the cells' variants given by the host: CAUSTICS_VARIANT_CACHE), the bake's maps
// of this frame as the lookup's one atlas layer; beyond the tiles, their mean.
#define CAUSTICS_VARIANT_CACHE 1
#include "library/caustics_mapping.glsl"
uniform vec3 u_floor_mean;        // the floor's mean irradiance, in the sun's
uniform vec3 u_sun_path;          // the sun's light left on its way down (absorption the
                                  // bake's maps do not hold)

vec3 floor_light(vec3 hit) {
    // Cells east and south of the window's north-west corner; map pixels for the
    // footprint, along the screen's axes (derivatives: uniform control flow).
    float tile_px = float(texelFetch(caustics_table, ivec2(0, CAUSTICS_ROW_HEADER), 0).y);
    vec2 at = vec2(hit.x - u_patch.x, u_patch.w - hit.y) / u_tile_size;
    vec2 px = at * tile_px;
    vec3 lookup = caustics_irradiance_filtered(ivec2(floor(at)), fract(at), 0.0,
                                               dFdx(px), dFdy(px));
    bool inside = all(greaterThanEqual(hit.xy, u_patch.xy)) && all(lessThan(hit.xy, u_patch.zw));
    return u_sun_path * (inside ? lookup : u_floor_mean);
}
#endif

in vec3 v_world;
in vec2 v_uv;
flat in int v_layer;

out vec4 f_radiance;

void main() {
    vec3 mean_normal = texture(u_water, vec3(v_uv, float(v_layer))).xyz;
    // The slopes a pixel averages: those the mipmap's texel averaged (a mean of
    // unit normals is 1 - s2 / 2 long, s2 their mean squared slope about it:
    // Toksvig 2005) and those it spans beyond one texel, the filtered normal's
    // change across the pixel (a box's variance, 1/12 of its width squared).
    float filtered = 2.0 * max(1.0 - length(mean_normal), 0.0);
    vec3 across_x = dFdx(mean_normal), across_y = dFdy(mean_normal);
    float spanned = (dot(across_x, across_x) + dot(across_y, across_y)) / 12.0;
    // Shared between the axes as the tiles' own slopes share theirs (evenly by still water).
    vec2 share = (u_far_slopes + 1e-9) / (u_far_slopes.x + u_far_slopes.y + 2e-9);
    vec2 variance = (filtered + spanned) * share;
    // Towards the patch's border its normals fade into the statistics of the sea
    // beyond (ocean_far.frag), so the edge of the tiles is no visible line.
    vec2 inside = min(v_world.xy - u_patch.xy, u_patch.zw - v_world.xy);
    float border = smoothstep(0.0, u_fade_m, min(inside.x, inside.y));
    f_radiance = vec4(sea_radiance(v_world, mix(u_far_normal, mean_normal, border),
                                   mix(u_far_slopes, variance, border)), 1.0);
}
