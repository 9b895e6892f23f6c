"""Tangent-space bent normals end to end: what a bake writes (bent_normals_tangent.png/.exr and
mesh.glb's TANGENT) decodes, with nothing but those files, to the bundle's object-space map.

An engine reads mesh.glb's TANGENT and NORMAL, interpolates them per pixel and decodes the map
with them; here that is baker.texels.tangent_space.texel_frames on the TANGENT read back from the glb.
"""

from __future__ import annotations

import numpy as np
import pytest

from baker.pipeline.bake import bake_file
from baker.bundle.read import read_bundle
from baker.gltf.readback import load_bundle_tangents
from baker.common.images import read_image
from baker.meshes.mesh import Mesh
from baker.texels.tangent_space import (TANGENT_EXR, TANGENT_PNG, tangent_from_png_pixels, texel_frames, to_object_space)
from gltf_validation import assert_valid_gltf
from scenes.analytic import open_plane, sphere_over_plane
from scenes.gltf_scene import write_scene

R = 64


def _decoded(bundle, name: str, convention: str) -> tuple[np.ndarray, np.ndarray]:
    """(object-space bent map decoded from the tangent map file `name`, mask) using mesh.glb."""
    tm = bundle.mesh()
    mesh = Mesh(vertices=np.asarray(tm.vertices, np.float64), faces=np.asarray(tm.faces, np.int64),
                normals=np.asarray(tm.vertex_normals, np.float64),
                uvs=np.asarray(tm.visual.uv, np.float64), name="bundle", source_sha256="",
                skipped_degenerate=0)
    tangents = load_bundle_tangents(bundle.path / "mesh.glb")
    assert tangents is not None, "mesh.glb has no TANGENT"
    frames = texel_frames(mesh, tangents[mesh.faces], bundle.resolution)
    pixels = _pixels(bundle.path / name)
    decoded = to_object_space(np.asarray(pixels, np.float64)[..., :3], frames, convention)
    return decoded, frames.valid & bundle.coverage


def _pixels(path) -> np.ndarray:
    """The tangent-space vectors a file holds: the EXR's floats, the PNG's 16-bit codes decoded
    (OpenImageIO; Pillow reads 16-bit RGB PNGs as 8-bit)."""
    if path.suffix == ".exr":
        return read_image(path)[0][..., :3].astype(np.float64)
    codes = np.round(read_image(path)[0][..., :3].astype(np.float64) * 65535).astype(np.uint16)
    return tangent_from_png_pixels(codes)


@pytest.fixture(scope="module")
def scene_bundle(tmp_path_factory):
    folder = tmp_path_factory.mktemp("tangents")
    source = write_scene(folder / "scene.glb")
    return read_bundle(bake_file(source, folder / "scene.vm", resolution=R, rays=16))


@pytest.mark.parametrize("name, bound", [
    (TANGENT_PNG, 2 * np.sqrt(3) / 65535 + 1e-5),   # 16-bit quantisation, float32 TANGENT
    (TANGENT_EXR, 1e-5),                            # float32
])
def test_the_written_tangent_map_decodes_to_the_object_space_map(scene_bundle, name, bound):
    decoded, mask = _decoded(scene_bundle, name, "opengl")
    assert mask.sum() > 0.3 * R * R
    error = np.linalg.norm(decoded[mask] - scene_bundle.bent[mask], axis=-1)
    assert error.max() <= bound, error.max()
    # and within 8-bit quantisation once the 16-bit map is re-quantised to 8 bits
    assert error.max() <= np.sqrt(3) / 255


def test_decoding_needs_the_right_frames(scene_bundle):
    """The check above can fail: with the handedness ignored the decode is far off."""
    decoded, mask = _decoded(scene_bundle, TANGENT_EXR, "directx")   # green read flipped
    error = np.linalg.norm(decoded[mask] - scene_bundle.bent[mask], axis=-1)
    assert error.max() > 0.05


def test_the_bundle_glb_with_tangents_is_valid(scene_bundle):
    assert scene_bundle.meta["normal_convention"] == "opengl"
    assert_valid_gltf(scene_bundle.path / "mesh.glb")


