#version 330
// One surface vertex: refract the sunlight through its normal (Snell's law) and
// follow the refracted ray down to the floor plane z = -u_depth.
// World units are metres, z up.  Floor positions leave in map pixels (x east,
// y down = south) split in two: the vertex's own pixel position, exact because
// the lattice is aligned with the pixel grid, plus the ray's small lateral
// displacement.  Differences of nearby vertices then keep full float32
// precision however large the map (a whole pool in one pass included).

uniform vec3 u_sun_dir;        // unit direction the light travels (z < 0: downwards)
uniform float u_ior;           // refractive index of water for this channel
uniform float u_depth;         // floor depth below the still surface (m)
uniform float u_absorption;    // Beer-Lambert coefficient (1/m) for this channel
uniform bool u_fresnel;        // weight by the Fresnel transmittance
uniform float u_pixel_size;    // map pixel side (m)
uniform vec2 u_grid_pixels;    // map pixel position of vertex (row 0, col 0): whole pixels
uniform float u_cell_pixels;   // lattice spacing in map pixels
// Pool walls standing above the water (caustics.transport.walls.Deck) shade the surface
// near the sunward walls.  u_shade: CAUSTICS_SHADE_NONE no walls (a bake's tile),
// _LIT keep the light that clears them, _BLOCKED keep only the light they block.
// BEGIN GENERATED constants
#ifndef CAUSTICS_SHARED
#define CAUSTICS_SHARED
#define CAUSTICS_WALL_NORTH 0
#define CAUSTICS_WALL_EAST 1
#define CAUSTICS_WALL_SOUTH 2
#define CAUSTICS_WALL_WEST 3
#define CAUSTICS_WALLS 4
#define CAUSTICS_SHADE_NONE 0
#define CAUSTICS_SHADE_LIT 1
#define CAUSTICS_SHADE_BLOCKED 2
#define CAUSTICS_TABLE_WIDTH 256
#define CAUSTICS_TABLE_ROWS 20
#define CAUSTICS_ROW_CODES 16
#define CAUSTICS_ROW_SLOTS 17
#define CAUSTICS_ROW_SIZES 18
#define CAUSTICS_ROW_HEADER 19
#define CAUSTICS_TRANSFER_LINEAR 0
#define CAUSTICS_TRANSFER_SQRT 1
#define CAUSTICS_MAX_REACH 2
#define CAUSTICS_STAR_BASE 8
#define CAUSTICS_VARIANT_BASE 64
#endif
// END GENERATED constants
uniform int u_shade;
uniform float u_freeboard;     // wall height above the still water line (m)
uniform vec2 u_pool_size;      // pool extent east, north (m); its south-west corner is 0
uniform vec2 u_map_origin;     // world (x, y) of the map's north-west corner (m)
uniform float u_cell_size;     // lattice spacing (m)

in vec2 in_cell;               // lattice position (col, row) of the vertex
in vec3 in_surface;            // (height (m), dh/dx, dh/dy)

out vec2 v_cell;
out float v_height;            // m
out vec2 v_base;               // pixel position of the undisplaced vertex (exact)
out vec2 v_shift;              // lateral displacement of its ray on the floor (pixels)
out float v_weight;            // transmittance x attenuation carried by the ray
out float v_transmittance;     // Fresnel x wall shade, no absorption (wall.geom attenuates)
out float v_path;              // in-water length (m) of the ray to the floor plane

// The share of the sunlight around surface point (x, y, h) that passed over the
// walls: 1 in the light, 0 in their shade, and across the shade's edge a ramp one
// lattice cell wide, so the triangles' mean weights place the edge within the
// cell instead of at the nearest vertex.
float clears_walls(vec2 base_pixels, float h) {
    vec2 xy = u_map_origin + vec2(base_pixels.x, -base_pixels.y) * u_pixel_size;
    vec2 back = -u_sun_dir.xy;                // towards the sun, seen from above
    if (back == vec2(0.0)) return 1.0;        // overhead: walls shade nothing
    vec2 run = vec2(back.x > 0.0 ? (u_pool_size.x - xy.x) / back.x
                    : back.x < 0.0 ? xy.x / -back.x : 1e30,
                    back.y > 0.0 ? (u_pool_size.y - xy.y) / back.y
                    : back.y < 0.0 ? xy.y / -back.y : 1e30);
    // Back along the ray to where it entered the box: its height there.
    float top = h - min(run.x, run.y) * u_sun_dir.z;
    // Moving one metre away from that wall raises the crossing by -sun_z / |back|.
    float across = run.x < run.y ? abs(back.x) : abs(back.y);
    float beyond_edge = (top - u_freeboard) * across / -u_sun_dir.z;  // m on the surface
    return clamp(0.5 + beyond_edge / u_cell_size, 0.0, 1.0);
}

float fresnel_transmittance(float cos_i, float cos_t, float n) {
    // Exact unpolarised Fresnel for air (n = 1) into water (n).
    float rs = (cos_i - n * cos_t) / (cos_i + n * cos_t);
    float rp = (cos_t - n * cos_i) / (cos_t + n * cos_i);
    return 1.0 - 0.5 * (rs * rs + rp * rp);
}

void main() {
    float h = in_surface.x;
    vec3 normal = normalize(vec3(-in_surface.yz, 1.0));
    // A facet the sun sees from behind gets no direct light: grazing, T = 0.
    float cos_i = max(-dot(u_sun_dir, normal), 0.0);
    vec3 t = refract(u_sun_dir, normal, 1.0 / u_ior);
    float cos_t = -dot(t, normal);
    float path = (-u_depth - h) / t.z;                 // |t| = 1, so this is metres

    float weight = u_fresnel ? fresnel_transmittance(cos_i, cos_t, u_ior) : 1.0;
    v_base = u_grid_pixels + in_cell * u_cell_pixels;
    if (u_shade != CAUSTICS_SHADE_NONE) {
        float lit = clears_walls(v_base, h);
        weight *= u_shade == CAUSTICS_SHADE_LIT ? lit : 1.0 - lit;
    }
    v_weight = weight * exp(-u_absorption * path);
    v_transmittance = weight;
    v_path = path;
    v_cell = in_cell;
    v_height = h;
    v_shift = vec2(t.x, -t.y) * (path / u_pixel_size);
    gl_Position = vec4(0.0);  // placed by the geometry shader
}
