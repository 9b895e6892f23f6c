"""Mesh loading: formats, scenes with transforms, normals with a crease angle, bad input."""

import json
import struct

import numpy as np
import pytest
import trimesh

from baker.common.folders import sha256_file
from baker.common.errors import UserError
from baker.meshes.mesh import Mesh, to_trimesh
from baker.meshes.load import load_mesh


def unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def corner_face_normals(mesh: Mesh):
    """For each face corner: (the vertex's shading normal, the face's geometric normal)."""
    fn = mesh.face_normals
    return mesh.normals[mesh.faces.reshape(-1)], np.repeat(fn, 3, axis=0)


# ---------------------------------------------------------------------------------- normals

def test_cube_keeps_flat_normals_with_crease_60(tmp_path):
    path = tmp_path / "box.stl"             # STL: a triangle soup, no vertex normals
    trimesh.creation.box(extents=(2, 1, 3)).export(path)
    mesh = load_mesh(path, crease_angle=60)
    assert len(mesh.faces) == 12
    assert len(mesh.vertices) == 24          # welded, then split into 6 flat faces × 4
    shading, geometric = corner_face_normals(mesh)
    np.testing.assert_allclose(shading, geometric, atol=1e-12)
    # above 90° the cube's corners are smoothed: 8 shared vertices
    smooth = load_mesh(path, crease_angle=100)
    assert len(smooth.vertices) == 8
    np.testing.assert_allclose(np.abs(smooth.normals), 1 / np.sqrt(3), atol=1e-12)


def test_sphere_is_smooth(tmp_path):
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=2.0)
    path = tmp_path / "sphere.stl"
    sphere.export(path)
    mesh = load_mesh(path)
    assert len(mesh.vertices) == len(sphere.vertices)   # welded, nothing split
    radial = unit(mesh.vertices)
    assert np.einsum("ij,ij->i", mesh.normals, radial).min() > 0.999
    np.testing.assert_allclose(np.linalg.norm(mesh.normals, axis=1), 1, atol=1e-12)
    assert mesh.skipped_degenerate == 0
    assert mesh.source_sha256 == sha256_file(path)
    assert mesh.uvs is None and mesh.name == "sphere"


def test_obj_file_normals_are_kept(tmp_path):
    path = tmp_path / "tri.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0.6 0.8\nvn 0 0 1\nvn 0.6 0 0.8\n"
                    "vt 0 0\nvt 1 0\nvt 0 1\nf 1/1/1 2/2/2 3/3/3\n")
    mesh = load_mesh(path)
    order = np.argsort(mesh.vertices[:, 0] + 2 * mesh.vertices[:, 1])  # (0,0),(1,0),(0,1)
    np.testing.assert_allclose(mesh.normals[order], [[0, 0.6, 0.8], [0, 0, 1], [0.6, 0, 0.8]],
                               atol=1e-12)
    np.testing.assert_allclose(mesh.uvs[order], [[0, 0], [1, 0], [0, 1]], atol=1e-12)


def test_obj_without_normals_gets_computed_ones(tmp_path):
    path = tmp_path / "tri.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    mesh = load_mesh(path)
    np.testing.assert_allclose(mesh.normals, [[0, 0, 1]] * 3, atol=1e-12)


def test_uv_seams_are_not_welded(tmp_path):
    # two triangles sharing positions along an edge, with different UVs there
    path = tmp_path / "seam.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n"
                    "vt 0 0\nvt 0.4 0\nvt 0.4 0.4\nvt 0.6 0.6\nvt 1 1\nvt 0.6 1\n"
                    "f 1/1 2/2 3/3\nf 1/4 3/5 4/6\n")
    mesh = load_mesh(path)
    assert len(mesh.vertices) == 6
    # the seam is no crease: both sides of it share one smooth normal
    np.testing.assert_allclose(mesh.normals, [[0, 0, 1]] * 6, atol=1e-12)


# ----------------------------------------------------------------------------- glTF scenes

def rotation(axis, degrees):
    return trimesh.transformations.rotation_matrix(np.radians(degrees), axis)


