"""Hostile numbers and files: one line naming the problem and exit 2,
never a traceback and never a corrupted output with exit 0."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from baker.common.errors import UserError
from baker.common.images import read_image, write_exr
from viewer.cli import main
from hostile import assert_one_line


def run_cli(argv, capsys) -> tuple[int, list[str]]:
    """(exit status, stderr lines) of `vismap ARGV`; argparse usage errors exit through SystemExit."""
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:
        code = exc.code
    return code, capsys.readouterr().err.strip().splitlines()


@pytest.fixture(scope="module")
def files(plane_bake):
    return plane_bake


# --- item 8: every number is validated where it enters ---------------------------------------

FLAGS = {
    "bake --seed -1": (["bake", "{mesh}", "-o", "out.vm", "--seed", "-1"], "--seed"),
    "bake --blur nan": (["bake", "{mesh}", "-o", "out.vm", "--blur", "nan"], "--blur"),
    "bake --tolerance nan": (["bake", "{mesh}", "-o", "out.vm", "--adaptive", "--tolerance", "nan"], "--tolerance"),
    "bake --angle-tolerance nan": (["bake", "{mesh}", "-o", "out.vm", "--angle-tolerance", "nan"], "--angle-tolerance"),
    "bake --max-distance inf": (["bake", "{mesh}", "-o", "out.vm", "--max-distance", "inf"], "--max-distance"),
    "bake --threads 100000": (["bake", "{mesh}", "-o", "out.vm", "--threads", "100000"], "--threads"),
    "bake --crease-angle nan": (["bake", "{mesh}", "-o", "out.vm", "--crease-angle", "nan"], "--crease-angle"),
    "view --fov 1e-30": (["view", "{bundle}", "--fov", "1e-30", "--screenshot", "x.png"], "--fov"),
    "view --eye 1e300,0,0": (["view", "{bundle}", "--eye", "1e300,0,0", "--screenshot", "x.png"], "--eye"),
    "view --target 0,1e30,0": (["view", "{bundle}", "--target", "0,1e30,0", "--screenshot", "x.png"],
                               "--target"),
    "view --exposure 1e6": (["view", "{bundle}", "--exposure", "1e6", "--screenshot", "x.png"], "--exposure"),
    "view --size 16384x16384": (["view", "{bundle}", "--size", "16384x16384", "--screenshot", "x.png"],
                                "--size"),
    "view --msaa 1000": (["view", "{bundle}", "--msaa", "1000", "--screenshot", "x.png"], "--msaa"),
    "view --env-rotation 1e300": (["view", "{bundle}", "--env-rotation", "1e300", "--screenshot", "x.png"],
                                  "--env-rotation"),
    "view --anisotropy 1e300": (["view", "{bundle}", "--anisotropy", "1e300", "--screenshot", "x.png"],
                                "--anisotropy"),
    "view --fps 1e300": (["view", "{bundle}", "--fps", "1e300", "--turntable", "x.gif"], "--fps"),
    "demo --size 16384x16384": (["demo", "-o", "out", "--size", "16384x16384", "--headless"], "--size"),
    "shade --samples 1e9": (["shade", "{bundle}", "{env}", "--samples", "1000000000"], "--samples"),
    "shade --seed -1": (["shade", "{bundle}", "{env}", "--model", "reference", "--seed", "-1"], "--seed"),
    "shade --threads 0": (["shade", "{bundle}", "{env}", "--threads", "0"], "--threads"),
    "shade --rotation 1e300": (["shade", "{bundle}", "{env}", "--rotation", "1e300"], "--rotation"),
    "shade --albedo nan": (["shade", "{bundle}", "{env}", "--albedo", "nan"], "albedo"),
    "filter-env --source-height 1e6": (["filter-env", "{env}", "--source-height", "1000000"],
                                       "--source-height"),
    "filter-env --rotation -1e300": (["filter-env", "{env}", "--rotation=-1e300"], "--rotation"),
    # a negative value after a space is the flag's value too: its own check answers, not argparse
    "filter-env --rotation -1e300 spaced": (["filter-env", "{env}", "--rotation", "-1e300"], "--rotation -1e+300"),
    "view --eye -5,21": (["view", "{bundle}", "--eye", "-5,21", "--screenshot", "x.png"],
                         "--eye '-5,21': expected three numbers"),
    "view --exposure -1e6": (["view", "{bundle}", "--exposure", "-1e6", "--screenshot", "x.png"],
                             "--exposure '-1e6'"),
}


@pytest.mark.parametrize("case", list(FLAGS))
def test_bad_flag_one_line_exit_2(files, case, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    argv, needle = FLAGS[case]
    before = sorted(p.name for p in files["bundle"].rglob("*"))
    code, err = run_cli([a.format(**files) for a in argv], capsys)
    assert_one_line(code, err, needle)
    assert not list(tmp_path.iterdir())  # nothing written
    assert sorted(p.name for p in files["bundle"].rglob("*")) == before


def broken_copy(files, name: str, edit) -> str:
    """A copy of the module's bundle with one file changed by `edit(path)`."""
    bundle = files["tmp"] / f"broken-{name}.vm"
    if bundle.exists():
        shutil.rmtree(bundle)
    shutil.copytree(files["bundle"], bundle)
    edit(bundle)
    return str(bundle)


