"""baker.meshes.readers against trimesh (what baker.meshes.load reads files with today): the same
arrays on the shared real meshes and on small generated files of every variant read, None
(trimesh reads it) for every shape not read, ValueError for corrupt files, no allocation from a
header's counts, and never a mesh that differs from trimesh's."""

from __future__ import annotations

import tracemalloc
from pathlib import Path

import numpy as np
import pytest
import trimesh

from baker.meshes import load as M
from scenes.library import shared_data_dir
from baker.meshes.readers import read_mesh
from baker.meshes.polygons import triangulate

DATA = shared_data_dir()


def trimesh_parts(path):
    """What baker.meshes.load gets from trimesh for a file: (vertices, faces, normals, uvs)."""
    path = Path(path)
    parts = M._parts(M._trimesh_load(path, path.suffix.lower()), str(path))
    assert len(parts) == 1
    return parts[0]


def corners(t):
    v, f, n, uv = t
    return v[f], None if n is None else n[f], None if uv is None else uv[f]


def equal(a, b):
    if a is None or b is None:
        return a is None and b is None
    return a.shape == b.shape and np.array_equal(a, b)


def assert_same(path, exact_order=True):
    """read_mesh(path) gives trimesh's arrays (exact_order False: the same vertex count and
    every corner's position, normal and UV, vertices perhaps in another order)."""
    ref, got = trimesh_parts(path), read_mesh(path)
    assert got is not None, "fell back to trimesh"
    v, f, n, uv = got
    assert v.dtype == np.float64 and v.ndim == 2 and v.shape[1] == 3 and v.flags.c_contiguous
    assert f.dtype == np.int64 and f.ndim == 2 and f.shape[1] == 3
    assert n is None or (n.dtype == np.float64 and n.shape == v.shape)
    assert uv is None or (uv.dtype == np.float64 and uv.shape == (len(v), 2))
    assert len(v) == len(ref[0]) and len(f) == len(ref[1])
    if exact_order:
        assert all(equal(a, b) for a, b in zip(ref, got)), [equal(a, b) for a, b in zip(ref, got)]
    assert all(equal(a, b) for a, b in zip(corners(ref), corners(got)))
    return got


# ---------------------------------------------------------------------------- real meshes

@pytest.mark.skipif(not DATA.is_dir(), reason="../shared/data is absent")
@pytest.mark.parametrize("name, exact", [("stanford_bunny.obj", True), ("lucy_100k.ply", True),
                                         ("spot.obj", False)])
def test_shared_meshes_read_as_trimesh_reads_them(name, exact):
    v, f, n, uv = assert_same(DATA / name, exact_order=exact)
    if name == "spot.obj":       # UV seams: split corners, ordered by (v, vt)
        assert uv is not None and len(v) == 3225 > 2930
        assert len(np.unique(v, axis=0)) < len(v)


# ---------------------------------------------------------------------------- PLY

def tetra(quads=False):
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0.5]], dtype=np.float64) * 0.7
    faces = [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]
    if quads:
        faces = [[0, 1, 4, 2], [0, 1, 3], [1, 4, 3], [0, 3, 2], [2, 4, 3, 1, 0]]
    n = v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-9) + [0, 0, 0.25]
    uv = np.c_[v[:, 0] * 0.5 + 0.1, v[:, 1] * 0.25 + 0.3]
    return v, faces, n, uv


