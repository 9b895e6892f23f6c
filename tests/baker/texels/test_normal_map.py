"""The asset's normal map in the bake (baker.texels.normal_map): on an open plane whose normal
map tilts every texel's normal by γ, the hemisphere about the tilted normal is cut by the plane
(directions below it count as occluded), leaving a lune of dihedral angle π − γ:

    uniform weighting:  V = area(lune) / area(hemisphere) = 2(π − γ) / 2π = 1 − γ/π
    cosine weighting:   V = (1/π) ∫_lune cos θ' dω = (1 + cos γ)/2   (the sky view factor of a
                        plane tilted by γ: the cosine lobe about n' clipped by the plane)

and, uniform, B is the lune's mean direction: by its mirror symmetry swapping N_g and n', the
bisector normalize(N_g + n').  Tolerances are the ray count's (tests/baker/rays/test_visibility.py).
"""

from __future__ import annotations

import numpy as np
import pytest

from baker.bundle.read import read_bundle
from surfaces import normal_mapped_plane_gltf
from viewer.cli import main

TILT = np.radians(40.0)
N_RAYS = 256


def tilt_rgb(gamma=TILT, towards=1.0):
    """The 8-bit colour of the tangent-space normal (±sin γ, 0, cos γ)."""
    n = np.array([towards * np.sin(gamma), 0.0, np.cos(gamma)])
    return np.round((n + 1) / 2 * 255).astype(np.uint8)


def decoded(rgb, scale=1.0):
    """The unit tangent-space normal glTF decodes from an 8-bit colour (and scale)."""
    n = 2 * np.asarray(rgb, float) / 255 - 1
    n[:2] *= scale
    return n / np.linalg.norm(n)


def bake(tmp_path, path, *extra, weighting="uniform"):
    out = tmp_path / (path.stem + "-" + weighting + "-".join(extra) + ".vm")
    assert main(["bake", str(path), "-o", str(out), "--resolution", "32", "--rays", str(N_RAYS),
                 "--weighting", weighting, "--uv", "keep", "--quiet", *extra]) == 0
    return read_bundle(out)


def constant_plane(tmp_path, rgb, scale=None):
    return normal_mapped_plane_gltf(tmp_path / "plane.gltf", np.tile(rgb, (4, 4, 1)), scale=scale)


@pytest.mark.parametrize("scale", [None, 0.5])
def test_a_constant_tilt_gives_one_minus_gamma_over_pi(tmp_path, scale):
    rgb = tilt_rgb()
    local = decoded(rgb, 1.0 if scale is None else scale)
    gamma = np.arccos(local[2])                       # the decoded tilt from N_g (8-bit, scale)
    b = bake(tmp_path, constant_plane(tmp_path, rgb, scale))
    v = b.visibility[b.coverage]
    exact = 1 - gamma / np.pi
    k = v.size
    assert abs(v.mean() - exact) < 5 * np.sqrt(exact * (1 - exact) / (N_RAYS * k))
    assert np.all(np.abs(v - exact) < 5 * np.sqrt(exact * (1 - exact) / N_RAYS))
    # B: the bisector of N_g = +Y and n' = x T + y B + z N with T = +X, B = −Z, N = +Y
    mapped = np.array([local[0], local[2], -local[1]])
    bisector = (mapped + [0, 1, 0]) / np.linalg.norm(mapped + [0, 1, 0])
    mean_b = b.bent[b.coverage].mean(axis=0)
    assert np.degrees(np.arccos(mean_b @ bisector / np.linalg.norm(mean_b))) < 1.0
    assert b.meta["normal_map"] is True
    if scale == 0.5:                                  # the scale did tilt less
        assert gamma < np.radians(25)


def test_a_constant_tilt_cosine_weighted_is_the_sky_view_factor(tmp_path):
    rgb = tilt_rgb()
    gamma = np.arccos(decoded(rgb)[2])
    b = bake(tmp_path, constant_plane(tmp_path, rgb), weighting="cosine")
    v = b.visibility[b.coverage]
    exact = (1 + np.cos(gamma)) / 2
    assert abs(v.mean() - exact) < 5 * np.sqrt(exact * (1 - exact) / (N_RAYS * v.size))
    # the two weightings differ by more than the tolerance here: the test tells them apart
    assert abs(exact - (1 - gamma / np.pi)) > 0.02


def test_ignore_normal_map_bakes_the_open_plane(tmp_path):
    b = bake(tmp_path, constant_plane(tmp_path, tilt_rgb()), "--ignore-normal-map")
    np.testing.assert_array_equal(b.visibility[b.coverage], 1.0)
    assert b.meta["normal_map"] is False
    assert b.meta["settings"]["ignore_normal_map"] is True


@pytest.mark.parametrize("offset, left_sign", [(None, 1.0), ([0.5, 0.0], -1.0)])
def test_the_map_is_read_at_the_texels_uv_in_its_frame(tmp_path, offset, left_sign):
    """Left half of the image tilts toward +u (T = +X), right half toward −u (NEAREST): B leans
    to +X where u < ½; a KHR_texture_transform offset of ½ in u swaps the halves (REPEAT)."""
    image = np.empty((8, 8, 3), np.uint8)
    image[:, :4] = tilt_rgb(towards=1.0)
    image[:, 4:] = tilt_rgb(towards=-1.0)
    path = normal_mapped_plane_gltf(tmp_path / "halves.gltf", image, sampler={"magFilter": 9728},
                                    transform=None if offset is None else {"offset": offset})
    b = bake(tmp_path, path)
    bx = b.bent[..., 0]
    cover = b.coverage
    left, right = cover.copy(), cover.copy()
    left[:, 15:] = False                       # columns = u; the two beside u = ½ left out
    right[:, :17] = False
    assert np.all(np.sign(bx[left]) == left_sign) and np.all(np.sign(bx[right]) == -left_sign)
    assert np.all(np.abs(bx[left]) > 0.2)


@pytest.mark.parametrize("info", [{"scale": "big"}, {"texCoord": -1},
                                  {"extensions": {"KHR_texture_transform": {"offset": [0]}}}])
def test_a_malformed_normal_texture_is_one_line(tmp_path, capsys, info):
    import json

    path = constant_plane(tmp_path, tilt_rgb())
    doc = json.loads(path.read_text())
    doc["materials"][0]["normalTexture"].update(info)
    path.write_text(json.dumps(doc))
    assert main(["bake", str(path), "-o", str(tmp_path / "bad.vm"), "--resolution", "16",
                 "--rays", "8", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "normalTexture is malformed" in err[0]
