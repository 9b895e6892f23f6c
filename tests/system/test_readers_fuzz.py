"""Property-based tests of every reader of outside bytes: meshes
(OBJ/PLY/STL/OFF/glTF/GLB), a glTF's buffer and image uris, environments (EXR/HDR/PNG), a
bundle's bake.json and its shaded/index.json.  Each generated input either gives a valid result or a UserError (one line,
exit 2 in the CLI) — never another exception — within a time bound (hypothesis deadline) and
a memory bound (tracemalloc's peak, which numpy's allocations report to)."""

from __future__ import annotations

import json
import math
import shutil
import struct
import tempfile
from pathlib import Path

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import given, strategies as st  # noqa: E402

from baker.bundle import shaded as shaded_store  # noqa: E402
from baker.bundle.read import read_bundle  # noqa: E402
from baker.environments.envmap import load_environment, MAX_RADIANCE  # noqa: E402
from baker.common.errors import UserError  # noqa: E402
from baker.common.images import write_exr, write_png  # noqa: E402
from baker.meshes.load import load_mesh  # noqa: E402
from viewer.cli import main  # noqa: E402
from fuzzing import FUZZ, bounded  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore::RuntimeWarning")   # trimesh on NaN input
def scratch(name: str, data: bytes) -> Path:
    folder = Path(tempfile.mkdtemp(prefix="vismap-fuzz-"))
    path = folder / name
    path.write_bytes(data)
    return path


# --- meshes ----------------------------------------------------------------------------------

NUMBERS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.integers(-5, 5).map(float),
    st.sampled_from([0.0, 1.0, -1.0, 1e30, 3.5e38, 1e-45, float("nan"), float("inf")]))
INDICES = st.integers(-4, 12)


def _num(x: float) -> str:
    return repr(x) if math.isfinite(x) else {True: "inf", False: "-inf"}.get(x > 0, "nan") if x == x else "nan"


@st.composite
def obj_text(draw) -> bytes:
    lines = []
    for _ in range(draw(st.integers(0, 14))):
        kind = draw(st.sampled_from(["v", "vt", "vn", "f", "f2", "junk", "o", "mtllib"]))
        if kind == "v":
            lines.append("v " + " ".join(_num(draw(NUMBERS)) for _ in range(draw(st.integers(0, 4)))))
        elif kind == "vt":
            lines.append("vt " + " ".join(_num(draw(NUMBERS)) for _ in range(2)))
        elif kind == "vn":
            lines.append("vn " + " ".join(_num(draw(NUMBERS)) for _ in range(3)))
        elif kind == "f":
            lines.append("f " + " ".join(str(draw(INDICES)) for _ in range(draw(st.integers(1, 5)))))
        elif kind == "f2":
            lines.append("f " + " ".join(f"{draw(INDICES)}/{draw(INDICES)}/{draw(INDICES)}" for _ in range(3)))
        elif kind == "mtllib":
            lines.append("mtllib " + draw(st.sampled_from(["../../etc/passwd", "x.mtl", "/dev/zero"])))
        elif kind == "o":
            lines.append("o " + draw(st.text(max_size=8)))
        else:
            lines.append(draw(st.text(max_size=20)))
    return "\n".join(lines).encode("utf-8", "surrogatepass")


def _valid_tetra(ext: str) -> bytes:
    import trimesh
    tm = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]],
                         [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]], process=False)
    data = tm.export(file_type=ext)
    return data if isinstance(data, bytes) else data.encode()


@st.composite
def mutated(draw, base: bytes) -> bytes:
    data = bytearray(base)
    for _ in range(draw(st.integers(1, 6))):
        op = draw(st.sampled_from(["flip", "truncate", "insert", "delete"]))
        if not data:
            break
        i = draw(st.integers(0, len(data) - 1))
        if op == "flip":
            data[i] = draw(st.integers(0, 255))
        elif op == "truncate":
            del data[i:]
        elif op == "insert":
            data[i:i] = draw(st.binary(max_size=16))
        else:
            del data[i:i + draw(st.integers(1, 16))]
    return bytes(data)


