#version 330
// One water tile of the open sea per instance (Stam 1997, Fig. 9), drawn with the
// grid of every u_step-th vertex of the bake's (N+1)^2 (its level of detail),
// lifted by the height of the tile variant its cell holds.  Instance k of a draw
// is the cell u_order lists at u_first + k; the cell (row, col) covers
// x in [col L, (col+1) L] and y in [(rows-1-row) L, (rows-row) L], vertex (i, j)
// of it x = x0 + j L/N, y = y1 - i L/N (the package conventions).

uniform isampler2D u_cells;       // tile variant of each cell: texel (col, row)
uniform isampler2D u_steps;       // each cell's grid step (0: not drawn): texel (col, row)
uniform isampler2D u_order;       // cells drawn, (row << 16) | col; entry k at texel
                                  // (k & (2^u_order_bits - 1), k >> u_order_bits)
uniform sampler2DArray u_water;   // layer = variant: unit normal (xyz), height (w, m); texel (j, i)
uniform int u_order_bits;         // log2 of u_order's width
uniform int u_first;              // this draw's first entry of u_order
uniform int u_step;               // this draw's grid step, in the bake's vertices (2^k)
uniform int u_tile_res;           // N, lattice steps per tile edge
uniform float u_tile_size;        // L, m
uniform mat4 u_view;              // world -> camera (pyrr's, read column-major)
uniform mat4 u_projection;

in ivec2 in_vertex;               // (column j, row i) of the bake's grid

out vec3 v_world;                 // m
out vec2 v_uv;                    // the vertex's texel centre in its variant's layer
flat out int v_layer;

// The coarser of this tile's grid step and its neighbour's across one edge (the
// neighbour ``towards``; none, or one not drawn, leaves this tile's own).
int edge_step(ivec2 cell, ivec2 towards, ivec2 window) {
    ivec2 other = cell + towards;
    if (any(lessThan(other, ivec2(0))) || any(greaterThanEqual(other, window))) {
        return u_step;
    }
    return max(u_step, texelFetch(u_steps, other, 0).r);
}

// Index t along an edge moved to the nearest vertex of a grid of ``step`` (a power of
// two: masks and shifts, as below, cost llvmpipe's vertex shader less than divisions).
int snapped(int t, int step) {
    return (t + (step >> 1)) & ~(step - 1);
}

void main() {
    ivec2 window = textureSize(u_cells, 0);
    int k = u_first + gl_InstanceID;
    int entry = texelFetch(u_order, ivec2(k & ((1 << u_order_bits) - 1), k >> u_order_bits),
                            0).r;
    ivec2 cell = ivec2(entry & 0xFFFF, entry >> 16);
    v_layer = texelFetch(u_cells, cell, 0).r;
    // Seams: an edge's vertices move onto the coarser grid of the two tiles that share
    // it, so both draw it as the same segments between the same vertices (the finer
    // tile's last row of cells fans into them): no crack where levels meet.
    ivec2 vertex = in_vertex;
    if (vertex.x == 0) {
        vertex.y = snapped(vertex.y, edge_step(cell, ivec2(-1, 0), window));
    } else if (vertex.x == u_tile_res) {
        vertex.y = snapped(vertex.y, edge_step(cell, ivec2(1, 0), window));
    }
    if (vertex.y == 0) {
        vertex.x = snapped(vertex.x, edge_step(cell, ivec2(0, -1), window));
    } else if (vertex.y == u_tile_res) {
        vertex.x = snapped(vertex.x, edge_step(cell, ivec2(0, 1), window));
    }
    float height = texelFetch(u_water, ivec3(vertex, v_layer), 0).w;
    vec2 corner = vec2(cell.x, window.y - cell.y);  // the tile's north-west corner, in tiles
    vec2 xy = u_tile_size * (corner + vec2(vertex.x, -vertex.y) / float(u_tile_res));
    v_world = vec3(xy, height);
    v_uv = (vec2(vertex) + 0.5) / float(u_tile_res + 1);
    gl_Position = u_projection * u_view * vec4(v_world, 1.0);
}
