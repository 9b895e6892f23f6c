// The shadowed SH transfer of vm-transfer (viewer/transfer_maps.py): T_0..T_24 packed four to a
// layer in seven RGBA16F layers, and the residual's SH coefficients rotated by env_angle on the
// CPU (exact per band), zero-padded to 28. The residual's irradiance is sum_k T_k L_k.
uniform sampler2DArray transfer_map;
uniform vec3 sh_coeffs[28];

vec3 sh_transfer(vec2 uv) {
    vec3 e = vec3(0.0);
    for (int layer = 0; layer < 7; ++layer) {
        vec4 t = texture(transfer_map, vec3(uv, float(layer)));
        int k = 4 * layer;
        e += t.x * sh_coeffs[k] + t.y * sh_coeffs[k + 1] + t.z * sh_coeffs[k + 2] + t.w * sh_coeffs[k + 3];
    }
    return e;
}