@st.composite
def ply_bytes(draw) -> bytes:
    binary = draw(st.booleans())
    nv, nf = draw(st.integers(0, 6)), draw(st.integers(0, 6))
    fmt = "binary_little_endian" if binary else "ascii"
    head = (f"ply\nformat {fmt} 1.0\nelement vertex {draw(st.sampled_from([nv, nv + 3, 10**9]))}\n"
            "property float x\nproperty float y\nproperty float z\n"
            f"element face {nf}\nproperty list uchar int vertex_indices\nend_header\n").encode()
    body = b""
    for _ in range(nv):
        xyz = [draw(NUMBERS) for _ in range(3)]
        body += struct.pack("<3f", *[np.float32(x) if abs(x) < 3.4e38 or x != x else np.float32(np.inf)
                                     for x in xyz]) if binary else (" ".join(map(_num, xyz)) + "\n").encode()
    for _ in range(nf):
        idx = [draw(INDICES) for _ in range(3)]
        body += struct.pack("<B3i", 3, *idx) if binary else ("3 " + " ".join(map(str, idx)) + "\n").encode()
    return head + body[:draw(st.integers(0, len(body)))]


@st.composite
def stl_bytes(draw) -> bytes:
    n = draw(st.integers(0, 5))
    claimed = draw(st.sampled_from([n, n + 1, 0, 2**31]))
    body = b"".join(struct.pack("<12fH", *[np.float32(draw(st.floats(width=32))) for _ in range(12)], 0)
                    for _ in range(n))
    return b"\0" * 80 + struct.pack("<I", claimed) + body


@st.composite
def off_bytes(draw) -> bytes:
    nv, nf = draw(st.integers(0, 6)), draw(st.integers(0, 6))
    lines = ["OFF", f"{draw(st.sampled_from([nv, nv + 2, -1]))} {nf} 0"]
    lines += [" ".join(_num(draw(NUMBERS)) for _ in range(3)) for _ in range(nv)]
    lines += [" ".join(str(draw(INDICES)) for _ in range(draw(st.integers(1, 5)))) for _ in range(nf)]
    return "\n".join(lines).encode()


JSON = st.recursive(st.none() | st.booleans() | st.integers(-3, 2**40) | st.floats(allow_nan=False)
                    | st.text(max_size=6),
                    lambda c: st.lists(c, max_size=4) | st.dictionaries(st.text(max_size=8), c, max_size=4),
                    max_leaves=12)


@st.composite
def gltf_bytes(draw) -> bytes:
    """A glTF document with a base64 buffer of random bytes, its fields sometimes replaced."""
    import base64
    raw = draw(st.binary(min_size=0, max_size=96))
    doc = {
        "asset": {"version": "2.0"},
        "buffers": [{"byteLength": draw(st.sampled_from([len(raw), len(raw) + 40, 2**40])),
                     "uri": "data:application/octet-stream;base64," + base64.b64encode(raw).decode()}],
        "bufferViews": [{"buffer": 0, "byteOffset": draw(st.integers(0, 64)), "byteLength": draw(st.integers(0, 96))}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": draw(st.integers(0, 8)), "type": "VEC3"},
                      {"bufferView": 0, "componentType": draw(st.sampled_from([5123, 5125, 5126, 1])),
                       "count": draw(st.integers(0, 9)), "type": "SCALAR"}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1,
                                    "mode": draw(st.sampled_from([4, 4, 0, 7]))}]}],
        "nodes": [{"mesh": 0, **draw(st.sampled_from([{}, {"scale": [1e39, 1, 1]},
                                                       {"matrix": [0.0] * 16}]))}],
        "scenes": [{"nodes": [0]}], "scene": 0,
    }
    for _ in range(draw(st.integers(0, 2))):
        key = draw(st.sampled_from(sorted(doc)))
        doc[key] = draw(JSON)
    return json.dumps(doc).encode()


def _glb(doc_bytes: bytes) -> bytes:
    pad = doc_bytes + b" " * (-len(doc_bytes) % 4)
    return struct.pack("<4sII", b"glTF", 2, 12 + 8 + len(pad)) + struct.pack("<I4s", len(pad), b"JSON") + pad


