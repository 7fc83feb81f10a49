#version 330
// One surface triangle: its flux (area seen by the sun x mean transmittance) is
// spread uniformly over its refracted image on the floor.  The image's pixel
// bounding box is emitted as a quad; the fragment shader computes each pixel's
// exact overlap with the image, so energy is conserved for images of any size,
// sub-pixel and folded ones included (where caustics are brightest).

layout(triangles) in;
layout(triangle_strip, max_vertices = 4) out;

uniform vec3 u_sun_dir;
uniform float u_pixel_size;    // m
uniform float u_cell_size;     // lattice spacing (m)

in vec2 v_cell[];
in float v_height[];
in vec2 v_base[];
in vec2 v_shift[];
in float v_weight[];

#include "coverage.glsl"
#include "facet.glsl"

void main() {
    float flux = sun_facing_area() * (v_weight[0] + v_weight[1] + v_weight[2]) / 3.0;
    if (flux <= 0.0) return;
    vec2 a = v_shift[0];
    vec2 b = (v_base[1] - v_base[0]) + v_shift[1];
    vec2 c = (v_base[2] - v_base[0]) + v_shift[2];
    emit_image(v_base[0], a, b, c, flux / (u_pixel_size * u_pixel_size));
}
