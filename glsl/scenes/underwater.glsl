// What is seen through the water surface from above (include after sky.glsl): a
// diffuse surface under the water lit by the light that reaches it and by the sky
// through the surface, dimmed by Beer-Lambert absorption, and that radiance
// leaving the water.  Radiance in sky.glsl's unit (the sun's irradiance, per sr).

// Diffuse sky light a flat surface lets through (Fresnel over a uniform sky).
const float SKY_TRANSMITTANCE = 0.93;

// The radiance of a diffuse surface of ``albedo`` ``depth`` m under the still water,
// facing up, lit by ``light`` (irradiance, in the sun's) and the sky through the
// surface, both through water of ``absorption`` (1/m per channel) on the way down.
vec3 underwater_diffuse(vec3 albedo, vec3 light, float depth, vec3 absorption) {
    vec3 sky = sky_irradiance() * SKY_TRANSMITTANCE * exp(-absorption * depth);
    return albedo / PI * (light + sky);
}

// The radiance an eye above the water sees of ``below``, the radiance arriving at
// the surface from under it, after ``path`` m of water of ``absorption``: radiance
// / n^2 is conserved across the surface, so leaving the water it is divided by
// n^2, and weighted by Fresnel's transmittance 1 - ``reflectance`` (a path's
// transmittance is reciprocal).
vec3 through_surface(vec3 below, float path, vec3 absorption, float reflectance, float ior) {
    return (1.0 - reflectance) * below * exp(-absorption * path) / (ior * ior);
}
