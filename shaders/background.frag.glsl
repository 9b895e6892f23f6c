#version 330 core
// The environment itself behind the mesh: L_env(R_y(-alpha) d) for the pixel's view ray d.
// Alpha 0 (EXR screenshots: alpha 1 on the mesh only).
#include "common.glsl"

uniform sampler2D environment_map;
uniform mat3 view_to_world;   // inverse of the view matrix's rotation
uniform vec2 inv_focal;       // (1 / P[0][0], 1 / P[1][1])
uniform float env_angle;

in vec2 v_ndc;
out vec4 out_radiance;

void main() {
    vec3 d = view_to_world * vec3(v_ndc * inv_focal, -1.0);
    out_radiance = vec4(equirect_lookup(environment_map, env_dir(d, env_angle)), 0.0);
}