def nested_json(bundle):
    (bundle / "bake.json").write_text("[" * 100_000 + "]" * 100_000)


def nan_in_json(bundle):
    meta = json.loads((bundle / "bake.json").read_text())
    meta["seconds"] = float("nan")
    (bundle / "bake.json").write_text(json.dumps(meta))


def set_channels(names, value):
    """An edit of visibility.exr that sets the named channels to `value` everywhere."""
    def edit(bundle):
        path = bundle / "visibility.exr"
        pixels, attrs = read_image(path)
        for name in names:
            pixels[..., attrs["channelnames"].index(name)] = value
        write_exr(path, pixels, attrs["channelnames"], {"vismap:version": attrs["vismap:version"]})
    return edit


BROKEN = {
    "bake.json nested 100000 deep": (nested_json, "bake.json"),
    "bake.json with NaN": (nan_in_json, "bake.json"),
    "NaN visibility.exr": (set_channels(["R", "G", "B"], np.nan), "NaN"),
    "visibility above 1": (set_channels(["R", "G", "B"], 7.0), "visibility outside"),
    "all-zero bent normals": (set_channels(["bent_x", "bent_y", "bent_z"], 0.0), "bent normals"),
    "no texel covered": (set_channels(["coverage"], 0.0), "covered"),
}


