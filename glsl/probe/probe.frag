#version 330
// Writes the weight to every channel so R32F and RGBA32F targets can both be checked.
in float v_weight;
out vec4 out_value;

void main() {
    out_value = vec4(v_weight);
}
