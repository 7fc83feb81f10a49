#version 330
// One surface vertex of one frame from its tile's temporal spectra: the
// harmonic sum  field = sum_h Re(S_h) w_h cos - Im(S_h) w_h sin  for height,
// dh/dx and dh/dy at once, captured by transform feedback into the vertex
// buffer that refract.vert reads as in_surface.  Nothing is rasterised.
//
// The phasors arrive already weighted and rounded once from float64 (the
// integer phase m f mod T is exact on the CPU), so the only float32 work here
// is 2H multiply-adds per output: see caustics/transport/evaluate.py for the error bound.

uniform sampler2DArray u_spectra;  // (2 cols, rows, H) RGB32F: texel (2 col, row, h) holds
                                   // Re S_h of (height m x frames, grad_x, grad_y), 2 col + 1 Im
uniform sampler2D u_phasors;       // (H, 1) RG32F: w_h (cos, sin) of this frame's phase
uniform int u_columns;             // vertices per row of the surface grid

out vec3 out_surface;              // (height (m), dh/dx, dh/dy): refract.vert's in_surface

void main() {
    int row = gl_VertexID / u_columns;
    int col = 2 * (gl_VertexID - row * u_columns);
    int harmonics = textureSize(u_phasors, 0).x;
    vec3 sum = vec3(0.0);
    for (int h = 0; h < harmonics; ++h) {
        vec2 phasor = texelFetch(u_phasors, ivec2(h, 0), 0).xy;
        vec3 re = texelFetch(u_spectra, ivec3(col, row, h), 0).xyz;
        vec3 im = texelFetch(u_spectra, ivec3(col + 1, row, h), 0).xyz;
        sum += phasor.x * re - phasor.y * im;
    }
    out_surface = sum;
}
