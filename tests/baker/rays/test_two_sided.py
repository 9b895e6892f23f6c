"""Double-sided surfaces (glTF `doubleSided`) are traced on both sides and keep the more open
one: a shell whose faces point inward bakes as seen from outside, as engines show it; an
outward shell, and every single-sided surface, bakes exactly as before."""

from __future__ import annotations

import json

import numpy as np
import pytest

from baker.bundle.read import read_bundle
from baker.common.folders import sha256_file
from surfaces import shell_glb
from viewer.cli import main


def bake(tmp_path, mesh, name, *extra):
    out = tmp_path / name
    assert main(["bake", str(mesh), "-o", str(out), "--resolution", "48", "--rays", "32",
                 "--quiet", *extra]) == 0
    return read_bundle(out)


def test_an_inward_double_sided_shell_bakes_as_seen_from_outside(tmp_path):
    inward = bake(tmp_path, shell_glb(tmp_path / "in2.glb", True, True), "in2.vm")
    v = inward.visibility[inward.coverage]
    assert v.mean() > 0.95                           # a convex shell's outside is all open
    sides = inward.meta["double_sided"]
    assert sides["texels"] == inward.meta["texels"] and sides["back_kept"] >= 0.98 * sides["texels"]
    # B of the kept side points outward: away from the centre, against the inward normals
    mesh = inward.mesh()
    assert np.mean(np.einsum("ij,ij->i", mesh.vertex_normals, mesh.vertices)) < 0     # inward faces
    from baker.shading.surface import surface_texels

    surface = surface_texels(inward)
    bent = inward.bent.reshape(-1, 3)[surface.index]
    assert (np.einsum("ij,ij->i", bent, surface.position) > 0).mean() > 0.98
    assert inward.meta["rays_cast"] == 2 * 32 * inward.meta["texels"]


def test_a_single_sided_inward_shell_is_closed_as_before(tmp_path):
    """Negative control: the same shell single-sided sees its own inside (V ≈ 0)."""
    one = bake(tmp_path, shell_glb(tmp_path / "in1.glb", True, False), "in1.vm")
    assert one.visibility[one.coverage].mean() < 0.05
    assert "double_sided" not in one.meta


@pytest.mark.parametrize("extra", [(), ("--ao-only",)])
def test_an_outward_double_sided_shell_bakes_the_same_maps(tmp_path, extra):
    """The back of an outward shell is its closed inside: the front is kept everywhere, so the
    maps are those of the single-sided shell, byte for byte."""
    two = bake(tmp_path, shell_glb(tmp_path / "out2.glb", False, True), "out2.vm", *extra)
    one = bake(tmp_path, shell_glb(tmp_path / "out1.glb", False, False), "out1.vm", *extra)
    assert two.meta["double_sided"]["back_kept"] == 0
    for f in ("visibility.exr", "ao.png", "bent_normals.png"):
        assert sha256_file(two.path / f) == sha256_file(one.path / f), f
    record = json.loads((two.path / "bake.json").read_text())
    assert record["double_sided"]["texels"] == record["texels"]