def write_ply(path, fmt, v, faces, normals=None, uvs=None, uv_names=("s", "t"),
              count="uchar", index="int", extra=False, vtype="float"):
    cols, names = [v[:, 0], v[:, 1], v[:, 2]], ["x", "y", "z"]
    if normals is not None:
        cols += [normals[:, 0], normals[:, 1], normals[:, 2]]
        names += ["nx", "ny", "nz"]
    if extra:
        cols += [np.arange(len(v)) % 200]
        names += ["red"]
    if uvs is not None:
        cols += [uvs[:, 0], uvs[:, 1]]
        names += list(uv_names)
    types = [vtype] * len(names)
    if extra:
        types[names.index("red")] = "uchar"
    head = ["ply", f"format {fmt} 1.0", "comment made by a test", f"element vertex {len(v)}"]
    head += [f"property {t} {c}" for t, c in zip(types, names)]
    head += [f"element face {len(faces)}", f"property list {count} {index} vertex_indices",
             "end_header"]
    out = ("\n".join(head) + "\n").encode()
    np_t = {"float": "f4", "double": "f8", "uchar": "u1", "int": "i4", "uint": "u4",
            "ushort": "u2", "short": "i2"}
    if fmt == "ascii":
        rows = [" ".join(repr(float(np.asarray(c[i], np_t[t]))) if t in ("float", "double")
                         else str(int(c[i])) for c, t in zip(cols, types)) for i in range(len(v))]
        rows += [" ".join(map(str, [len(f)] + list(f))) for f in faces]
        out += ("\n".join(rows) + "\n").encode()
    else:
        e = "<" if fmt == "binary_little_endian" else ">"
        rec = np.empty(len(v), dtype=[(c, e + np_t[t]) for c, t in zip(names, types)])
        for c, col in zip(names, cols):
            rec[c] = col
        out += rec.tobytes()
        for f in faces:
            out += np.array([len(f)], e + np_t[count]).tobytes() + np.array(f, e + np_t[index]).tobytes()
    Path(path).write_bytes(out)
    return path


PLY_FORMATS = ["ascii", "binary_little_endian", "binary_big_endian"]


@pytest.mark.parametrize("fmt", PLY_FORMATS)
@pytest.mark.parametrize("with_normals", [False, True])
@pytest.mark.parametrize("uv_names", [None, ("s", "t"), ("u", "v"), ("texture_u", "texture_v")])
def test_ply_variants(tmp_path, fmt, with_normals, uv_names):
    v, faces, n, uv = tetra()
    faces = faces + [[4, 1, 2]]        # vertex 4 used: trimesh keeps normals then
    p = write_ply(tmp_path / "m.ply", fmt, v, faces, n if with_normals else None,
                  uv if uv_names else None, uv_names or ("s", "t"))
    got = assert_same(p)
    assert (got[2] is not None) == with_normals and (got[3] is not None) == bool(uv_names)


@pytest.mark.parametrize("fmt", PLY_FORMATS)
@pytest.mark.parametrize("count, index", [("uchar", "int"), ("int", "uint"), ("ushort", "short")])
def test_ply_types_and_double_and_extra_properties(tmp_path, fmt, count, index):
    v, faces, n, uv = tetra()
    p = write_ply(tmp_path / "m.ply", fmt, v, faces, n, None, count=count, index=index,
                  extra=True, vtype="double")
    assert_same(p)


@pytest.mark.parametrize("fmt", PLY_FORMATS)
def test_ply_quads_in_trimesh_order(tmp_path, fmt):
    v, _, n, uv = tetra()
    quads = [[0, 1, 4, 2], [1, 3, 4, 2], [0, 3, 1, 4]]
    got = assert_same(write_ply(tmp_path / "q.ply", fmt, v, quads))
    assert got[1].tolist() == [[0, 1, 4], [1, 3, 4], [0, 3, 1], [4, 2, 0], [4, 2, 1], [1, 4, 0]]


def test_ascii_ply_mixed_polygons(tmp_path):
    v, faces, _, _ = tetra(quads=True)
    got = assert_same(write_ply(tmp_path / "p.ply", "ascii", v, faces))
    assert len(got[1]) == 3 + 2 + 3          # three triangles, a quad, a pentagon


