#version 330
// What a pixel of the pool's water shows: Fresnel's share of the sky and sun
// reflected, plus the rest refracted (Snell) into the pool box, whose floor or
// wall it meets is found analytically (the box's planes), shaded as albedo x
// (caustic irradiance + sky light, + the floor's light on a wall) and dimmed by
// Beer-Lambert along the way.  The floor's caustics come from the pool's floor
// image, or with CAUSTICS_FLOOR_LOOKUP defined from a tiles export, looked up at
// the hit point by caustics_mapping.glsl over the pool's cells of its seed's
// tiling (caustics_cells), filtered over the ray's footprint.
// Radiance in units of the sun's irradiance per steradian (see sky.glsl).

#include "sky.glsl"
#include "underwater.glsl"
#ifdef CAUSTICS_FLOOR_LOOKUP
#include "library/caustics_mapping.glsl"
uniform float u_time;              // s of the loop: the tiles' frames at that time
uniform float u_map_pixel;         // m, a caustic map pixel's side
#else
uniform sampler2D u_floor_light;   // irradiance / sun, texel row 0 north
#endif

uniform vec3 u_eye;                // m, the camera
uniform float u_ior;               // refractive index of the water
uniform float u_depth;             // m, floor below the still water
uniform vec2 u_pool_size;          // m: width (east), length (north)
uniform sampler2D u_normal;        // unit world normals on the vertex grid (as the heights)
uniform ivec2 u_vertices;          // that grid's (columns, rows)
uniform vec3 u_absorption;         // 1/m per channel, along the view ray and the sky light
uniform float u_glint_scale;       // the sun disc's solid angle in glints, x the sun's
uniform sampler2D u_wall_light_north;  // row 0 at the water line, columns left to right
uniform sampler2D u_wall_light_east;   //   as seen from inside the pool
uniform sampler2D u_wall_light_south;
uniform sampler2D u_wall_light_west;
uniform float u_wall_image_depth;  // m spanned by a wall image's rows
uniform sampler2D u_albedo;        // covers the floor (row 0 north), repeated on the walls
uniform vec3 u_floor_exitance;     // the floor's mean diffuse exitance / sun irradiance
// Each wall's left end at the water line (m), its unit "along" vector and its
// length (m), in the order north, east, south, west, as the pool's manifest has them.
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
// Wall k (CAUSTICS_WALL_NORTH, _EAST, _SOUTH, _WEST) of caustics.core.shared.WALLS:
uniform vec3 u_wall_left[CAUSTICS_WALLS];
uniform vec3 u_wall_along[CAUSTICS_WALLS];
uniform float u_wall_length[CAUSTICS_WALLS];

in vec3 v_world;
out vec4 f_radiance;

// Distance along unit d from p (inside the box) to the box's side planes x = 0, W
// and y = 0, L, and to the floor; 1e30 for a plane the ray runs parallel to.
vec3 exit_distances(vec3 p, vec3 d) {
    vec2 side = vec2(1e30);
    for (int k = 0; k < 2; ++k) {
        if (d[k] > 0.0) side[k] = (u_pool_size[k] - p[k]) / d[k];
        if (d[k] < 0.0) side[k] = -p[k] / d[k];
    }
    return vec3(side, d.z < 0.0 ? (-u_depth - p.z) / d.z : 1e30);
}

// The wall a ray leaving through a side meets.
int wall_of(vec3 t, vec3 d) {
    if (t.x < t.y) return d.x > 0.0 ? CAUSTICS_WALL_EAST : CAUSTICS_WALL_WEST;
    return d.y > 0.0 ? CAUSTICS_WALL_NORTH : CAUSTICS_WALL_SOUTH;
}

vec3 wall_light(int wall, vec2 uv) {
    // Every texture is read (uniform control flow keeps its derivatives defined).
    vec3 north = texture(u_wall_light_north, uv).rgb;
    vec3 east = texture(u_wall_light_east, uv).rgb;
    vec3 south = texture(u_wall_light_south, uv).rgb;
    vec3 west = texture(u_wall_light_west, uv).rgb;
    return wall == CAUSTICS_WALL_NORTH ? north : wall == CAUSTICS_WALL_EAST ? east
         : wall == CAUSTICS_WALL_SOUTH ? south : west;
}

