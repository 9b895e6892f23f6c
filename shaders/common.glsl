#version 330 core
// Shared conventions (docs/conventions.md; baker/environments/equirect.py is the reference).

const float PI = 3.14159265358979;

// Equirect (u, v) of a direction: u = atan2(d.x, -d.z) / 2pi mod 1, v = acos(d.y) / pi.
// v = 0 is image row 0 (+Y); textures are uploaded unflipped so t = v samples row v*H.
vec2 equirect_uv(vec3 d) {
    d = normalize(d);
    float u = (abs(d.x) + abs(d.z) > 1e-12) ? atan(d.x, -d.z) / (2.0 * PI) : 0.5;
    return vec2(fract(u), acos(clamp(d.y, -1.0, 1.0)) / PI);
}

// Direction to look up in the unrotated map for world direction d: R_y(-alpha) d,
// with R_y(a) = [[cos a, 0, sin a], [0, 1, 0], [-sin a, 0, cos a]].
vec3 env_dir(vec3 d, float alpha) {
    float c = cos(alpha), s = sin(alpha);
    return vec3(c * d.x - s * d.z, d.y, s * d.x + c * d.z);
}

// Lookups at level 0 (explicit LOD): the atan2 seam has a jump in u, and implicit
// derivatives there would pick a wrong mip level and draw a line.
vec3 equirect_lookup(sampler2D map, vec3 d) {
    return textureLod(map, equirect_uv(d), 0.0).rgb;
}