@st.composite
def hostile_numbers(draw, ext: str) -> bytes:
    """A well-formed file (trimesh's own writer) of a small mesh with hostile coordinates:
    huge, tiny, repeated, NaN or infinite, faces repeating vertices."""
    import trimesh
    n = draw(st.integers(3, 8))
    v = np.array([[draw(st.floats(-10, 10)) for _ in range(3)] for _ in range(n)])
    for _ in range(draw(st.sampled_from([0, 0, 1, 2]))):          # half the meshes stay benign
        v[draw(st.integers(0, n - 1)), draw(st.integers(0, 2))] = draw(NUMBERS)
    f = np.array([[draw(st.integers(0, n - 1)) for _ in range(3)] for _ in range(draw(st.integers(1, 6)))])
    try:
        tm = trimesh.Trimesh(v, f, process=False)
        data = tm.export(file_type=ext, embed_buffers=True) if ext == "gltf" else tm.export(file_type=ext)
    except Exception:        # trimesh's writer refuses some of these: nothing to read then
        return b""
    if isinstance(data, dict):
        data = data["model.gltf"]
    return data if isinstance(data, bytes) else data.encode()


MESH_CASES = {
    ".obj": st.one_of(obj_text(), mutated(_valid_tetra("obj")), hostile_numbers("obj"), st.binary(max_size=64)),
    ".ply": st.one_of(ply_bytes(), mutated(_valid_tetra("ply")), hostile_numbers("ply"), st.binary(max_size=64)),
    ".stl": st.one_of(stl_bytes(), mutated(_valid_tetra("stl")), hostile_numbers("stl"), st.binary(max_size=120)),
    ".off": st.one_of(off_bytes(), mutated(_valid_tetra("off")), hostile_numbers("off"), st.binary(max_size=64)),
    ".gltf": st.one_of(gltf_bytes(), hostile_numbers("gltf"), st.binary(max_size=64)),
    ".glb": st.one_of(gltf_bytes().map(_glb), mutated(_valid_tetra("glb")), hostile_numbers("glb"),
                      st.binary(max_size=64)),
}


def check_mesh_result(kind, result):
    if kind == "user":
        return
    mesh = result
    v = np.asarray(mesh.vertices)
    assert v.ndim == 2 and v.shape[1] == 3 and len(v) > 0
    assert np.isfinite(v.astype(np.float32)).all()
    f = np.asarray(mesh.faces)
    assert f.ndim == 2 and f.shape[1] == 3 and len(f) > 0
    assert f.min() >= 0 and f.max() < len(v)
    n = np.asarray(mesh.normals)
    assert n.shape == v.shape and np.isfinite(n).all()
    if mesh.uvs is not None:
        assert np.asarray(mesh.uvs).shape == (len(v), 2)


@pytest.mark.parametrize("ext", sorted(MESH_CASES))
def test_mesh_reader(ext):
    @FUZZ
    @given(data=MESH_CASES[ext])
    def run(data):
        path = scratch("m" + ext, data)
        try:
            check_mesh_result(*bounded(load_mesh, path))
        finally:
            shutil.rmtree(path.parent, ignore_errors=True)
    run()


# --- environments ----------------------------------------------------------------------------

PIXELS = st.sampled_from([0.0, 0.5, 1.0, 2.0, -1.0, 1e6, 3e38, float("nan"), float("inf"), 65504.0, 1e-40])


