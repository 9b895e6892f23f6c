"""Bombs the estimate must see and inputs that crashed: one line on stderr and exit 2 (or a
valid result), bounded in time and memory, with warnings as errors.

Each test builds its hostile input itself: a GLB whose nodes instance one mesh 10 k times, a PNG
declaring 20,000 × 10,000 from a small zlib stream of zeros, an honest 16,384 × 8,192 EXR, a
glTF texture declaring 14,000², environments of 100×50, 66×33 and 2×1, and damaged bundles and
checkpoints.
"""

from __future__ import annotations

import json
import struct
import subprocess
import sys
import time
import warnings
import zlib

import numpy as np
import pytest

from baker.pipeline.costs import declared_triangles
from hostile import assert_one_line, atlas_bake, cache, counting_child, run_cli  # noqa: F401 (cache: a fixture)


def run_child(argv, timeout=120):
    """`vismap ARGV` in a fresh process: (exit status, stderr lines, peak resident kB since exec)."""
    code = ("import pathlib, re, sys, warnings; warnings.simplefilter('error'); "
            "from viewer.cli import main; rc = main(sys.argv[1:]); print(re.search(r'VmHWM:\\s*(\\d+)', "
            "pathlib.Path('/proc/self/status').read_text())[1], file=sys.stderr); sys.exit(rc)")
    run = subprocess.run([sys.executable, "-c", code, *map(str, argv)], capture_output=True,
                         text=True, timeout=timeout)
    lines = run.stderr.strip().splitlines()
    return run.returncode, lines[:-1], int(lines[-1]) if lines and lines[-1].isdigit() else None


# --- the estimate sees instancing ---------------------------------------------------------------

def grid_glb(path, n, instances, offset=3.0, image: bytes | None = None):
    """A GLB of one n×n grid mesh (2n² triangles) instanced by `instances` nodes in a row;
    `image` (PNG bytes): with UVs and a material whose base colour is that texture."""
    k = n + 1
    u, v = np.meshgrid(np.arange(k, dtype=np.float32) / n, np.arange(k, dtype=np.float32) / n)
    pos = np.stack([u.ravel(), np.zeros(k * k, np.float32), v.ravel()], axis=1).astype(np.float32)
    i = (np.arange(n)[:, None] * k + np.arange(n)[None, :]).ravel().astype(np.uint32)
    tri = np.concatenate([np.stack([i, i + k, i + 1], 1), np.stack([i + 1, i + k, i + k + 1], 1)])
    idx = tri.astype(np.uint32).ravel()
    blob = pos.tobytes() + idx.tobytes()
    doc = {
        "asset": {"version": "2.0"},
        "buffers": [{"byteLength": len(blob)}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": pos.nbytes},
                        {"buffer": 0, "byteOffset": pos.nbytes, "byteLength": idx.nbytes}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": len(pos), "type": "VEC3",
                       "min": pos.min(0).tolist(), "max": pos.max(0).tolist()},
                      {"bufferView": 1, "componentType": 5125, "count": len(idx), "type": "SCALAR"}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
        "nodes": [{"mesh": 0, "translation": [offset * j, 0.0, 0.0]} for j in range(instances)],
        "scenes": [{"nodes": list(range(instances))}],
        "scene": 0,
    }
    if image is not None:
        uv = np.stack([u.ravel(), v.ravel()], axis=1).astype(np.float32)
        start = len(blob)
        blob += uv.tobytes() + image
        doc["buffers"][0]["byteLength"] = len(blob)
        doc["bufferViews"] += [{"buffer": 0, "byteOffset": start, "byteLength": uv.nbytes},
                               {"buffer": 0, "byteOffset": start + uv.nbytes, "byteLength": len(image)}]
        doc["accessors"].append({"bufferView": 2, "componentType": 5126, "count": len(uv), "type": "VEC2"})
        doc["meshes"][0]["primitives"][0]["attributes"]["TEXCOORD_0"] = 2
        doc["meshes"][0]["primitives"][0]["material"] = 0
        doc["images"] = [{"bufferView": 3, "mimeType": "image/png"}]
        doc["textures"] = [{"source": 0}]
        doc["materials"] = [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]
    text = json.dumps(doc).encode()
    text += b" " * (-len(text) % 4)
    blob += b"\0" * (-len(blob) % 4)
    body = struct.pack("<I4s", len(text), b"JSON") + text + struct.pack("<I4s", len(blob), b"BIN\0") + blob
    path.write_bytes(struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body)
    return 2 * n * n * instances


