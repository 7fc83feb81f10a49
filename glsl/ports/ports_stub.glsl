// Appended to caustics_mapping.glsl (after #version 450) to translate it
// (caustics.exports.ports): a library has no entry point, so this one calls the
// three entry points and keeps their results in a private variable, which the
// tools cannot drop as unused.  The ports leave it out.
layout(local_size_x = 1) in;
vec4 caustics_port_sink;
void main() {
    caustics_port_sink = vec4(caustics_irradiance(ivec2(0), vec2(0.0), 0.0),
                              float(caustics_tile(ivec2(0), 0u)))
        + vec4(caustics_irradiance_filtered(ivec2(0), vec2(0.0), 0.0, vec2(0.0), vec2(0.0)), 0.0);
}