@st.composite
def environment_file(draw) -> tuple[str, bytes]:
    kind = draw(st.sampled_from(["exr", "hdr", "png", "png16"]))
    h = draw(st.integers(1, 8))
    w = draw(st.sampled_from([2 * h, 2 * h, h, h + 1]))
    c = draw(st.sampled_from([1, 3, 4, 2]))
    values = np.array(draw(st.lists(PIXELS, min_size=1, max_size=4)), np.float32)
    pixels = values[np.arange(h * w * c) % len(values)].reshape(h, w, c)
    folder = Path(tempfile.mkdtemp(prefix="vismap-fuzz-"))
    try:
        if kind == "exr":
            path = folder / "e.exr"
            write_exr(path, pixels, half=draw(st.booleans()))
        elif kind == "hdr":
            import OpenImageIO as oiio
            path = folder / "e.hdr"
            rgb = np.ascontiguousarray(np.repeat(pixels[:, :, :1], 3, axis=2))
            out = oiio.ImageOutput.create(str(path))
            out.open(str(path), oiio.ImageSpec(w, h, 3, "float"))
            out.write_image(rgb)
            out.close()
        else:
            path = folder / "e.png"
            write_png(path, np.nan_to_num(pixels), bits=16 if kind == "png16" else 8)
        data = path.read_bytes()
    finally:
        shutil.rmtree(folder, ignore_errors=True)
    if draw(st.booleans()):
        data = draw(mutated(data))
    return "e." + ("png" if kind.startswith("png") else kind), data


def test_environment_reader():
    @FUZZ
    @given(case=environment_file(), mapping=st.sampled_from(["equirect", "equirect", "angular"]))
    def run(case, mapping):
        name, data = case
        path = scratch(name, data)
        try:
            kind, env = bounded(load_environment, path, mapping)
            if kind == "ok":
                L = env.radiance
                assert L.ndim == 3 and L.shape[2] == 3 and L.shape[1] == 2 * L.shape[0] > 0
                assert np.isfinite(L).all() and (L >= 0).all() and L.max() <= MAX_RADIANCE
        finally:
            shutil.rmtree(path.parent, ignore_errors=True)
    run()


# --- bake.json and shaded/index.json of a real bundle ---------------------------------------

@pytest.fixture(scope="module")
def real_bundle(plane_bake):
    bundle = plane_bake["bundle"]
    assert main(["shade", str(bundle), str(plane_bake["env"]), "--quiet"]) == 0
    assert (bundle / "shaded" / "index.json").is_file()
    return bundle


def _mutate_json(draw, doc):
    """doc with a few keys (at any depth) replaced, removed or added."""
    doc = json.loads(json.dumps(doc))
    for _ in range(draw(st.integers(1, 4))):
        node = doc
        for _ in range(draw(st.integers(0, 3))):
            children = list(node.items()) if isinstance(node, dict) else \
                list(enumerate(node)) if isinstance(node, list) else []
            children = [(k, v) for k, v in children if isinstance(v, (dict, list))]
            if not children:
                break
            node = draw(st.sampled_from(children))[1]
        op = draw(st.sampled_from(["replace", "remove", "add"]))
        if isinstance(node, dict) and node:
            key = draw(st.sampled_from(sorted(node)))
            if op == "remove":
                del node[key]
            else:
                node[key if op == "replace" else draw(st.text(max_size=6))] = draw(JSON)
        elif isinstance(node, list) and node:
            i = draw(st.integers(0, len(node) - 1))
            if op == "remove":
                del node[i]
            else:
                node[i] = draw(JSON)
    return doc


SPECIAL_TEXT = st.sampled_from(['[' * 100000, '{"version": NaN}', "", "\xff\xfe", "null", "[]",
                                '{"entries": ' + '[' * 5000 + ']' * 5000 + ', "version": 1}'])


@st.composite
def mutated_document(draw, text: str) -> bytes:
    how = draw(st.sampled_from(["json", "json", "bytes", "special"]))
    if how == "json":
        return json.dumps(_mutate_json(draw, json.loads(text))).encode()
    if how == "bytes":
        return draw(mutated(text.encode()))
    return draw(SPECIAL_TEXT).encode("utf-8", "surrogatepass")


def _copy(bundle: Path) -> Path:
    folder = Path(tempfile.mkdtemp(prefix="vismap-fuzz-"))
    shutil.copytree(bundle, folder / "b.vm")
    return folder / "b.vm"


