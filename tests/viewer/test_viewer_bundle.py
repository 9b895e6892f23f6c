"""The baker–viewer boundary on a real bundle: the face mask (256², 16 rays) in the interior.

baker.shading.shade evaluates the seed's model in texture space, (ρ/π)·V·E(R_y(−α) B), and stores
it in the bundle; the viewer's `vm` mode evaluates the same per fragment, from the VM texture
and the irradiance map, and its `shaded` mode shows the stored map.  Both frames must agree,
which holds only if the two sides read the maps the same way up (row 0 = top = v = 1, the
glTF v flip) and turn the environment the same way.  Controls: the map shaded at −α must
disagree clearly; the same again without occlusion, with the interpolated normals (the mask
faces +Z and curves away from it: most normals are far from +Y).

The environment is the library's interior: lit from the side, so a turn of 140° changes the
shading by several times its size.  (Overcast barely changes with azimuth, so it cannot show
the sign; under the clear sky's sun the two sides differ by ~2.5 % for a reason that is not a
bug: with 16 rays a texel's B is noisy, and E of the re-normalised interpolated B is not the
interpolated E of the B's where E is nearly linear in n, as on the sunlit side.)  The two
sides interpolate different things (per texel vs per fragment), a difference that halves
with each doubling of the resolution: ~1.8 % at 64², ~0.8 % at 128², ~0.4 % at 256² (no
occlusion); 256² bakes in about a second.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from baker.bundle import shaded as shaded_store
from baker.shading import shade as shading
from baker.bundle.read import read_bundle
from baker.environments.envmap import load_environment
from baker.common.images import write_exr
from baker.environments.irradiance import irradiance_map
from viewer import headless
from viewer import scene as scenes
from viewer.view_data import ViewSettings

pytestmark = pytest.mark.gl
ALPHA_DEG = 70.0
ALBEDO = 0.8
SIZE = (256, 256)
TOLERANCE = 0.01   # mean relative difference over mesh pixels


@pytest.fixture(scope="module")
def real(tmp_path_factory):
    """A baked face-mask bundle, the interior as an EXR, its exact irradiance, and stored vm maps."""
    from baker.pipeline.bake import bake_file
    from scenes.environments import PROFILES
    from scenes.library import scene_path

    tmp = tmp_path_factory.mktemp("real-bundle")
    with pytest.MonkeyPatch.context() as mp:  # the session's scene cache (conftest), not ~
        mp.setenv("VISMAP_CACHE", str(tmp_path_factory.getbasetemp() / "vismap-cache"))
        bundle_path = bake_file(scene_path("face-mask"), tmp / "m.vm", resolution=256, rays=16, force=True)
    env_path = tmp / "interior.exr"
    write_exr(env_path, PROFILES["interior"](32))
    env = load_environment(env_path)
    E = irradiance_map(env.radiance)  # what the viewer computes on load without --irradiance
    bundle = read_bundle(bundle_path)
    maps = {}
    for sign in (+1, -1):
        alpha = math.radians(sign * ALPHA_DEG)
        maps["vm", sign] = shading.shade_vm(bundle, E, alpha, ALBEDO)
        maps["no-occlusion", sign] = shading.shade_no_occlusion(bundle, E, alpha, ALBEDO)
        shaded_store.store_shaded(bundle_path, env.sha256, sign * ALPHA_DEG, "vm", maps["vm", sign],
                             {"albedo": ALBEDO}, png=False)
    return {"bundle": bundle_path, "env": env_path, "maps": maps}


@pytest.fixture(scope="module")
def viewer(ctx, real):
    scene = scenes.load_scene(real["bundle"], real["env"])
    # the stored map at +α, found by the key the CLI uses (environment hash, rotation, model)
    scene.data.shaded["shaded"] = scenes.shaded_map(scene, "shaded", ALPHA_DEG, ALBEDO)
    v = headless.HeadlessViewer(scene.data, size=SIZE, samples=0, gbuffer=True, ctx=ctx)
    yield v
    v.release()


def frame(viewer, mode: str, rotation: float = ALPHA_DEG) -> np.ndarray:
    camera = viewer.clip(viewer.default_camera())
    settings = ViewSettings(mode=mode, env_rotation=rotation, albedo=ALBEDO, background=False)
    return viewer.linear(camera, settings)


def mean_relative_difference(a: np.ndarray, b: np.ndarray) -> float:
    """Mean over mesh pixels and channels of |a − b|, relative to the mean of |b|."""
    on = (a[..., 3] > 0.5) & (b[..., 3] > 0.5)
    assert on.sum() > 5000, "the mask should fill a good part of the frame"
    return float(np.abs(a[on, :3] - b[on, :3]).mean() / np.abs(b[on, :3]).mean())


def test_stored_vm_map_agrees_with_the_viewer_vm_frame(viewer, frame_artifacts):
    vm = frame(viewer, "vm")
    shaded = frame(viewer, "shaded")  # the stored map of the baker's vm model
    with frame_artifacts("stored-vm", vm, shaded):
        assert mean_relative_difference(shaded, vm) < TOLERANCE


def test_map_shaded_at_minus_alpha_disagrees(viewer, real, frame_artifacts):
    vm = frame(viewer, "vm")
    viewer.renderer.set_shaded("shaded", real["maps"]["vm", -1])
    try:
        wrong = frame(viewer, "shaded")
    finally:
        viewer.renderer.set_shaded("shaded", real["maps"]["vm", +1])
    with frame_artifacts("stored-vm-minus-alpha", vm, wrong):
        assert mean_relative_difference(wrong, vm) > 10 * TOLERANCE
    # ... and the viewer turned the other way agrees with it: the sign, not the maps, differs
    turned = frame(viewer, "vm", -ALPHA_DEG)
    with frame_artifacts("vm-minus-alpha", turned, wrong):
        assert mean_relative_difference(wrong, turned) < TOLERANCE


def test_stored_map_is_turned_by_the_rotation_it_was_stored_for(viewer, real):
    """find_shaded's key: the map stored at −70° (normalised 290°) is found at 290°."""
    scene = scenes.load_scene(real["bundle"], real["env"])
    found = scenes.shaded_map(scene, "shaded", 360.0 - ALPHA_DEG, ALBEDO)
    np.testing.assert_allclose(found, real["maps"]["vm", -1], rtol=1e-6, atol=1e-7)


