"""The browser viewer (viewer.web, docs/web.md): the ES shaders are the desktop's text, the site
holds what the renderer uploads, and headless Chromium draws the picture the desktop draws.

The page's frames come from its test hook (`?test=1&cases=MODE@DEG,...`: each frame read back with
gl.readPixels into the DOM, which `chromium --dump-dom` prints).  They are compared with the
desktop viewer's headless frames of the same camera, size, rotation and mode: the displayed
picture within 2 % relative RMSE on the pixels both draw as mesh.  Not bit for bit: SwiftShader
and llvmpipe rasterise edges, pick mip levels and shape the anisotropic footprint each their own
way (all within what GL allows), which moves single pixels at silhouettes and chart seams.
"""

from __future__ import annotations

import json
import math
import re
import shutil
import subprocess
import sys
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from baker.common.images import write_exr
from viewer import shaders
from viewer.cli import main
from viewer.web import browser
from viewer.modes import WEB_MODES
from viewer.web.export import all_programs, folder_bytes

ROOT = Path(__file__).resolve().parents[2]
SKY = ROOT / "tests" / "golden" / "inputs" / "sky.exr"       # a sky with a sun: lights for vm-lights
GOLDEN_BUNDLE = ROOT / "tests" / "golden" / "scene.vm"
SIZE = (192, 144)
# the variants the page compiles (viewer.web.export.program_sources), and none
ES_CHECK_DEFINES = [None, {"MODE": "MODE_VM"}, {"MODE": "MODE_BENT", "BASE_COLOUR": None},
                    {"MODE": "MODE_VM_LIGHTS", "SHADOW_LIGHTS": 0},
                    {"MODE": "MODE_VM_LIGHTS", "SHADOW_LIGHTS": 3, "CONE_LAYERS": 8, "BASE_COLOUR": None},
                    {"MODE": "MODE_NO_OCCLUSION", "NORMAL_MAP": None, "BASE_COLOUR": None},
                    {"MODE": "MODE_AO", "CUTOUTS": None}, {"MODE": "MODE_VM", "BASE_COLOUR": None, "CUTOUTS": None}]


def needs_chromium():
    if browser.chromium() is None:
        pytest.skip("no chromium on this machine")


def export(bundle, out, env=SKY, *extra) -> Path:
    args = ["export-web", str(bundle), "-o", str(out), *extra]
    if env is not None:
        args += ["--env", str(env)]
    assert main(args) == 0
    return Path(out)


def page(site, query: str) -> str:
    from viewer.web.serve import SiteServer

    with SiteServer(site) as server:
        return browser.dump_dom(server.url + "index.html?" + query)


def frames(site, cases, size=SIZE, extra: str = "") -> list[dict]:
    cases = ",".join(f"{m}@{r:g}" for m, r in cases)
    return browser.page_frames(page(site, f"test=1&size={size[0]}x{size[1]}&cases={cases}{extra}"), size)


# -- the shaders: one text, two headers ---------------------------------------------------------

def desktop_text_of(es_text: str) -> list[str]:
    """The ES text with the header swap undone: what the desktop compiles."""
    lines = es_text.splitlines()
    assert lines[0] == shaders.ES_VERSION
    extra = set(shaders.ES_PREAMBLE) | {f"flat out highp int {shaders.ES_PRIMITIVE_ID};",
                                        f"flat in highp int {shaders.ES_PRIMITIVE_ID};"}
    kept = [ln for ln in lines[1:] if ln not in extra and not ln.startswith(f"void main() {{ {shaders.ES_VERTEX_MAIN}")]
    return ["#version 330 core"] + [ln.replace(shaders.ES_PRIMITIVE_ID, "gl_PrimitiveID")
                                    .replace(f"void {shaders.ES_VERTEX_MAIN}(", "void main(") for ln in kept]


@pytest.mark.parametrize("defines", ES_CHECK_DEFINES)
def test_es_text_is_the_desktop_text_with_its_header_swapped(defines):
    for name in ("mesh.vert.glsl", "mesh.frag.glsl", "shadow.vert.glsl", "post.frag.glsl",
                 "background.frag.glsl", "fullscreen.vert.glsl"):
        desktop = shaders.resolve(name, defines)
        es = shaders.resolve(name, defines, target="es")
        assert desktop_text_of(es.text) == desktop.plain.splitlines(), name   # the #line lines blank
        assert "#line" not in es.text and "#line" in desktop.text
        assert len(es.origins) == len(es.text.splitlines()) == len(es.plain.splitlines())
        # the formulas' lines keep their files and lines: errors in ES still name shaders/FILE:LINE
        assert [o for o in es.origins if o] == [o for o in desktop.origins if o]


