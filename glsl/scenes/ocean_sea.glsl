// The open sea's radiance at a point of the water seen from the eye (include after
// sky.glsl): the sky and the sun reflected, Fresnel-weighted, the deep water's
// colour transmitted, and haze towards the horizon's colour with distance.
// Radiance in sky.glsl's unit (the sun's irradiance, per steradian).

uniform vec3 u_eye;              // m, world
uniform float u_ior;             // water's refractive index
uniform vec3 u_deep_water;       // radiance of the light that deep water sends up
uniform float u_haze_per_m;      // 1/m: the haze's extinction (0: clear air)
uniform vec3 u_far_normal;       // mean of the tiles' unit normals (length < 1)

// A mean of unit normals is shorter than 1: for small slopes |mean| = 1 - s2 / 2,
// s2 the mean squared slope |grad h|^2 of the normals it averages, and a reflected
// ray tilts by twice the normal: the reflected sun spreads into a Gaussian lobe
// of variance 2 s2 per axis (radians^2).  The glint is the sun's own disc
// (sky.glsl) with the weight the disc's variance has in the lobe's, and the
// lobe's Gaussian with the rest, both of irradiance 1: sun_radiance widened
// instead would be flat-topped, a slab of light over the far sea.
vec3 glint(vec3 reflected, float mean_length) {
    float disc = SUN_SOLID_ANGLE / (2.0 * PI);  // the disc's variance per axis
    float spread = 2.0 * max(2.0 * (1.0 - mean_length), 0.0);
    float variance = disc + spread;
    float angle2 = 2.0 * (1.0 - clamp(dot(reflected, u_to_sun), -1.0, 1.0));
    float lobe = exp(-0.5 * angle2 / variance) / (2.0 * PI * variance);
    return (disc / variance) * sun_radiance(reflected, 1.0) + vec3((spread / variance) * lobe);
}

vec3 horizon_radiance(vec3 view) {
    vec2 ahead = length(view.xy) > 0.0 ? normalize(view.xy) : vec2(1.0, 0.0);
    return sky_radiance(vec3(ahead, 0.0));
}

vec3 sea_radiance(vec3 world, vec3 mean_normal) {
    vec3 view = normalize(world - u_eye);
    float len = length(mean_normal);
    vec3 n = mean_normal / len;
    vec3 r = reflect(view, n);
    // A ray a steep facet reflects downwards meets the sea again: it sees the sky
    // above it rather than below the horizon.
    r.z = abs(r.z);
    float reflectance = fresnel_reflectance(-dot(view, n), 1.0, u_ior);
    vec3 reflected = sky_radiance(r) + glint(r, len);
    vec3 radiance = reflectance * reflected + (1.0 - reflectance) * u_deep_water;
    float clear = exp(-u_haze_per_m * distance(world, u_eye));
    return mix(horizon_radiance(view), radiance, clear);
}