def test_a_curved_mesh_with_seams_round_trips(tmp_path):
    """A sphere (xatlas charts: seams, mirrored charts possible) over a plane."""
    src = tmp_path / "s.glb"
    sphere_over_plane().export(src)
    bundle = read_bundle(bake_file(src, tmp_path / "s.vm", resolution=R, rays=16, uv="atlas"))
    decoded, mask = _decoded(bundle, TANGENT_PNG, "opengl")
    error = np.linalg.norm(decoded[mask] - bundle.bent[mask], axis=-1)
    assert error.max() <= 2 * np.sqrt(3) / 65535 + 1e-5, error.max()


def test_a_flat_open_plane_is_neutral(tmp_path):
    """--ao-only stores B = N, which is (0, 0, 1) in tangent space: (0.5, 0.5, 1.0) exactly."""
    src = tmp_path / "p.glb"
    open_plane().export(src)
    bundle = read_bundle(bake_file(src, tmp_path / "p.vm", resolution=32, rays=4, ao_only=True))
    codes = np.round(read_image(bundle.path / TANGENT_PNG)[0] * 65535).astype(np.int64)
    assert (codes[bundle.coverage] == [32768, 32768, 65535]).all()


def test_directx_flips_green_only(tmp_path):
    src = tmp_path / "s.glb"
    sphere_over_plane().export(src)
    gl = read_bundle(bake_file(src, tmp_path / "gl.vm", resolution=32, rays=8))
    dx = read_bundle(bake_file(src, tmp_path / "dx.vm", resolution=32, rays=8,
                               normal_convention="directx"))
    a, _ = read_image(gl.path / TANGENT_EXR)
    b, _ = read_image(dx.path / TANGENT_EXR)
    assert np.array_equal(a[..., 0], b[..., 0]) and np.array_equal(a[..., 2], b[..., 2])
    assert np.array_equal(a[..., 1], -b[..., 1])


def test_object_space_only_writes_no_tangent_maps(tmp_path):
    src = tmp_path / "s.glb"
    sphere_over_plane().export(src)
    bundle = read_bundle(bake_file(src, tmp_path / "o.vm", resolution=32, rays=8,
                                   tangent_space=False))
    assert not (bundle.path / TANGENT_PNG).exists() and not (bundle.path / TANGENT_EXR).exists()
    assert load_bundle_tangents(bundle.path / "mesh.glb") is None
    assert "normal_convention" not in bundle.meta
    assert_valid_gltf(bundle.path / "mesh.glb")


def test_a_big_bake_keeps_a_slim_gbuffer_for_the_frames(tmp_path, monkeypatch):
    """Over KEEP_GBUFFER the bake hands the writer GBuffer.for_frames (float32
    barycentrics) instead of rasterising again: one rasterisation, and the tangent maps of a
    whole kept G-buffer within float32 rounding (PNG codes at most one step apart)."""
    import baker.pipeline.bake as bake
    import baker.texels.tangent_space as tangent_space

    source = tmp_path / "scene.glb"
    sphere_over_plane().export(source)
    whole = read_bundle(bake_file(source, tmp_path / "whole.vm", resolution=R, rays=8))
    calls = []
    real = tangent_space.rasterize
    monkeypatch.setattr(tangent_space, "rasterize", lambda *a: calls.append(a) or real(*a))
    monkeypatch.setattr(bake, "KEEP_GBUFFER", 0)
    slim = read_bundle(bake_file(source, tmp_path / "slim.vm", resolution=R, rays=8))
    assert calls == []                                  # the writer did not rasterise again
    for name, step in ((TANGENT_EXR, 1e-6), (TANGENT_PNG, 1.0 / 65535 + 1e-9)):
        a, b = (read_image(bundle.path / name)[0] for bundle in (whole, slim))
        assert np.abs(a.astype(np.float64) - b).max() <= step
    np.testing.assert_array_equal(read_image(whole.path / "visibility.exr")[0],
                                  read_image(slim.path / "visibility.exr")[0])
