"""Which UVs a bake uses (baker.uvs.plan.plan_uvs / baker.uvs.atlas.ensure_uvs): UVs outside [0,1] that do not
overlap once each chart (UV island) moves by whole tiles (texture repeats) are kept, and the
bake says so in the asset's terms; a chart straddling the border by a little
is clipped, with the area said; every time the mesh's UVs are not used, the reason is said."""

from __future__ import annotations

import numpy as np
import pytest

from baker.uvs.atlas import ensure_uvs
from baker.uvs.plan import _area_outside, CLIP_TOLERANCE, plan_uvs
from baker.meshes.mesh import Mesh


def grid(n: int = 6, lo=(0.0, 0.0), size=(1.0, 1.0), offset=(0.0, 0.0, 0.0)) -> Mesh:
    """A flat n × n-quad grid in y = 0 whose UVs span lo + [0, size]²."""
    s = np.linspace(0, 1, n + 1)
    u, v = [a.reshape(-1) for a in np.meshgrid(s, s)]
    vertices = np.column_stack([u, np.zeros_like(u), v]) + offset
    i = np.arange(n)
    a = (i[:, None] * (n + 1) + i[None, :]).reshape(-1)
    faces = np.concatenate([np.stack([a, a + n + 1, a + 1], 1), np.stack([a + 1, a + n + 1, a + n + 2], 1)])
    uvs = np.column_stack([lo[0] + size[0] * u, lo[1] + size[1] * v])
    return Mesh(vertices=vertices, faces=faces.astype(np.int64), normals=np.tile([0.0, 1, 0], (len(u), 1)),
                uvs=uvs, name="grid", source_sha256="", skipped_degenerate=0)


def merged(*meshes: Mesh) -> Mesh:
    offset = np.cumsum([0] + [len(m.vertices) for m in meshes[:-1]])
    return Mesh(vertices=np.concatenate([m.vertices for m in meshes]),
                faces=np.concatenate([m.faces + o for m, o in zip(meshes, offset)]),
                normals=np.concatenate([m.normals for m in meshes]),
                uvs=np.concatenate([m.uvs for m in meshes]), name="two", source_sha256="",
                skipped_degenerate=0)


def clipped_area(tri: np.ndarray) -> float:
    """Area of a triangle inside [0,1]² by Sutherland–Hodgman, one polygon at a time."""
    poly = [tuple(p) for p in tri]
    for axis, bound, keep_below in ((0, 0, False), (0, 1, True), (1, 0, False), (1, 1, True)):
        def inside(p):
            return p[axis] <= bound if keep_below else p[axis] >= bound
        out = []
        for k, p in enumerate(poly):
            q = poly[(k + 1) % len(poly)]
            if inside(p):
                out.append(p)
            if inside(p) != inside(q):
                t = (bound - p[axis]) / (q[axis] - p[axis])
                out.append((p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])))
        poly = out
        if not poly:
            return 0.0
    x, y = np.array(poly).T
    return 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def test_area_outside_is_exact():
    tri = np.array([[[-0.5, 0], [0.5, 0], [0.5, 1]],         # 3/8 inside
                    [[0.5, 0.5], [1.5, 0.5], [0.5, 1.5]],    # the square [0.5, 1]² inside
                    [[-1, -1], [3, -1], [-1, 3]],            # contains the whole square
                    [[0.1, 0.1], [0.1, 0.9], [0.9, 0.1]]])   # clockwise, wholly inside
    outside, total = _area_outside(tri)
    assert total == pytest.approx(0.5 + 0.5 + 8 + 0.32)
    assert outside == pytest.approx(0.125 + 0.25 + 7.0, abs=1e-12)
    rng = np.random.default_rng(7)
    tri = rng.uniform(-0.6, 1.6, (200, 3, 2))
    outside, total = _area_outside(tri)
    inside = sum(clipped_area(t) for t in tri)
    assert outside == pytest.approx(total - inside, rel=1e-9)


def test_charts_outside_move_by_whole_tiles():
    mesh = grid(lo=(3.0, -2.0))
    plan = plan_uvs(mesh)
    assert plan.problem is None
    assert plan.note == ("UVs kept: the one UV island lies outside the 0-1 texture square (u 3 to 4, "
                         "v -2 to -1); the bake moved it by whole texture repeats (-3 in u and +2 in v) "
                         "into the square, because the maps it bakes cover only that square; mesh.glb "
                         "holds the moved UVs, and the asset's own read the same texels through a "
                         "repeating texture (glTF's default wrap)")
    np.testing.assert_array_equal(plan.uvs, mesh.uvs + [-3.0, 2.0])
    lines = []
    out, source = ensure_uvs(mesh, "keep", report=lines.append)
    assert source == "mesh" and lines == [plan.note]
    assert out.uvs is not mesh.uvs and (mesh.uvs >= 3 - 2).any()      # the mesh's own untouched


