"""UVs: keep valid ones, rebuild bad ones with xatlas; the overlap test; xatlas' crashes."""

import sys
from dataclasses import replace

import numpy as np
import pytest
import trimesh

from baker.uvs import atlas as atlas_mod
from baker.uvs.atlas import ensure_uvs
from baker.uvs.plan import uv_problems
from baker.common.errors import UserError
from baker.texels.charts import chart_ids
from baker.texels.rasterizer import rasterize
from baker.meshes.mesh import Mesh
from baker.meshes.normals import crease_normals


def grid_mesh(n=8, lo=0.05, hi=0.95):
    """An n×n quad grid in the plane z = 0 with UVs = its xy mapped into [lo, hi]²."""
    t = np.linspace(0, 1, n + 1)
    x, y = np.meshgrid(t, t)
    verts = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)
    idx = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    uvs = lo + (hi - lo) * verts[:, :2]
    return Mesh(vertices=verts, faces=faces, normals=np.tile([0.0, 0, 1], (len(verts), 1)),
                uvs=uvs, name="grid", source_sha256="", skipped_degenerate=0)


def sphere_mesh(subdivisions=2):
    s = trimesh.creation.icosphere(subdivisions=subdivisions)
    v, f, n, _ = crease_normals(np.asarray(s.vertices), np.asarray(s.faces, dtype=np.int64), None)
    return Mesh(vertices=v, faces=f, normals=n, uvs=None, name="ball", source_sha256="",
                skipped_degenerate=0)


def overlapping_texels(mesh, R=256):
    """Independent of baker.uvs.atlas: texel centres inside two or more triangles (rasterize
    gives each centre one triangle, so count by each triangle on its own)."""
    from baker.uvs.grid import texel_centres_uv
    c = texel_centres_uv(R).reshape(-1, 2)
    count = np.zeros(len(c), dtype=int)
    P = mesh.uvs[mesh.faces]
    for lo in range(0, len(P), 64):
        T = P[lo:lo + 64]
        e = []
        for k in range(3):
            a, b = T[:, k], T[:, (k + 1) % 3]
            e.append((b[:, None, 0] - a[:, None, 0]) * (c[None, :, 1] - a[:, None, 1])
                     - (b[:, None, 1] - a[:, None, 1]) * (c[None, :, 0] - a[:, None, 0]))
        e = np.stack(e)
        eps = 1e-9
        inside = ((e > eps).all(axis=0) | (e < -eps).all(axis=0))
        count += inside.sum(axis=0)
    return int((count > 1).sum())


def test_valid_uvs_are_kept():
    mesh = grid_mesh()
    assert uv_problems(mesh) is None
    for mode in ("auto", "keep"):
        out, source = ensure_uvs(mesh, mode)
        assert source == "mesh" and out is mesh


def test_mirrored_but_disjoint_uvs_are_fine():
    mesh = grid_mesh()
    mesh.uvs[:, 0] = 1 - mesh.uvs[:, 0]          # every triangle flips its winding in UV
    assert uv_problems(mesh) is None


def test_missing_and_outside_uvs():
    mesh = grid_mesh()
    assert uv_problems(replace(mesh, uvs=None)) == "none"
    assert uv_problems(replace(mesh, uvs=mesh.uvs + 0.5)) == "outside [0,1]²"
    with pytest.raises(UserError, match="no UVs"):
        ensure_uvs(replace(mesh, uvs=None), "keep")
    with pytest.raises(UserError, match="outside"):
        ensure_uvs(replace(mesh, uvs=mesh.uvs * 2), "keep")
    with pytest.raises(UserError, match="--uv"):
        ensure_uvs(mesh, "bogus")


def test_overlapping_uvs_are_rebuilt_with_xatlas():
    # two layers: the same grid twice (in 3-D one above the other) sharing one UV layout
    g = grid_mesh(6)
    top = g.vertices + [0, 0, 1.0]
    mesh = Mesh(vertices=np.concatenate([g.vertices, top]),
                faces=np.concatenate([g.faces, g.faces + len(g.vertices)]),
                normals=np.concatenate([g.normals, g.normals]),
                uvs=np.concatenate([g.uvs, g.uvs]), name="dup", source_sha256="",
                skipped_degenerate=0)
    assert overlapping_texels(mesh) > 0
    assert uv_problems(mesh) == "overlapping"
    said = []
    kept, source = ensure_uvs(mesh, "keep", report=said.append)   # the artist's own layout,
    assert source == "mesh" and kept.uvs is mesh.uvs              # baked as asked, with a warning
    assert len(said) == 1 and "overlapping" in said[0] and "--uv keep" in said[0]
    out, source = ensure_uvs(mesh, "auto", resolution=128)
    assert source == "xatlas"
    assert uv_problems(out) is None
    assert overlapping_texels(out) == 0
    assert len(out.faces) == len(mesh.faces)
    # positions are the same surface: every new vertex is one of the old ones
    d = np.linalg.norm(out.vertices[:, None] - mesh.vertices[None], axis=2).min(axis=1)
    assert d.max() == 0