def test_ply_with_uvs_keeps_used_vertices_and_their_normals(tmp_path):
    """The one difference from trimesh: it drops the file's normals when a vertex is unused
    (their count no longer matches); these readers keep the used vertices' normals."""
    v, faces, n, uv = tetra()                 # vertex 4 unused
    p = write_ply(tmp_path / "m.ply", "binary_little_endian", v, faces, n, uv)
    ref, got = trimesh_parts(p), read_mesh(p)
    assert ref[2] is None and len(ref[0]) == 4
    assert equal(got[0], ref[0]) and equal(got[1], ref[1]) and equal(got[3], ref[3])
    assert np.array_equal(got[2], n[:4].astype(np.float32).astype(np.float64))


def test_binary_ply_of_mixed_polygons_or_wrong_size_is_an_error(tmp_path):
    v, faces, _, _ = tetra(quads=True)
    p = write_ply(tmp_path / "p.ply", "binary_little_endian", v, faces)
    with pytest.raises(ValueError, match="need"):
        read_mesh(p)
    data = write_ply(tmp_path / "t.ply", "binary_little_endian", *tetra()[:2]).read_bytes()
    (tmp_path / "t.ply").write_bytes(data[:-5])
    with pytest.raises(ValueError, match="bytes"):
        read_mesh(tmp_path / "t.ply")


def test_a_huge_count_allocates_nothing(tmp_path):
    v, faces, _, _ = tetra()
    for fmt in PLY_FORMATS:
        data = write_ply(tmp_path / "h.ply", fmt, v, faces).read_bytes()
        (tmp_path / "h.ply").write_bytes(data.replace(b"element vertex 5", b"element vertex 1000000000"))
        tracemalloc.start()
        try:
            try:
                assert read_mesh(tmp_path / "h.ply") is None
            except ValueError as exc:
                assert "1,000,000,000 vertices" in str(exc)
            assert tracemalloc.get_traced_memory()[1] < 1 << 20
        finally:
            tracemalloc.stop()


@pytest.mark.parametrize("header_extra", [
    "element edge 0\nproperty int vertex1\n",          # another element
])
def test_ply_shapes_not_read_fall_back(tmp_path, header_extra):
    v, faces, _, _ = tetra()
    data = write_ply(tmp_path / "m.ply", "ascii", v, faces).read_bytes()
    (tmp_path / "m.ply").write_bytes(data.replace(b"end_header", header_extra.encode() + b"end_header"))
    assert read_mesh(tmp_path / "m.ply") is None


def test_ply_with_face_texcoords_falls_back(tmp_path):
    data = (b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
            b"property float z\nelement face 1\nproperty list uchar int vertex_indices\n"
            b"property list uchar float texcoord\nend_header\n0 0 0\n1 0 0\n0 1 0\n"
            b"3 0 1 2 6 0 0 1 0 0 1\n")
    (tmp_path / "m.ply").write_bytes(data)
    assert read_mesh(tmp_path / "m.ply") is None


# ---------------------------------------------------------------------------- OBJ

CUBE_V = "".join(f"v {x} {y} {z}\n" for x in (0, 1) for y in (0, 1) for z in (0, 1))
CUBE_QUADS = [(1, 2, 4, 3), (5, 7, 8, 6), (1, 5, 6, 2), (3, 4, 8, 7), (1, 3, 7, 5), (2, 6, 8, 4)]


def obj_cube(mode, negative=False):
    """A cube as OBJ quads; mode: v, vt (per-face UVs: split corners), vn (per-face normals),
    vtn."""
    text = "# a cube\no cube\n" + CUBE_V
    text += "vt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n"
    text += "vn 1 0 0\nvn 0 1 0\nvn 0 0 1\nvn -1 0 0\nvn 0 -1 0\nvn 0 0 -1\n"
    text += "g sides\ns off\n"
    for i, q in enumerate(CUBE_QUADS):
        corners = []
        for j, vi in enumerate(q):
            vi_, ti, ni = (vi - 9, j - 4, i - 6) if negative else (vi, j + 1, i + 1)
            corners.append({"v": f"{vi_}", "vt": f"{vi_}/{ti}", "vn": f"{vi_}//{ni}",
                            "vtn": f"{vi_}/{ti}/{ni}"}[mode])
        text += "f " + " ".join(corners) + "\n"
    return text