def test_gltf_scene_with_two_transformed_nodes(tmp_path):
    box = trimesh.creation.box(extents=(1, 2, 3))
    box = trimesh.Trimesh(box.vertices, box.faces, process=False)
    box_normals = box.vertex_normals.copy()             # written to the file as NORMAL
    tet = trimesh.creation.icosphere(subdivisions=1)
    tet = trimesh.Trimesh(tet.vertices, tet.faces, vertex_normals=unit(tet.vertices),
                          process=False)
    T1 = trimesh.transformations.translation_matrix([5, 0, 0]) @ rotation([0, 0, 1], 30)
    T2 = (trimesh.transformations.translation_matrix([0, -3, 1]) @ rotation([1, 1, 0], 70)
          @ np.diag([2.0, 0.5, 1.0, 1.0]))            # non-uniform scale: normals need M^-T
    scene = trimesh.Scene()
    scene.add_geometry(box, node_name="a", geom_name="box", transform=T1)
    scene.add_geometry(tet, node_name="b", geom_name="ball", transform=T2)
    path = tmp_path / "scene.glb"
    path.write_bytes(scene.export(file_type="glb"))

    mesh = load_mesh(path)
    assert len(mesh.faces) == len(box.faces) + len(tet.faces)
    want_v = np.concatenate([trimesh.transform_points(box.vertices, T1),
                             trimesh.transform_points(tet.vertices, T2)])
    want_n = np.concatenate([unit(box_normals @ np.linalg.inv(T1[:3, :3])),
                             unit(tet.vertex_normals @ np.linalg.inv(T2[:3, :3]))])
    # match vertices by position (the loader may reorder); float32 storage in the file
    d = np.linalg.norm(mesh.vertices[:, None] - want_v[None], axis=2)
    hit = d.argmin(axis=0)
    assert d.min(axis=0).max() < 1e-5
    assert len(np.unique(hit)) == len(want_v) == len(mesh.vertices)
    # the file's normals (the box's are trimesh's corner averages, not flat: they really came
    # from the file), transformed by M^-T and renormalised
    np.testing.assert_allclose(mesh.normals[hit], want_n, atol=1e-5)
    ball_v = want_v[len(box.vertices):]
    hit = hit[len(box.vertices):]
    # faces still wind outwards after the transforms
    centre = ball_v.mean(axis=0)
    ball_faces = np.isin(mesh.faces, hit).all(axis=1)
    fc = mesh.vertices[mesh.faces[ball_faces]].mean(axis=1)
    assert (np.einsum("ij,ij->i", mesh.face_normals[ball_faces], fc - centre) > 0).all()


def test_gltf_mirroring_transform_keeps_faces_outward(tmp_path):
    ball = trimesh.creation.icosphere(subdivisions=1)
    scene = trimesh.Scene()
    scene.add_geometry(ball, node_name="m", transform=np.diag([-1.0, 1, 1, 1]))
    path = tmp_path / "mirror.glb"
    path.write_bytes(scene.export(file_type="glb"))
    mesh = load_mesh(path)
    fc = mesh.vertices[mesh.faces].mean(axis=1)
    assert (np.einsum("ij,ij->i", mesh.face_normals, fc) > 0).all()
    assert np.einsum("ij,ij->i", mesh.normals, unit(mesh.vertices)).min() > 0.9


def read_glb_texcoords(path):
    """TEXCOORD_0 exactly as stored in a .glb (glTF convention, v down)."""
    data = path.read_bytes()
    json_len = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20:20 + json_len])
    bin_start = 20 + json_len + 8
    acc = doc["accessors"][doc["meshes"][0]["primitives"][0]["attributes"]["TEXCOORD_0"]]
    view = doc["bufferViews"][acc["bufferView"]]
    offset = bin_start + view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    return np.frombuffer(data, dtype=np.float32, count=2 * acc["count"], offset=offset).reshape(-1, 2)


