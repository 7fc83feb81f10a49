#version 330
// One water tile of the open sea per instance (Stam 1997, Fig. 9): every instance
// draws the same (N+1)^2 vertex grid, lifted by the height of the tile variant its
// cell holds.  Instance k is cell (row k / columns, column k % columns) of the
// window, row 0 north; the cell (row, col) covers x in [col L, (col+1) L] and
// y in [(rows-1-row) L, (rows-row) L], vertex (i, j) of it x = x0 + j L/N,
// y = y1 - i L/N (the package conventions).

uniform isampler2D u_cells;       // tile variant of each cell: texel (col, row)
uniform sampler2DArray u_water;   // layer = variant: unit normal (xyz), height (w, m); texel (j, i)
uniform int u_tile_res;           // N, lattice steps per tile edge
uniform float u_tile_size;        // L, m
uniform mat4 u_view;              // world -> camera (pyrr's, read column-major)
uniform mat4 u_projection;

in ivec2 in_vertex;               // (column j, row i) of the shared grid

out vec3 v_world;                 // m
out vec2 v_uv;                    // the vertex's texel centre in its variant's layer
flat out int v_layer;

void main() {
    ivec2 window = textureSize(u_cells, 0);
    ivec2 cell = ivec2(gl_InstanceID % window.x, gl_InstanceID / window.x);
    v_layer = texelFetch(u_cells, cell, 0).r;
    float height = texelFetch(u_water, ivec3(in_vertex, v_layer), 0).w;
    vec2 corner = vec2(cell.x, window.y - cell.y);  // the tile's north-west corner, in tiles
    vec2 xy = u_tile_size * (corner + vec2(in_vertex.x, -in_vertex.y) / float(u_tile_res));
    v_world = vec3(xy, height);
    v_uv = (vec2(in_vertex) + 0.5) / float(u_tile_res + 1);
    gl_Position = u_projection * u_view * vec4(v_world, 1.0);
}
