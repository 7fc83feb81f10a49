#version 430
// tests/test_ports.py: the mip levels that GL made of the atlas, texel by texel, so
// that the ports read the very texels the GLSL reads.
layout(local_size_x = 16, local_size_y = 16) in;
uniform highp sampler2DArray u_atlas;
uniform int u_level;
layout(std430, binding = 0) writeonly buffer levels { vec4 texels[]; };
void main() {
    ivec3 size = textureSize(u_atlas, u_level);
    ivec3 at = ivec3(gl_GlobalInvocationID);
    if (at.x >= size.x || at.y >= size.y) return;
    texels[(at.z * size.y + at.y) * size.x + at.x] = texelFetch(u_atlas, at, u_level);
}
