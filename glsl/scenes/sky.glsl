// The sky and the sun seen from the scene, and Fresnel's reflectance, for the
// scene renders (include after #version).  Radiance is in units of the sun's
// irradiance on a plane facing it (per steradian), the caustic maps' unit, so
// a floor lit by the maps and by sky_irradiance() is in one unit.
// World frame: z up.

uniform vec3 u_to_sun;  // unit vector from the scene towards the sun (z > 0); the
                        // refraction passes' u_sun_dir is the way the light travels

// Preetham's clear sky (caustics.light.sky, which computes these uniforms and the
// same radiance in numpy): the luminance Y and chromaticities x, y of a direction are
// the zenith's times Perez's F(theta, gamma), gamma the angle from the sun; then
// linear sRGB.  Below the horizon the sky is the horizon's.
uniform vec3 u_sky_perez[5];    // Perez's A, B, C, D, E, each for (Y, x, y)
uniform vec3 u_sky_zenith;      // the zenith's (Y, x, y) over F(0, theta_sun)
uniform vec3 u_sky_irradiance;  // RGB the whole sky gives a horizontal plane
const float PI = 3.14159265358979;
const float HORIZON_COS = 1e-4;        // cos theta at and below the horizon
// BEGIN GENERATED sky
const float SUN_SOLID_ANGLE = 6.8e-05;   // sr
const mat3 CAUSTICS_XYZ_TO_RGB = mat3(3.2406, -0.9689, 0.0557, -1.5372, 1.8758, -0.204, -0.4986, 0.0415, 1.057);
// END GENERATED sky

vec3 sky_radiance(vec3 dir) {
    // A direction below the horizon sees the horizon at its azimuth.
    vec3 up = vec3(dir.xy, max(dir.z, 0.0));
    up = length(up) > 0.0 ? normalize(up) : vec3(1.0, 0.0, 0.0);
    float cos_theta = max(up.z, HORIZON_COS);
    float gamma = acos(clamp(dot(up, u_to_sun), -1.0, 1.0));
    vec3 perez = (1.0 + u_sky_perez[0] * exp(u_sky_perez[1] / cos_theta))
               * (1.0 + u_sky_perez[2] * exp(u_sky_perez[3] * gamma)
                  + u_sky_perez[4] * cos(gamma) * cos(gamma));
    vec3 yxy = u_sky_zenith * perez;
    vec3 xyz = vec3(yxy.y * yxy.x / yxy.z, yxy.x, (1.0 - yxy.y - yxy.z) * yxy.x / yxy.z);
    return CAUSTICS_XYZ_TO_RGB * xyz;
}

// The sky's irradiance on a horizontal plane (integrated once, in Python).
vec3 sky_irradiance() {
    return u_sky_irradiance;
}

// The sun's disc widened to solid_angle_scale times its solid angle with the same
// irradiance (1), so a glint covers pixels instead of aliasing; soft-edged.  The
// edge's ramp is symmetric in the cosine, in which solid angle is linear, so the
// disc keeps its solid angle and its irradiance.
vec3 sun_radiance(vec3 dir, float solid_angle_scale) {
    float omega = SUN_SOLID_ANGLE * solid_angle_scale;
    float edge = 1.0 - omega / (2.0 * PI);   // cos of the disc's radius
    float soft = 0.1 * (1.0 - edge);
    float inside = smoothstep(edge - soft, edge + soft, dot(dir, u_to_sun));
    return vec3(inside / omega);
}

// Unpolarised Fresnel reflectance (Rs + Rp) / 2 of light going from index n1 into
// n2 at an angle of incidence with cosine cos_incident; 1 beyond the critical angle.
float fresnel_reflectance(float cos_incident, float n1, float n2) {
    float c = clamp(cos_incident, 0.0, 1.0);
    float sin2_t = (n1 / n2) * (n1 / n2) * (1.0 - c * c);
    if (sin2_t >= 1.0) {
        return 1.0;
    }
    float ct = sqrt(1.0 - sin2_t);
    float rs = (n1 * c - n2 * ct) / (n1 * c + n2 * ct);
    float rp = (n2 * c - n1 * ct) / (n2 * c + n1 * ct);
    return 0.5 * (rs * rs + rp * rp);
}
