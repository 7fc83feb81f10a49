// The tone curve of every picture people look at, the twin of caustics.io.tone's
// tonemap (include after #version): Khronos PBR Neutral on exposed linear RGB, then
// the sRGB transfer function.  Colours up to CAUSTICS_TONE_START pass unchanged
// (but for the toe); brighter ones roll off towards 1 and towards white, so a
// highlight never clips at a finite radiance.
// BEGIN GENERATED tone
const float CAUSTICS_TONE_START = 0.76;
const float CAUSTICS_TONE_DESATURATION = 0.15;
const float CAUSTICS_TONE_TOE_OFFSET = 0.04;
// END GENERATED tone

vec3 caustics_neutral(vec3 color) {
    float low = min(color.r, min(color.g, color.b));
    float offset = low < 2.0 * CAUSTICS_TONE_TOE_OFFSET
        ? low - low * low / (4.0 * CAUSTICS_TONE_TOE_OFFSET) : CAUSTICS_TONE_TOE_OFFSET;
    color -= offset;
    float peak = max(color.r, max(color.g, color.b));
    if (peak < CAUSTICS_TONE_START) return color;
    float d = 1.0 - CAUSTICS_TONE_START;
    float rolled = 1.0 - d * d / (peak + d - CAUSTICS_TONE_START);
    color *= rolled / peak;
    float towards_white = 1.0 - 1.0 / (CAUSTICS_TONE_DESATURATION * (peak - rolled) + 1.0);
    return mix(color, vec3(rolled), towards_white);
}

vec3 caustics_srgb(vec3 linear) {
    vec3 v = clamp(linear, 0.0, 1.0);
    return mix(12.92 * v, 1.0 + 1.055 * (pow(v, vec3(1.0 / 2.4)) - 1.0),
               step(vec3(0.0031308), v));
}

// radiance: linear, >= 0, in the scene's unit; exposure: a linear multiplier on it.
// sRGB-encoded display values in [0, 1].
vec3 caustics_tone(vec3 radiance, float exposure) {
    return caustics_srgb(caustics_neutral(max(radiance, 0.0) * exposure));
}
