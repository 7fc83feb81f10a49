// The open sea's radiance at a point of the water seen from the eye (include after
// sky.glsl and underwater.glsl): Stam 1997's Figure 9, "The Wine-Dark Sea".  The sky
// reflected by Fresnel's share at the mean normal, the sun's glint from the facets'
// slopes (a lobe that rolls off), the deep water's colour transmitted (or, defined
// OCEAN_SHALLOW, a sand floor seen through the water), and haze towards the
// horizon's colour with distance.  Radiance in sky.glsl's unit (the sun's
// irradiance, per steradian).

uniform vec3 u_eye;              // m, world
uniform float u_ior;             // water's refractive index
#ifdef OCEAN_SHALLOW
uniform float u_depth;           // m: the sand floor below the still water
uniform vec3 u_absorption;       // 1/m per channel: the water's, along every path
uniform vec3 u_sand;             // the floor's albedo, linear RGB
// The irradiance (in the sun's) on the floor at ``hit`` (m, z = -u_depth), through
// the water: each shader's own (the caustics lookup under the tiles).
vec3 floor_light(vec3 hit);
#else
uniform vec3 u_deep_water;       // radiance of the light that deep water sends up
#endif
uniform float u_haze_per_m;      // 1/m: the haze's extinction (0: clear air)
uniform vec3 u_far_normal;       // mean of the tiles' unit normals (length < 1)
uniform vec2 u_far_slopes;       // the tiles' slope variance along x (east) and y (north)

// Slope variance the sun's disc adds on each axis: the disc as the Gaussian of its
// peak has an angular variance of SUN_SOLID_ANGLE / (2 pi) per axis, and a facet
// turns the reflected ray by twice its tilt (a quarter of that in slope).
const float SUN_SLOPE_VARIANCE = SUN_SOLID_ANGLE / (8.0 * PI);

// Smith's masking of a Gaussian (Beckmann) slope distribution of variance s2 per
// axis, for a direction with cosine c to the mean normal (Walter et al. 2007's fit).
float smith_masking(float c, float s2) {
    c = clamp(c, 1e-4, 1.0);
    float a = c / sqrt(2.0 * s2 * (1.0 - c * c) + 1e-12);
    return a >= 1.6 ? 1.0 : (3.535 * a + 2.181 * a * a) / (1.0 + 2.276 * a + 2.577 * a * a);
}

// The sun's glint, before Fresnel: the sun (irradiance 1) reflected by facets whose
// slopes are Gaussian about the mean normal n's, with ``variance`` per axis (x, y),
// seen towards ``to_eye`` (Bruneton, Neyret and Holzschuch 2010, the sun's term):
// p(zeta_h) G / (4 cos theta_v cos^4 theta_h), zeta_h the slope of the facet that
// mirrors the sun to the eye, h its normal.  Without masking (G = 1) its integral
// of L cos theta_v over the view directions is the sun's cosine to n: every facet's
// light goes somewhere, and a wider lobe is a dimmer one.
float sun_glint(vec3 to_eye, vec3 n, vec2 variance) {
    vec3 h = normalize(to_eye + u_to_sun);
    float cos_v = dot(to_eye, n);
    if (cos_v <= 0.0 || h.z <= 0.0) return 0.0;
    vec2 v = variance + SUN_SLOPE_VARIANCE;
    vec2 d = n.xy / n.z - h.xy / h.z;  // the facet's slope -grad h, less the mean's
    float p = exp(-0.5 * dot(d * d, 1.0 / v)) / (2.0 * PI * sqrt(v.x * v.y));
    float s2 = 0.5 * (v.x + v.y);
    float g = smith_masking(cos_v, s2) * smith_masking(dot(u_to_sun, n), s2);
    float cos_h2 = h.z * h.z;
    return p * g / (4.0 * cos_v * cos_h2 * cos_h2);
}

vec3 horizon_radiance(vec3 view) {
    vec2 ahead = length(view.xy) > 0.0 ? normalize(view.xy) : vec2(1.0, 0.0);
    return sky_radiance(vec3(ahead, 0.0));
}

// What the water below sends up through the surface at ``world`` along the view
// ray, refracted at ``n`` (Snell): the deep water's colour, or the sand floor's
// light where the refracted ray meets it, absorbed on the way there and back.
vec3 upwelling(vec3 world, vec3 view, vec3 n, float reflectance) {
#ifdef OCEAN_SHALLOW
    vec3 down = refract(view, n, 1.0 / u_ior);
    float path = (-u_depth - world.z) / min(down.z, -1e-6);
    vec3 floor_radiance = underwater_diffuse(u_sand, floor_light(world + path * down), u_depth,
                                             u_absorption);
    return through_surface(floor_radiance, path, u_absorption, reflectance, u_ior);
#else
    return (1.0 - reflectance) * u_deep_water;
#endif
}

// ``mean_normal``: the facets' mean normal over the pixel (not unit); ``variance``:
// their slopes' variance about it, per axis (x, y).
vec3 sea_radiance(vec3 world, vec3 mean_normal, vec2 variance) {
    vec3 view = normalize(world - u_eye);
    vec3 n = normalize(mean_normal);
    vec3 r = reflect(view, n);
    // A ray a steep facet reflects downwards meets the sea again: it sees the sky
    // above it rather than below the horizon.
    r.z = abs(r.z);
    float reflectance = fresnel_reflectance(-dot(view, n), 1.0, u_ior);
    // The glint's facets face the half vector: their Fresnel is at its angle.
    vec3 h = normalize(u_to_sun - view);
    vec3 glint = fresnel_reflectance(dot(h, -view), 1.0, u_ior)
                 * sun_glint(-view, n, variance) * vec3(1.0);
    vec3 radiance = reflectance * sky_radiance(r) + glint + upwelling(world, view, n, reflectance);
    float clear = exp(-u_haze_per_m * distance(world, u_eye));
    return mix(horizon_radiance(view), radiance, clear);
}