@pytest.mark.parametrize("mode", ["v", "vt", "vn", "vtn"])
@pytest.mark.parametrize("negative", [False, True])
def test_obj_cube_variants(tmp_path, mode, negative):
    p = tmp_path / "c.obj"
    p.write_text(obj_cube(mode, negative))
    v, f, n, uv = assert_same(p, exact_order=False)
    assert len(f) == 12
    pairs = {(q[j], j % 4 if mode in ("vt", "vtn") else 0, i if mode in ("vn", "vtn") else 0)
             for i, q in enumerate(CUBE_QUADS) for j in range(4)}
    assert len(v) == len(pairs)
    assert (n is not None) == (mode in ("vn", "vtn")) and (uv is not None) == (mode in ("vt", "vtn"))
    # the documented order: by (v, vt, vn) of the file
    assert (np.diff(v[:, 0] * 4 + v[:, 1] * 2 + v[:, 2]) >= 0).all()


def test_obj_triangles_quads_and_polygons_mixed(tmp_path):
    text = CUBE_V + "f 1 2 3\nf 1 2 4 3\nf 5 6 8 7 3\nf 2 6 8\n"
    p = tmp_path / "m.obj"
    p.write_text(text)
    got = assert_same(p)
    assert got[1].tolist() == [[0, 1, 2], [0, 1, 3], [3, 2, 0], [4, 5, 7], [4, 7, 6],
                               [4, 6, 2], [1, 5, 7]]


def test_obj_with_uvs_normals_colours_and_objects(tmp_path):
    rng = np.random.default_rng(5)
    v = rng.normal(size=(30, 3))
    text = "mtllib m.mtl\n" + "".join(f"v {a!r} {b!r} {c!r} 0.5 0.5 0.5\n" for a, b, c in v.tolist())
    text += "".join(f"vt {a!r} {b!r} 0\n" for a, b in rng.random((30, 2)).tolist())
    text += "".join(f"vn {a!r} {b!r} {c!r}\n" for a, b, c in rng.normal(size=(30, 3)).tolist())
    text += "usemtl skin\no a\n"
    f = rng.integers(1, 16, (20, 3))
    text += "".join(f"f {a}/{a}/{b} {b}/{b}/{c} {c}/{c}/{a}\n" for a, b, c in f)
    f = rng.integers(16, 31, (20, 3))
    text += "o b\ng part\n# the second object\n\n"
    text += "".join(f"f {a}/{a}/{b} {b}/{b}/{c} {c}/{c}/{a}\n" for a, b, c in f)
    p = tmp_path / "m.obj"
    p.write_text(text)
    got = assert_same(p, exact_order=False)
    assert got[2] is not None and got[3] is not None


def test_obj_vertices_after_faces(tmp_path):
    p = tmp_path / "m.obj"
    p.write_text(CUBE_V + "f 1 2 3\nv 2 2 2\nf 9 1 2\nf 4 9 1\n")
    assert len(assert_same(p)[0]) == 5


