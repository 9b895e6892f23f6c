"""The glTF-Validator harness itself: it passes what is valid and catches what is not, so the
session check in conftest.py (every bundle mesh.glb the tests write) can be trusted."""

from __future__ import annotations

import json

import pytest

from gltf_validation import assert_valid_gltf, problems, validate, validator_missing

pytestmark = pytest.mark.skipif(validator_missing() is not None,
                                reason=f"glTF-Validator unavailable: {validator_missing()}")


def test_a_baked_bundle_mesh_passes(tmp_path):
    from baker.pipeline.bake import bake_file
    from scenes.analytic import sphere_over_plane

    src = tmp_path / "scene.glb"
    sphere_over_plane().export(src)
    out = bake_file(src, tmp_path / "scene.vm", resolution=32, rays=8)
    assert_valid_gltf(out / "mesh.glb")


def test_an_invalid_gltf_is_caught(tmp_path):
    bad = tmp_path / "bad.gltf"
    bad.write_text(json.dumps({"asset": {"version": "2.0"}, "nodes": [{"mesh": 3}]}))
    (report,) = validate([bad])
    assert report["errors"] >= 1
    assert "mesh" in problems(report).lower() or "UNRESOLVED_REFERENCE" in problems(report)


def test_a_warning_is_caught(tmp_path):
    # a property glTF does not define is a warning (UNEXPECTED_PROPERTY), not an error
    path = tmp_path / "w.gltf"
    path.write_text(json.dumps({"asset": {"version": "2.0", "colour": 1}}))
    (report,) = validate([path])
    assert (report["errors"], report["warnings"]) == (0, 1), report
    with pytest.raises(AssertionError, match="UNEXPECTED_PROPERTY"):
        assert_valid_gltf(path)