def test_declared_triangles_are_what_the_loader_expands_to(tmp_path):
    from baker.meshes.load import load_mesh

    for n, instances in ((4, 1), (3, 5), (6, 2)):
        path = tmp_path / f"g{n}_{instances}.glb"
        want = grid_glb(path, n, instances)
        assert declared_triangles(path) == want == len(load_mesh(path).faces)


def test_a_glb_of_10k_instances_is_refused_up_front(tmp_path):
    """10 k nodes instancing an 80 k-triangle mesh: 800 M triangles, refused before loading
    (seconds, and no more memory than the file and the imports)."""
    path = tmp_path / "bomb.glb"
    assert grid_glb(path, 200, 10_000) == 800_000_000
    assert path.stat().st_size < 3_000_000
    start = time.perf_counter()
    code, err, peak_kb = run_child(["bake", path, "-o", tmp_path / "bomb.vm", "--quiet"])
    seconds = time.perf_counter() - start
    assert code == 2, err
    assert "Traceback" not in "\n".join(err) and "800,000,000 triangles" in err[-1], err
    assert seconds < 30 and peak_kb < 500_000, (seconds, peak_kb)
    assert not (tmp_path / "bomb.vm").exists()


# --- vm-lights on environments whose height is below 64 and not 32 ----------------------------

