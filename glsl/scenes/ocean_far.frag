#version 330
// Everything behind the instanced tiles, one full-screen pass drawn first: the sky
// above the horizon, and below it the sea beyond the tiles, the still plane z = 0
// shaded with the statistics of the tiles' slopes (their mean normal and variance), out
// to the horizon where the haze makes it the sky's horizon colour.
#include "sky.glsl"
#include "underwater.glsl"
#include "ocean_sea.glsl"
#ifdef OCEAN_SHALLOW
uniform vec3 u_floor_mean;               // as in ocean.frag: the floor beyond the tiles
uniform vec3 u_sun_path;
vec3 floor_light(vec3 hit) {
    return u_sun_path * u_floor_mean;
}
#endif

uniform mat4 u_inverse_view_projection;  // clip -> world
uniform vec2 u_picture;                  // (width, height), pixels

out vec4 f_radiance;

void main() {
    vec4 clip = vec4(2.0 * gl_FragCoord.xy / u_picture - 1.0, 1.0, 1.0);
    vec4 far = u_inverse_view_projection * clip;
    vec3 dir = normalize(far.xyz / far.w - u_eye);
    if (dir.z >= 0.0) {
        f_radiance = vec4(sky_radiance(dir) + sun_radiance(dir, 1.0), 1.0);
    } else {
        f_radiance = vec4(sea_radiance(u_eye - dir * (u_eye.z / dir.z), u_far_normal,
                                       u_far_slopes), 1.0);
    }
}
