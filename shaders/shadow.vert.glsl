#version 330 core
// Depth-only pass of one light's shadow map (viewer/shadows.py): world = object space, into
// the light's orthographic tile.  CUTOUTS: the base-colour UVs and COLOR_0's alpha of the test.

uniform mat4 light_ndc;
in vec3 in_position;
#ifdef CUTOUTS
in vec2 in_colour_uv;
in vec4 in_colour;
out vec2 v_colour_uv;
out float v_alpha;
#endif

void main() {
#ifdef CUTOUTS
    v_colour_uv = in_colour_uv;
    v_alpha = in_colour.a;
#endif
    gl_Position = light_ndc * vec4(in_position, 1.0);
}
