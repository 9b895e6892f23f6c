"""Double-sided materials in the viewer: a back face shades with the reversed normal (glTF's
doubleSided), so an inward double-sided shell looks like the outward single-sided one; a
single-sided surface and a mesh without materials are drawn as before."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from baker.common.images import read_image
from surfaces import shell_glb
from viewer.cli import main


pytestmark = pytest.mark.gl
SKY = Path(__file__).resolve().parents[1] / "golden" / "inputs" / "sky.exr"   # a sky with a sun


def frame(tmp_path, glb, name, mode, rays=32):
    bundle = tmp_path / f"{name}.vm"
    if not bundle.exists():
        assert main(["bake", str(glb), "-o", str(bundle), "--resolution", "48", "--rays", str(rays),
                     "--quiet"]) == 0
    shot = tmp_path / f"{name}-{mode}.exr"
    assert main(["view", str(bundle), "--env", str(SKY), "--headless", "--size", "96x72", "--mode", mode, "--msaa", "0",
                 "--eye", "0,1.5,4", "--target", "0,0,0", "--no-background", "--screenshot", str(shot)]) == 0
    return read_image(shot)[0]


@pytest.mark.parametrize("mode", ["no-occlusion", "vm"])
def test_an_inward_double_sided_shell_looks_like_the_outward_shell(tmp_path, mode):
    inward = frame(tmp_path, shell_glb(tmp_path / "in.glb", True, True), "in", mode, rays=128)
    outward = frame(tmp_path, shell_glb(tmp_path / "out.glb", False, False), "out", mode, rays=128)
    mesh = outward[..., 3] > 0.5
    assert mesh.sum() > 1000 and np.array_equal(inward[..., 3] > 0.5, mesh)
    rel = np.abs(inward[..., :3] - outward[..., :3])[mesh] / np.maximum(outward[..., :3][mesh], 1e-6)
    # no-occlusion: the same normals, exactly; vm: V = 1 and B up to the rays' noise and the two
    # atlases (xatlas charts the reversed winding otherwise): about 1 % (32 rays: 2.3 %)
    assert np.median(rel) < (1e-5 if mode == "no-occlusion" else 0.02), np.median(rel)


def test_without_the_flip_the_inward_shell_is_lit_from_inside(tmp_path):
    """Negative control: the inward shell single-sided (culled back faces: only its far inner
    side shows) does not look like the outward shell."""
    inward = frame(tmp_path, shell_glb(tmp_path / "in1.glb", True, False), "in1", "no-occlusion")
    outward = frame(tmp_path, shell_glb(tmp_path / "out.glb", False, False), "out", "no-occlusion")
    mesh = (outward[..., 3] > 0.5) & (inward[..., 3] > 0.5)
    assert np.abs(inward[..., :3] - outward[..., :3])[mesh].mean() > 0.05