@pytest.mark.parametrize("width", [100, 66, 2])
def test_vm_lights_takes_small_environments(plane_bake, tmp_path, capsys, width):
    from baker.common.images import read_image, write_exr

    env = tmp_path / f"e{width}.exr"
    write_exr(env, np.random.default_rng(width).gamma(1.0, 1.0, (width // 2, width, 3)).astype(np.float32))
    out = tmp_path / "s.exr"
    code, err = run_cli(["shade", plane_bake["bundle"], env, "--model", "vm-lights", "--no-store",
                         "-o", out], capsys)
    assert code == 0, err
    assert np.isfinite(read_image(out)[0]).all()
    shot = tmp_path / "v.exr"
    code, err = run_cli(["view", plane_bake["bundle"], "--env", env, "--mode", "vm-lights",
                         "--size", "64x48", "--screenshot", shot], capsys)
    assert code == 0, err
    frame = read_image(shot)[0]
    assert np.isfinite(frame).all() and frame[..., :3].max() > 0


# --- declared image sizes -------------------------------------------------------------------------

def zeros_zlib(length: int) -> bytes:
    """A zlib stream of `length` zero bytes, built in milliseconds: one MB compressed after a
    full flush (which resets the history, so every such MB compresses to the same bytes)
    repeated, and the Adler-32 of L zeros, (L mod 65521) << 16 | 1."""
    block = bytes(1 << 20)
    z = zlib.compressobj(9)
    head = z.compress(block) + z.flush(zlib.Z_FULL_FLUSH)
    mid = z.compress(block) + z.flush(zlib.Z_FULL_FLUSH)
    n, rest = divmod(length, 1 << 20)
    tail = z.compress(bytes(rest)) + z.flush()
    return head + mid * (n - 1) + tail[:-4] + struct.pack(">I", ((length % 65521) << 16) | 1)


def png_declaring(width: int, height: int, channels: int = 3) -> bytes:
    """A valid 8-bit PNG of width × height black pixels: its IDAT is the zlib stream of every
    row's zero filter byte and zero pixels (a 20,000 × 10,000 RGB one is ~0.6 MB)."""
    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    colour = {1: 0, 3: 2, 4: 6}[channels]
    ihdr = struct.pack(">IIBBBBB", width, height, 8, colour, 0, 0, 0)
    return (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) +
            chunk(b"IDAT", zeros_zlib(height * (1 + channels * width))) + chunk(b"IEND", b""))


def black_exr(path, width: int, height: int, tmp):
    """An honest ZIP EXR of width × height black half RGB in a fraction of a second: OIIO writes
    one chunk (16 rows of zeros), whose header gets the full windows and whose chunk is
    repeated under a new offset table."""
    import OpenImageIO as oiio

    small = tmp / "chunk.exr"
    spec = oiio.ImageSpec(width, 16, 3, "half")
    spec.attribute("compression", "zip")
    out = oiio.ImageOutput.create(str(small))
    out.open(str(small), spec)
    out.write_image(np.zeros((16, width, 3), np.float16))
    out.close()
    data = small.read_bytes()
    pos, header = 8, bytearray(data[:8])
    while data[pos] != 0:                       # attributes: name\0 type\0 size value
        name_end = data.index(b"\0", pos)
        type_end = data.index(b"\0", name_end + 1)
        size = struct.unpack("<i", data[type_end + 1:type_end + 5])[0]
        value = data[type_end + 5:type_end + 5 + size]
        if data[pos:name_end] in (b"dataWindow", b"displayWindow"):
            value = struct.pack("<4i", 0, 0, width - 1, height - 1)
        header += data[pos:type_end + 5] + value
        pos = type_end + 5 + size
    header += b"\0"
    first = struct.unpack("<Q", data[pos + 1:pos + 9])[0]
    body = data[first + 8:first + 8 + struct.unpack("<i", data[first + 4:first + 8])[0]]
    count = height // 16
    table_end = len(header) + 8 * count
    offsets = struct.pack(f"<{count}Q", *(table_end + i * (8 + len(body)) for i in range(count)))
    path.write_bytes(bytes(header) + offsets + b"".join(
        struct.pack("<ii", 16 * i, len(body)) + body for i in range(count)))


def test_the_bomb_builders_are_honest(tmp_path):
    """A small PNG and EXR of each builder decode to black at their declared size."""
    from baker.common.images import read_image

    for length in (1 << 20, 3_500_001):
        assert zlib.decompress(zeros_zlib(length)) == bytes(length)
    (tmp_path / "s.png").write_bytes(png_declaring(300, 200))
    black_exr(tmp_path / "s.exr", 64, 32, tmp_path)
    for name, shape in (("s.png", (200, 300)), ("s.exr", (32, 64))):
        pixels, _ = read_image(tmp_path / name)
        assert pixels.shape[:2] == shape and not pixels.any()


def rle_hdr(path, width: int, height: int) -> None:
    """An honest Radiance HDR of black pixels, each scanline run-length encoded (new RLE: per
    component, runs of at most 127 zeros), so 16,384 × 8,192 is 8.5 MB."""
    runs, left = [], width
    while left:
        runs.append(bytes([128 + min(127, left), 0]))
        left -= min(127, left)
    row = bytes([2, 2, width >> 8, width & 255]) + b"".join(runs) * 4
    path.write_bytes(b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y %d +X %d\n" % (height, width)
                     + row * height)


@pytest.fixture(scope="module")
def env_bombs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("env-bombs")
    (tmp / "declared.png").write_bytes(png_declaring(20_000, 10_000))
    black_exr(tmp / "honest.exr", 16_384, 8_192, tmp)
    rle_hdr(tmp / "honest.hdr", 16_384, 8_192)
    assert (tmp / "declared.png").stat().st_size < 1_000_000
    return tmp


def test_a_png_declaring_20000_by_10000_is_refused_from_its_header(env_bombs, tmp_path):
    start = time.perf_counter()
    code, err, peak_kb = run_child(["filter-env", env_bombs / "declared.png", "-o", tmp_path / "f.exr"])
    assert time.perf_counter() - start < 30
    assert_one_line(code, err, "20,000×10,000 pixels would need about 23.0 GB of memory, more "
                               "than the bound of 33,554,432 pixels")
    assert peak_kb < 400_000, peak_kb
    assert not (tmp_path / "f.exr").exists()


def test_an_honest_16k_exr_is_refused_in_every_verb(env_bombs, plane_bake, tmp_path, capsys):
    for argv in (["filter-env", env_bombs / "honest.exr", "-o", tmp_path / "f.exr"],
                 ["shade", plane_bake["bundle"], env_bombs / "honest.exr", "--no-store", "-o",
                  tmp_path / "s.exr"],
                 ["view", plane_bake["bundle"], "--env", env_bombs / "honest.exr", "--screenshot",
                  tmp_path / "v.png"],
                 ["view", plane_bake["bundle"], "--env", env_bombs / "declared.png", "--screenshot",
                  tmp_path / "v.png"],
                 ["filter-env", env_bombs / "honest.hdr", "-o", tmp_path / "f.exr"]):
        code, err = run_cli(argv, capsys)
        assert_one_line(code, err, "would need about")
        assert "16,384×8,192 pixels would need about 15.4 GB" in err[0] or "20,000×10,000" in err[0]
    assert not any(tmp_path.iterdir())


def test_the_environment_bound_is_the_declared_pixel_count(tmp_path, monkeypatch):
    from baker.common.errors import UserError
    from baker.common.images import write_exr
    from baker.environments import envmap

    monkeypatch.setattr(envmap, "MAX_PIXELS", 64 * 32)
    write_exr(tmp_path / "at.exr", np.ones((32, 64, 3), np.float32))
    write_exr(tmp_path / "over.exr", np.ones((33, 66, 3), np.float32))
    rle_hdr(tmp_path / "at.hdr", 64, 32)
    assert envmap.load_environment(tmp_path / "at.exr").radiance.shape == (32, 64, 3)
    assert not envmap.load_environment(tmp_path / "at.hdr").radiance.any()   # the RLE is honest
    with pytest.raises(UserError, match="66×33 pixels would need about"):
        envmap.load_environment(tmp_path / "over.exr")


def test_a_texture_declaring_14000_squared_is_refused_without_decoding():
    from baker.common.errors import UserError
    from baker.gltf.texture_image import decode_texture

    for side in (10_000, 14_000):
        data = png_declaring(side, side, 4)
        assert len(data) < 1_000_000
        start = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("error")          # PIL's DecompressionBombWarning included
            with pytest.raises(UserError, match=f"declares {side:,}×{side:,} pixels"):
                decode_texture(data, "mesh.glb: image 0")
        assert time.perf_counter() - start < 2.0


def test_view_of_a_bundle_whose_texture_declares_14000_squared_is_one_line(tmp_path, capsys):
    """Baked (the bake copies the image, never decodes it), then viewed: one line, in seconds."""
    asset = tmp_path / "textured.glb"
    grid_glb(asset, 4, 1, image=png_declaring(14_000, 14_000, 4))
    bundle = tmp_path / "t.vm"
    code, err = run_cli(["bake", asset, "-o", bundle, "--resolution", "16", "--rays", "4",
                         "--quiet"], capsys)
    assert code == 0, err
    start = time.perf_counter()
    code, err = run_cli(["view", bundle, "--screenshot", tmp_path / "v.png"], capsys)
    assert_one_line(code, err, "declares 14,000×14,000 pixels (784 MB to decode), more than "
                               "the viewer decodes")
    assert time.perf_counter() - start < 20


def test_a_wide_texture_is_box_averaged_to_the_viewers_bound_in_linear_light():
    import io

    from PIL import Image

    from baker.common.display import srgb_to_linear
    from baker.gltf.texture_image import MAX_SIDE, decode_texture

    rgba = np.random.default_rng(3).integers(0, 256, (9, 2 * MAX_SIDE + 3, 4), dtype=np.uint8)
    buf = io.BytesIO()
    Image.fromarray(rgba, "RGBA").save(buf, "PNG")
    got = decode_texture(buf.getvalue(), "t")
    linear = rgba.astype(np.float32) / 255.0
    linear[..., :3] = srgb_to_linear(linear[..., :3])
    want = linear[:8, :2 * MAX_SIDE].reshape(2, 4, MAX_SIDE // 2, 4, 4).mean(axis=(1, 3))
    assert got.shape == (2, MAX_SIDE // 2, 4)
    np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-7)
    small = rgba[:, :40]                             # within the bound: as before, bit for bit
    buf = io.BytesIO()
    Image.fromarray(small, "RGBA").save(buf, "PNG")
    linear = small.astype(np.float32) / 255.0
    linear[..., :3] = srgb_to_linear(linear[..., :3])
    assert np.array_equal(decode_texture(buf.getvalue(), "t"), linear)


def test_a_big_jpeg_is_decoded_at_a_fraction_of_its_size(monkeypatch):
    import io

    from PIL import Image

    import baker.gltf.texture_image as T

    monkeypatch.setattr(T, "MAX_DECODE_PIXELS", 100 * 100)
    monkeypatch.setattr(T, "MAX_SIDE", 16)
    buf = io.BytesIO()
    Image.new("RGB", (300, 300), (200, 100, 50)).save(buf, "JPEG")
    got = T.decode_texture(buf.getvalue(), "t")            # drafted to 75², then 8× to 9²
    assert got.shape == (9, 9, 4)
    buf = io.BytesIO()
    Image.new("RGB", (300, 300), (200, 100, 50)).save(buf, "PNG")
    with pytest.raises(Exception, match="declares 300×300 pixels"):
        T.decode_texture(buf.getvalue(), "t")


# --- atlas-cache entries validated against the mesh they claim to serve --------------------------


@pytest.mark.parametrize("how", ["warped", "vertex map", "another mesh"])
def test_an_entry_that_fills_its_atlas_but_not_for_this_mesh_is_a_miss(cache, tmp_path, monkeypatch, how):
    """Entries that pass every check of shape, range and layout (`valid`) but are no atlas of
    the mesh: UVs warped (u⁴: fills the atlas, no overlap, areas out of proportion), a vertex
    map that gives other corners, and another mesh's atlas of the same counts (the same layout
    of triangles given to other faces)."""
    from baker.uvs import atlas_cache

    texels = atlas_bake(tmp_path / "clean.vm")
    (entry,) = cache.glob("*.npz")
    with np.load(entry) as d:
        fields = {k: np.array(d[k]) for k in d.files}
    faces = len(fields["indices"])
    vertices = int(fields["vmapping"].max()) + 1
    if how == "warped":                              # u ↦ u⁴ between the layout's own ends
        u = fields["uv"][:, 0]
        lo, hi = u.min(), u.max()
        fields["uv"][:, 0] = lo + (hi - lo) * ((u - lo) / (hi - lo)) ** 4
    elif how == "vertex map":                        # two mesh vertices swapped throughout
        vm = fields["vmapping"]
        a, b = vm[0], vm[vm != vm[0]][0]
        fields["vmapping"] = np.where(vm == a, b, np.where(vm == b, a, vm))
    else:                                            # the faces' corners shuffled among them
        fields["indices"] = fields["indices"][np.random.default_rng(1).permutation(faces)]
    np.savez(entry, **fields)
    assert atlas_cache.valid({k: fields[k] for k in ("vmapping", "indices", "uv", "size")},
                             vertices, faces), "the poison must pass the shape checks"
    calls = counting_child(monkeypatch)
    assert atlas_bake(tmp_path / "b.vm") == texels
    assert calls, "the poisoned entry was used"


def test_a_cap_of_5000_digits_is_said_before_xatlas_runs(cache, tmp_path, monkeypatch, capsys):
    from baker.uvs import atlas as atlas_mod
    from baker.uvs import atlas_cache

    monkeypatch.setattr(atlas_cache, "_warned", set())
    monkeypatch.setenv(atlas_cache.MAX_ENV, "9" * 5000)
    order = []
    original = atlas_mod.run_child
    monkeypatch.setattr(atlas_mod, "run_child", lambda *a, **k: order.append("xatlas") or original(*a, **k))
    monkeypatch.setattr(atlas_cache, "warn", lambda line, report=None: order.append(line))
    assert atlas_bake(tmp_path / "b.vm") > 0
    assert len(order) == 2 and order[1] == "xatlas", order
    assert "is not a size in bytes" in order[0] and "(5,000 characters)" in order[0] and len(order[0]) < 200
    assert len(list(cache.glob("*.npz"))) == 1       # cached under the default cap


# --- tracebacks and wrong results -------------------------------------------------------------------

def test_view_up_zero_and_an_eye_straight_above(plane_bake, tmp_path, capsys):
    shot = tmp_path / "v.png"
    code, err = run_cli(["view", plane_bake["bundle"], "--up", "0,0,0", "--screenshot", shot], capsys)
    assert_one_line(code, err, "--up is the zero vector")
    code, err = run_cli(["view", plane_bake["bundle"], "--eye", "0,5,0", "--target", "0,0,0",
                         "--screenshot", shot], capsys)
    assert_one_line(code, err, "--eye is straight above or below --target, along the default up")
    assert "give --up" in err[0] and "--up is parallel" not in err[0]
    code, err = run_cli(["view", plane_bake["bundle"], "--eye", "0,5,0", "--target", "0,0,0",
                         "--up", "0,-2,0", "--screenshot", shot], capsys)
    assert_one_line(code, err, "--up is parallel to the viewing direction")
    assert not shot.exists()


@pytest.fixture
def shaded_copy(plane_bake, tmp_path, capsys):
    import shutil

    bundle = tmp_path / "s.vm"
    shutil.copytree(plane_bake["bundle"], bundle)
    assert run_cli(["shade", bundle, plane_bake["env"], "--model", "vm", "--quiet"], capsys)[0] == 0
    return bundle


def test_a_one_channel_stored_map_is_one_line(shaded_copy, plane_bake, tmp_path, capsys):
    from baker.common.images import write_exr

    (stored,) = (shaded_copy / "shaded").glob("*.exr")
    write_exr(stored, np.ones((16, 16, 1), np.float32), ("Y",))
    code, err = run_cli(["view", shaded_copy, "--env", plane_bake["env"], "--mode", "shaded",
                         "--screenshot", tmp_path / "v.png"], capsys)
    assert_one_line(code, err, "with 1 channel(s), not the bundle's 16² RGB")


@pytest.mark.parametrize("albedo", [1e-300, 5e-324, 2.0, -0.5])
def test_a_stored_albedo_out_of_range_is_one_line(shaded_copy, plane_bake, tmp_path, capsys, albedo):
    index = shaded_copy / "shaded" / "index.json"
    doc = json.loads(index.read_text())
    doc["entries"][0]["albedo"] = albedo
    index.write_text(json.dumps(doc))
    for extra in ([], ["--albedo", "0.5"]):
        code, err = run_cli(["view", shaded_copy, "--env", plane_bake["env"], "--mode", "shaded",
                             "--screenshot", tmp_path / "v.png", *extra], capsys)
        assert_one_line(code, err, f"the albedo {albedo:g} recorded for")


def strict_json(text):
    """json.loads that refuses NaN and Infinity (which are not JSON)."""
    def no_constant(name):
        raise ValueError(f"{name} in the JSON output")
    return json.loads(text, parse_constant=no_constant)


@pytest.mark.parametrize("kind", ["black", "denormal", "NaN but one pixel"])
def test_dark_environments_give_json_without_nan_or_warnings(plane_bake, tmp_path, capsys, kind):
    from baker.common.images import write_exr

    env = np.zeros((16, 32, 3), np.float32)
    if kind == "denormal":
        env[:] = 1e-40
    elif kind != "black":
        env[:] = np.nan
        env[3, 5] = 1.0
    path = tmp_path / "env.exr"
    write_exr(path, env)
    printed = []
    code, _ = run_cli(["filter-env", path, "-o", tmp_path / "f.exr", "--json"], capsys, printed)
    assert code == 0
    assert strict_json(printed[-1])["sh9"]
    code, err = run_cli(["shade", plane_bake["bundle"], path, "--compare", "--samples", "4",
                         "--no-store", "--json"], capsys, printed)
    assert code == 0, err
    out = strict_json(printed[-1])
    rows = out["comparison"]["rows"]
    assert rows and all(set(r) >= {"rel_rmse", "bias"} for r in rows)
    if kind == "black":             # 0 / 0: undefined, said as null
        assert all(r["rel_rmse"] is None for r in rows)


def test_an_all_nan_environment_is_one_line(plane_bake, tmp_path, capsys):
    from baker.common.images import write_exr

    path = tmp_path / "env.exr"
    write_exr(path, np.full((16, 32, 3), np.nan, np.float32))
    for argv in (["filter-env", path, "-o", tmp_path / "f.exr", "--json"],
                 ["shade", plane_bake["bundle"], path, "--no-store", "--json"]):
        code, err = run_cli(argv, capsys)
        assert_one_line(code, err, "every pixel is NaN or infinite")


def test_bent_normals_of_1e30_are_one_line_without_overflow(plane_bake, tmp_path, capsys):
    import shutil

    from baker.common.images import read_image, write_exr

    bundle = tmp_path / "b.vm"
    shutil.copytree(plane_bake["bundle"], bundle)
    pixels, attrs = read_image(bundle / "visibility.exr")
    names = attrs["channelnames"]
    pixels[..., names.index("bent_x")] = 1e30
    write_exr(bundle / "visibility.exr", pixels, names,
              {k: v for k, v in attrs.items() if k.startswith("vismap:")})
    for argv in (["view", bundle, "--screenshot", tmp_path / "v.png"],
                 ["shade", bundle, plane_bake["env"], "--no-store", "-o", tmp_path / "s.exr"]):
        code, err = run_cli(argv, capsys)
        assert_one_line(code, err, "bent normals are not unit vectors")
