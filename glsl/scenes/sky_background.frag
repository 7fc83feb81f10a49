#version 330
// The sky behind a scene: each pixel's view direction from the inverse camera
// matrices (after fullscreen.vert), the sun's disc at its true size.

#include "sky.glsl"

uniform mat4 u_inverse_view_projection;  // clip -> world
uniform vec2 u_viewport;                 // pixels (width, height)

out vec4 f_radiance;

void main() {
    vec2 ndc = 2.0 * gl_FragCoord.xy / u_viewport - 1.0;
    vec4 near = u_inverse_view_projection * vec4(ndc, -1.0, 1.0);
    vec4 far = u_inverse_view_projection * vec4(ndc, 1.0, 1.0);
    vec3 dir = normalize(far.xyz / far.w - near.xyz / near.w);
    f_radiance = vec4(sky_radiance(dir) + sun_radiance(dir, 1.0), 1.0);
}