@pytest.mark.parametrize("case", list(BROKEN))
def test_broken_bundle_one_line_exit_2(files, case, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    edit, needle = BROKEN[case]
    bundle = broken_copy(files, case.replace(" ", "-"), edit)
    code, err = run_cli(["shade", bundle, files["env"], "--no-store"], capsys)
    assert_one_line(code, err, needle)


def test_bake_json_is_strict_json(files):
    text = (files["bundle"] / "bake.json").read_text()
    json.loads(text, parse_constant=lambda name: pytest.fail(f"bake.json holds {name}"))


# --- item 3: values checked in the precision they are stored and used in ----------------------

def write_obj(path, vertices, faces=((1, 2, 3),)):
    lines = [f"v {x!r} {y!r} {z!r}" for x, y, z in vertices]
    lines += [f"f {a} {b} {c}" for a, b, c in faces]
    path.write_text("\n".join(lines) + "\n")
    return path


MESHES = {
    "beyond float32": ([(0.0, 0.0, 0.0), (1e39, 0.0, 0.0), (0.0, 1.0, 0.0)], "float32"),
    "beyond 1e18": ([(0.0, 0.0, 0.0), (1e25, 0.0, 0.0), (0.0, 1e25, 0.0)], "scale the mesh down"),
    "under 1e-18 across": ([(0.0, 0.0, 0.0), (1e-25, 0.0, 0.0), (0.0, 1e-25, 0.0)], "scale the mesh up"),
    "collapses in float32": ([(1e10, 0.0, 0.0), (1e10 + 1e-3, 0.0, 0.0), (1e10, 1e-3, 0.0)], "degenerate"),
}


@pytest.mark.parametrize("case", list(MESHES))
def test_meshes_meaningless_in_float32_are_refused(case, tmp_path, capsys):
    vertices, needle = MESHES[case]
    mesh = write_obj(tmp_path / "m.obj", vertices)
    out = tmp_path / "m.vm"
    code, err = run_cli(["bake", mesh, "-o", out, "--resolution", "16", "--rays", "8", "--quiet"], capsys)
    assert_one_line(code, err, needle)
    assert not out.exists()


def test_environment_beyond_float32_range_is_refused(files, tmp_path, capsys):
    env = tmp_path / "sun.exr"
    write_exr(env, np.full((8, 16, 3), 3e38, np.float32))
    out = tmp_path / "irr.exr"
    code, err = run_cli(["filter-env", env, "-o", out, "--no-report"], capsys)
    assert_one_line(code, err, "radiance")
    assert not out.exists()
    code, err = run_cli(["shade", files["bundle"], env, "--no-store"], capsys)
    assert_one_line(code, err, "radiance")


@pytest.mark.parametrize("fill", [np.nan, np.inf])
def test_an_environment_with_no_finite_pixel_is_refused(files, fill, tmp_path, capsys, recwarn):
    """Every pixel NaN (or inf): one line naming the file and exit 2 in every verb that reads it,
    no numpy RuntimeWarning, nothing written."""
    env = tmp_path / "void.exr"
    write_exr(env, np.full((8, 16, 3), fill, np.float32))
    before = sorted(p.name for p in files["bundle"].rglob("*"))
    for argv in (["filter-env", env, "-o", tmp_path / "irr.exr"], ["shade", files["bundle"], env],
                 ["view", files["bundle"], "--env", env, "--screenshot", tmp_path / "x.png"]):
        code, err = run_cli(argv, capsys)
        assert_one_line(code, err, f"{env}: every pixel is NaN or infinite")
    assert not [w for w in recwarn if issubclass(w.category, RuntimeWarning)]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["void.exr"]
    assert sorted(p.name for p in files["bundle"].rglob("*")) == before


def test_a_gltf_1_asset_is_one_line_naming_it_and_its_conversion(tmp_path, capsys):
    import struct

    doc = json.dumps({"asset": {"version": "1.0"}, "buffers": {"binary_glTF": {"byteLength": 8}}}).encode()
    doc += b" " * (-len(doc) % 4)
    body = b"\x89PNG\r\n\x1a\n"
    glb = tmp_path / "old.glb"
    glb.write_bytes(struct.pack("<4sIIII", b"glTF", 1, 20 + len(doc) + len(body), len(doc), 0) + doc + body)
    code, err = run_cli(["bake", glb, "-o", tmp_path / "old.vm", "--quiet"], capsys)
    assert_one_line(code, err, f"{glb}: is glTF 1.0")
    assert "gltf-pipeline" in err[0] and "corrupt" not in err[0]
    assert not (tmp_path / "old.vm").exists()


def test_an_irradiance_map_that_overflows_is_an_error_not_a_file():
    from baker.environments.irradiance import filter_environment, irradiance_map

    bright = np.full((8, 16, 3), 3e38, np.float32)
    for method in ("exact", "sh9"):
        with pytest.raises(UserError, match="not finite"):
            irradiance_map(bright, (16, 8), method=method)
        with pytest.raises(UserError, match="not finite"):
            filter_environment(bright, (16, 8), method=method)


def test_a_bake_result_that_is_not_finite_is_an_error():
    from baker.rays.raytrace import Occluder
    from baker.rays.visibility import RaySettings, visibility_at_points

    v = np.array([[-1.0, 0, -1], [1, 0, -1], [0, 0, 1]])
    occluder = Occluder(v, np.array([[0, 1, 2]]), threads=1)
    position = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]])
    normal = np.array([[0.0, 1.0, 0.0], [np.nan, np.nan, np.nan]])
    with pytest.raises(UserError, match="not finite"):
        visibility_at_points(occluder, position, normal, normal, np.arange(2), RaySettings(rays=8), 2)


@pytest.mark.parametrize("value, needle", [(np.nan, "NaN"), (-1.0, "negative"), (3e38, "beyond")])
def test_irradiance_file_with_bad_values_is_refused(value, needle, tmp_path):
    from baker.environments.irradiance import read_irradiance

    path = tmp_path / "irr.exr"
    E = np.ones((8, 16, 3), np.float32)
    E[2, 3] = value
    write_exr(path, E)
    with pytest.raises(UserError, match=needle):
        read_irradiance(path)


