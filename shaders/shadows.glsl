// Soft shadows of the split environment's compact lights (viewer/shadows.py has the numbers
// and the reasons): one orthographic depth tile per light in one atlas, a PCSS-like filter
// whose radius comes from the light's angular radius and the occluder distance, compared
// against the receiver's plane plus a slope-scaled bias.  MAX_SHADOWED_LIGHTS: injected by
// viewer/shaders.py from viewer/numpy_shading.py.

uniform sampler2DShadow shadow_compare;  // the atlas, GL_LEQUAL comparison, bilinear (2x2 PCF)
uniform sampler2D shadow_depth;          // the same texture, raw depths, nearest
uniform int light_count;
uniform vec3 light_dir[MAX_SHADOWED_LIGHTS];      // world, toward the light: R_y(alpha) d
uniform vec3 light_power[MAX_SHADOWED_LIGHTS];    // RGB, irradiance on a surface facing it
uniform float light_sin_radius[MAX_SHADOWED_LIGHTS];  // sin of the angular radius
uniform mat4 shadow_matrix[MAX_SHADOWED_LIGHTS];  // world -> (s, t, depth) of the atlas, in [0, 1]
uniform vec4 shadow_rect[MAX_SHADOWED_LIGHTS];    // the tile's texel centres (s0, t0, s1, t1)
// (texels of penumbra radius per unit of depth, largest and smallest radius in texels, 0)
uniform vec4 shadow_params[MAX_SHADOWED_LIGHTS];
uniform vec2 shadow_texel;                        // 1 / atlas size
uniform vec2 shadow_bias;                         // (constant, of the depth range; slope, texels)
uniform float shadow_normal_offset;               // texels along the geometric normal, × sin(n, l)
// The triangles, for the shadow terminator offset (terminator.glsl): per face in draw order
// (gl_PrimitiveID + shadow_face_offset) its corners' vertex numbers and 1 where it is smooth;
// per vertex one texel, the position's float bits and the unit normal as two 16-bit octahedral
// coordinates (viewer/shadows.py, `octahedral`); row-major in rows of 2^shadow_data_shift texels
// (shifts and masks: llvmpipe has no vector integer division).  Four fetches a fragment.
uniform usampler2D shadow_faces;
uniform usampler2D shadow_vertices;
uniform int shadow_data_shift;
uniform int shadow_face_offset;
uniform int shadow_terminator;                    // 0: the lookups start from the flat triangle

#include "terminator.glsl"

// Taps uniform over the unit disc (Vogel's spiral: radius sqrt((i + 1/2) / n), angle i times the
// golden angle), turned per pixel.
const int BLOCKER_TAPS = 5;   // the centre (an umbra is never missed) and four around it
const vec2 BLOCKER_DISC[5] = vec2[5](vec2(0.0, 0.0), vec2(0.353553, 0.000000), vec2(-0.451544, 0.413652),
    vec2(0.069116, -0.787542), vec2(0.569142, 0.742346));
const int PCF_TAPS = 8;
const vec2 PCF_DISC[8] = vec2[8](vec2(0.250000, 0.000000), vec2(-0.319290, 0.292496), vec2(0.048872, -0.556877),
    vec2(0.402444, 0.524918), vec2(-0.738535, -0.130636), vec2(0.699605, -0.445031),
    vec2(-0.234004, 0.870484), vec2(-0.446271, -0.859268));

// Control flow: llvmpipe runs both sides of an `if` under a lane mask and a loop's body at least
// once, so early-outs save nothing there: the cost is the taps, BLOCKER_TAPS + PCF_TAPS per light
// (the PCF result is used only where the search found a blocker).  The light loop runs to a
// constant SHADOW_LIGHTS (viewer/renderer.py compiles one variant per light count: unrolled, and
// no cost at all without lights); without it, to the uniform light_count.
#ifndef SHADOW_LIGHTS
#define SHADOW_LIGHTS light_count
#define SHADOW_LIGHTS_UNIFORM
#endif

