// Tone maps and the sRGB transfer function (baker/display.py is the numpy reference).
// TONEMAP_NONE, TONEMAP_ACES, TONEMAP_REINHARD: numbers injected by viewer/shaders.py from
// viewer/numpy_shading.py (the values of post.frag.glsl's `tonemap_op`).

// Narkowicz 2015, "ACES Filmic Tone Mapping Curve" (fit of the ACES RRT+ODT).
vec3 tonemap_aces(vec3 x) {
    return clamp(x * (2.51 * x + 0.03) / (x * (2.43 * x + 0.59) + 0.14), 0.0, 1.0);
}

vec3 tonemap_reinhard(vec3 x) {
    return x / (1.0 + x);
}

vec3 tonemap(vec3 x, int op) {
    x = max(x, vec3(0.0));
    if (op == TONEMAP_ACES) return tonemap_aces(x);
    if (op == TONEMAP_REINHARD) return tonemap_reinhard(x);
    return clamp(x, 0.0, 1.0);
}

// IEC 61966-2-1 encoding of linear values in [0, 1].
vec3 linear_to_srgb(vec3 x) {
    x = clamp(x, 0.0, 1.0);
    return mix(12.92 * x, 1.055 * pow(x, vec3(1.0 / 2.4)) - 0.055, step(vec3(0.0031308), x));
}
