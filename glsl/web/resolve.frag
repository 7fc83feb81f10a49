#version 330
// The web page's last pass (after common/fullscreen.vert): each canvas pixel the mean
// of its u_supersample x u_supersample rays in the scene's float target, as
// caustics.scenes.pool reduces its picture, then the tone curve of every picture.

#include "common/tone.glsl"

uniform sampler2D u_rays;      // linear radiance, u_supersample^2 texels a pixel
uniform int u_supersample;     // rays per pixel side
uniform float u_exposure;      // linear multiplier before the curve

out vec4 f_colour;

void main() {
    ivec2 first = ivec2(gl_FragCoord.xy) * u_supersample;
    vec3 sum = vec3(0.0);
    for (int y = 0; y < u_supersample; ++y)
        for (int x = 0; x < u_supersample; ++x)
            sum += texelFetch(u_rays, first + ivec2(x, y), 0).rgb;
    f_colour = vec4(caustics_tone(sum / float(u_supersample * u_supersample), u_exposure), 1.0);
}