@pytest.mark.parametrize("text", [
    CUBE_V + "f 1 2 3 \\\n 4\n",                            # a line continuation
    CUBE_V + "f 1 2 3 # a comment\n",                       # a comment after data
    CUBE_V + "usemtl a\nf 1 2 3\nusemtl b\nf 2 3 4\n",      # two materials
    CUBE_V + "l 1 2\nf 1 2 3\n",                            # a polyline
    CUBE_V + "f 1 2 3\nf 1/1 2/2 3/3\n",                    # mixed corner formats
    CUBE_V + "f 1 2 3\n  f 2 3 4\n",                        # leading whitespace
    CUBE_V + "f 0 2 3\n",                                   # index 0
    CUBE_V + "f 1 2 9\n",                                   # out of range
    CUBE_V + "f -1 -2 -3\nv 0 0 5\n",                       # relative indices, vertices after
    CUBE_V + "f 1/2/ 2/3/ 3/4/\n",                          # empty slots
    CUBE_V + "f 1 2\n",                                     # a face of two corners
    "v 1 2\nv 1 2\nv 1 2\nf 1 2 3\n",                      # 2D vertices
    CUBE_V.replace("v 0 0 0", "v 0 0") + "f 1 2 3\n",       # one short vertex
    CUBE_V + "vt 0 0\nf 1/1 2/2 3/3\n",                     # a vt index out of range
    CUBE_V + "vt 0 0\nvtx 1 1\nvt 1 0\nf 1/1 2/2 3/2\n",     # an unknown keyword
    CUBE_V + "vn 0 0 1\nvn\nf 1//1 2//1 3//1\n",            # an empty vn
])
def test_obj_shapes_not_read_fall_back(tmp_path, text):
    p = tmp_path / "m.obj"
    p.write_text(text)
    assert read_mesh(p) is None


def test_obj_read_in_many_small_blocks(tmp_path, monkeypatch):
    """Blocks of a few lines each give the same mesh as one block."""
    from baker.meshes import ascii_numbers
    rng = np.random.default_rng(2)
    text = "".join(f"v {a!r} {b!r} {c!r}\n" for a, b, c in rng.normal(size=(40, 3)).tolist())
    text += "".join(f"vt {a!r} {b!r}\n" for a, b in rng.random((40, 2)).tolist())
    text += "".join(f"f {a}/{b} {b}/{c} {c}/{a}\n" for a, b, c in rng.integers(1, 41, (60, 3)))
    text += "".join(f"f {a}/{a} {b}/{b} {c}/{c} {a}/{b}\n" for a, b, c in rng.integers(1, 41, (9, 3)))
    p = tmp_path / "m.obj"
    p.write_text(text)
    whole = read_mesh(p)
    monkeypatch.setattr(ascii_numbers, "BLOCK_BYTES", 50)
    assert all(equal(a, b) for a, b in zip(whole, read_mesh(p)))
    assert_same(p, exact_order=False)


def test_obj_crlf_and_no_final_newline(tmp_path):
    p = tmp_path / "m.obj"
    p.write_bytes((CUBE_V + "f 1 2 3\nf 2 4 3").replace("\n", "\r\n").encode())
    assert_same(p)


# ---------------------------------------------------------------------------- STL

@pytest.mark.parametrize("binary", [True, False])
def test_stl_binary_and_ascii(tmp_path, binary):
    sphere = trimesh.creation.icosphere(subdivisions=1, radius=1.3)
    p = tmp_path / "s.stl"
    data = trimesh.exchange.stl.export_stl(sphere) if binary else \
        trimesh.exchange.stl.export_stl_ascii(sphere).encode()
    p.write_bytes(data)
    v, f, n, uv = assert_same(p)
    assert len(v) == 3 * len(f) == 3 * len(sphere.faces) and n is None and uv is None


def test_stl_ascii_of_another_layout_falls_back(tmp_path):
    p = tmp_path / "s.stl"
    p.write_text("solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\n"
                 "vertex 0 1 0\nvertex 1 1 0\nendloop\nendfacet\nendsolid x\n")
    assert read_mesh(p) is None


# ---------------------------------------------------------------------------- triangulation

def test_triangulate_orders():
    counts = np.array([3, 4, 5, 4])
    flat = np.arange(16)
    t = triangulate(counts, flat)
    assert t.tolist() == [[0, 1, 2], [3, 4, 5], [12, 13, 14], [5, 6, 3], [14, 15, 12],
                          [7, 8, 9], [7, 9, 10], [7, 10, 11]]
    t = triangulate(counts, flat, fan_per_face=True)
    assert t.tolist() == [[0, 1, 2], [3, 4, 5], [5, 6, 3], [7, 8, 9], [7, 9, 10], [7, 10, 11],
                          [12, 13, 14], [14, 15, 12]]
    assert triangulate(np.array([3, 2]), np.arange(5)) is None


