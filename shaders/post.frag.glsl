#version 330 core
// Linear radiance -> display: exposure (x 2^EV), tone map, sRGB.  Colour modes (visibility,
// bent) show their values unchanged on the mesh (weighted by its coverage alpha).
#include "common.glsl"
#include "tonemap.glsl"

uniform sampler2D radiance;
uniform float exposure_scale;
uniform int tonemap_op;
uniform bool raw_mesh;

in vec2 v_ndc;
out vec4 out_color;

void main() {
    vec4 r = texelFetch(radiance, ivec2(gl_FragCoord.xy), 0);
    vec3 display = linear_to_srgb(tonemap(r.rgb * exposure_scale, tonemap_op));
    if (raw_mesh) display = mix(display, clamp(r.rgb, 0.0, 1.0), clamp(r.a, 0.0, 1.0));
    out_color = vec4(display, 1.0);
}
