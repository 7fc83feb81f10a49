#version 330
// Photon splatting (benchmarks/photons.py): a photon adds its irradiance to the
// one pixel it lands in, with the bake's ONE, ONE float32 blending.
flat in float v_irradiance;

out vec4 out_value;

void main() {
    out_value = vec4(v_irradiance);
}
