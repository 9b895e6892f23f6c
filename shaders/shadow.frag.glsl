#version 330 core
// Depth only: the depth buffer is all the shadow pass writes.  CUTOUTS: the mesh shader's alpha
// test (shaders/mesh.frag.glsl), so a cut-out's shadow has its holes.

#ifdef CUTOUTS
uniform float base_alpha;         // the material's baseColorFactor alpha
uniform sampler2D base_map;       // its base-colour texture (a white texel when it has none)
uniform float alpha_cutoff;       // 0: opaque, never cut
in vec2 v_colour_uv;
in float v_alpha;
#endif

void main() {
#ifdef CUTOUTS
    if (base_alpha * texture(base_map, v_colour_uv).a * v_alpha < alpha_cutoff) {
        discard;
    }
#endif
}
