#version 330 core
// Depth-only pass of one light's shadow map (viewer/shadows.py): world = object space, into
// the light's orthographic tile.

uniform mat4 light_ndc;
in vec3 in_position;

void main() {
    gl_Position = light_ndc * vec4(in_position, 1.0);
}
