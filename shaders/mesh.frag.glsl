#version 330 core
// Diffuse shading of the mesh; MODE (a #define) picks the model (docs/conventions.md, "Shading models").
// Output: linear radiance before exposure and tone map, alpha 1 (colour modes: the value).
// The reflectance RHO is the uniform grey `albedo`, or with BASE_COLOUR the asset's linear base
// colour: the material's factor x its texture at the base-colour UVs x the vertex colour.
// MODE_VM, MODE_AO, ...: numbers injected by viewer/shaders.py from viewer/numpy_shading.py.
#include "common.glsl"

#ifndef MODE
#define MODE MODE_VM
#endif

uniform sampler2D vm_map;         // RGBA: V, B.xyz (object space); rows flipped to GL's v-up
uniform sampler2D irradiance_map; // equirect E(n), unflipped (t = v); vm-lights: the residual's
uniform sampler2D shaded_map;     // a stored texture-space map: the baker's reference or vm radiance
uniform float albedo;
uniform float env_angle;          // alpha, radians
uniform vec3 flat_light;
uniform int two_sided;            // 1: a double-sided material, whose back faces shade with -N

in vec3 v_normal;
in vec2 v_uv;

#if defined(BASE_COLOUR) || defined(CUTOUTS)
uniform vec4 base_factor;         // the material's baseColorFactor (linear)
uniform sampler2D base_map;       // its texture (linear RGBA16F; a white texel when it has none), t = v, REPEAT
in vec2 v_colour_uv;
#endif
#ifdef CUTOUTS
// glTF's MASK (BLEND drawn as MASK at 0.5, as baked: baker.gltf.look.alpha_mode): a fragment
// whose alpha, factor x texture x COLOR_0 as the bake's rays read it, is below the cutoff is
// not there (0: an opaque material, never cut).
uniform float alpha_cutoff;
in float v_alpha;
#endif
#ifdef BASE_COLOUR
in vec3 v_colour;
#ifdef GBUFFER
uniform int face_offset;          // the first face of this draw in the renderer's face order
#endif
#endif

#ifdef NORMAL_MAP
// The material's normalTexture (glTF 2.0), per pixel as baker/texels/normal_map.py decodes it:
// n_t = normalize((2 rgb - 1) * (scale, scale, 1)) in the frame T = normalize(t - (N.t) N),
// B = sign(w) cross(N, T) of the interpolated TANGENT; viewer/numpy_shading.py `mapped_normal`.
uniform sampler2D normal_map;     // RGB as stored (RGBA16F), t = v
uniform float normal_scale;
uniform int normal_mapped;        // 0: this draw's material has no normal map
in vec4 v_tangent;
in vec2 v_normal_uv;
vec3 mapped_normal(vec3 n) {
    vec3 t = v_tangent.xyz - dot(n, v_tangent.xyz) * n;
    float len = length(t);
    if (normal_mapped == 0 || len <= 1e-9) {
        return n;
    }
    t /= len;
    vec3 b = (v_tangent.w < 0.0 ? -1.0 : 1.0) * cross(n, t);
    vec3 m = texture(normal_map, v_normal_uv).rgb * 2.0 - 1.0;
    vec3 p = m.x * normal_scale * t + m.y * normal_scale * b + m.z * n;
    float lp = length(p);
    return lp > 1e-12 ? p / lp : n;
}
#endif

#if MODE == MODE_VM_LIGHTS || MODE == MODE_VM_TRANSFER
#include "shadows.glsl"
in vec3 v_position;
#if !defined(SHADOW_LIGHTS_UNIFORM)
#if SHADOW_LIGHTS == 0
#define NO_SHADOWED_LIGHTS
#endif
#endif
#endif
#if MODE == MODE_VM_TRANSFER
#include "sh_transfer.glsl"
#endif
#if MODE == MODE_VM_LIGHTS
#ifdef CONE_LAYERS
// The residual's bent-cone stack (baker/cone_irradiance.py): layer k holds the aperture
// sin^2 theta = (k + 1) / CONE_LAYERS at r = (k + 0.5) / CONE_LAYERS, so V reads at r = V - 0.5 / K;
// clamping in r reads the narrowest layer below V = 1/K, as cone_lookup does.
uniform sampler3D cone_map;
vec3 cone_lookup(vec3 d, float v) {
    return textureLod(cone_map, vec3(equirect_uv(d), v - 0.5 / float(CONE_LAYERS)), 0.0).rgb;
}
#endif
#endif

