#version 330
// Adds one texel of a tile's caustic map to the floor pixel it lands on; the
// target is float32 with ONE, ONE blending, so light a tile throws onto its
// neighbours is summed where it lands.  texelFetch is nearest sampling by
// integer address: the quad sits on pixel boundaries, so every fragment reads
// exactly the texel of its own pixel and the sum is exact (no filtering).

uniform sampler2DArray u_maps; // one layer per baked tile used, irradiance

flat in ivec2 v_map_origin;
flat in int v_layer;

out vec4 out_irradiance;

void main() {
    ivec2 texel = ivec2(gl_FragCoord.xy) - v_map_origin;
    // Mono maps are R32F: .gb read 0, and an R32F target keeps only .r anyway.
    out_irradiance = vec4(texelFetch(u_maps, ivec3(texel, v_layer), 0).rgb, 0.0);
}
