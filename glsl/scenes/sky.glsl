// The sky and the sun seen from the scene, and Fresnel's reflectance, for the
// scene renders (include after #version).  Radiance is in units of the sun's
// irradiance on a plane facing it (per steradian), the caustic maps' unit, so
// a floor lit by the maps and by sky_irradiance() is in one unit.
// World frame: z up.

uniform vec3 u_to_sun;  // unit vector from the scene towards the sun (z > 0); the
                        // refraction passes' u_sun_dir is the way the light travels

// A clear sky as a gradient in the cosine mu of the zenith angle:
// L(mu) = zenith + (horizon - zenith) (1 - mu)^SKY_FALLOFF, which integrates in
// closed form (sky_irradiance).  Below the horizon it is the horizon's radiance.
const vec3 SKY_ZENITH = vec3(0.012, 0.024, 0.050);
const vec3 SKY_HORIZON = vec3(0.050, 0.055, 0.060);
const float SKY_FALLOFF = 3.0;
const float PI = 3.14159265358979;
const float SUN_SOLID_ANGLE = 6.8e-5;  // sr, a disc of 0.267 degrees radius

vec3 sky_radiance(vec3 dir) {
    float mu = clamp(dir.z, 0.0, 1.0);
    return SKY_ZENITH + (SKY_HORIZON - SKY_ZENITH) * pow(1.0 - mu, SKY_FALLOFF);
}

// The sky's irradiance on a horizontal plane: the integral of L(mu) mu over the
// upper hemisphere, pi zenith + 2 pi (horizon - zenith) / ((k + 1)(k + 2)).
vec3 sky_irradiance() {
    float k = SKY_FALLOFF;
    return PI * SKY_ZENITH + 2.0 * PI * (SKY_HORIZON - SKY_ZENITH) / ((k + 1.0) * (k + 2.0));
}

// The sun's disc widened to solid_angle_scale times its solid angle with the same
// irradiance (1), so a glint covers pixels instead of aliasing; soft-edged.
vec3 sun_radiance(vec3 dir, float solid_angle_scale) {
    float omega = SUN_SOLID_ANGLE * solid_angle_scale;
    float edge = 1.0 - omega / (2.0 * PI);   // cos of the disc's radius
    float inside = smoothstep(edge - 0.2 * (1.0 - edge), edge, dot(dir, u_to_sun));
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