# --- item 7: valid files are read ---------------------------------------------------------------

def _binary_ply_with_comment(comment: bytes) -> bytes:
    import trimesh

    data = trimesh.exchange.ply.export_ply(trimesh.creation.icosphere(1), encoding="binary")
    return data.replace(b"ply\n", b"ply\ncomment " + comment + b"\n", 1)


LATIN1 = b"mod\xe8le de caf\xe9, \xa9 2024"
TEXT_MESHES = {
    "obj": (b"# " + LATIN1 + b"\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", 1),
    "ply": (b"ply\nformat ascii 1.0\ncomment " + LATIN1 + b"\nelement vertex 3\nproperty float x\n"
            b"property float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\n"
            b"end_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n", 1),
    "binary ply": (_binary_ply_with_comment(LATIN1), 80),
    "off": (b"OFF\n# " + LATIN1 + b"\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n", 1),
    "stl": (b"solid " + LATIN1 + b"\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\n"
            b"vertex 0 1 0\nendloop\nendfacet\nendsolid\n", 1),
}


@pytest.mark.parametrize("kind", list(TEXT_MESHES))
def test_mesh_with_a_latin1_comment_loads(kind, tmp_path):
    from baker.meshes.load import load_mesh

    data, faces = TEXT_MESHES[kind]
    path = tmp_path / f"caf\u00e9.{kind.split()[-1]}"
    path.write_bytes(data)
    assert len(load_mesh(path).faces) == faces


@pytest.mark.parametrize("suffix", [".png", ".jpg"])
def test_8bit_environment_is_decoded_as_srgb_with_a_warning(suffix, tmp_path, capsys):
    from PIL import Image

    from baker.environments.envmap import load_environment

    path = tmp_path / f"sky{suffix}"
    Image.fromarray(np.full((8, 16, 3), 128, np.uint8)).save(path)
    env = load_environment(path)
    # sRGB 128/255 is linear 0.2158 (taken as linear it would be 0.502)
    np.testing.assert_allclose(env.radiance, 0.2158605, atol=2e-3)
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "warning" in err[0] and "dynamic range" in err[0], err


def test_8bit_environment_through_filter_env_warns_and_succeeds(tmp_path, capsys, monkeypatch):
    from PIL import Image

    monkeypatch.chdir(tmp_path)
    Image.fromarray(np.full((8, 16, 3), 255, np.uint8)).save(tmp_path / "white.png")
    code, err = run_cli(["filter-env", "white.png", "-o", "irr.exr", "--size", "16x8", "--no-report",
                         "-q"], capsys)
    assert code == 0 and len(err) == 1 and "8-bit" in err[0], err
    E, _ = read_image(tmp_path / "irr.exr")
    np.testing.assert_allclose(E, np.pi, rtol=1e-4)   # sRGB 1.0 is linear 1: E = pi


def test_hdr_environment_gives_no_warning(files, capsys):
    from baker.environments.envmap import load_environment

    load_environment(files["env"])
    assert capsys.readouterr().err == ""


@pytest.mark.gl
def test_a_frame_buffer_the_gl_cannot_make_is_one_line(files, ctx, monkeypatch):
    import moderngl

    from viewer import headless
    from viewer.scene import load_scene

    def refuse(*args, **kwargs):
        raise moderngl.Error("the framebuffer is not complete\n(GL_FRAMEBUFFER_INCOMPLETE)")

    monkeypatch.setattr(headless, "FrameTarget", refuse)
    scene = load_scene(files["bundle"], files["env"])
    with pytest.raises(UserError, match=r"--size 64x48: this GL cannot make a frame buffer .*"
                                        r"\(the framebuffer is not complete\)$"):
        headless.HeadlessViewer(scene.data, size=(64, 48), ctx=ctx)


def test_auto_exposure_stays_in_the_exposure_range():
    from viewer.headless import auto_exposure
    from viewer.view_data import ViewSettings

    class Dim:
        def linear(self, camera, settings):
            frame = np.zeros((4, 4, 4), np.float32)
            frame[..., :3], frame[..., 3] = 1e-30, 1.0
            return frame

    assert auto_exposure(Dim(), None, ViewSettings()) == 32.0
