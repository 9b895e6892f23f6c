"""The viewer applies the asset's normalTexture to the shading normal (shaders/mesh.frag.glsl's
NORMAL_MAP variant, viewer.numpy_shading.mapped_normal): a plane whose map tilts its normal by
a constant γ shows, in no-occlusion mode, (ρ/π)·E(n′) of the tilted normal n′ at every pixel;
without the map, E(N).  Meshes without a normalTexture draw as before (the golden frames)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from baker.common.images import read_image
from baker.environments import equirect
from baker.environments.envmap import load_environment
from baker.environments.irradiance import irradiance_map
from surfaces import normal_mapped_plane_gltf
from viewer import numpy_shading
from viewer.cli import main

pytestmark = pytest.mark.gl
SKY = Path(__file__).resolve().parents[1] / "golden" / "inputs" / "sky.exr"   # a sky with a sun
TILT = np.radians(50.0)


def tilt_rgb(gamma=TILT):
    n = np.array([np.sin(gamma), 0.0, np.cos(gamma)])          # toward +u (T = +X)
    return np.round((n + 1) / 2 * 255).astype(np.uint8)


def frame(tmp_path, gltf, name, mode="no-occlusion", rotation=0.0, *bake_flags):
    bundle = tmp_path / f"{name}.vm"
    if not bundle.exists():
        assert main(["bake", str(gltf), "-o", str(bundle), "--resolution", "32", "--rays", "16",
                     "--uv", "keep", "--quiet", *bake_flags]) == 0
    shot = tmp_path / f"{name}-{mode}.exr"
    assert main(["view", str(bundle), "--env", str(SKY), "--headless", "--size", "64x48",
                 "--mode", mode, "--msaa", "0", "--eye", "0,2.5,0.8", "--target", "0,0,0",
                 "--env-rotation", str(rotation), "--no-background", "--screenshot", str(shot)]) == 0
    return read_image(shot)[0]


def irradiance(normal, rotation_deg=0.0):
    """(1/π)·E(n) of the viewer's irradiance map of SKY (albedo 1: the plane's base colour)."""
    E = irradiance_map(load_environment(SKY).radiance)
    d = equirect.environment_lookup_direction(np.atleast_2d(normal), np.radians(rotation_deg))
    return equirect.sample_bilinear(E, d)[0] / np.pi


@pytest.mark.parametrize("rotation", [0.0, 210.0])
def test_a_constant_tilt_shows_the_tilted_normals_irradiance(tmp_path, rotation):
    image = np.tile(tilt_rgb(), (4, 4, 1))
    mapped = frame(tmp_path, normal_mapped_plane_gltf(tmp_path / "mapped.gltf", image), "mapped",
                   rotation=rotation)
    on = mapped[..., 3] == 1
    assert on.sum() > 500
    # n′ as the GPU holds the map (RGBA16F): the numpy twin, in the plane's frame T = +X, N = +Y
    twin = numpy_shading.mapped_normal(np.array([[0.0, 1, 0]]), np.array([[1.0, 0, 0, 1]]),
                                       np.array([[0.3, 0.6]]), image / 255.0)[0]
    exact = 2 * tilt_rgb().astype(float) / 255 - 1
    exact = np.array([exact[0], exact[2], -exact[1]]) / np.linalg.norm(exact)
    assert np.degrees(np.arccos(min(twin @ exact, 1.0))) < 0.05      # 8-bit in half floats
    want = irradiance(twin, rotation)
    np.testing.assert_allclose(mapped[on, :3], np.broadcast_to(want, (on.sum(), 3)), rtol=3e-3, atol=1e-3)
    # the same plane without a map shows E(+Y): a different colour (the test tells them apart).
    # (Not a map of 8-bit "flat" (128, 128, 255): its 0.3° tilt moves the lookup near the
    # equirect's pole, where the bilinear map changes by % across φ.)
    plain = frame(tmp_path, normal_mapped_plane_gltf(tmp_path / "flat.gltf", None), "flat",
                  rotation=rotation)
    np.testing.assert_allclose(plain[on, :3], np.broadcast_to(irradiance([0.0, 1, 0], rotation),
                                                              (on.sum(), 3)), rtol=3e-3, atol=1e-3)
    assert np.abs(want - irradiance([0.0, 1, 0], rotation)).max() > 0.05 * want.max()


def test_a_zero_scale_flattens_the_map_and_vm_shows_the_tilted_bake(tmp_path):
    """scale 0 flattens the map to N (glTF: n_t = normalize((2 rgb − 1)·(0, 0, 1))); in vm mode
    the maps baked with the tilt differ from the flattened bake's."""
    image = np.tile(tilt_rgb(), (4, 4, 1))
    zero = frame(tmp_path, normal_mapped_plane_gltf(tmp_path / "zero.gltf", image, scale=0.0), "zero")
    on = zero[..., 3] == 1
    np.testing.assert_allclose(zero[on, :3], np.broadcast_to(irradiance([0.0, 1, 0]), (on.sum(), 3)),
                               rtol=3e-3, atol=1e-3)
    mapped = normal_mapped_plane_gltf(tmp_path / "mapped.gltf", image)
    flat_tilted = frame(tmp_path, mapped, "mapped", mode="vm")
    flat_plain = frame(tmp_path, normal_mapped_plane_gltf(tmp_path / "z2.gltf", image, scale=0.0),
                       "z2", mode="vm")
    # vm: V and B come from the maps (baked with the normal map): the tilted bake differs
    assert np.abs(flat_tilted[on, :3] - flat_plain[on, :3]).max() > 1e-3


def test_a_bundle_without_tangents_gets_mikktspace_frames(tmp_path, monkeypatch):
    """--no-tangent-space still writes TANGENT where a material has a normalTexture (glTF: a
    map without them leaves the frames to the client); a mesh.glb without them (an older
    bundle: its TANGENT hidden from the reader here) gets MikkTSpace's from the viewer
    (T = +X here), which draws the same frame."""
    from baker.gltf import materials
    from baker.gltf.readback import load_bundle_tangents

    image = np.tile(tilt_rgb(), (4, 4, 1))
    path = normal_mapped_plane_gltf(tmp_path / "mapped.gltf", image)
    with_tangents = frame(tmp_path, path, "with")
    no_maps = tmp_path / "without.vm"
    assert main(["bake", str(path), "-o", str(no_maps), "--resolution", "32", "--rays", "16",
                 "--uv", "keep", "--quiet", "--no-tangent-space"]) == 0
    assert not (no_maps / "bent_normals_tangent.png").exists()
    assert load_bundle_tangents(no_maps / "mesh.glb") is not None
    hidden = []
    monkeypatch.setattr(materials, "load_bundle_tangents", lambda path: hidden.append(path))
    without = frame(tmp_path, path, "without", "no-occlusion", 0.0)
    assert hidden                        # the viewer asked, and made its own frames
    np.testing.assert_allclose(without, with_tangents, rtol=1e-5, atol=1e-6)