// Visible fraction of light k from the world point p, receiver normal g_n (any sign): the
// triangle's, or on a smooth face the shading normal at the point moved by the terminator offset.
float light_visibility(int k, vec3 p, vec3 g_n, mat2 spin) {
    mat4 m = shadow_matrix[k];
    // normal offset at grazing light only: the receiver moved off its surface by up to
    // shadow_normal_offset texels as the light comes within ~35 deg of its plane, where the
    // slope-scaled bias is clamped (floor_md) and thin rims would leak light
    vec3 g_unit = normalize(g_n);
    float texel_world = shadow_texel.x / length(vec3(m[0][0], m[1][0], m[2][0]));
    float sine = sqrt(max(1.0 - dot(g_unit, light_dir[k]) * dot(g_unit, light_dir[k]), 0.0));
    vec3 side = dot(g_unit, light_dir[k]) < 0.0 ? -g_unit : g_unit;
    p += side * (shadow_normal_offset * texel_world * smoothstep(0.8, 1.0, sine));
    vec3 q = (m * vec4(p, 1.0)).xyz;
    vec4 prm = shadow_params[k];
    vec4 rect = shadow_rect[k];
    // receiver plane in (s, t, depth): normal A^-T n, A's rows orthogonal: m_i = n.a_i / |a_i|^2
    vec3 a_s = vec3(m[0][0], m[1][0], m[2][0]);
    vec3 a_t = vec3(m[0][1], m[1][1], m[2][1]);
    vec3 a_d = vec3(m[0][2], m[1][2], m[2][2]);
    float md = dot(g_n, a_d) / dot(a_d, a_d);
    float floor_md = 0.1 * length(g_n) / length(a_d);  // the plane at most ~84 deg from facing the light
    md = md < 0.0 ? min(md, -floor_md) : max(md, floor_md);
    vec2 slope = -vec2(dot(g_n, a_s) / dot(a_s, a_s), dot(g_n, a_t) / dot(a_t, a_t)) / md;  // d depth / d(s, t)
    vec2 slope_texel = slope * shadow_texel;             // depth per texel step
    float bias = shadow_bias.x + shadow_bias.y * (abs(slope_texel.x) + abs(slope_texel.y));
    // blocker search over the widest penumbra the cone can cast here (raw depths, nearest texel)
    float search = clamp(prm.x * q.z, prm.z, prm.y);
    vec2 size = 1.0 / shadow_texel;
    float blockers = 0.0, blocker_depth = 0.0;
    for (int i = 0; i < BLOCKER_TAPS; ++i) {
        vec2 o = spin * BLOCKER_DISC[i] * search;
        vec2 uv = clamp(q.xy + o * shadow_texel, rect.xy, rect.zw);
        float z = texelFetch(shadow_depth, ivec2(uv * size), 0).r;
        bool blocks = z < q.z + dot(slope_texel, o) - bias;
        blockers += blocks ? 1.0 : 0.0;
        blocker_depth += blocks ? z : 0.0;
    }
    // PCF over the penumbra of the mean blocker's distance (hardware comparison, 2 x 2 each)
    float radius = clamp(prm.x * (q.z - blocker_depth / max(blockers, 1.0)), prm.z, prm.y);
    float lit = 0.0;
    for (int i = 0; i < PCF_TAPS; ++i) {
        vec2 o = spin * PCF_DISC[i] * radius;
        vec2 uv = clamp(q.xy + o * shadow_texel, rect.xy, rect.zw);
        lit += textureLod(shadow_compare, vec3(uv, q.z + dot(slope_texel, o) - bias), 0.0);
    }
    return blockers > 0.0 ? lit / float(PCF_TAPS) : 1.0;
}

