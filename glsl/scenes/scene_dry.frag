#version 330
// A diffuse surface in the open: sun (no shadows) plus sky, the sky's share
// falling from all of it (facing up) to half (a vertical face).

#include "sky.glsl"

uniform sampler2D u_albedo;        // the albedo image of surfaces that have one

in vec3 v_normal;
in vec3 v_albedo;
out vec4 f_radiance;

void main() {
    vec3 n = normalize(v_normal);
    // Read in uniform control flow (its derivatives pick the MIP level), used if asked.
    vec3 image = texture(u_albedo, v_albedo.xy).rgb;
    vec3 albedo = v_albedo.z < 0.0 ? image : v_albedo;
    vec3 light = vec3(max(dot(n, u_to_sun), 0.0)) + sky_irradiance() * (0.5 + 0.5 * n.z);
    f_radiance = vec4(albedo / PI * light, 1.0);
}