def test_glb_uv_round_trip(tmp_path):
    verts = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=np.float64)
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    uv = np.array([[0.125, 0.25], [0.875, 0.25], [0.875, 0.625], [0.125, 0.625]])  # OpenGL, v up
    tm = trimesh.Trimesh(verts, faces, visual=trimesh.visual.TextureVisuals(uv=uv), process=False)
    path = tmp_path / "quad.glb"
    path.write_bytes(tm.export(file_type="glb"))
    stored = read_glb_texcoords(path)
    # the file holds glTF's convention: v pointing down
    np.testing.assert_allclose(np.sort(stored[:, 1]), np.sort(1 - uv[:, 1]), atol=1e-7)
    mesh = load_mesh(path)
    assert mesh.uvs is not None
    got = {tuple(np.round(v, 6)): t for v, t in zip(mesh.vertices, mesh.uvs)}
    for v, t in zip(verts, uv):
        np.testing.assert_allclose(got[tuple(np.round(v, 6))], t, atol=1e-7)
    # and back out through to_trimesh: the same OpenGL UVs
    back = to_trimesh(mesh)
    np.testing.assert_allclose(back.visual.uv, mesh.uvs)
    np.testing.assert_allclose(back.vertex_normals, mesh.normals)


def test_scene_with_a_part_without_uvs_drops_uvs(tmp_path):
    a = trimesh.creation.box()
    a = trimesh.Trimesh(a.vertices, a.faces, process=False,
                        visual=trimesh.visual.TextureVisuals(uv=np.full((8, 2), 0.5)))
    b = trimesh.creation.box()
    scene = trimesh.Scene([a, b])
    path = tmp_path / "mixed.glb"
    path.write_bytes(scene.export(file_type="glb"))
    mesh = load_mesh(path)
    assert mesh.uvs is None
    assert len(mesh.faces) == 24


@pytest.mark.parametrize("ext", ["obj", "ply", "off", "stl"])
def test_formats_load_the_same_surface(tmp_path, ext):
    sphere = trimesh.creation.icosphere(subdivisions=2)
    path = tmp_path / f"s.{ext}"
    sphere.export(path)
    mesh = load_mesh(path)
    assert len(mesh.faces) == len(sphere.faces)
    assert len(mesh.vertices) == len(sphere.vertices)
    assert abs(to_trimesh(mesh).area - sphere.area) < 1e-5
    assert mesh.faces.dtype == np.int64 and mesh.vertices.dtype == np.float64


# ---------------------------------------------------------------------------- bad input

def raises(path, *words):
    with pytest.raises(UserError) as info:
        load_mesh(path)
    msg = str(info.value)
    assert "\n" not in msg and str(path) in msg, msg
    for w in words:
        assert w in msg.lower(), msg
    return msg


def test_missing_file(tmp_path):
    raises(tmp_path / "nope.obj", "no such file")


def test_unsupported_extension(tmp_path):
    p = tmp_path / "mesh.xyz"
    p.write_text("1 2 3\n")
    raises(p, "unsupported")


def test_empty_file(tmp_path):
    p = tmp_path / "empty.ply"
    p.write_bytes(b"")
    raises(p, "empty")


@pytest.mark.parametrize("ext", ["obj", "ply", "glb", "stl", "off"])
def test_garbage_bytes(tmp_path, ext):
    p = tmp_path / f"garbage.{ext}"
    p.write_bytes(bytes(np.random.default_rng(3).integers(0, 256, 3000, dtype=np.uint8)))
    with pytest.raises(UserError) as info:
        load_mesh(p)
    assert str(p) in str(info.value) and "\n" not in str(info.value)


def gltf1_document(body_length: int, buffer_uri: str | None = None) -> dict:
    """A glTF 1.0 document of one triangle (objects keyed by id), its binary body laid out as
    `gltf1_body`: a PNG image first, as real 1.0 assets often do, then positions and indices."""
    buffer = {"byteLength": body_length, **({"uri": buffer_uri} if buffer_uri else {})}
    return {"asset": {"version": "1.0"}, "buffers": {"binary_glTF": buffer},
            "bufferViews": {"pos": {"buffer": "binary_glTF", "byteOffset": 68, "byteLength": 36},
                            "idx": {"buffer": "binary_glTF", "byteOffset": 104, "byteLength": 6}},
            "accessors": {"p": {"bufferView": "pos", "componentType": 5126, "count": 3, "type": "VEC3"},
                          "i": {"bufferView": "idx", "componentType": 5123, "count": 3, "type": "SCALAR"}},
            "meshes": {"m": {"primitives": [{"attributes": {"POSITION": "p"}, "indices": "i"}]}},
            "nodes": {"n": {"meshes": ["m"]}}, "scenes": {"s": {"nodes": ["n"]}}, "scene": "s"}