def test_charts_that_overlap_once_wrapped_are_refused_with_the_reason():
    a, b = grid(), grid(lo=(1.0, 0.0), offset=(2.0, 0, 0))
    plan = plan_uvs(merged(a, b))
    assert plan.problem == "overlapping"
    assert plan.reason.startswith("UVs from xatlas: the mesh's UVs are outside [0,1] and "
                                  "overlapping once wrapped (")
    # two halves that tile side by side once wrapped are fine
    a, b = grid(size=(0.45, 1.0)), grid(lo=(1.5, 0.0), size=(0.45, 1.0), offset=(2.0, 0, 0))
    plan = plan_uvs(merged(a, b))
    assert plan.problem is None and plan.note.startswith(
        "UVs kept: 1 of the 2 UV islands lies outside the 0-1 texture square (u 1.5 to 1.95, v 0 to 1); "
        "the bake moved it by whole texture repeats (-1 in u) into the square")
    assert plan.uvs.min() >= 0 and plan.uvs.max() <= 1


def test_the_note_on_moved_islands_speaks_in_the_asset_s_terms(tmp_path):
    """A glTF's islands are said in its own UV set and coordinates (v down), and what mesh.glb
    keeps; islands moved by different amounts are said by the largest; the refusal says why."""
    from baker.meshes.load import load_mesh
    from baker.meshes.mesh import to_trimesh

    a, b = grid(lo=(3.0, -2.0), size=(0.45, 1.0)), grid(lo=(0.5, 0.0), size=(0.45, 1.0), offset=(2.0, 0, 0))
    to_trimesh(merged(a, b)).export(tmp_path / "far.glb")
    mesh = load_mesh(tmp_path / "far.glb")
    assert mesh.source is not None and mesh.uv_set == 0
    plan = plan_uvs(mesh)
    assert plan.problem is None
    # the GL v of -2..-1 is the file's 2..3 (v_file = 1 - v); a shift of +2 in GL v is -2 there
    assert plan.note == ("UVs kept: 1 of the 2 UV islands of TEXCOORD_0 lies outside the 0-1 texture "
                         "square (u 3 to 3.45, v 2 to 3); the bake moved it by whole texture repeats "
                         "(-3 in u and -2 in v) into the square, because the maps it bakes cover only "
                         "that square; mesh.glb keeps the asset's UVs (the shift is in "
                         "_VISMAP_UV_OFFSET), which read the same texels through a repeating texture "
                         "(glTF's default wrap)")
    both = merged(grid(lo=(3.0, 0.0), size=(0.45, 1.0)), grid(lo=(-1.5, 0.0), size=(0.45, 1.0), offset=(2.0, 0, 0)))
    note = plan_uvs(both).note
    assert note.startswith("UVs kept: all 2 UV islands lie outside the 0-1 texture square (u -1.5 to 3.45, "
                           "v 0 to 1); the bake moved each by whole texture repeats (up to 3 in u) into")
    far = plan_uvs(grid(lo=(2.95, 0.0)))
    assert far.problem == "outside [0,1]²" and far.reason.endswith(
        "even with each UV island moved by whole texture repeats into the 0-1 square)")


def test_a_chart_over_the_border_by_a_little_is_clipped():
    plan = plan_uvs(grid(lo=(-0.005, 0.0)))                # 0.5 % of its area left of u = 0
    assert plan.problem is None
    assert plan.note == "UVs kept: 0.5 % of the UV area lies outside [0,1] and is not baked (clipped)"
    far = plan_uvs(grid(lo=(-0.05, 0.0)))                  # 5 %: beyond the tolerance
    assert 0.05 > CLIP_TOLERANCE and far.problem == "outside [0,1]²"
    assert "5 % of their area" in far.reason


def test_the_reason_is_said_whenever_the_uvs_are_not_used():
    lines = []
    dup = merged(grid(), grid(offset=(0, 1.0, 0)))
    out, source = ensure_uvs(dup, "auto", resolution=64, report=lines.append)
    assert source == "xatlas"
    assert lines[0].startswith("UVs from xatlas: the mesh's UVs are overlapping (")
    assert "texel centres in two triangles)" in lines[0]
    lines.clear()
    from dataclasses import replace
    ensure_uvs(replace(grid(), uvs=None, uv_note="1 of 3 primitives have no TEXCOORD_0"), "auto",
               resolution=64, report=lines.append)
    assert lines[0] == "UVs from xatlas: 1 of 3 primitives have no TEXCOORD_0"
    with pytest.raises(Exception, match="1 of 3 primitives have no TEXCOORD_0"):
        ensure_uvs(replace(grid(), uvs=None, uv_note="1 of 3 primitives have no TEXCOORD_0"), "keep")


def test_spot_keeps_its_uvs(shared_data, tmp_path):
    """spot.obj has four of its 3,225 UV coordinates slightly outside [0,1]: kept, clipped."""
    from baker.pipeline.bake import bake_file
    from baker.bundle.read import read_bundle
    from baker.meshes.load import load_mesh
    from baker.shading.surface import texel_geometry

    mesh = load_mesh(shared_data / "spot.obj")
    outside = (mesh.uvs < 0) | (mesh.uvs > 1)
    assert 0 < outside.sum() <= 8
    plan = plan_uvs(mesh)
    assert plan.problem is None and plan.note.endswith("lies outside [0,1] and is not baked (clipped)")
    b = read_bundle(bake_file(shared_data / "spot.obj", tmp_path / "spot.vm", resolution=64, rays=4))
    assert b.meta["uv_source"] == "mesh"
    texel_geometry(b)
