"""The shader loader (#include, #define, #line, cycles, error locations, the program cache,
the injected table of mode and tone-map numbers) and the GLSL maths of shaders/common.glsl
and shaders/tonemap.glsl against numpy over arrays (transform feedback)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from baker.common import display
from baker.environments import equirect
from viewer import numpy_shading
from viewer import shaders

FILES = {
    "top.glsl": '#version 330 core\n// top\n#include "a.glsl"\nfloat top_value() { return A + B; }\n',
    "a.glsl": '#define A 1.0\n#include "b.glsl"\n// end of a\n',
    "b.glsl": "#define B 2.0\n",
    "cycle1.glsl": '#version 330 core\n#include "cycle2.glsl"\n',
    "cycle2.glsl": '#include "cycle1.glsl"\n',
    "noversion.glsl": "void main() {}\n",
    "bad.vert.glsl": '#version 330 core\n#include "bad_chunk.glsl"\nvoid main() { gl_Position = vec4(f()); }\n',
    "bad_chunk.glsl": "// a chunk\nfloat f() {\n    return undefined_thing;\n}\n",
    "good.frag.glsl": "#version 330 core\nout vec4 c;\nvoid main() { c = vec4(1.0); }\n",
}


def reader(name: str) -> str:
    if name in FILES:
        return FILES[name]
    return shaders.read_shader_file(name)


def test_include_keeps_version_first_and_injects_defines():
    src = shaders.resolve("top.glsl", {"MODE": 3, "GBUFFER": None}, reader)
    lines = src.text.splitlines()
    assert lines[0] == "#version 330 core"
    table = [f"#define {k} {v}" for k, v in numpy_shading.GLSL_CONSTANTS.items()]
    n = len(table)
    assert lines[1:1 + n] == table  # the mode and tone-map numbers first, then the caller's
    assert lines[1 + n:3 + n] == ["#define MODE 3", "#define GBUFFER"]
    assert "#define A 1.0" in lines and "#define B 2.0" in lines
    assert not any("#include" in ln for ln in lines)
    assert src.files == ["top.glsl", "a.glsl", "b.glsl"]


def test_line_directives_restore_each_file_numbering():
    src = shaders.resolve("top.glsl", None, reader)
    lines = src.text.splitlines()
    # after `#line N S`, the next line is line N of file S
    for k, ln in enumerate(lines):
        if ln.startswith("#line"):
            n, s = (int(v) for v in ln.split()[1:])
            nxt = k + 1
            while nxt < len(lines) and lines[nxt].startswith("#line"):
                n, s = (int(v) for v in lines[nxt].split()[1:])
                nxt += 1
            if nxt < len(lines):
                fname = src.files[s]
                assert lines[nxt] == reader(fname).splitlines()[n - 1]
    # origins agree with the same numbering, and `plain` has the same line count
    assert len(src.plain.splitlines()) == len(lines)
    for ln, origin in zip(lines, src.origins):
        if origin is not None and origin[1] > 1:
            assert ln == reader(origin[0]).splitlines()[origin[1] - 1]


def test_include_cycle_is_refused():
    with pytest.raises(shaders.ShaderError, match="cycle: cycle1.glsl -> cycle2.glsl -> cycle1.glsl"):
        shaders.resolve("cycle1.glsl", None, reader)


def test_missing_version_and_missing_file():
    with pytest.raises(shaders.ShaderError, match="first line must be #version"):
        shaders.resolve("noversion.glsl", None, reader)
    with pytest.raises(shaders.ShaderError, match="not found: shaders/nope.glsl"):
        shaders.resolve("nope.glsl")


def test_package_shaders_resolve():
    for name in ("mesh.vert.glsl", "mesh.frag.glsl", "background.frag.glsl", "post.frag.glsl",
                 "fullscreen.vert.glsl", "overlay.vert.glsl", "overlay.frag.glsl", "shadow.vert.glsl",
                 "shadow.frag.glsl"):
        text = shaders.resolve(name, {"MODE": "MODE_VM"}).text
        assert text.startswith("#version 330 core\n")
        assert text.count("#version") == 1


def test_the_glsl_names_modes_and_tone_maps_and_python_numbers_them():
    """Every mode and tone map has its GLSL name in the injected table, and no shader file
    gives a MODE_* or TONEMAP_* name a number of its own."""
    assert {numpy_shading.glsl_name("MODE", m) for m in numpy_shading.MODE_INDEX} | {
        numpy_shading.glsl_name("TONEMAP", t) for t in display.TONEMAPS} | {
        "MAX_SHADOWED_LIGHTS"} == set(numpy_shading.GLSL_CONSTANTS)
    assert numpy_shading.GLSL_CONSTANTS["MAX_SHADOWED_LIGHTS"] == numpy_shading.MAX_SHADOWED_LIGHTS
    assert sorted(numpy_shading.TONEMAP_INDEX.values()) == list(range(len(display.TONEMAPS)))
    assert sorted(numpy_shading.MODE_INDEX.values()) == list(range(len(numpy_shading.MODE_INDEX)))
    folder = Path(shaders.__file__).resolve().parents[1] / "shaders"
    numbered = re.compile(r"^\s*#\s*define\s+(MODE_|TONEMAP_|MAX_SHADOWED_LIGHTS)\w*", re.M)
    for path in sorted(folder.glob("*.glsl")):
        assert not numbered.search(path.read_text()), f"{path.name} numbers a mode or tone map itself"
    used = {name for path in folder.glob("*.glsl") for name in re.findall(r"\b(?:MODE|TONEMAP)_\w+", path.read_text())}
    assert used <= set(numpy_shading.GLSL_CONSTANTS), used - set(numpy_shading.GLSL_CONSTANTS)


@pytest.mark.gl
def test_compile_error_names_file_and_line(ctx):
    with pytest.raises(shaders.ShaderError) as info:
        shaders.program(ctx, "bad.vert.glsl", "good.frag.glsl", reader=reader)
    message = str(info.value)
    assert message.splitlines()[0].startswith("shaders/bad_chunk.glsl:3:")
    assert "undefined_thing" in message
    assert ">   3|     return undefined_thing;" in message  # numbered source, line marked


@pytest.mark.gl
@pytest.mark.parametrize("mode", numpy_shading.MODE_INDEX)
def test_every_mesh_variant_compiles(ctx, mode):
    for defines in ({"MODE": numpy_shading.glsl_name("MODE", mode)},
                    {"MODE": numpy_shading.glsl_name("MODE", mode), "GBUFFER": None}):
        shaders.program(ctx, "mesh.vert.glsl", "mesh.frag.glsl", defines)


@pytest.mark.gl
def test_programs_are_compiled_once_per_context_sources_and_defines(ctx):
    post = shaders.program(ctx, "fullscreen.vert.glsl", "post.frag.glsl")
    assert shaders.program(ctx, "fullscreen.vert.glsl", "post.frag.glsl") is post
    vm = shaders.program(ctx, "mesh.vert.glsl", "mesh.frag.glsl", {"MODE": "MODE_VM"})
    assert shaders.program(ctx, "mesh.vert.glsl", "mesh.frag.glsl", {"MODE": "MODE_VM"}) is vm
    ao = shaders.program(ctx, "mesh.vert.glsl", "mesh.frag.glsl", {"MODE": "MODE_AO"})
    assert ao is not vm and ao.glo != vm.glo
    gbuffer = shaders.program(ctx, "mesh.vert.glsl", "mesh.frag.glsl", {"MODE": "MODE_VM", "GBUFFER": None})
    assert gbuffer is not vm
    assert shaders.program(ctx, "fullscreen.vert.glsl", "background.frag.glsl") is not post


MODE_FEEDBACK = """#version 330 core
flat out int out_mode;
void main() {
    out_mode = MODE;
}
"""


@pytest.mark.gl
def test_mode_define_carries_the_number_of_the_python_table(ctx):
    files = {"mode.vert.glsl": MODE_FEEDBACK}
    read = lambda n: files[n] if n in files else shaders.read_shader_file(n)
    for mode, number in numpy_shading.MODE_INDEX.items():
        prog = shaders.program(ctx, "mode.vert.glsl", None, {"MODE": numpy_shading.glsl_name("MODE", mode)},
                               varyings=("out_mode",), reader=read)
        out = ctx.buffer(reserve=4)
        vao = ctx.vertex_array(prog, [])
        vao.transform(out, vertices=1)
        assert np.frombuffer(out.read(), dtype=np.int32)[0] == number, mode
        vao.release()
        out.release()


FEEDBACK = """#version 330 core
#include "common.glsl"
#include "tonemap.glsl"
uniform float alpha;
uniform int tonemap_op;
in vec3 in_dir;
out vec2 out_uv;
out vec3 out_rotated;
out vec3 out_aces;
out vec3 out_reinhard;
out vec3 out_srgb;
out vec3 out_op;
void main() {
    out_uv = equirect_uv(in_dir);
    out_rotated = env_dir(in_dir, alpha);
    vec3 x = abs(in_dir) * 4.0;
    out_aces = tonemap(x, TONEMAP_ACES);
    out_reinhard = tonemap(x, TONEMAP_REINHARD);
    out_srgb = linear_to_srgb(abs(in_dir));
    out_op = tonemap(x, tonemap_op);
}
"""
VARYINGS = ("out_uv", "out_rotated", "out_aces", "out_reinhard", "out_srgb", "out_op")
FLOATS = 17


@pytest.mark.gl
def test_glsl_equirect_rotation_and_tonemaps_match_numpy(ctx):
    rng = np.random.default_rng(3)
    d = rng.normal(size=(2000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    d = d[np.abs(d[:, 0]) + np.abs(d[:, 2]) > 1e-3]  # away from the poles, where u is arbitrary
    files = dict(FILES, **{"feedback.vert.glsl": FEEDBACK})
    prog = shaders.program(ctx, "feedback.vert.glsl", None, varyings=VARYINGS,
                           reader=lambda n: files[n] if n in files else shaders.read_shader_file(n))
    alpha = 1.234
    prog["alpha"] = alpha
    prog["tonemap_op"] = numpy_shading.TONEMAP_INDEX["aces"]
    vbo = ctx.buffer(d.astype("f4").tobytes())
    out = ctx.buffer(reserve=len(d) * FLOATS * 4)
    vao = ctx.vertex_array(prog, [(vbo, "3f", "in_dir")])
    vao.transform(out, vertices=len(d))
    got = np.frombuffer(out.read(), dtype=np.float32).reshape(len(d), FLOATS).astype(np.float64)
    u, v = equirect.uv_from_direction(d)
    du = np.abs(got[:, 0] - u)
    # GPU atan/acos are approximations (llvmpipe: ~5e-5): 1e-4 is 1/150 texel at 64 rows
    np.testing.assert_allclose(np.minimum(du, 1 - du), 0, atol=1e-4)  # u wraps at 1
    np.testing.assert_allclose(got[:, 1], v, atol=1e-4)
    np.testing.assert_allclose(got[:, 2:5], equirect.environment_lookup_direction(d, alpha), atol=2e-6)
    x = np.abs(d) * 4.0
    np.testing.assert_allclose(got[:, 5:8], display.tonemap(x, "aces"), atol=2e-6)
    np.testing.assert_allclose(got[:, 8:11], display.tonemap(x, "reinhard"), atol=2e-6)
    np.testing.assert_allclose(got[:, 11:14], display.linear_to_srgb(np.abs(d)), atol=2e-6)
    for obj in (vao, out, vbo):
        obj.release()


@pytest.mark.gl
@pytest.mark.parametrize("name", display.TONEMAPS)
def test_tonemap_number_from_the_python_table_selects_that_tone_map(ctx, name):
    """The renderer sets post.frag.glsl's `tonemap_op` from TONEMAP_INDEX: each number makes
    the GLSL apply the tone map of that name (x up to 40, beyond every curve's knee)."""
    x = np.abs(np.random.default_rng(5).normal(size=(500, 3))) * 10.0
    files = {"feedback.vert.glsl": FEEDBACK}
    prog = shaders.program(ctx, "feedback.vert.glsl", None, varyings=VARYINGS,
                           reader=lambda n: files[n] if n in files else shaders.read_shader_file(n))
    prog["alpha"] = 0.0
    prog["tonemap_op"] = numpy_shading.TONEMAP_INDEX[name]
    vbo, out = ctx.buffer((x / 4.0).astype("f4").tobytes()), ctx.buffer(reserve=len(x) * FLOATS * 4)
    vao = ctx.vertex_array(prog, [(vbo, "3f", "in_dir")])
    vao.transform(out, vertices=len(x))
    got = np.frombuffer(out.read(), dtype=np.float32).reshape(len(x), FLOATS)[:, 14:17]
    np.testing.assert_allclose(got, display.tonemap(x, name), atol=2e-6)
    others = [t for t in display.TONEMAPS if t != name]
    assert all(np.abs(got - display.tonemap(x, t)).max() > 0.05 for t in others)
    for obj in (vao, out, vbo):
        obj.release()


@pytest.mark.gl
def test_glsl_uv_at_the_poles_is_finite(ctx):
    files = {"feedback.vert.glsl": FEEDBACK}
    prog = shaders.program(ctx, "feedback.vert.glsl", None, varyings=VARYINGS,
                           reader=lambda n: files[n] if n in files else shaders.read_shader_file(n))
    prog["alpha"] = 0.0
    d = np.array([[0, 1, 0], [0, -1, 0]], "f4")
    vbo, out = ctx.buffer(d.tobytes()), ctx.buffer(reserve=2 * FLOATS * 4)
    vao = ctx.vertex_array(prog, [(vbo, "3f", "in_dir")])
    vao.transform(out, vertices=2)
    got = np.frombuffer(out.read(), dtype=np.float32).reshape(2, FLOATS)
    assert np.isfinite(got).all()
    np.testing.assert_allclose(got[:, 1], [0.0, 1.0], atol=1e-6)


@pytest.mark.gl
def test_vm_lights_variants(ctx):
    """vm-lights compiles per light count (SHADOW_LIGHTS: an unrolled loop; 0: no shadow code
    at all); without the define it loops to the uniform light_count and keeps the shadows."""
    def prog(extra):
        return shaders.program(ctx, "mesh.vert.glsl", "mesh.frag.glsl", {"MODE": "MODE_VM_LIGHTS", **extra})

    assert "light_count" in prog({}) and "shadow_compare" in prog({})
    none = prog({"SHADOW_LIGHTS": 0})
    assert "shadow_compare" not in none and "light_dir" not in none
    for n in range(1, numpy_shading.MAX_SHADOWED_LIGHTS + 1):
        p = prog({"SHADOW_LIGHTS": n})
        assert "shadow_compare" in p and "light_count" not in p
        assert n <= p["light_dir"].array_length <= numpy_shading.MAX_SHADOWED_LIGHTS  # the GL may trim it


TERMINATOR_FEEDBACK = """#version 330 core
#include "terminator.glsl"
in vec3 in_p;
in vec3 in_a;
in vec3 in_b;
in vec3 in_c;
in vec3 in_na;
in vec3 in_nb;
in vec3 in_nc;
out vec3 out_w;
out vec3 out_q;
out float out_used;
void main() {
    out_w = triangle_weights(in_p, in_a, in_b, in_c);
    vec3 q;
    out_used = terminator_point(in_p, out_w, in_a, in_b, in_c, in_na, in_nb, in_nc, q) ? 1.0 : 0.0;
    out_q = q;
}
"""


@pytest.mark.gl
def test_glsl_terminator_offset_matches_numpy(ctx):
    """shaders/terminator.glsl against its twin, viewer.numpy_shading.shadow_start (the weights
    of the point, then the baker's baker.rays.light_visibility.terminator_origins): weights,
    the moved point and where it is used (both branches: bent normals, and random ones that
    point inward), on points inside their triangles and a little outside (clamped)."""
    from baker.rays.light_visibility import smooth_faces

    rng = np.random.default_rng(8)
    m = 3000
    # well-shaped triangles (float32 weights of a sliver lose digits in the GLSL and numpy alike)
    corner = np.array([[1.0, 0.0, 0.0], [-0.5, 0.866, 0.0], [-0.5, -0.866, 0.0]])
    turn = np.linalg.qr(rng.normal(size=(m, 3, 3)))[0]
    tri = (corner[None] + 0.3 * rng.normal(size=(m, 3, 3))) @ turn + rng.normal(size=(m, 1, 3))
    g = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    g /= np.linalg.norm(g, axis=1, keepdims=True)
    normals = g[:, None, :] + 0.6 * rng.normal(size=(m, 3, 3))
    normals[: m // 4] = rng.normal(size=(m // 4, 3, 3))          # anything, inward ones too
    normals /= np.linalg.norm(normals, axis=2, keepdims=True)
    b = rng.dirichlet([1.0, 1.0, 1.0], m)
    b[: m // 10] += 0.05 * rng.normal(size=(m // 10, 3))          # a little outside: clamped
    p = np.einsum("kj,kjd->kd", b, tri)
    assert smooth_faces(tri, normals).all()
    data = np.concatenate([p[:, None], tri, normals], axis=1).astype("f4")   # (m, 7, 3)
    files = {"terminator.vert.glsl": TERMINATOR_FEEDBACK}
    prog = shaders.program(ctx, "terminator.vert.glsl", None, varyings=("out_w", "out_q", "out_used"),
                           reader=lambda n: files[n] if n in files else shaders.read_shader_file(n))
    vbo, out = ctx.buffer(np.ascontiguousarray(data).tobytes()), ctx.buffer(reserve=m * 7 * 4)
    vao = ctx.vertex_array(prog, [(vbo, "3f 3f 3f 3f 3f 3f 3f", "in_p", "in_a", "in_b", "in_c",
                                   "in_na", "in_nb", "in_nc")])
    vao.transform(out, vertices=m)
    got = np.frombuffer(out.read(), dtype=np.float32).reshape(m, 7).astype(np.float64)
    for obj in (vao, out, vbo):
        obj.release()
    d = data.astype(np.float64)
    p, tri, normals = d[:, 0], d[:, 1:4], d[:, 4:7]
    w = numpy_shading.triangle_weights(p, tri)
    q, used = numpy_shading.shadow_start(p, tri, normals)
    np.testing.assert_allclose(got[:, :3], w, atol=2e-5)
    assert (w >= 0).all() and np.allclose(w.sum(axis=1), 1.0)
    # where the move is nearly tangent the float32 sign may differ: compare elsewhere
    moved = p - np.einsum("mk,mkd->md", w * np.minimum(np.einsum("mkd,mkd->mk", p[:, None] - tri, normals), 0), normals)
    face = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    face *= np.where(np.einsum("md,md->m", face, normals.sum(axis=1)) < 0, -1.0, 1.0)[:, None]
    clear = np.abs(np.einsum("md,md->m", moved - p, face)) > 1e-4 * np.linalg.norm(face, axis=1)
    assert clear.mean() > 0.8 and 0.1 < used.mean() < 0.95
    np.testing.assert_array_equal(got[clear, 6] > 0.5, used[clear])
    np.testing.assert_allclose(got[clear, 3:6], q[clear], atol=5e-5)
