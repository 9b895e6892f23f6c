"""A real glTF asset through bake → bundle → viewer: the headless viewer shows its materials.

The multi-object scene (scenes.gltf_scene) is baked; `vismap view --mode ao` renders ρ·V, so
dividing its linear EXR screenshot by the `--albedo 0.8` one gives each pixel's base colour:
the boxes' factor-only paint must appear as it is in the file, and no pixel keeps the grey.
"""

from __future__ import annotations

import numpy as np
import pytest

from baker.pipeline.bake import bake_file
from baker.common.images import read_image
from scenes.gltf_scene import PAINT_FACTOR, write_scene
from viewer.cli import main

pytestmark = pytest.mark.gl


@pytest.fixture(scope="module")
def scene_bundle(tmp_path_factory):
    folder = tmp_path_factory.mktemp("asset")
    return bake_file(write_scene(folder / "scene.glb"), folder / "scene.vm", resolution=64, rays=16)


def _shot(bundle, path, *extra) -> np.ndarray:
    assert main(["view", str(bundle), "--mode", "ao", "--screenshot", str(path),
                 "--size", "160x120", *extra]) == 0
    return read_image(path)[0]


def test_the_viewer_shows_the_assets_own_colours(scene_bundle, tmp_path):
    coloured = _shot(scene_bundle, tmp_path / "colour.exr")
    grey = _shot(scene_bundle, tmp_path / "grey.exr", "--albedo", "0.8")
    mesh = (coloured[..., 3] > 0.5) & (grey[..., 3] > 0.5)
    lit = mesh & (grey[..., :3].min(axis=-1) > 0.05)
    assert lit.sum() > 500
    base = 0.8 * coloured[lit, :3] / grey[lit, :3]          # ρ per pixel: ao = ρ·V
    paint = np.abs(base - np.asarray(PAINT_FACTOR[:3])).max(axis=-1) < 0.01
    assert paint.mean() > 0.05, "the boxes' paint (factor only) does not show"
    assert (np.abs(base - 0.8).max(axis=-1) > 0.05).mean() > 0.95, "pixels left grey"
    # the grey frame is grey: the override replaces every colour
    g = grey[lit, :3]
    assert np.abs(g - g.mean(axis=-1, keepdims=True)).max() < 1e-4


def test_the_textures_sampler_comes_from_the_file(scene_bundle):
    from baker.bundle.read import read_bundle
    from baker.gltf.look import CLAMP, NEAREST, Sampler

    look = read_bundle(scene_bundle).look()
    textured = [m for m in look.materials if m.texture is not None]
    assert len(textured) == 1 and textured[0].sampler == Sampler(NEAREST, CLAMP, CLAMP)
    assert all(m.sampler is None for m in look.materials if m.texture is None)