// The share of a light's disc (angular radius r, sin r given) above the surface's own plane,
// whose sine of elevation toward the light's centre is e: the baker counts directions below the
// geometric surface as occluded (baker/light_visibility.py), and a depth bias cannot see them.
// The disc cut by a line at t = e / sin r of its radius: (acos(-t) + t sqrt(1 - t^2)) / pi.
float above_surface(float e, float sin_r) {
    float t = clamp(e / max(sin_r, 1e-4), -1.0, 1.0);
    return (acos(-t) + t * sqrt(1.0 - t * t)) / PI;
}

ivec2 data_texel(int i) {
    return ivec2(i & ((1 << shadow_data_shift) - 1), i >> shadow_data_shift);
}

void triangle_corner(uint v, out vec3 position, out vec3 normal) {
    uvec4 t = texelFetch(shadow_vertices, data_texel(int(v)), 0);
    position = uintBitsToFloat(t.xyz);
    // octahedral: (x, y) signed 16-bit in the low and high halves, then the lower hemisphere folded
    vec2 e = vec2(float(int(t.w << 16u) >> 16), float(int(t.w) >> 16)) / 32767.0;
    vec3 n = vec3(e, 1.0 - abs(e.x) - abs(e.y));
    float fold = max(-n.z, 0.0);
    n.xy += vec2(n.x >= 0.0 ? -fold : fold, n.y >= 0.0 ? -fold : fold);
    normal = normalize(n);
}

// Where the shadow lookups of the fragment at p start (q) and whether that is on the curved
// surface: the terminator offset on a smooth face (terminator.glsl), else p itself.
bool shadow_start(vec3 p, out vec3 q) {
    uvec4 face = texelFetch(shadow_faces, data_texel(gl_PrimitiveID + shadow_face_offset), 0);
    vec3 P0, P1, P2, N0, N1, N2;
    triangle_corner(face.x, P0, N0);
    triangle_corner(face.y, P1, N1);
    triangle_corner(face.z, P2, N2);
    vec3 moved;
    bool curved = terminator_point(p, triangle_weights(p, P0, P1, P2), P0, P1, P2, N0, N1, N2, moved)
                  && face.w != 0u && shadow_terminator != 0;
    q = curved ? moved : p;
    return curved;
}

// Sum over the lights of P_l max(0, n.l) vis_l at the world point p (shading normal n, the
// normal map's where there is one).  On a smooth face the lookups start from the curved surface
// (shadow_start) and its plane is the interpolated normal's (s, unmapped: a normal map tilts
// the cosine, not the surface), as in the baker (baker/rays/light_visibility.py); elsewhere the
// triangle's.
vec3 shadowed_lights(vec3 n, vec3 s, vec3 p) {
    vec3 g_n = cross(dFdx(p), dFdy(p));  // the triangle's own plane: exact within a triangle
    if (dot(g_n, g_n) < 1e-30) g_n = s;
    vec3 q;
    bool curved = shadow_start(p, q);
    // per-pixel turn of the tap pattern (a direction from two hashes of the pixel, interleaved
    // gradient noise; no trigonometry): noise rather than banding
    vec2 h = fract(52.9829189 * fract(vec2(dot(gl_FragCoord.xy, vec2(0.06711056, 0.00583715)),
                                           dot(gl_FragCoord.xy, vec2(0.00583715, 0.06711056))))) - 0.5;
    vec2 r = dot(h, h) > 1e-8 ? normalize(h) : vec2(1.0, 0.0);
    mat2 spin = mat2(r.x, r.y, -r.y, r.x);
    vec3 g = normalize(dot(g_n, s) < 0.0 ? -g_n : g_n);   // the geometric normal, on s's side
    vec3 receiver = curved ? s : g_n;
    vec3 horizon = curved ? s : g;
    vec3 sum = vec3(0.0);
    for (int k = 0; k < SHADOW_LIGHTS; ++k) {
        float cosine = max(dot(n, light_dir[k]), 0.0);
        sum += light_power[k] * (cosine * light_visibility(k, q, receiver, spin)
                                 * above_surface(dot(horizon, light_dir[k]), light_sin_radius[k]));
    }
    return sum;
}
