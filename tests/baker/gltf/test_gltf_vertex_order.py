"""mesh.glb keeps the asset's vertex order where nothing forces a split (baker.gltf.glb
.in_source_order): a grid stored in a shuffled order comes back byte for byte, and a cube of
shared corners, which its crease normals and atlas must split, still gets its splits, in the
order of first use as before.  The maps do not depend on the order."""

from __future__ import annotations

import numpy as np
import pytest

from baker.bundle.read import read_bundle
from baker.gltf.glb import in_source_order, unique_corners
from baker.pipeline.bake import bake_file
from gltf_validation import assert_valid_gltf
from scenes import gltf_scene
from test_gltf_asset import attribute, doc_of

RES, RAYS = 32, 8


def bake(tmp_path, name: str, data: bytes, **options):
    path = tmp_path / f"{name}.glb"
    path.write_bytes(data)
    return path, read_bundle(bake_file(path, tmp_path / f"{name}.vm", resolution=RES, rays=RAYS, **options))


def primitive(path, mesh: int = 0) -> tuple[dict, dict]:
    """(attribute name -> values, indices) of a GLB's first primitive of `mesh`, read with pygltflib."""
    prim = doc_of(path)["meshes"][mesh]["primitives"][0]
    return ({k: attribute(path, a) for k, a in prim["attributes"].items()},
            attribute(path, prim["indices"]).reshape(-1))


def test_a_grid_that_needs_no_split_keeps_its_vertex_order_byte_for_byte(tmp_path):
    path, b = bake(tmp_path, "grid", gltf_scene.shuffled_grid_glb(), uv="keep")
    out = b.path / "mesh.glb"
    assert_valid_gltf(out)
    src, src_indices = primitive(path)
    dst, dst_indices = primitive(out)
    assert set(dst) == set(src) | {"TANGENT"}
    for name, values in src.items():
        assert dst[name].dtype == values.dtype and dst[name].tobytes() == values.tobytes(), name
    assert dst_indices.tobytes() == src_indices.tobytes()
    # the order of first use is another order: the shuffle is seen
    first_use = np.unique(src_indices, return_index=True)[1].argsort()
    assert not np.array_equal(first_use, np.arange(len(first_use)))


def test_a_cube_of_shared_corners_still_splits_in_first_use_order(tmp_path):
    path, b = bake(tmp_path, "cube", gltf_scene.shared_cube_glb())
    out = b.path / "mesh.glb"
    assert_valid_gltf(out)
    src, src_indices = primitive(path)
    dst, dst_indices = primitive(out)
    assert len(src["POSITION"]) == 8 and len(dst["POSITION"]) == 24       # 3 faces meet at a corner
    np.testing.assert_array_equal(dst["POSITION"][dst_indices], src["POSITION"][src_indices])
    # first use: output vertex k first appears in the index list before vertex k + 1
    first = np.unique(dst_indices, return_index=True)[1]
    assert (np.diff(first) > 0).all()
    normals = dst["NORMAL"][dst_indices].reshape(-1, 3, 3)
    assert (np.abs(normals - normals[:, :1]) < 1e-6).all()                 # flat: one normal per face


def test_the_maps_do_not_depend_on_the_vertex_order(tmp_path):
    """The same grid stored in two orders bakes the same maps (and the same mesh as read back, up
    to the order)."""
    _, one = bake(tmp_path, "one", gltf_scene.shuffled_grid_glb(seed=1), uv="keep")
    _, two = bake(tmp_path, "two", gltf_scene.shuffled_grid_glb(seed=2), uv="keep")
    np.testing.assert_array_equal(one.visibility, two.visibility)
    np.testing.assert_array_equal(one.bent, two.bent)
    np.testing.assert_array_equal(one.coverage, two.coverage)
    a, b = one.mesh(), two.mesh()
    assert {tuple(r) for r in a.vertices} == {tuple(r) for r in b.vertices}
    np.testing.assert_array_equal(a.vertices[a.faces], b.vertices[b.faces])


@pytest.mark.parametrize("split", [False, True])
def test_in_source_order(split):
    """Without a split: the vertices sorted by source vertex (gaps of unused source vertices
    closed), the corners pointing at the same source vertices; with one: unchanged."""
    rng = np.random.default_rng(4)
    source = rng.permutation(np.repeat(np.arange(0, 40, 2), 3))            # 20 used of 40, 3 corners each
    tangent = source % 7 if not split else np.where(np.arange(len(source)) == 5, 99, source % 7)
    first, inverse = unique_corners([source], [tangent])
    got_first, got_inverse = in_source_order(first, inverse, source)
    if split:
        assert len(first) == 21
        np.testing.assert_array_equal(got_first, first)
        np.testing.assert_array_equal(got_inverse, inverse)
        return
    assert len(first) == 20
    np.testing.assert_array_equal(source[got_first], np.arange(0, 40, 2))
    np.testing.assert_array_equal(source[got_first][got_inverse], source)
    np.testing.assert_array_equal(tangent[got_first][got_inverse], tangent)


def test_the_single_node_file_keeps_the_baked_order_where_tangents_split_nothing(tmp_path):
    """An OBJ's mesh.glb: the baked vertices in their order when every corner of a vertex has
    the same tangent, as without tangents."""
    from baker.common.images import write_png
    from baker.gltf.writer import write_glb
    from baker.meshes.load import load_mesh

    path = tmp_path / "quad.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 1 0 1\nv 0 0 1\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n"
                    "f 3/3 4/4 1/1\nf 1/1 2/2 3/3\n")
    mesh = load_mesh(path)
    write_png(tmp_path / "ao.png", np.full((8, 8), 0.5), bits=16, colour="linear")
    plain, tangent = tmp_path / "plain.glb", tmp_path / "tangent.glb"
    write_glb(plain, None, tmp_path / "ao.png", asset=mesh)
    write_glb(tangent, None, tmp_path / "ao.png", asset=mesh,
              corner_tangents=np.zeros((len(mesh.faces), 3, 4)) + [1.0, 0, 0, 1])
    (a, ia), (t, it) = primitive(plain), primitive(tangent)
    assert a["POSITION"].tobytes() == t["POSITION"].tobytes() and ia.tobytes() == it.tobytes()
    np.testing.assert_array_equal(a["POSITION"], np.asarray(mesh.vertices, np.float32))
    assert_valid_gltf(tangent)
