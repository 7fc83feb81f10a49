#version 330
// Pass-through: positions are already in clip space; each vertex carries a weight.
in vec2 in_position;
in float in_weight;
out float v_weight;

void main() {
    gl_Position = vec4(in_position, 0.0, 1.0);
    v_weight = in_weight;
}
