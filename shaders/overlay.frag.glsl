#version 330 core
// Premultiplied text image over the frame.

uniform sampler2D text;
in vec2 v_uv;
out vec4 out_color;

void main() {
    out_color = texture(text, v_uv);
}