def test_es_primitive_id_only_where_the_source_reads_it():
    lights = {"MODE": "MODE_VM_LIGHTS", "SHADOW_LIGHTS": 2}
    frag = shaders.resolve("mesh.frag.glsl", lights, target="es").text
    assert "gl_PrimitiveID" not in frag and f"flat in highp int {shaders.ES_PRIMITIVE_ID};" in frag
    post = shaders.resolve("post.frag.glsl", target="es").text
    assert shaders.ES_PRIMITIVE_ID not in post           # no triangle read, no varying declared
    vert = shaders.resolve("mesh.vert.glsl", lights, target="es").text.splitlines()
    assert vert[-1] == (f"void main() {{ {shaders.ES_VERTEX_MAIN}(); {shaders.ES_PRIMITIVE_ID} = gl_VertexID / 3; }}")
    with pytest.raises(ValueError):
        shaders.resolve("mesh.frag.glsl", target="gles2")


def test_the_site_holds_every_program_the_page_draws(tmp_path):
    programs = all_programs(True, 3, 8)
    assert {f"mesh:{m}:{c}" for m in WEB_MODES for c in (0, 1)} | {"background", "post", "shadow"} == set(programs)
    assert all(p["vertex"].startswith("#version 300 es\n") and p["fragment"].startswith("#version 300 es\n")
               for p in programs.values())
    assert "#define SHADOW_LIGHTS 3" in programs["mesh:vm-lights:1"]["fragment"]
    assert "#define CONE_LAYERS 8" in programs["mesh:vm-lights:0"]["fragment"]


# -- the site -----------------------------------------------------------------------------------

def test_export_writes_a_site_whole(tmp_path, capsys):
    site = export(GOLDEN_BUNDLE, tmp_path / "site")
    manifest = json.loads((site / "site.json").read_text())
    assert manifest["format"] == "vismap-web" and manifest["version"] == 1
    for key, entry in manifest["arrays"].items():
        data = (site / entry["file"]).read_bytes()
        assert len(data) == np.dtype(entry["dtype"]).itemsize * int(np.prod(entry["shape"])), key
    for name in ("index.html", "vismap.js", "shaders.json", "mesh.glb"):
        assert (site / name).is_file()
    # the VM as the renderer uploads it: rows flipped (GL's v-up), float16
    from baker.bundle.read import read_bundle

    bundle = read_bundle(GOLDEN_BUNDLE)
    vm = np.frombuffer((site / "vm.bin").read_bytes(), "<f2").reshape(manifest["arrays"]["vm"]["shape"])
    np.testing.assert_allclose(vm[::-1, :, 0], bundle.visibility, atol=1e-3)
    # the draws cover every face once, in order
    assert sum(c for _, _, c in manifest["draws"]) == manifest["arrays"]["faces"]["shape"][0]
    assert manifest["lights"], "the sky's sun is a light"
    # again over the same folder: replaced, nothing left beside it
    export(GOLDEN_BUNDLE, site, SKY, "--mode", "ao")
    assert json.loads((site / "site.json").read_text())["settings"]["mode"] == "ao"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["site"]
    assert folder_bytes(site) < 2e6


@pytest.mark.parametrize("case", ["not-a-bundle", "bad-mode", "bad-exposure", "occupied", "map-too-large",
                                  "no-env-file"])
def test_refusals_are_one_line_exit_2(tmp_path, capsys, monkeypatch, case):
    out = tmp_path / "site"
    args = ["export-web", str(GOLDEN_BUNDLE), "-o", str(out), "--env", str(SKY)]
    if case == "not-a-bundle":
        args[1] = str(tmp_path)
    elif case == "bad-mode":
        args += ["--mode", "reference"]
    elif case == "bad-exposure":
        args += ["--exposure", "bright"]
    elif case == "occupied":
        out.mkdir()
        (out / "thesis.tex").write_text("mine")
    elif case == "map-too-large":   # the golden bundle's maps against a page limit below them
        monkeypatch.setattr("viewer.web.export.MAX_TEXTURE", 16)
    elif case == "no-env-file":
        args[-1] = str(tmp_path / "missing.hdr")
    capsys.readouterr()
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.startswith("vismap export-web: error: ") and err.count("\n") == 1 and "Traceback" not in err
    if case == "occupied":
        assert (out / "thesis.tex").read_text() == "mine"
    else:
        assert not out.exists()