// The floor's caustic irradiance at floor_uv (0 to 1 east, 0 to 1 south of the
// north-west corner), for a ray that meets the floor (``on_floor``).  Called in
// uniform control flow: the lookup's footprint is the derivatives of the floor
// position across the screen.
vec3 floor_light(vec2 floor_uv, bool on_floor) {
#ifdef CAUSTICS_FLOOR_LOOKUP
    vec2 px = floor_uv * u_pool_size / u_map_pixel;   // map pixels east, south
    vec2 dx = dFdx(px), dy = dFdy(px);
    // Its gradients given, the lookup may branch: a ray that meets a wall skips it.
    if (!on_floor) return vec3(0.0);
    float tile_px = float(texelFetch(caustics_table, ivec2(0, CAUSTICS_ROW_HEADER), 0).y);
    vec2 cells = px / tile_px;
    // The box's edge belongs to its last cell (a hit at x = W is not beyond the pool).
    ivec2 local = clamp(ivec2(floor(cells)), ivec2(0),
                        caustics_cells.zw - caustics_cells.xy - 1);
    return caustics_irradiance_filtered(caustics_cells.xy + local, cells - vec2(local),
                                        u_time, dx, dy);
#else
    return texture(u_floor_light, floor_uv).rgb;
#endif
}

// Radiance leaving the floor or wall point a refracted ray d from p reaches,
// arriving back at the surface (absorbed along the way).
vec3 pool_radiance(vec3 p, vec3 d) {
    vec3 t = exit_distances(p, d);
    float s = min(min(t.x, t.y), t.z);
    vec3 hit = p + s * d;
    bool on_floor = t.z <= min(t.x, t.y);
    int wall = wall_of(t, d);
    vec3 left = u_wall_left[wall], along = u_wall_along[wall];
    float run = dot(hit - left, along);
    vec2 floor_uv = vec2(hit.x, u_pool_size.y - hit.y) / u_pool_size;
    vec2 wall_uv = vec2(run / u_wall_length[wall], -hit.z / u_wall_image_depth);
    vec3 on_floor_light = floor_light(floor_uv, on_floor);
    vec3 light = on_floor ? on_floor_light : wall_light(wall, wall_uv);
    vec2 albedo_uv = on_floor ? floor_uv : vec2(run, -hit.z) / u_pool_size;
    vec3 albedo = texture(u_albedo, albedo_uv).rgb;
    // The sky through the surface: all of it on the floor, half on a wall.  A wall
    // also faces the lit floor, half its view (an infinite floor's view factor),
    // whose light comes up through the water from below.
    vec3 sky = sky_irradiance() * SKY_TRANSMITTANCE * exp(u_absorption * hit.z)
               * (on_floor ? 1.0 : 0.5);
    vec3 bounce = on_floor ? vec3(0.0)
                           : 0.5 * u_floor_exitance * exp(-u_absorption * (u_depth + hit.z));
    return albedo / PI * (light + sky + bounce) * exp(-u_absorption * s);
}

void main() {
    vec3 view = normalize(v_world - u_eye);
    // Sample (col, row) of the grid is texel centre ((col, row) + 0.5) / (columns, rows).
    vec2 grid = vec2(v_world.x, u_pool_size.y - v_world.y) / u_pool_size
                * vec2(u_vertices - 1);
    vec3 normal = normalize(texture(u_normal, (grid + 0.5) / vec2(u_vertices)).xyz);
    float cos_i = max(-dot(view, normal), 0.0);
    float reflectance = fresnel_reflectance(cos_i, 1.0, u_ior);
    vec3 mirrored = reflect(view, normal);
    vec3 reflected = sky_radiance(mirrored) + sun_radiance(mirrored, u_glint_scale);
    vec3 refracted = refract(view, normal, 1.0 / u_ior);
    // pool_radiance has its path's absorption already: no more water to cross.
    vec3 seen = through_surface(pool_radiance(v_world, refracted), 0.0, u_absorption,
                                reflectance, u_ior);
    f_radiance = vec4(reflectance * reflected + seen, 1.0);
}
