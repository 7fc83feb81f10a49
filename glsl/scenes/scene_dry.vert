#version 330
// A dry, flat-shaded surface of a scene (the deck around a pool, its walls above
// the water): world position, normal and albedo per vertex.

uniform mat4 u_view_projection;    // world -> clip

in vec3 in_position;               // m, world
in vec3 in_normal;                 // unit
in vec3 in_albedo;                 // linear RGB, or (u, v, -1): u_albedo's texel at (u, v)

out vec3 v_normal;
out vec3 v_albedo;

void main() {
    v_normal = in_normal;
    v_albedo = in_albedo;
    gl_Position = u_view_projection * vec4(in_position, 1.0);
}