def test_one_overlapping_triangle_pair_is_found():
    mesh = grid_mesh(12)
    assert uv_problems(mesh) is None
    uvs = mesh.uvs.copy()
    # move one interior vertex far enough to fold its fan over its neighbours
    v = 6 * 13 + 6
    uvs[v] += [0.12, 0.0]
    assert overlapping_texels(replace(mesh, uvs=uvs), R=256) > 0
    assert uv_problems(replace(mesh, uvs=uvs)) == "overlapping"


def test_overlap_count_does_not_depend_on_blocks_or_threads(monkeypatch):
    """The overlap test's blocks of triangles (counted on threads) add up to one count: random
    overlapping triangles, against a brute force over texel centres."""
    import baker.common.parallel as parallel
    import baker.uvs.plan as uv_plan

    rng = np.random.default_rng(8)
    uv = rng.random((300, 2))
    faces = rng.integers(0, 300, (150, 3))
    faces = faces[(faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2]) & (faces[:, 2] != faces[:, 0])]
    R = 64
    c = (np.arange(R) + 0.5) / R
    centres = np.stack(np.meshgrid(c, 1.0 - c), -1).reshape(-1, 2)
    tri = uv[faces]
    edge = lambda a, b: ((b[:, None, 0] - a[:, None, 0]) * (centres[None, :, 1] - a[:, None, 1])
                         - (b[:, None, 1] - a[:, None, 1]) * (centres[None, :, 0] - a[:, None, 0]))
    e = np.stack([edge(tri[:, 1], tri[:, 2]), edge(tri[:, 2], tri[:, 0]), edge(tri[:, 0], tri[:, 1])])
    length = np.stack([np.linalg.norm(tri[:, (k + 2) % 3] - tri[:, (k + 1) % 3], axis=1) for k in range(3)])
    area = e.sum(axis=0)[:, :1]          # sign of the winding, per triangle (any centre)
    inside = ((np.sign(area)[None] * e / length[:, :, None] * R) > 1e-3).all(axis=0)
    want = int((inside.sum(axis=0) > 1).sum())
    assert want > 0
    for block, workers in ((1 << 16, 1), (7, 2), (40, 3)):      # whole, and blocks on threads
        monkeypatch.setattr(uv_plan, "_OVERLAP_BLOCK", block)
        monkeypatch.setattr(parallel, "WORKERS", workers)
        assert uv_plan._overlap_count(uv, faces, R) == want


def test_xatlas_atlas_in_unit_square_without_overlap_and_with_padding():
    mesh = sphere_mesh(2)
    out, source = ensure_uvs(mesh, "atlas", resolution=128, padding=2)
    assert source == "xatlas"
    assert out.uvs.min() >= 0 and out.uvs.max() <= 1
    assert out.uvs.max(axis=0).max() > 0.9          # the atlas fills the map
    assert overlapping_texels(out, R=256) == 0
    assert uv_problems(out) is None
    # every vertex was remapped consistently: positions and normals of the same sphere
    np.testing.assert_allclose(np.linalg.norm(out.vertices, axis=1), 1, atol=1e-9)
    assert np.einsum("ij,ij->i", out.normals, out.vertices).min() > 0.95
    # charts: several islands; xatlas leaves 2·padding + 1 texels between charts, so even the
    # conservative bands (one texel around each chart) of two charts stay 3 texels apart:
    # no texel within two texels of a valid texel belongs to another chart
    charts = chart_ids(out)
    assert charts.max() >= 1
    g = rasterize(out, 128)
    lab = np.full((132, 132), -1)
    lab[2:-2, 2:-2] = np.where(g.valid, g.chart, -1)
    centre = lab[2:-2, 2:-2]
    for dr in range(-2, 3):
        for dc in range(-2, 3):
            other = lab[2 + dr:130 + dr, 2 + dc:130 + dc]
            clash = (centre >= 0) & (other >= 0) & (centre != other)
            assert not clash.any(), (dr, dc)


def test_xatlas_crash_is_retried_then_reported(monkeypatch, tmp_path):
    mesh = sphere_mesh(1)
    # the first attempt dies like a segfaulting xatlas; the retry (jittered) works
    crash_once = tmp_path / "crash_once.py"
    crash_once.write_text("import os, runpy, sys\n"
                          "flag = sys.argv[2] + '.tried'\n"
                          "if not os.path.exists(flag):\n"
                          "    open(flag, 'w').close(); os.abort()\n"
                          "runpy.run_module('baker.uvs.xatlas_worker', run_name='__main__')\n")
    monkeypatch.setattr(atlas_mod, "WORKER_COMMAND", (sys.executable, str(crash_once)))
    out, source = ensure_uvs(mesh, "atlas", resolution=64)
    assert source == "xatlas" and uv_problems(out) is None
    # always crashing: one clear UserError
    always = tmp_path / "always.py"
    always.write_text("import os\nos.abort()\n")
    monkeypatch.setattr(atlas_mod, "WORKER_COMMAND", (sys.executable, str(always)))
    with pytest.raises(UserError, match="xatlas"):
        ensure_uvs(mesh, "atlas", resolution=64)