layout(location = 0) out vec4 out_radiance;
#ifdef GBUFFER
layout(location = 1) out vec4 out_uv;
layout(location = 2) out vec4 out_normal;
#endif

// V and re-normalised B from the (mip-mapped, filtered) VM; B = N where filtering cancels it.
vec4 visibility_and_bent(vec3 n) {
    vec4 t = texture(vm_map, v_uv);
    float len = length(t.yzw);
    vec3 b = len > 1e-6 ? t.yzw / len : n;
    return vec4(t.x, b);
}

void main() {
#ifdef CUTOUTS
    if (base_factor.a * texture(base_map, v_colour_uv).a * v_alpha < alpha_cutoff) {
        discard;
    }
#endif
    vec3 n = normalize(v_normal);
    vec3 n_surface = n;           // the interpolated normal, unmapped: the shadow lookups' plane
#ifdef NORMAL_MAP
    n = mapped_normal(n);
#endif
    if (two_sided == 1 && !gl_FrontFacing) {
        n = -n;                   // glTF's doubleSided: the back face's normal is reversed
        n_surface = -n_surface;
    }
    vec3 c;
#ifdef BASE_COLOUR
    vec3 rho = base_factor.rgb * texture(base_map, v_colour_uv).rgb * v_colour;
#define RHO rho
#else
#define RHO albedo
#endif
#if MODE == MODE_VM
    vec4 vb = visibility_and_bent(n);
    c = (RHO / PI) * vb.x * equirect_lookup(irradiance_map, env_dir(vb.yzw, env_angle));
#elif MODE == MODE_VM_LIGHTS
    // the VM on the residual (irradiance_map is the residual's here) plus the shadowed lights
    vec4 vb = visibility_and_bent(n);
#ifdef CONE_LAYERS
    vec3 e = vb.x * cone_lookup(env_dir(vb.yzw, env_angle), vb.x);
#else
    vec3 e = vb.x * equirect_lookup(irradiance_map, env_dir(vb.yzw, env_angle));
#endif
#ifdef NO_SHADOWED_LIGHTS
    c = (RHO / PI) * e;
#else
    c = (RHO / PI) * (e + shadowed_lights(n, n_surface, v_position));
#endif
#elif MODE == MODE_VM_TRANSFER
    // the residual through the shadowed SH transfer, plus vm-lights' shadowed lights
#ifdef NO_SHADOWED_LIGHTS
    c = (RHO / PI) * sh_transfer(v_uv);
#else
    c = (RHO / PI) * (sh_transfer(v_uv) + shadowed_lights(n, n_surface, v_position));
#endif
#elif MODE == MODE_AO
    c = vec3(RHO * texture(vm_map, v_uv).x);
#elif MODE == MODE_NO_OCCLUSION
    c = (RHO / PI) * equirect_lookup(irradiance_map, env_dir(n, env_angle));
#elif MODE == MODE_REFERENCE || MODE == MODE_SHADED
    c = texture(shaded_map, v_uv).rgb;
#ifdef BASE_COLOUR
    c *= rho;                     // the stored map is at albedo 1 when the asset's colours show
#endif
#elif MODE == MODE_VISIBILITY
    c = vec3(texture(vm_map, v_uv).x);
#elif MODE == MODE_BENT
    c = 0.5 * visibility_and_bent(n).yzw + 0.5;
#elif MODE == MODE_FLAT
    c = vec3(RHO * (0.1 + 0.9 * max(dot(n, flat_light), 0.0)));
#endif
    out_radiance = vec4(c, 1.0);
#ifdef GBUFFER
#ifdef BASE_COLOUR
    out_uv = vec4(v_uv, v_colour_uv);
    out_normal = vec4(n, float(face_offset + gl_PrimitiveID));
#else
    out_uv = vec4(v_uv, 0.0, 1.0);
    out_normal = vec4(n, 1.0);
#endif
#endif
}
