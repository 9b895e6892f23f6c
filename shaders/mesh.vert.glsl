#version 330 core
// The mesh in object space = world space (the model matrix is identity: the environment turns).

uniform mat4 view_projection;

in vec3 in_position;
in vec3 in_normal;
in vec2 in_uv;

out vec3 v_normal;
out vec2 v_uv;
#if defined(BASE_COLOUR) || defined(CUTOUTS)
in vec2 in_colour_uv;             // the base-colour texture's UVs (v up)
in vec4 in_colour;                // linear vertex colour (COLOR_0; ones when none)
out vec2 v_colour_uv;
#endif
#ifdef BASE_COLOUR
out vec3 v_colour;
#endif
#ifdef CUTOUTS
out float v_alpha;                // COLOR_0's alpha, for the material's cutoff
#endif
#ifdef NORMAL_MAP
in vec4 in_tangent;               // TANGENT: xyz, w = handedness (bitangent = w cross(N, T))
in vec2 in_normal_uv;             // the normalTexture's UVs (v up)
out vec4 v_tangent;
out vec2 v_normal_uv;
#endif
#ifdef MODE
#if MODE == MODE_VM_LIGHTS || MODE == MODE_VM_TRANSFER
#define WITH_POSITION
out vec3 v_position;              // world (= object) space, for the shadow maps
#endif
#endif

void main() {
    v_normal = in_normal;
    v_uv = in_uv;
#if defined(BASE_COLOUR) || defined(CUTOUTS)
    v_colour_uv = in_colour_uv;
#endif
#ifdef BASE_COLOUR
    v_colour = in_colour.rgb;     // alpha: only the cut-outs use it
#endif
#ifdef CUTOUTS
    v_alpha = in_colour.a;
#endif
#ifdef WITH_POSITION
    v_position = in_position;
#endif
#ifdef NORMAL_MAP
    v_tangent = in_tangent;
    v_normal_uv = in_normal_uv;
#endif
    gl_Position = view_projection * vec4(in_position, 1.0);
}