def test_no_occlusion_agrees_with_baker_normals_off_the_y_axis(viewer, real, frame_artifacts):
    frame(viewer, "no-occlusion")
    _, normals = viewer.target.read_gbuffer()
    on = np.linalg.norm(normals, axis=-1) > 0.5
    assert np.mean(np.abs(normals[on, 1]) < 0.7) > 0.5, "most of the mask's normals are far from ±Y"
    viewer.renderer.set_shaded("reference", real["maps"]["no-occlusion", +1])
    live = frame(viewer, "no-occlusion")
    stored = frame(viewer, "reference")
    with frame_artifacts("stored-no-occlusion", live, stored):
        assert mean_relative_difference(stored, live) < TOLERANCE
    # controls: turned the wrong way, or read upside down (row 0 taken as v = 0)
    viewer.renderer.set_shaded("reference", real["maps"]["no-occlusion", -1])
    wrong = frame(viewer, "reference")
    with frame_artifacts("stored-no-occlusion-minus-alpha", live, wrong):
        assert mean_relative_difference(wrong, live) > 10 * TOLERANCE
    viewer.renderer.set_shaded("reference", real["maps"]["no-occlusion", +1][::-1].copy())
    flipped = frame(viewer, "reference")
    with frame_artifacts("stored-no-occlusion-flipped", live, flipped):
        assert mean_relative_difference(flipped, live) > 10 * TOLERANCE