def test_bake_json_reader(real_bundle):
    text = (real_bundle / "bake.json").read_text()

    @FUZZ
    @given(data=mutated_document(text))
    def run(data):
        copy = _copy(real_bundle)
        try:
            (copy / "bake.json").write_bytes(data)
            kind, bundle = bounded(read_bundle, copy)
            if kind == "ok":
                assert bundle.visibility.shape == (16, 16) and np.isfinite(bundle.bent).all()
            # what reads bake.json besides: the shaded store and a re-bake's folder check
            bounded(shaded_store.list_shaded, copy)
            bounded(shaded_store.describe_shaded, copy)
        finally:
            shutil.rmtree(copy.parent, ignore_errors=True)
    run()


def test_index_json_reader(real_bundle):
    text = (real_bundle / "shaded" / "index.json").read_text()
    entry = json.loads(text)["entries"][0]

    @FUZZ
    @given(data=mutated_document(text))
    def run(data):
        copy = _copy(real_bundle)
        try:
            (copy / "shaded" / "index.json").write_bytes(data)
            kind, entries = bounded(shaded_store.list_shaded, copy)
            if kind == "ok":
                assert isinstance(entries, list) and all(isinstance(e, dict) for e in entries)
                for e in entries:   # every listed file stays inside shaded/
                    assert (copy / "shaded" / e["file"]).resolve().parent == (copy / "shaded").resolve()
            kind, rgb = bounded(shaded_store.find_shaded, copy, entry["env_sha256"],
                                entry["rotation_deg"], entry["model"], 0.5)
            if kind == "ok" and rgb is not None:
                assert rgb.shape == (16, 16, 3) and np.isfinite(rgb).all()
            bounded(shaded_store.describe_shaded, copy)
        finally:
            shutil.rmtree(copy.parent, ignore_errors=True)
    run()


# --- what these tests found, pinned (each was a traceback, a second stderr line or 1.6 GB) ---

def test_found_multiline_image_errors_are_one_line(tmp_path, capfd):
    good = tmp_path / "ok.png"
    write_png(good, np.full((8, 16, 3), 0.5))
    bad = tmp_path / "bad.png"
    bad.write_bytes(good.read_bytes()[:100])           # truncated: libpng complains on fd 2
    code = main(["filter-env", str(bad), "-o", str(tmp_path / "e.exr")])
    err = capfd.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "cannot read image" in err[0], err


def test_found_non_utf8_exr_header_is_one_line(tmp_path):
    write_exr(tmp_path / "v.exr", np.ones((4, 8, 3), np.float32))
    data = (tmp_path / "v.exr").read_bytes()
    (tmp_path / "bad.exr").write_bytes(data.replace(b"chlist", b"ch\x80ist"))
    with pytest.raises(UserError, match="corrupt header"):
        load_environment(tmp_path / "bad.exr")


def test_found_deep_or_foreign_bake_json_does_not_break_the_store(real_bundle):
    copy = _copy(real_bundle)
    try:
        for text in ("[" * 100000, "[1, 2]", '"text"'):
            (copy / "bake.json").write_text(text)
            assert shaded_store.list_shaded(copy) == []
            assert "no shaded maps" in shaded_store.describe_shaded(copy)
            with pytest.raises(UserError):
                read_bundle(copy)
        (copy / "shaded" / "index.json").write_text("[" * 100000)
        assert shaded_store.list_shaded(copy) == []
    finally:
        shutil.rmtree(copy.parent, ignore_errors=True)


def test_found_obj_vertex_with_one_coordinate(tmp_path):
    path = tmp_path / "m.obj"
    path.write_text("v 0\n00 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\n")
    assert bounded(load_mesh, path)[0] == "user"


def test_found_glb_chunk_longer_than_the_file(tmp_path):
    doc = json.loads(_gltf_of_tetra())
    body = json.dumps(doc).encode()
    data = _glb(body) + struct.pack("<I4s", 1_600_000_000, b"BIN\0")    # claims 1.6 GB
    path = tmp_path / "m.glb"
    path.write_bytes(data)
    kind, message = bounded(load_mesh, path)                          # bounded: < 256 MB traced
    assert kind == "user" and "corrupt GLB" in message


