#version 330
// Raster floor of the benchmarks: the cheapest fragment that still adds into the
// float32 target with ONE, ONE blending, as the bake's fragments do.
out vec4 out_value;

void main() {
    out_value = vec4(1.0);
}