def gltf1_body() -> bytes:
    png = b"\x89PNG\r\n\x1a\n" + bytes(60)               # 68 bytes: the image's first
    positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32).tobytes()
    return png + positions + np.array([0, 1, 2, 0], np.uint16).tobytes()


def test_a_gltf_1_binary_is_named_with_its_conversion(tmp_path):
    """KHR_binary_glTF (GLB version 1): header, content length, content format 0, JSON, body.
    Read as glTF 2.0 chunks its body's PNG signature is a length of 1,196,314,761 bytes."""
    body = gltf1_body()
    text = json.dumps(gltf1_document(len(body))).encode()
    text += b" " * (-len(text) % 4)
    p = tmp_path / "old.glb"
    p.write_bytes(struct.pack("<4sIIII", b"glTF", 1, 20 + len(text) + len(body), len(text), 0) + text + body)
    msg = raises(p, "gltf 1.0", "gltf-pipeline", "2.0")
    assert "corrupt" not in msg and "1,196,314,761" not in msg
    assert "`npx gltf-pipeline -i old.glb -o old-gltf2.glb`" in msg


@pytest.mark.parametrize("version", ["1.0", "1.0.1", "0.8"])
def test_a_gltf_1_json_is_named_with_its_conversion(tmp_path, version):
    import base64

    body = gltf1_body()
    doc = gltf1_document(len(body), "data:application/octet-stream;base64," + base64.b64encode(body).decode())
    doc["asset"]["version"] = version
    p = tmp_path / "old.gltf"
    p.write_text(json.dumps(doc))
    msg = raises(p, f"gltf {version}", "gltf-pipeline")
    assert "`npx gltf-pipeline -i old.gltf -o old-gltf2.glb`" in msg
    del doc["asset"]                                       # 1.0 without asset: its layout says
    p.write_text(json.dumps(doc))
    raises(p, "gltf 1.0", "gltf-pipeline")


def test_a_gltf_2_asset_that_says_1_0_is_named_too(tmp_path):
    """A document that reads as 2.0 but says asset.version 1.0 is refused as 1.0, not baked."""
    mesh = trimesh.Trimesh([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2]], process=False)
    data = mesh.export(file_type="gltf", embed_buffers=True)
    doc = json.loads(data["model.gltf"])
    assert doc["asset"]["version"] == "2.0"
    doc["asset"]["version"] = "1.0"
    p = tmp_path / "says-1.gltf"
    p.write_text(json.dumps(doc))
    raises(p, "gltf 1.0")
    doc["asset"]["version"] = "2.0"
    p.write_text(json.dumps(doc))
    assert len(load_mesh(p).faces) == 1


def test_obj_without_faces(tmp_path):
    p = tmp_path / "nofaces.obj"
    p.write_text("# nothing but a comment\n")
    raises(p, "no faces")


def test_point_cloud_ply(tmp_path):
    p = tmp_path / "cloud.ply"
    pts = np.random.default_rng(0).random((50, 3))
    p.write_text("ply\nformat ascii 1.0\nelement vertex 50\nproperty float x\nproperty float y\n"
                 "property float z\nend_header\n" + "".join(f"{a} {b} {c}\n" for a, b, c in pts))
    raises(p, "point cloud")


def test_point_cloud_obj(tmp_path):
    p = tmp_path / "cloud.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    msg = raises(p)
    assert "point cloud" in msg.lower() or "no faces" in msg.lower()


def test_nan_vertex(tmp_path):
    p = tmp_path / "nan.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv nan 1 0\nv 0 0 1\nf 1 2 3\nf 1 2 4\n")
    raises(p, "nan")


def test_inf_vertex(tmp_path):
    p = tmp_path / "inf.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv inf 1 0\nf 1 2 3\n")
    raises(p, "infinite")