def _gltf_of_tetra() -> bytes:
    import trimesh
    tm = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], [[0, 2, 1], [0, 1, 3]], process=False)
    return tm.export(file_type="gltf", embed_buffers=True)["model.gltf"]


# --- glTF uris: the asset's folder is the only one read ----------------------------------------

URI_PARTS = st.sampled_from(["..", ".", "", "quad.bin", "sub", "link", "inlink", "outside",
                             "%2e%2e", "%2E%2e", "%2f", "%2F..%2F", "%00", "q%75ad.bin", "{ROOT}",
                             "\n", "C:", "~"])
URIS = st.one_of(
    st.tuples(st.sampled_from(["", "", "/", "./", "{ROOT}/", "file://", "http://h/", "tls:", "data:"]),
              st.lists(URI_PARTS, min_size=1, max_size=6)).map(lambda t: t[0] + "/".join(t[1])),
    st.text(alphabet="./%2eEfF:quad.bin\\\0", max_size=24))


INSIDE = st.sampled_from(["quad.bin", "./quad.bin", "sub/../quad.bin", "inlink/quad.bin",
                          "q%75ad.bin", "sub/quad.bin", "inlink/../quad.bin"])


def _uri_asset(root: Path, buffer_uri: str, image_uri: str | None) -> Path:
    """root/asset/quad.gltf (a unit quad) whose buffer is `buffer_uri`; root/asset/quad.bin is
    its buffer, root/outside/quad.bin the canary: the same layout, coordinates × 7.  Links:
    asset/link → ../outside (out of the folder), asset/inlink → sub (in it)."""
    asset, outside = root / "asset", root / "outside"
    (asset / "sub").mkdir(parents=True)
    outside.mkdir()
    p = np.float32([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
    tail = np.uint16([0, 1, 2, 0, 2, 3]).tobytes()
    (asset / "quad.bin").write_bytes(p.tobytes() + tail)
    (outside / "quad.bin").write_bytes((7 * p).tobytes() + tail)
    (asset / "sub" / "quad.bin").write_bytes(p.tobytes() + tail)
    (root / "asset" / "link").symlink_to("../outside")
    (root / "asset" / "inlink").symlink_to("sub")
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0}],
           "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "indices": 1}]}],
           "buffers": [{"uri": buffer_uri.replace("{ROOT}", str(root)), "byteLength": 60}],
           "bufferViews": [{"buffer": 0, "byteLength": 48}, {"buffer": 0, "byteOffset": 48, "byteLength": 12}],
           "accessors": [{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3"},
                         {"bufferView": 1, "componentType": 5123, "count": 6, "type": "SCALAR"}]}
    if image_uri is not None:
        doc["images"] = [{"uri": image_uri.replace("{ROOT}", str(root))}]
    (asset / "quad.gltf").write_text(json.dumps(doc))
    return asset / "quad.gltf"


def test_gltf_uri_reader():
    """Any buffer or image uri: the quad itself (read from the asset's folder) or one line;
    never the canary's coordinates (a read outside), never another exception."""
    import os
    import urllib.parse

    @FUZZ
    @given(buffer_uri=URIS | INSIDE, image_uri=st.none() | URIS | INSIDE)
    def run(buffer_uri, image_uri):
        root = Path(tempfile.mkdtemp(prefix="vismap-fuzz-"))
        try:
            path = _uri_asset(root, buffer_uri, image_uri)
            kind, result = bounded(load_mesh, path)
            if kind == "user":
                assert "CANARY" not in result
                return
            check_mesh_result(kind, result)
            assert np.asarray(result.vertices).max() <= 1.0 + 1e-6     # the quad, not the canary
            for uri in filter(None, (buffer_uri, image_uri)):           # every uri read was inside
                uri = uri.replace("{ROOT}", str(root))
                if not uri.startswith("data:"):
                    real = os.path.realpath(root / "asset" / urllib.parse.unquote(uri))
                    assert real.startswith(str(root / "asset") + os.sep), uri
        finally:
            for link in ("link", "inlink"):
                (root / "asset" / link).unlink(missing_ok=True)
            shutil.rmtree(root, ignore_errors=True)
    run()
