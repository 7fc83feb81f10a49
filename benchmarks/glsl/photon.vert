#version 330
// Photon splatting, the benchmark the exact maps are compared with
// (benchmarks/photons.py): photon u_first + gl_VertexID starts at a jittered
// point of a u_strata grid of cells over the tile, uniform over its area.
// It lands where the piecewise-linear transport of its surface triangle puts
// that point: the barycentric mix of the triangle's refracted vertices (the
// bake's refract.vert outputs, captured into u_rays).  Its flux is the tile
// area it stands for x the triangle's sun-facing / horizontal area x its mean
// weight, so the splatted map converges to the bake's exact map.

uniform sampler2D u_rays;      // per vertex 3 RG texels: v_base, v_shift (pixels), (v_weight, v_height)
uniform int u_cells;           // lattice cells per row (and column)
uniform ivec2 u_strata;        // jitter grid columns, rows; photons per map = their product
uniform int u_first;           // first photon of this batch
uniform uint u_seed;
uniform vec3 u_sun_dir;
uniform float u_pixel_size;    // m
uniform float u_cell_size;     // lattice spacing (m)
uniform vec2 u_map_pixels;     // map width, height in pixels

flat out float v_irradiance;   // the photon's flux / pixel area

vec2 v_cell[3];                // what facet.glsl reads
float v_height[3];

#include "transport/facet.glsl"

uint pcg(uint v) {             // PCG hash (Jarzynski and Olano 2020)
    uint state = v * 747796405u + 2891336453u;
    uint word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

vec2 jitter(uint photon) {
    uint a = pcg(photon ^ u_seed), b = pcg(a);
    return vec2(a >> 8u, b >> 8u) / 16777216.0;
}

vec2 floor_point(ivec2 v, out float weight) {
    vec2 base = texelFetch(u_rays, ivec2(3 * v.y, v.x), 0).xy;
    vec2 shift = texelFetch(u_rays, ivec2(3 * v.y + 1, v.x), 0).xy;
    vec2 wh = texelFetch(u_rays, ivec2(3 * v.y + 2, v.x), 0).xy;
    weight = wh.x;
    return base + shift;
}

void main() {
    int photon = u_first + gl_VertexID;
    int row = photon / u_strata.x;
    vec2 lattice = (vec2(photon - row * u_strata.x, row) + jitter(uint(photon)))
                   * float(u_cells) / vec2(u_strata);  // (col, row) in cells
    ivec2 cell = min(ivec2(lattice), ivec2(u_cells - 1));
    vec2 f = lattice - vec2(cell);
    // grid_triangles' split: (i,j),(i+1,j),(i,j+1) below the diagonal, else the other.
    bool first = f.x + f.y < 1.0;
    ivec2 o = ivec2(cell.y, cell.x);
    ivec2 v0 = first ? o : o + ivec2(1, 1);
    ivec2 v1 = o + ivec2(1, 0), v2 = o + ivec2(0, 1);
    vec2 w = first ? f : 1.0 - f.yx;                // weights of v2 (x) and v1 (y)
    float w0, w1, w2;
    vec2 p0 = floor_point(v0, w0), p1 = floor_point(v1, w1), p2 = floor_point(v2, w2);
    vec2 p = p0 + w.y * (p1 - p0) + w.x * (p2 - p0);
    ivec2 vs[3] = ivec2[3](v0, v1, v2);
    for (int k = 0; k < 3; ++k) {
        v_cell[k] = vec2(vs[k].y, vs[k].x);
        v_height[k] = texelFetch(u_rays, ivec2(3 * vs[k].y + 2, vs[k].x), 0).y;
    }
    float horizontal = 0.5 * u_cell_size * u_cell_size;
    float tile_area = float(u_cells * u_cells) * u_cell_size * u_cell_size;
    float flux = sun_facing_area() / horizontal * (w0 + w1 + w2) / 3.0
                 * tile_area / float(u_strata.x * u_strata.y);
    v_irradiance = flux / (u_pixel_size * u_pixel_size);
    gl_Position = vec4(2.0 * p / u_map_pixels - 1.0, 0.0, 1.0);
    gl_PointSize = 1.0;
}
