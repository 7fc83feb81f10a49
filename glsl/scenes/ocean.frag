#version 330
// The instanced water tiles: each fragment's normal from its variant's normals,
// filtered to the pixel's footprint (mipmaps), then shaded as the sea.
#include "sky.glsl"
#include "ocean_sea.glsl"

uniform sampler2DArray u_water;   // as in ocean.vert
uniform vec4 u_patch;             // the instanced tiles' (x0, y0, x1, y1), m
uniform float u_fade_m;           // m: the border strip that blends into the sea beyond

in vec3 v_world;
in vec2 v_uv;
flat in int v_layer;

out vec4 f_radiance;

void main() {
    vec3 mean_normal = texture(u_water, vec3(v_uv, float(v_layer))).xyz;
    // Towards the patch's border its normals fade into the statistics of the sea
    // beyond (ocean_far.frag), so the edge of the tiles is no visible line.
    vec2 inside = min(v_world.xy - u_patch.xy, u_patch.zw - v_world.xy);
    float border = smoothstep(0.0, u_fade_m, min(inside.x, inside.y));
    f_radiance = vec4(sea_radiance(v_world, mix(u_far_normal, mean_normal, border)), 1.0);
}