# ---------------------------------------------------------------------------- never a wrong mesh

def _seeds():
    """Valid files of every variant, to mutate."""
    import tempfile
    out = []
    folder = Path(tempfile.mkdtemp(prefix="vismap-readers-"))
    v, faces, n, uv = tetra()
    for fmt in PLY_FORMATS:
        out.append((".ply", write_ply(folder / "a.ply", fmt, v, faces + [[4, 1, 2]], n, uv).read_bytes()))
        out.append((".ply", write_ply(folder / "b.ply", fmt, v, [[0, 1, 4, 2], [1, 3, 4, 2]]).read_bytes()))
    for mode in ("v", "vt", "vn", "vtn"):
        out.append((".obj", obj_cube(mode).encode()))
    out.append((".obj", (CUBE_V + "f 1 2 3\nf 1 2 4 3\nf 5 6 8 7 3\n").encode()))
    sphere = trimesh.creation.icosphere(subdivisions=0)
    out.append((".stl", trimesh.exchange.stl.export_stl(sphere)))
    out.append((".stl", trimesh.exchange.stl.export_stl_ascii(sphere).encode()))
    return out


def test_mutated_files_give_trimesh_mesh_none_or_value_error():
    """Whatever the bytes: read_mesh gives None, a ValueError, or exactly trimesh's mesh
    (corner by corner); never another exception, never a different mesh."""
    pytest.importorskip("hypothesis")
    from hypothesis import HealthCheck, given, settings, strategies as st
    import shutil
    import tempfile

    seeds = _seeds()

    @st.composite
    def mutated(draw):
        ext, base = draw(st.sampled_from(seeds))
        data = bytearray(base)
        for _ in range(draw(st.integers(1, 4))):
            i = draw(st.integers(0, max(len(data) - 1, 0)))
            op = draw(st.sampled_from(["flip", "digit", "insert", "delete", "truncate"]))
            if op == "flip" and data:
                data[i] = draw(st.integers(0, 255))
            elif op == "digit" and data:
                data[i] = draw(st.sampled_from(b"0123456789 -/.\n"))
            elif op == "insert":
                data[i:i] = draw(st.sampled_from([b" ", b"\n", b"-", b"/", b"1", b"#", b"e", b"\r"]))
            elif op == "delete":
                del data[i:i + draw(st.integers(1, 4))]
            else:
                del data[i:]
        return ext, bytes(data)

    @settings(max_examples=400, deadline=None, derandomize=True, database=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
    @given(case=mutated())
    def run(case):
        ext, data = case
        folder = Path(tempfile.mkdtemp(prefix="vismap-readers-"))
        path = folder / ("m" + ext)
        path.write_bytes(data)
        try:
            try:
                got = read_mesh(path)
            except ValueError:
                return
            if got is None:
                return
            try:
                ref = trimesh_parts(path)
            except Exception:           # noqa: BLE001 - trimesh cannot read what we read
                pytest.fail(f"read a mesh trimesh cannot read: {data[:200]!r}")
            assert len(got[0]) == len(ref[0]) and len(got[1]) == len(ref[1]), data[:300]
            if ext == ".ply" and ref[2] is None and got[3] is not None:
                got = got[:2] + (None,) + got[3:]      # the documented difference (see above)
            assert all(equal(a, b) for a, b in zip(corners(ref), corners(got))), data[:300]
        finally:
            shutil.rmtree(folder, ignore_errors=True)
    run()


# ---------------------------------------------------------------------------- numpy digit paths

def read_both(data: bytes, monkeypatch):
    """read_obj of the bytes with the numpy digit parsers and with np.fromstring alone."""
    from baker.meshes import ascii_numbers, obj

    fast = obj.read_obj(data)
    monkeypatch.setattr(ascii_numbers, "FAST", False)
    slow = obj.read_obj(data)
    monkeypatch.setattr(ascii_numbers, "FAST", True)
    return fast, slow


def bit_equal(a, b):
    if a is None or b is None:
        return a is None and b is None
    return a.dtype == b.dtype and a.shape == b.shape and \
        np.array_equal(np.ascontiguousarray(a).view(np.uint8), np.ascontiguousarray(b).view(np.uint8))


def random_number(rng, clean=False) -> str:
    """Decimals as exporters write them, and (unless clean) the shapes the digit parser
    leaves to fromstring."""
    c = rng.random()
    x = rng.uniform(-1, 1) * 10.0 ** int(rng.integers(-4, 7))
    if clean:                                              # at most 15 digits: the fast path
        return "%.*f" % (int(rng.integers(0, 9)), x) if c < 0.9 else str(int(x))
    if c < 0.35:
        return "%.*f" % (int(rng.integers(0, 16)), x)      # up to 15 decimals (some too long)
    if c < 0.5:
        return repr(float(np.float32(x)))                  # shortest float32 repr, e-notation too
    if c < 0.6:
        return str(int(rng.integers(-100, 100)))
    if c < 0.65:
        return rng.choice(["-0.000", "0", "-0", "007.50", "1e3", "+1.5", "1.", ".5"])
    return "%.17g" % x


@pytest.mark.parametrize("seed", range(60))
def test_obj_digit_parsers_equal_fromstring(monkeypatch, seed):
    """The numpy digit parsers give the np.fromstring path's arrays bit for bit (or both
    None): random decimals of every length, signs, -0, leading zeros, e-notation, '+', '1.',
    tabs and runs of spaces, CRLF, no final newline, comments, negative and zero-padded
    indices, v/vt/vn in each face format, polygons of mixed sizes, vertices with 4 values."""
    from baker.meshes import ascii_numbers, obj

    rng = np.random.default_rng(seed)
    clean = seed % 2 == 1
    nv = int(rng.integers(3, 60))
    sep = [" ", "  ", "\t", " \t "][seed % 4] if seed % 5 == 0 else " "
    nl = "\r\n" if seed % 7 == 0 else "\n"
    width = 4 if seed % 11 == 0 else 3
    lines = ["# vismap", "o grid"]
    lines += ["v " + sep.join(random_number(rng, clean) for _ in range(width)) for _ in range(nv)]
    fmt = ["v", "v/vt", "v//vn", "v/vt/vn"][seed % 4]
    if "vt" in fmt:
        lines += ["vt " + sep.join(random_number(rng, clean) for _ in range(2)) for _ in range(nv)]
    if "vn" in fmt:
        lines += ["vn " + sep.join(random_number(rng, clean) for _ in range(3)) for _ in range(nv)]
    if seed % 6 == 0:
        lines.append("# faces")
    for _ in range(int(rng.integers(1, 40))):
        k = 3 if seed % 3 else int(rng.integers(3, 7))
        idx = rng.integers(1, nv + 1, k)
        if seed % 13 == 0:
            idx = np.where(rng.random(k) < 0.5, idx - nv - 1, idx)    # negative indices
        words = ["%03d" % i if seed % 17 == 0 and i > 0 else str(i) for i in idx]
        corner = {"v": "{0}", "v/vt": "{0}/{0}", "v//vn": "{0}//{0}", "v/vt/vn": "{0}/{0}/{0}"}
        lines.append("f " + " ".join(corner[fmt].format(w) for w in words))
    data = (nl.join(lines) + ("" if seed % 9 == 0 else nl)).encode()
    taken = []
    parse = ascii_numbers.fast_floats


    def counted(*args):
        got = parse(*args)
        if ascii_numbers.FAST:
            taken.append(got)
        return got

    monkeypatch.setattr(obj, "fast_floats", counted)
    fast, slow = read_both(data, monkeypatch)
    assert (fast is None) == (slow is None)
    if clean:                                              # the digit parser read the decimals
        assert taken and all(t is not None for t in taken) and fast is not None
    if fast is not None:
        assert all(bit_equal(a, b) for a, b in zip(fast, slow))


def test_obj_digit_parser_takes_the_usual_files(monkeypatch):
    """It is used (not left to fromstring) for the usual shapes, and its decimals equal
    Python's float() (correctly rounded) on numbers of up to 15 digits."""
    from baker.meshes import ascii_numbers

    rng = np.random.default_rng(3)
    x = rng.uniform(-1, 1, (4000, 3)) * 10.0 ** rng.integers(-3, 6, (4000, 1))
    text = "".join("v %.*f %.6f %.8f\n" % (int(d), a, b, c)
                   for d, (a, b, c) in zip(rng.integers(0, 9, 4000), x))
    block = text.encode()
    starts = np.r_[0, np.flatnonzero(np.frombuffer(block, np.uint8) == 10)[:-1] + 1]
    got = ascii_numbers.fast_floats(block, starts, b"v ")
    assert got is not None
    want = np.array([[float(w) for w in line.split()[1:]] for line in text.splitlines()])
    assert bit_equal(got, want)
    faces = b"".join(b"f %d/%d %d/%d %d/%d\n" % tuple(np.repeat(rng.integers(1, 10 ** 7, 3), 2))
                     for _ in range(500))
    fstarts = np.r_[0, np.flatnonzero(np.frombuffer(faces, np.uint8) == 10)[:-1] + 1]
    values, per_line = ascii_numbers.fast_ints(faces, fstarts)
    assert (per_line == 6).all()
    assert values.tolist() == [int(w) for w in faces.replace(b"/", b" ").split() if w != b"f"]


def test_obj_digit_parsers_in_many_threaded_blocks(tmp_path, monkeypatch):
    """Blocks parsed on threads (forced tiny blocks) give the one-block, one-thread arrays."""
    from baker.meshes import ascii_numbers, obj, readers
    from scenes.grid import write_height_grid_obj

    for uvs in (True, False):
        p = write_height_grid_obj(tmp_path / f"g{uvs}.obj", 5000, uvs=uvs)
        whole = readers.read_mesh(p)
        monkeypatch.setattr(ascii_numbers, "BLOCK_BYTES", 2000)
        monkeypatch.setattr(obj, "_WORKERS", 2)
        blocks = readers.read_mesh(p)
        monkeypatch.setattr(obj, "_WORKERS", 1)
        monkeypatch.setattr(ascii_numbers, "FAST", False)
        slow = readers.read_mesh(p)
        monkeypatch.undo()
        assert all(bit_equal(a, b) and bit_equal(a, c) for a, b, c in zip(whole, blocks, slow))


@pytest.mark.parametrize("uvs", [True, False])
def test_height_grid_obj_and_stl_writers_read_as_trimesh_reads_them(tmp_path, uvs):
    """scenes.grid's OBJ (numpy-formatted text) and binary STL writers: trimesh reads the
    grid back (positions within the 6 decimals written; STL exact float32), and so do these
    readers, equal to trimesh."""
    from scenes.grid import height_grid, side_for, write_height_grid_obj, write_height_grid_stl

    v, f, uv = height_grid(side_for(300))
    obj = write_height_grid_obj(tmp_path / "g.obj", 300, uvs=uvs)
    got = assert_same(obj, exact_order=True)
    assert np.abs(got[0] - v).max() <= 5e-7 and np.array_equal(got[1], f)
    assert (got[3] is None) if not uvs else np.abs(got[3] - uv).max() <= 5e-7
    stl = write_height_grid_stl(tmp_path / "g.stl", 300)
    got = assert_same(stl)
    assert np.array_equal(got[0], v[f].reshape(-1, 3).astype(np.float64))
