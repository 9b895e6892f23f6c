"""The shader loader (#include, #define, #line, cycles, error locations) and the GLSL maths
of shaders/common.glsl and shaders/tonemap.glsl against numpy over arrays (transform feedback)."""

from __future__ import annotations

import numpy as np
import pytest

from baker import equirect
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
    assert lines[1:3] == ["#define MODE 3", "#define GBUFFER"]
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
                 "fullscreen.vert.glsl", "overlay.vert.glsl", "overlay.frag.glsl"):
        text = shaders.resolve(name, {"MODE": 0}).text
        assert text.startswith("#version 330 core\n")
        assert text.count("#version") == 1


@pytest.fixture(autouse=True)
def _gl_errors(request):
    if "ctx" not in request.fixturenames:
        yield
        return
    c = request.getfixturevalue("ctx")
    assert c.error == "GL_NO_ERROR"
    yield
    assert c.error == "GL_NO_ERROR"


@pytest.mark.gl
def test_compile_error_names_file_and_line(ctx):
    with pytest.raises(shaders.ShaderError) as info:
        shaders.program(ctx, "bad.vert.glsl", "good.frag.glsl", reader=reader)
    message = str(info.value)
    assert message.splitlines()[0].startswith("shaders/bad_chunk.glsl:3:")
    assert "undefined_thing" in message
    assert ">   3|     return undefined_thing;" in message  # numbered source, line marked


@pytest.mark.gl
@pytest.mark.parametrize("mode", range(8))
def test_every_mesh_variant_compiles(ctx, mode):
    for defines in ({"MODE": mode}, {"MODE": mode, "GBUFFER": None}):
        shaders.program(ctx, "mesh.vert.glsl", "mesh.frag.glsl", defines).release()


FEEDBACK = """#version 330 core
#include "common.glsl"
#include "tonemap.glsl"
uniform float alpha;
in vec3 in_dir;
out vec2 out_uv;
out vec3 out_rotated;
out vec3 out_aces;
out vec3 out_reinhard;
out vec3 out_srgb;
void main() {
    out_uv = equirect_uv(in_dir);
    out_rotated = env_dir(in_dir, alpha);
    vec3 x = abs(in_dir) * 4.0;
    out_aces = tonemap(x, TONEMAP_ACES);
    out_reinhard = tonemap(x, TONEMAP_REINHARD);
    out_srgb = linear_to_srgb(abs(in_dir));
}
"""


@pytest.mark.gl
def test_glsl_equirect_rotation_and_tonemaps_match_numpy(ctx):
    from baker.images import linear_to_srgb

    rng = np.random.default_rng(3)
    d = rng.normal(size=(2000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    d = d[np.abs(d[:, 0]) + np.abs(d[:, 2]) > 1e-3]  # away from the poles, where u is arbitrary
    files = dict(FILES, **{"feedback.vert.glsl": FEEDBACK})
    prog = shaders.program(ctx, "feedback.vert.glsl", None, varyings=(
        "out_uv", "out_rotated", "out_aces", "out_reinhard", "out_srgb"),
        reader=lambda n: files[n] if n in files else shaders.read_shader_file(n))
    alpha = 1.234
    prog["alpha"] = alpha
    vbo = ctx.buffer(d.astype("f4").tobytes())
    out = ctx.buffer(reserve=len(d) * 14 * 4)
    vao = ctx.vertex_array(prog, [(vbo, "3f", "in_dir")])
    vao.transform(out, vertices=len(d))
    got = np.frombuffer(out.read(), dtype=np.float32).reshape(len(d), 14).astype(np.float64)
    u, v = equirect.uv_from_direction(d)
    du = np.abs(got[:, 0] - u)
    # GPU atan/acos are approximations (llvmpipe: ~5e-5): 1e-4 is 1/150 texel at 64 rows
    np.testing.assert_allclose(np.minimum(du, 1 - du), 0, atol=1e-4)  # u wraps at 1
    np.testing.assert_allclose(got[:, 1], v, atol=1e-4)
    np.testing.assert_allclose(got[:, 2:5], equirect.environment_lookup_direction(d, alpha), atol=2e-6)
    x = np.abs(d) * 4.0
    np.testing.assert_allclose(got[:, 5:8], numpy_shading.tonemap(x, "aces"), atol=2e-6)
    np.testing.assert_allclose(got[:, 8:11], numpy_shading.tonemap(x, "reinhard"), atol=2e-6)
    np.testing.assert_allclose(got[:, 11:14], linear_to_srgb(np.abs(d)), atol=2e-6)
    for obj in (vao, out, vbo, prog):
        obj.release()


@pytest.mark.gl
def test_glsl_uv_at_the_poles_is_finite(ctx):
    files = {"feedback.vert.glsl": FEEDBACK}
    prog = shaders.program(ctx, "feedback.vert.glsl", None, varyings=(
        "out_uv", "out_rotated", "out_aces", "out_reinhard", "out_srgb"),
        reader=lambda n: files[n] if n in files else shaders.read_shader_file(n))
    prog["alpha"] = 0.0
    d = np.array([[0, 1, 0], [0, -1, 0]], "f4")
    vbo, out = ctx.buffer(d.tobytes()), ctx.buffer(reserve=2 * 14 * 4)
    vao = ctx.vertex_array(prog, [(vbo, "3f", "in_dir")])
    vao.transform(out, vertices=2)
    got = np.frombuffer(out.read(), dtype=np.float32).reshape(2, 14)
    assert np.isfinite(got).all()
    np.testing.assert_allclose(got[:, 1], [0.0, 1.0], atol=1e-6)