def test_degenerate_faces_skipped_and_counted(tmp_path):
    p = tmp_path / "degen.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 2 0 0\nv 1 0 0\n"
                 "f 1 2 3\n"        # fine
                 "f 1 2 4\n"        # collinear: zero area
                 "f 2 5 3\n"        # 2 and 5 are the same point: repeated after welding
                 "f 3 3 1\n")       # repeated index
    mesh = load_mesh(p)
    assert len(mesh.faces) == 1 and mesh.skipped_degenerate == 3
    assert len(mesh.vertices) == 3                      # unused vertices dropped


def test_all_faces_degenerate(tmp_path):
    p = tmp_path / "alldegen.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\nf 1 1 2\n")
    raises(p, "degenerate")


def test_real_head_scan_keeps_its_uvs_and_normals(shared_data):
    from baker.uvs.plan import uv_problems
    path = shared_data / "leeperrysmith_head.glb"
    mesh = load_mesh(path)
    assert len(mesh.faces) == 17_684 and mesh.skipped_degenerate == 0
    assert mesh.uvs is not None and mesh.uvs.min() >= 0 and mesh.uvs.max() <= 1
    np.testing.assert_allclose(np.linalg.norm(mesh.normals, axis=1), 1, atol=1e-6)
    # its normals are the file's, close to (but not) the smooth normals of the surface
    fn = mesh.face_normals
    agree = np.einsum("ij,ij->i", mesh.normals[mesh.faces[:, 0]], fn)
    assert np.median(agree) > 0.95
    # its UV layout folds over itself in a few small places: a bake rebuilds it
    assert uv_problems(mesh) == "overlapping"


def test_crease_angle_out_of_range(tmp_path):
    p = tmp_path / "tri.obj"
    p.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(UserError, match="crease"):
        load_mesh(p, crease_angle=-5)


def _check_coordinates_reference(vertices, where):
    """baker.meshes.load.check_coordinates before it read only column minima and maxima (the seed's
    elementwise version): the messages the fast one must give."""
    from baker.common.checks import MAX_COORDINATE
    from baker.meshes.load import _finite32, MIN_EXTENT

    bad = ~_finite32(vertices).all(axis=1)
    if bad.any():
        first = int(np.flatnonzero(bad)[0])
        raise UserError(f"{where}: {int(bad.sum())} vertices are NaN, infinite or beyond "
                        f"float32's range (the first is vertex {first + 1})")
    largest = float(np.abs(vertices).max()) if len(vertices) else 0.0
    if largest > MAX_COORDINATE:
        raise UserError(f"{where}: a coordinate is {largest:.3g}, beyond ±{MAX_COORDINATE:g} where "
                        "float32 geometry is meaningless; scale the mesh down")
    extent = float(np.ptp(vertices, axis=0).max()) if len(vertices) else 0.0
    if 0 < extent < MIN_EXTENT:
        raise UserError(f"{where}: the mesh is {extent:.3g} across, below {MIN_EXTENT:g} where "
                        "float32 geometry is meaningless; scale the mesh up")


@pytest.mark.parametrize("seed", range(40))
def test_check_coordinates_gives_the_elementwise_messages(seed):
    """NaN, ±inf, beyond float32 (1e39, 3.4028235e38 and its neighbour that rounds to inf),
    beyond ±1e18, tiny meshes, -0.0 and empty arrays: the same error (or none) as the
    elementwise check."""
    from baker.meshes.load import check_coordinates

    rng = np.random.default_rng(seed)
    n = int(rng.integers(0, 30))
    v = rng.normal(size=(n, 3)) * 10.0 ** int(rng.integers(-25, 3))
    specials = [np.nan, np.inf, -np.inf, 1e39, -3.4028235e38, 3.4028235677973366e38,
                2e18, -1e18, 1e18 * (1 + 2 ** -52), -0.0, 1e-300]
    for _ in range(int(rng.integers(0, 4))):
        if n:
            v[rng.integers(0, n), rng.integers(0, 3)] = specials[int(rng.integers(0, len(specials)))]
    messages = []
    for check in (_check_coordinates_reference, check_coordinates):
        try:
            check(v, "m.obj")
            messages.append(None)
        except UserError as exc:
            messages.append(str(exc))
    assert messages[0] == messages[1]