@pytest.mark.parametrize("stop, status", [(2, 0), (15, 143)])   # Ctrl-C: stopped; SIGTERM: as every verb
def test_view_web_serves_the_site_and_prints_its_url(tmp_path, stop, status):
    proc = subprocess.Popen([sys.executable, "-c", "import sys; from viewer.cli import main; sys.exit(main(sys.argv[1:]))",
                             "view", str(GOLDEN_BUNDLE), "--env", str(SKY), "--web"],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    try:
        line = proc.stdout.readline()
        url = re.search(r"http://127\.0\.0\.1:\d+/", line)
        assert url, line + proc.stderr.read() if proc.poll() is not None else line
        with urllib.request.urlopen(url.group(0) + "site.json", timeout=30) as response:
            assert json.loads(response.read())["format"] == "vismap-web"
        with urllib.request.urlopen(url.group(0), timeout=30) as response:
            assert b"vismap.js" in response.read()
    finally:
        proc.send_signal(stop)
        proc.wait(timeout=30)
    assert proc.returncode == status


def test_view_web_refuses_a_bad_bundle_in_one_line(tmp_path, capsys):
    assert main(["view", str(tmp_path), "--web"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("vismap view: error: ") and err.count("\n") == 1


# -- the page in Chromium -----------------------------------------------------------------------

@pytest.fixture(scope="module")
def golden_site(tmp_path_factory):
    needs_chromium()
    return export(GOLDEN_BUNDLE, tmp_path_factory.mktemp("web") / "golden")


@pytest.mark.slow
def test_every_program_compiles_and_draws_in_chromium(golden_site):
    got = frames(golden_site, [(m, 0.0) for m in WEB_MODES], size=(64, 48), extra="&compile=all")
    assert [f["mode"] for f in got] == list(WEB_MODES)
    for f in got:
        assert (f["linear"][..., 3] > 0.5).sum() > 50, f["mode"]      # the mesh is there
        assert np.isfinite(f["linear"]).all() and f["display"].max() > 0


@pytest.mark.slow
def test_the_page_reports_shader_errors(golden_site, tmp_path):
    site = tmp_path / "broken"
    shutil.copytree(golden_site, site)
    programs = json.loads((site / "shaders.json").read_text())
    for key in ("mesh:vm:0", "mesh:vm:1"):   # the golden scene's look has colours: 1 is drawn
        programs[key]["fragment"] = programs[key]["fragment"].replace("void main() {", "void main() { undefined_thing;", 1)
    (site / "shaders.json").write_text(json.dumps(programs))
    dom = page(site, "test=1&size=32x24&mode=vm")
    assert browser.field(dom, "status") == "failed"
    errors = browser.field(dom, "errors")
    assert "shader mesh:vm:1 (fragment)" in errors
    # the log names the file and line that hold it (the #line source strings, mapped back)
    line = 1 + next(i for i, text in enumerate(shaders.read_shader_file("mesh.frag.glsl").splitlines())
                    if text.startswith("void main() {"))
    assert f"shaders/mesh.frag.glsl:{line}:" in errors, errors
    with pytest.raises(RuntimeError, match="undefined_thing"):
        browser.page_frames(dom, (32, 24))


@pytest.fixture(scope="module")
def mask(tmp_path_factory):
    """The library's face mask (256², 64 rays), exported with the sky: the desktop's scene beside it."""
    needs_chromium()
    from baker.pipeline.bake import bake_file
    from scenes.library import scene_path
    from viewer import scene as scenes

    folder = tmp_path_factory.mktemp("mask")
    bundle = bake_file(scene_path("face-mask"), folder / "m.vm", resolution=256, rays=64)
    return {"site": export(bundle, folder / "site"), "scene": scenes.load_scene(bundle, SKY, mode="vm-lights")}


def desktop_frames(scene, cases, ctx, size=SIZE):
    """The desktop's frames of `cases` at the exposure its window picks (auto, from vm), and that EV."""
    from viewer.camera import framing_camera
    from viewer.headless import HeadlessViewer, auto_exposure
    from viewer.scene import shown_settings
    from viewer.view_data import ViewSettings

    viewer = HeadlessViewer(scene.data, size=size, ctx=ctx)
    try:
        camera = framing_camera(scene.data.vertices)
        ev = round(auto_exposure(viewer, camera, ViewSettings(albedo=None)), 3)
        out = []
        for mode, rotation in cases:
            settings = shown_settings(ViewSettings(mode=mode, env_rotation=rotation, albedo=None, exposure=ev))
            out.append({"linear": viewer.linear(camera, settings), "display": viewer.image(camera, settings)})
        return out, ev
    finally:
        viewer.release()


def away_from_edges(on: np.ndarray, normal: np.ndarray) -> np.ndarray:
    """The pixels of `on` whose 3×3 neighbours are all on and whose normals (the desktop's
    G-buffer, (h, w, 3)) turn less than 10° from theirs: where SwiftShader and llvmpipe
    rasterise alike (docs/web.md)."""
    h, w = on.shape
    inner, pad_on = on.copy(), np.pad(on, 1)
    pad_n = np.pad(normal, ((1, 1), (1, 1), (0, 0)))
    for dy in range(3):
        for dx in range(3):
            inner &= pad_on[dy:dy + h, dx:dx + w]
            inner &= (pad_n[dy:dy + h, dx:dx + w] * normal).sum(-1) > math.cos(math.radians(10))
    return inner


def relative_rmse(a, b) -> float:
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    return float(np.sqrt(((a - b) ** 2).mean() / (a ** 2).mean()))


CASES = [(m, 0.0) for m in WEB_MODES] + [("vm", 90.0), ("vm-lights", 90.0), ("vm-lights", 200.0)]


@pytest.mark.slow
@pytest.mark.gl
def test_the_page_draws_the_desktop_picture(ctx, mask, frame_artifacts):
    # at the window's exposure: in a dark frame one 8-bit step alone is several per cent
    desk, ev = desktop_frames(mask["scene"], CASES, ctx)
    web = frames(mask["site"], CASES, extra=f"&exposure={ev}")
    for (mode, rotation), w, d in zip(CASES, web, desk):
        on_w, on_d = w["linear"][..., 3] > 0.5, d["linear"][..., 3] > 0.5
        on = on_w & on_d
        assert on.sum() > 3000 and (on_w ^ on_d).sum() < 0.01 * on.sum(), (mode, rotation)
        error = relative_rmse(d["display"][on], w["display"][on])
        print(f"{mode} at {rotation:g} deg, {ev:+.2f} EV: relative RMSE {100 * error:.2f} % on {on.sum()} pixels")
        with frame_artifacts(f"web-{mode}-{rotation:g}", d["display"] / 255, w["display"] / 255, encoded=True):
            assert error < 0.02, (mode, rotation)
        # and no bias in the radiance itself
        mean_d, mean_w = d["linear"][on, :3].mean(), w["linear"][on, :3].mean()
        assert abs(mean_w - mean_d) < 0.01 * mean_d, (mode, rotation, mean_d, mean_w)
    # the page's own auto exposure (its first frame, as the window's) is the desktop's rule
    dom = page(mask["site"], f"test=1&size={SIZE[0]}x{SIZE[1]}&cases=vm@0")
    assert abs(float(browser.field(dom, "exposure-picked")) - ev) < 0.02
    # control: a wrong rotation is told apart by the same measure
    rotated = desk[CASES.index(("vm", 90.0))]["display"]
    on = (web[0]["linear"][..., 3] > 0.5) & (desk[0]["linear"][..., 3] > 0.5)
    assert relative_rmse(rotated[on], web[0]["display"][on]) > 0.05


@pytest.mark.slow
def test_a_quarter_turn_is_the_rotated_environment(mask, tmp_path):
    from baker.environments.envmap import load_environment

    sky = load_environment(SKY).radiance
    # as the desktop's test: column i of the map turned by 90 degrees is column i + W/4 of the original
    write_exr(tmp_path / "rolled.exr", np.roll(sky, -sky.shape[1] // 4, axis=1).astype(np.float32))
    rolled = export(mask["scene"].bundle_path, tmp_path / "rolled", tmp_path / "rolled.exr")
    for mode in ("vm", "no-occlusion"):
        a = frames(mask["site"], [(mode, 90.0)], size=(96, 72))[0]["linear"]
        b = frames(rolled, [(mode, 0.0)], size=(96, 72))[0]["linear"]
        np.testing.assert_allclose(a, b, rtol=2e-3, atol=2e-4)


def test_the_parsers_modes_are_the_exporters():
    from viewer.cli import export_web
    from viewer.web import export as web_export

    assert export_web.WEB_MODES is web_export.WEB_MODES is WEB_MODES


def test_the_pages_shadow_frames_are_viewer_shadows(tmp_path):
    """The page's port of LightFrame.fit (and the camera's look-at and perspective) gives the
    desktop's matrices to rounding: run in node on the script's own text."""
    import shutil as sh

    from viewer.camera import look_at, perspective
    from viewer.shadows import MARGIN_TEXELS, LightFrame

    node = sh.which("node")
    if node is None:
        pytest.skip("no node on this machine")
    script = (ROOT / "viewer" / "web" / "vismap.js").read_text()
    maths = script[script.index("// -- small maths"):script.index("// -- loading")]
    fit = script[script.index("function fitLight("):]
    fit = fit[:fit.index("\n}\n") + 3]
    rng = np.random.default_rng(4)
    points = rng.normal(size=(50, 3))
    cases = [((0.3, 0.8, -0.5), 0.05, 2048, (4096, 2048), (2048, 0)), ((0.0, 1.0, 0.001), 0.3, 1024, (1024, 1024), (0, 0))]
    calls = [f"fitLight({list(d)}, P, {t}, {tile}, {list(atlas)}, {list(origin)}, {MARGIN_TEXELS})"
             for d, t, tile, atlas, origin in cases]
    program = (maths + fit + f"const P = {points.tolist()};\nconsole.log(JSON.stringify([{', '.join(calls)}, "
               "lookAt([1, 2, 3], [0.1, 0, -0.2], [0, 1, 0]), perspective(35, 1.5, 0.2, 9)]));\n")
    (tmp_path / "fit.js").write_text(program)
    out = json.loads(subprocess.run([node, str(tmp_path / "fit.js")], capture_output=True, text=True,
                                    check=True, timeout=60).stdout)
    for (d, t, tile, atlas, origin), got in zip(cases, out):
        want = LightFrame.fit(d, points, t, tile, atlas, origin)
        np.testing.assert_allclose(np.reshape(got["ndc"], (4, 4)), want.ndc, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(np.reshape(got["lookup"], (4, 4)), want.lookup, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(got["rect"], want.tile_rect, rtol=1e-12)
        np.testing.assert_allclose(got["penumbra"], want.penumbra_scale, rtol=1e-12)
    np.testing.assert_allclose(np.reshape(out[-2], (4, 4)), look_at((1, 2, 3), (0.1, 0, -0.2), (0, 1, 0)), atol=1e-12)
    np.testing.assert_allclose(np.reshape(out[-1], (4, 4)), perspective(35, 1.5, 0.2, 9), atol=1e-12)


@pytest.mark.slow
def test_a_file_url_says_to_serve_the_folder(golden_site):
    dom = browser.dump_dom((golden_site / "index.html").as_uri() + "?test=1", budget_ms=10000)
    assert browser.field(dom, "status") == "failed"
    assert "serve the folder" in browser.field(dom, "errors")


@pytest.mark.slow
@pytest.mark.gl
def test_the_assets_materials_draw_as_on_the_desktop(ctx, golden_site):
    """The golden scene (materials, a textured floor, vertex colours, culled and double-sided
    faces): the BASE_COLOUR programs and the per-material draws, away from edges (a 3×3
    neighbourhood on the mesh with normals within 10° of the pixel's: the two rasterisers'
    edges differ) and with anisotropic filtering off (the two implementations' 16× footprints
    differ by ~4 % on its grazing floor; off, both are trilinear)."""
    from viewer import scene as scenes
    from viewer.camera import framing_camera
    from viewer.headless import HeadlessViewer
    from viewer.view_data import ViewSettings

    cases = [(m, 0.0) for m in WEB_MODES] + [("vm", 90.0), ("vm-lights", 90.0)]
    web = frames(golden_site, cases, extra="&anisotropy=1&exposure=0")
    scene = scenes.load_scene(GOLDEN_BUNDLE, SKY, mode="vm-lights")
    viewer = HeadlessViewer(scene.data, size=SIZE, gbuffer=True, ctx=ctx)
    try:
        camera = framing_camera(scene.data.vertices)
        w, h = SIZE
        for (mode, rotation), page_frame in zip(cases, web):
            settings = scenes.shown_settings(ViewSettings(mode=mode, env_rotation=rotation, albedo=None, anisotropy=1.0))
            linear = viewer.linear(camera, settings)
            normal = viewer.target.read_gbuffer()[1].astype(np.float64)
            shown = viewer.image(camera, settings)
            on = (linear[..., 3] > 0.5) & (page_frame["linear"][..., 3] > 0.5)
            inner = away_from_edges(on, normal)
            assert inner.sum() > 1000
            error = relative_rmse(shown[inner], page_frame["display"][inner])
            print(f"golden scene, {mode} at {rotation:g} deg: relative RMSE {100 * error:.2f} % on {inner.sum()} pixels")
            assert error < 0.02, (mode, rotation)
    finally:
        viewer.release()


@pytest.mark.slow
@pytest.mark.parametrize("rotation", [0.0, 210.0])
def test_the_assets_normal_map_tilts_the_pages_normal(tmp_path, rotation):
    """The desktop's exact case (tests/viewer/test_normal_texture.py): a plane whose normalTexture
    tilts its normal by 50° shows (ρ/π)·E(n′) of the tilted normal at every pixel."""
    needs_chromium()
    from baker.environments import equirect
    from baker.environments.envmap import load_environment
    from baker.environments.irradiance import irradiance_map
    from surfaces import normal_mapped_plane_gltf
    from viewer import numpy_shading

    n = np.array([np.sin(np.radians(50.0)), 0.0, np.cos(np.radians(50.0))])
    image = np.tile(np.round((n + 1) / 2 * 255).astype(np.uint8), (4, 4, 1))
    gltf = normal_mapped_plane_gltf(tmp_path / "mapped.gltf", image)
    assert main(["bake", str(gltf), "-o", str(tmp_path / "p.vm"), "--resolution", "32", "--rays", "16",
                 "--uv", "keep", "--quiet"]) == 0
    site = export(tmp_path / "p.vm", tmp_path / "site")
    assert json.loads((site / "site.json").read_text())["normal_maps"][0]["texture"] == "normal_0"
    got = frames(site, [("no-occlusion", rotation)], size=(64, 48),
                 extra="&eye=0,2.5,0.8&target=0,0,0&background=0&exposure=0")[0]["linear"]
    on = got[..., 3] == 1
    assert on.sum() > 500
    twin = numpy_shading.mapped_normal(np.array([[0.0, 1, 0]]), np.array([[1.0, 0, 0, 1]]),
                                       np.array([[0.3, 0.6]]), image / 255.0)[0]
    E = irradiance_map(load_environment(SKY).radiance)
    lookup = lambda d: equirect.sample_bilinear(E, equirect.environment_lookup_direction(
        np.atleast_2d(d), np.radians(rotation)))[0] / np.pi
    want = lookup(twin)
    np.testing.assert_allclose(got[on, :3], np.broadcast_to(want, (on.sum(), 3)), rtol=3e-3, atol=1e-3)
    assert np.abs(want - lookup([0.0, 1, 0])).max() > 0.05 * want.max()   # the map's tilt shows


def cut_card_glb(path) -> Path:
    """A 4 × 4 ground (opaque) and standing on it a double-sided 2 × 2 card facing +Z whose
    base-colour texture is an 8 × 8 checkerboard of alpha 1 and 0 (MASK at 0.5)."""
    import trimesh
    from PIL import Image

    i = np.arange(32) // 4
    rgba = np.full((32, 32, 4), 230, np.uint8)
    rgba[..., 3] = np.where((i[:, None] + i[None, :]) % 2 == 0, 255, 0)
    card = trimesh.Trimesh([[-1, 0.1, 0], [1, 0.1, 0], [1, 2.1, 0], [-1, 2.1, 0]], [[0, 1, 2], [0, 2, 3]],
                           process=False)
    card.visual = trimesh.visual.TextureVisuals(uv=[[0, 0], [1, 0], [1, 1], [0, 1]],
                                                material=trimesh.visual.material.PBRMaterial(
                                                    name="card", baseColorTexture=Image.fromarray(rgba, "RGBA"),
                                                    alphaMode="MASK", alphaCutoff=0.5, doubleSided=True))
    ground = trimesh.Trimesh([[-2, 0, -2], [-2, 0, 2], [2, 0, 2], [2, 0, -2]], [[0, 1, 2], [0, 2, 3]], process=False)
    ground.visual = trimesh.visual.TextureVisuals(uv=[[0, 0], [0, 1], [1, 1], [1, 0]],
                                                  material=trimesh.visual.material.PBRMaterial(
                                                      name="ground", baseColorFactor=[150, 150, 150, 255]))
    path.write_bytes(trimesh.Scene([ground, card]).export(file_type="glb"))
    return path


@pytest.mark.slow
@pytest.mark.gl
def test_the_page_cuts_out_as_the_desktop(ctx, tmp_path, frame_artifacts):
    """A cut-out card over a ground: the page compiles the CUTOUTS variants (mesh and shadow)
    and draws the desktop's picture, holes and their shadows included, in vm (BASE_COLOUR), ao
    (grey: CUTOUTS alone) and vm-lights: the same mesh pixels (the holes' included: under 1 %
    differ) and within 2 % relative RMSE away from the edges, the holes' among them (a 3×3
    neighbourhood on the mesh with the desktop's normals within 10°: the two rasterisers'
    edges and mip levels differ), at the window's exposure, anisotropic filtering off."""
    needs_chromium()
    from viewer import scene as scenes
    from viewer.camera import framing_camera
    from viewer.headless import HeadlessViewer, auto_exposure
    from viewer.view_data import ViewSettings

    bundle = tmp_path / "card.vm"
    assert main(["bake", str(cut_card_glb(tmp_path / "card.glb")), "-o", str(bundle), "--resolution", "64",
                 "--rays", "16", "--quiet"]) == 0
    site = export(bundle, tmp_path / "site")
    manifest = json.loads((site / "site.json").read_text())
    assert manifest["cutouts"] and {m["name"]: m.get("alpha_cutoff") for m in manifest["materials"]} == \
        {"ground": None, "card": 0.5}
    programs = json.loads((site / "shaders.json").read_text())
    assert all(("#define CUTOUTS" in programs[k]["fragment"]) == (k != "shadow")
               for k in programs if k.startswith(("mesh:", "shadow")))
    assert "shadow:cutouts" in programs
    cases = [("vm", 0.0), ("ao", 0.0), ("vm-lights", 0.0), ("vm-lights", 120.0)]
    scene = scenes.load_scene(bundle, SKY, mode="vm-lights")
    viewer = HeadlessViewer(scene.data, size=SIZE, gbuffer=True, ctx=ctx)
    try:
        camera = framing_camera(scene.data.vertices)
        ev = round(auto_exposure(viewer, camera, ViewSettings(albedo=None)), 3)
        web = frames(site, cases, extra=f"&exposure={ev}&anisotropy=1")
        w, h = SIZE
        for (mode, rotation), page_frame in zip(cases, web):
            settings = scenes.shown_settings(ViewSettings(mode=mode, env_rotation=rotation, albedo=None,
                                                          exposure=ev, anisotropy=1.0))
            linear = viewer.linear(camera, settings)
            normal = viewer.target.read_gbuffer()[1].astype(np.float64)
            shown = viewer.image(camera, settings)
            on_d, on_w = linear[..., 3] > 0.5, page_frame["linear"][..., 3] > 0.5
            on = on_d & on_w
            assert on.sum() > 2000 and (on_w ^ on_d).sum() < 0.01 * on.sum(), (mode, rotation)
            inner = away_from_edges(on, normal)
            card = inner & (np.abs(normal[..., 2]) > 0.99)
            assert inner.sum() > 1000 and card.sum() > 200, (mode, rotation)
            error = relative_rmse(shown[inner], page_frame["display"][inner])
            print(f"cut-out card, {mode} at {rotation:g} deg: relative RMSE {100 * error:.2f} % on {inner.sum()} pixels")
            with frame_artifacts(f"web-cutout-{mode}-{rotation:g}", shown / 255, page_frame["display"] / 255,
                                 encoded=True):
                assert error < 0.02, (mode, rotation)
        # control: the page without the CUTOUTS define draws the card whole, told apart at once
        whole = tmp_path / "whole"
        shutil.copytree(site, whole)
        text = (whole / "shaders.json").read_text().replace("#define CUTOUTS\\n", "")
        assert "#define CUTOUTS" not in text
        (whole / "shaders.json").write_text(text)
        solid = frames(whole, cases[:1], extra=f"&exposure={ev}&anisotropy=1")[0]["linear"][..., 3] > 0.5
        cut = web[0]["linear"][..., 3] > 0.5
        assert (solid & ~cut).sum() > 0.1 * cut.sum()
    finally:
        viewer.release()
