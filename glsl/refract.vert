#version 330
// One surface vertex: refract the sunlight through its normal (Snell's law) and
// follow the refracted ray down to the floor plane z = -u_depth.
// World units are metres, z up; floor positions leave in map pixels (row-down).

uniform vec3 u_sun_dir;        // unit direction the light travels (z < 0: downwards)
uniform float u_ior;           // refractive index of water for this channel
uniform float u_depth;         // floor depth below the still surface (m)
uniform float u_absorption;    // Beer-Lambert coefficient (1/m) for this channel
uniform bool u_fresnel;        // weight by the Fresnel transmittance
uniform vec2 u_map_origin;     // world (x, y) of the map's north-west corner (m)
uniform float u_pixel_size;    // map pixel side (m)

in vec2 in_xy;                 // surface vertex, world x east / y north (m)
in vec3 in_surface;            // (height (m), dh/dx, dh/dy)

out vec3 v_surface;            // world position of the surface vertex (m)
out vec2 v_floor;              // where its refracted ray meets the floor (map pixels)
out float v_weight;            // transmittance x attenuation carried by the ray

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
    vec2 floor_xy = in_xy + path * t.xy;

    float weight = u_fresnel ? fresnel_transmittance(cos_i, cos_t, u_ior) : 1.0;
    weight *= exp(-u_absorption * path);

    v_surface = vec3(in_xy, h);
    v_floor = vec2(floor_xy.x - u_map_origin.x, u_map_origin.y - floor_xy.y) / u_pixel_size;
    v_weight = weight;
    gl_Position = vec4(0.0);  // placed by the geometry shader
}
