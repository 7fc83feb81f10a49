#version 330
// One vertex of the pool's water mesh, displaced by the pool's own height map of
// this frame.  The map is a vertex grid (columns, rows), sample (col, row) at
// x = col * W / (columns - 1), y = H - row * H / (rows - 1); the mesh takes every
// u_mesh_step-th sample (the fragment shader reads the normals at full resolution).

uniform sampler2D u_height;        // m above the still water, one texel per sample
uniform vec2 u_pool_size;          // m: width (east), length (north)
uniform ivec2 u_vertices;          // the map's vertex grid (columns, rows)
uniform int u_mesh_step;           // map samples per mesh cell
uniform mat4 u_view_projection;    // world -> clip

out vec3 v_world;                  // m

void main() {
    int columns = (u_vertices.x - 1) / u_mesh_step + 1;
    ivec2 cell = ivec2(gl_VertexID % columns, gl_VertexID / columns) * u_mesh_step;
    vec2 step = u_pool_size / vec2(u_vertices - 1);
    vec2 xy = vec2(float(cell.x) * step.x, u_pool_size.y - float(cell.y) * step.y);
    v_world = vec3(xy, texelFetch(u_height, cell, 0).r);
    gl_Position = u_view_projection * vec4(v_world, 1.0);
}
