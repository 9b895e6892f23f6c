"""`vismap bake LOW --from HIGH` against its peer, Blender Cycles' AO bake with "selected to
active" (docs/high-to-low.md#against-blender-cycles): first on the floor beside a tall wall,
where both must give the exact cosine-weighted V, then on a sculpt and its game mesh, where
they must agree within 0.03 on average.  Slow; skipped without bpy ($VISMAP_BPY_PYTHON naming a
Python that imports it, docs/testing.md) or a `blender` executable."""

from __future__ import annotations

import numpy as np
import pytest

from baker.bundle.read import read_bundle
from scenes.analytic import FLOOR_UV, floor_and_wall, floor_and_wall_expected
from viewer.bench import cycles_peer

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def bpy_command():
    command = cycles_peer.bpy_command()
    if command is None:
        pytest.skip(f"no bpy (${cycles_peer.BPY_ENV}) and no blender executable")
    return command


def both_bakes(tmp_path, command, high, low, res, samples, front, back):
    """(vismap's V, Cycles' AO, the texels both bake inside LOW's charts)."""
    low_path = cycles_peer.write_obj(tmp_path / "low.obj", low["v"], low["f"], low["uv"], low["n"])
    high_path = cycles_peer.write_obj(tmp_path / "high.obj", high["v"], high["f"])
    cycles_peer.vismap_bake(low_path, high_path, tmp_path / "out.vm", res, samples, front, back)
    theirs, _ = cycles_peer.cycles_bake(command, tmp_path, low, high, res, samples, front, back)
    bundle = read_bundle(tmp_path / "out.vm")
    inside = cycles_peer.interior(bundle.coverage)
    assert bundle.projection[inside].all()                   # every texel inside found HIGH
    return bundle.visibility, theirs, inside


def test_floor_beside_a_wall_exact_in_both(tmp_path, bpy_command):
    """LOW: the floor alone, 0.01 above HIGH's floor; HIGH: the floor and its 10 × 20 wall.
    Each floor texel projects onto HIGH's floor below it, where the cosine-weighted V is exact
    (the wall's solid-angle integral): ½ at the wall's foot.  A byte image in sRGB would store
    that ½ as 0.735 (the colour-space mistake this checks is gone)."""
    m = floor_and_wall()
    verts, faces, uv = np.asarray(m.vertices), np.asarray(m.faces), np.asarray(m.visual.uv)
    corner = verts[faces]
    on_floor = (np.abs(corner[:, :, 1]) < 1e-9).all(axis=1)
    used, inverse = np.unique(faces[on_floor], return_inverse=True)
    low_f = inverse.reshape(-1, 3)
    low = {"v": verts[used] + [0.0, 0.01, 0.0], "f": low_f, "uv": uv[used][low_f],
           "n": np.tile([0.0, 1.0, 0.0], (len(used), 1))}
    high = {"v": verts, "f": faces}
    R = 128
    ours, theirs, inside = both_bakes(tmp_path, bpy_command, high, low, R, 256, 0.05, 0.05)
    rows, cols = np.nonzero(inside)
    u, v = (cols + 0.5) / R, 1.0 - (rows + 0.5) / R          # row 0 = top: v = 1
    u0, v0, u1, v1 = FLOOR_UV
    points = np.stack([(u - u0) / (u1 - u0), np.zeros(len(u)), 0.5 - (v - v0) / (v1 - v0)], axis=1)
    exact, _ = floor_and_wall_expected(points, weighting="cosine")
    assert len(exact) > 2000 and exact.min() < 0.51           # texels at the wall's foot
    # 256 quasi-random rays a texel: the error of either bake is far below a random one's
    # (σ ≈ 0.5/√256 = 0.031 a texel at V = ½)
    for name, got in (("vismap", ours), ("Cycles", theirs)):
        err = got[rows, cols] - exact
        assert np.abs(err).mean() < 0.01 and abs(err.mean()) < 0.005, (name, np.abs(err).mean(), err.mean())
    foot = points[:, 0] < 0.05
    assert abs(theirs[rows, cols][foot].mean() - exact[foot].mean()) < 0.01
    assert np.abs(ours[inside] - theirs[inside]).mean() < 0.015


def test_sculpt_onto_game_mesh_within_003_of_cycles(tmp_path, bpy_command):
    """A bumpy sphere sculpt (20,480 triangles) onto a 320-triangle icosphere with one UV chart
    a triangle: mean |V − Cycles' AO| ≤ 0.03 over the charts' texels, on a surface that is
    occluded enough for that to mean something."""
    high, low = cycles_peer.sculpt_pair(5, 2, amplitude=2.0)
    ours, theirs, inside = both_bakes(tmp_path, bpy_command, high, low, 256, 256, 0.5, 0.5)
    assert inside.sum() > 10_000
    assert (1 - theirs[inside]).mean() > 0.15 and (theirs[inside] < 0.5).sum() > 200
    diff = ours[inside] - theirs[inside]
    assert np.abs(diff).mean() <= 0.03, (np.abs(diff).mean(), diff.mean())
