#version 330
// The tests' probe of the scenes' light (tests/test_sky.py): texel i of u_input
// in, texel i out, through sky_radiance (u_mode 0: a direction in), sun_radiance
// (1) or caustics_tone (2: a linear colour in, at u_exposure).
#include "scenes/sky.glsl"
#include "common/tone.glsl"

uniform sampler2D u_input;
uniform int u_mode;
uniform float u_exposure;

out vec4 f_value;

void main() {
    vec3 value = texelFetch(u_input, ivec2(gl_FragCoord.xy), 0).xyz;
    vec3 result = u_mode == 0 ? sky_radiance(value)
                : u_mode == 1 ? sun_radiance(value, 1.0)
                : caustics_tone(value, u_exposure);
    f_value = vec4(result, 1.0);
}
