"""The whole bake through `vismap bake`: analytic answers per texel, determinism, the bundle,
bad input (one line, exit 2, nothing half-written) and interruption."""

from __future__ import annotations

import json

import numpy as np
import pytest

from baker.rays import raytrace
from baker.rays import tiles as tiles_module
from baker.rays import visibility
from baker.bundle.read import read_bundle
from baker.common.folders import sha256_file
from baker.common.errors import UserError
from baker.texels.filtering import box_mip_chain
from scenes import analytic
from scenes.library import scene_path
from viewer.cli import main


def bake(tmp_path, scene, *extra, name="out.vm"):
    out = tmp_path / name
    code = main(["bake", str(scene_path(scene) if isinstance(scene, str) else scene),
                 "-o", str(out), "--quiet", *extra])
    assert code == 0
    return read_bundle(out)


def texel_uv(res):
    c = (np.arange(res) + 0.5) / res
    return np.meshgrid(c, 1.0 - c)  # (u, v) per (row, column): row 0 is the top, v = 1


def texels_in(bundle, rect, margin=2):
    """Covered texels whose centres lie inside a UV rectangle, away from its edges."""
    res = bundle.resolution
    u, v = texel_uv(res)
    u0, v0, u1, v1 = rect
    m = margin / res
    return bundle.coverage & (u > u0 + m) & (u < u1 - m) & (v > v0 + m) & (v < v1 - m)


def uv_to_position(rect, u, v, corner, e_u, e_v):
    s = (u - rect[0]) / (rect[2] - rect[0])
    t = (v - rect[1]) / (rect[3] - rect[1])
    return corner + s[:, None] * e_u + t[:, None] * e_v


def sd(v, n, k=1):
    return np.sqrt(v * (1 - v) / (n * k))


def test_open_plane_bundle(tmp_path):
    b = bake(tmp_path, "open-plane", "--resolution", "48", "--rays", "64")
    inside = texels_in(b, analytic.OPEN_PLANE_UV, margin=0)
    assert inside.sum() == 48 * 48
    np.testing.assert_array_equal(b.visibility[inside], 1.0)
    angle = np.degrees(np.arccos(np.clip(b.bent[inside] @ [0, 1, 0], -1, 1)))
    assert angle.mean() < 2.6  # 0.4 MC standard errors at 64 rays, as in test_sampling
    meta = b.meta
    assert meta["uv_source"] == "mesh" and meta["texels"] == 48 * 48
    assert meta["rays_cast"] == 48 * 48 * 64 and meta["rays"] == 64


def _floor_points(b):
    """Object-space floor points of the floor-wall scene's floor texels (x ∈ [0, 1], z ∈ [−½, ½])."""
    sel = texels_in(b, analytic.FLOOR_UV)
    u, v = texel_uv(b.resolution)
    x0, y0, x1, y1 = analytic.FLOOR_UV
    s = (u[sel] - x0) / (x1 - x0)
    t = (v[sel] - y0) / (y1 - y0)
    return sel, s, t


@pytest.mark.parametrize("weighting", ["uniform", "cosine"])
def test_floor_and_wall_against_exact_solid_angles(tmp_path, weighting):
    n = 128
    b = bake(tmp_path, "floor-wall", "--resolution", "96", "--rays", str(n), "--weighting", weighting)
    mesh = b.mesh()
    sel = texels_in(b, analytic.FLOOR_UV)
    # recover each floor texel's surface point from the baked mesh by barycentric lookup of its UV
    u, v = texel_uv(b.resolution)
    points = _points_from_uv(mesh, u[sel], v[sel])
    assert np.allclose(points[:, 1], 0) and points[:, 0].min() >= 0
    origins = points + [0, raytrace.ORIGIN_OFFSET * np.linalg.norm(np.ptp(mesh.vertices, axis=0)), 0]
    expected_v, expected_b = analytic.floor_and_wall_expected(origins, weighting=weighting)
    got = b.visibility[sel]
    k = got.size
    assert abs((got - expected_v).mean()) < 5 * sd(0.5, n, k)
    assert np.abs(got - expected_v).max() < 5 * sd(0.5, n)
    near = points[:, 0] < 0.1
    assert near.sum() > 5 and np.abs(got[near] - 0.5).mean() < 0.02
    if weighting == "uniform":
        ang = np.degrees(np.arccos(np.clip(np.sum(b.bent[sel] * expected_b, axis=1), -1, 1)))
        assert ang.mean() < 2.0
        foot = np.degrees(np.arctan2(b.bent[sel][near, 0], b.bent[sel][near, 1]))
        assert abs(foot.mean() - 45.0) < 2.0


def _points_from_uv(mesh, u, v):
    """Surface points at UV coordinates (each inside some UV triangle), by barycentric lookup."""
    uv_all = mesh.visual.uv[mesh.faces]                  # (m, 3, 2)
    lo, hi = uv_all.min(axis=1), uv_all.max(axis=1)
    near = (hi[:, 0] >= u.min()) & (lo[:, 0] <= u.max()) & (hi[:, 1] >= v.min()) & (lo[:, 1] <= v.max())
    faces = mesh.faces[near]
    uv = uv_all[near]
    q = np.stack([u, v], 1)
    a, b_, c = uv[:, 0], uv[:, 1], uv[:, 2]
    v0, v1 = b_ - a, c - a
    den = v0[:, 0] * v1[:, 1] - v1[:, 0] * v0[:, 1]
    d = q[:, None, :] - a[None]
    l1 = (d[..., 0] * v1[None, :, 1] - v1[None, :, 0] * d[..., 1]) / den[None]
    l2 = (v0[None, :, 0] * d[..., 1] - d[..., 0] * v0[None, :, 1]) / den[None]
    l0 = 1 - l1 - l2
    inside = (l0 >= -1e-9) & (l1 >= -1e-9) & (l2 >= -1e-9)
    face = inside.argmax(axis=1)
    assert inside.any(axis=1).all()
    i = np.arange(len(q))
    w = np.stack([l0[i, face], l1[i, face], l2[i, face]], 1)
    return np.einsum("kj,kjd->kd", w, mesh.vertices[faces[face]])


@pytest.mark.parametrize("weighting", ["uniform", "cosine"])
def test_sphere_over_plane_bundle(tmp_path, weighting):
    n = 128
    b = bake(tmp_path, "sphere-over-plane", "--resolution", "128", "--rays", str(n),
             "--weighting", weighting)
    mesh = b.mesh()
    sel = texels_in(b, analytic.PLANE_UV)
    u, v = texel_uv(b.resolution)
    points = _points_from_uv(mesh, u[sel], v[sel])
    delta = raytrace.ORIGIN_OFFSET * np.linalg.norm(np.ptp(mesh.vertices, axis=0))
    origins = points + [0, delta, 0]
    expected_v, expected_b, valid = analytic.sphere_over_plane_expected(origins, 0.5, [0, 1.0, 0], weighting)
    assert valid.all()
    got = b.visibility[sel]
    err = got - expected_v
    assert abs(err.mean()) < 5 * sd(0.8, n, got.size) + 1e-3
    assert np.abs(err).max() < 5 * sd(expected_v.min(), n) + 1e-3
    under = np.linalg.norm(points[:, [0, 2]], axis=1) < 0.05
    exact = np.cos(np.arcsin(0.5)) if weighting == "uniform" else 0.75
    assert under.any() and np.abs(got[under] - exact).max() < 5 * sd(exact, n) + 2e-3
    ang = np.degrees(np.arccos(np.clip(np.sum(b.bent[sel] * expected_b, axis=1), -1, 1)))
    assert ang.mean() < 3.0


def test_same_seed_same_bytes_whatever_threads_and_blocks(tmp_path, monkeypatch):
    args = ("--resolution", "40", "--rays", "32", "--seed", "5")
    one = bake(tmp_path, "sphere-over-plane", *args, "--threads", "1", name="a.vm")
    monkeypatch.setattr(visibility, "BLOCK_RAYS", 999)
    two = bake(tmp_path, "sphere-over-plane", *args, "--threads", "2", name="b.vm")
    for f in ("visibility.exr", "ao.png", "bent_normals.png", "mesh.glb"):
        assert sha256_file(one.path / f) == sha256_file(two.path / f), f
    other = bake(tmp_path, "sphere-over-plane", "--resolution", "40", "--rays", "32", "--seed", "6",
                 name="c.vm")
    assert sha256_file(other.path / "visibility.exr") != sha256_file(one.path / "visibility.exr")


def test_error_rule_same_bytes_whatever_threads_and_blocks(tmp_path, monkeypatch):
    args = ("--resolution", "40", "--rays", "128", "--seed", "5", "--adaptive", "error",
            "--v-error", "0.04", "--b-error", "8")
    one = bake(tmp_path, "sphere-over-plane", *args, "--threads", "1", name="a.vm")
    monkeypatch.setattr(visibility, "BLOCK_RAYS", 999)
    two = bake(tmp_path, "sphere-over-plane", *args, "--threads", "2", name="b.vm")
    for f in ("visibility.exr", "ao.png", "bent_normals.png", "mesh.glb"):
        assert sha256_file(one.path / f) == sha256_file(two.path / f), f
    assert one.meta["adaptive_rule"] == "error" and one.meta["settings"]["rays"]["rule"] == "error"
    assert one.meta["rays_cast"] == two.meta["rays_cast"]


def test_adaptive_casts_no_more_than_fixed(tmp_path):
    fixed = bake(tmp_path, "sphere-over-plane", "--resolution", "48", "--rays", "128", name="f.vm")
    adapt = bake(tmp_path, "sphere-over-plane", "--resolution", "48", "--rays", "128", "--adaptive",
                 "--batch", "16", name="a.vm")
    assert adapt.meta["rays_cast"] < fixed.meta["rays_cast"]
    dist = adapt.meta["rays_per_texel"]
    assert dist["max"] <= 128 and dist["min"] >= 16 * 3
    assert sum(dist["histogram"].values()) == adapt.meta["texels"]
    sel = adapt.coverage
    assert np.abs(adapt.visibility[sel] - fixed.visibility[sel]).mean() < 0.02


def test_every_mip_level_is_free_of_background(tmp_path):
    # the mask's own UVs are an oval in the unit square: gutters around it
    b = bake(tmp_path, "face-mask", "--resolution", "64", "--rays", "16", "--blur", "1")
    assert 0.3 < b.coverage.mean() < 0.95
    chain = box_mip_chain(np.dstack([b.visibility, b.bent]))
    lo, hi = b.visibility[b.coverage].min(), b.visibility[b.coverage].max()
    for level in chain:
        assert np.all(level[..., 0] >= lo - 1e-6) and np.all(level[..., 0] <= hi + 1e-6)
        assert np.linalg.norm(level[..., 1:], axis=-1).min() > 0.3
    # the gutters really were filled: no zero (background) texel anywhere at level 0
    assert np.linalg.norm(b.bent, axis=-1).min() > 0.99


def test_blur_keeps_constant_map_and_stays_inside_charts(tmp_path):
    b = bake(tmp_path, "open-plane", "--resolution", "32", "--rays", "16", "--blur", "2")
    np.testing.assert_array_equal(b.visibility[b.coverage], 1.0)


def test_ao_only_bundle(tmp_path):
    full = bake(tmp_path, "sphere-over-plane", "--resolution", "48", "--rays", "32", name="f.vm")
    ao = bake(tmp_path, "sphere-over-plane", "--resolution", "48", "--rays", "32", "--ao-only", name="a.vm")
    np.testing.assert_array_equal(ao.visibility, full.visibility)
    assert ao.meta["ao_only"] and not full.meta["ao_only"]


def test_bundle_contents_and_glb_round_trip(tmp_path):
    b = bake(tmp_path, "face-mask", "--resolution", "32", "--rays", "8")
    meta = json.loads((b.path / "bake.json").read_text())
    for key in ("version", "resolution", "rays", "weighting", "adaptive", "seed", "texels", "rays_cast",
                "seconds", "rays_per_second", "total_seconds", "mesh_sha256", "uv_source"):
        assert key in meta
    assert meta["mesh_sha256"] == sha256_file(scene_path("face-mask"))
    source = analytic  # noqa: F841
    from scenes.library import make_mesh
    src = make_mesh("face-mask")
    mesh = b.mesh()
    assert len(mesh.faces) == len(src.faces)
    # kept UVs survive the glb round trip (glTF stores v down; trimesh flips it back)
    np.testing.assert_allclose(np.sort(mesh.visual.uv, axis=0), np.sort(src.visual.uv, axis=0), atol=1e-6)
    from baker.common.images import read_image
    ao, _ = read_image(b.path / "ao.png")
    np.testing.assert_allclose(ao[..., 0], b.visibility, atol=1 / 65535 + 1e-7)


def test_reader_checks_version_and_mesh(tmp_path):
    b = bake(tmp_path, "open-plane", "--resolution", "16", "--rays", "4")
    meta = json.loads((b.path / "bake.json").read_text())
    (b.path / "bake.json").write_text(json.dumps(dict(meta, version=99)))
    with pytest.raises(UserError, match="version"):
        read_bundle(b.path)
    (b.path / "bake.json").write_text(json.dumps(meta))
    with open(b.path / "mesh.glb", "ab") as fh:
        fh.write(b"\0")
    with pytest.raises(UserError, match="belong together"):
        read_bundle(b.path)


# ---------------------------------------------------------------- bad input: one line, exit 2

def _bad(tmp_path, capsys, argv, needle):
    out = tmp_path / "bad.vm"
    code = main(["bake", *argv, "-o", str(out), "--quiet"]) if "-o" not in argv else main(["bake", *argv, "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert len(err.splitlines()) == 1 and needle in err and "Traceback" not in err, err
    assert not out.exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".bad.vm")]


def test_missing_mesh(tmp_path, capsys):
    _bad(tmp_path, capsys, [str(tmp_path / "nope.obj")], "no such file")


def test_unreadable_mesh(tmp_path, capsys):
    f = tmp_path / "junk.ply"
    f.write_bytes(b"\x00\x01garbage" * 10)
    _bad(tmp_path, capsys, [str(f)], "junk.ply")


def test_empty_mesh(tmp_path, capsys):
    f = tmp_path / "empty.obj"
    f.write_text("")
    _bad(tmp_path, capsys, [str(f)], "empty.obj")


def test_point_cloud(tmp_path, capsys):
    f = tmp_path / "cloud.obj"
    f.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    _bad(tmp_path, capsys, [str(f)], "cloud.obj")


def test_nan_vertices(tmp_path, capsys):
    f = tmp_path / "nan.obj"
    f.write_text("v 0 0 0\nv 1 0 nan\nv 0 1 0\nf 1 2 3\n")
    _bad(tmp_path, capsys, [str(f)], "nan.obj")


@pytest.mark.parametrize("flag,value", [("--resolution", "4"), ("--resolution", "100000"),
                                        ("--rays", "0"), ("--rays", "10000000")])
def test_out_of_range(tmp_path, capsys, flag, value):
    _bad(tmp_path, capsys, [str(scene_path("open-plane")), flag, value], "out of range")


def test_degenerate_faces_are_skipped_and_counted(tmp_path):
    f = tmp_path / "degen.obj"
    f.write_text("v 0 0 0\nv 1 0 0\nv 0 0 -1\nv 2 0 0\nvt 0 0\nvt 1 0\nvt 0 1\nvt 1 1\n"
                 "f 1/1 2/2 3/3\nf 1/1 2/2 4/4\nf 1/1 1/1 2/2\n")
    out = tmp_path / "d.vm"
    assert main(["bake", str(f), "-o", str(out), "--resolution", "16", "--rays", "4", "--quiet"]) == 0
    assert read_bundle(out).meta["degenerate_faces_skipped"] == 2


def test_refuses_foreign_output_folder(tmp_path, capsys):
    out = tmp_path / "bad.vm"
    out.mkdir()
    (out / "precious.txt").write_text("keep me")
    code = main(["bake", str(scene_path("open-plane")), "-o", str(out), "--quiet", "--resolution", "16",
                 "--rays", "4"])
    err = capsys.readouterr().err
    assert code == 2 and "precious.txt" in err and (out / "precious.txt").exists()
    # vismap replaces only its own bundles: --force does not remove foreign files either
    assert main(["bake", str(scene_path("open-plane")), "-o", str(out), "--quiet", "--resolution", "16",
                 "--rays", "4", "--force"]) == 2
    assert (out / "precious.txt").read_text() == "keep me" and not (out / "bake.json").exists()


def test_interrupted_bake_leaves_previous_bundle(tmp_path, monkeypatch):
    b = bake(tmp_path, "open-plane", "--resolution", "16", "--rays", "4")
    before = {f.name: sha256_file(f) for f in b.path.iterdir() if f.is_file()}

    def interrupt(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(tiles_module, "visibility_at_points", interrupt)
    assert main(["bake", str(scene_path("open-plane")), "-o", str(b.path), "--quiet",
                 "--resolution", "32", "--rays", "8"]) == 130
    monkeypatch.undo()
    # and interrupted while writing the bundle itself
    import baker.bundle.write as bundle_write
    monkeypatch.setattr(bundle_write, "_write_glb", interrupt)
    assert main(["bake", str(scene_path("open-plane")), "-o", str(b.path), "--quiet",
                 "--resolution", "32", "--rays", "8"]) == 130
    after = {f.name: sha256_file(f) for f in b.path.iterdir() if f.is_file()}
    assert after == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.vm"]


@pytest.mark.parametrize("weighting", ["uniform", "cosine"])
def test_crease_texels_see_their_solid_angle(tmp_path, weighting):
    """Every covered texel of the floor, the conservative band along the concave crease at the
    wall's foot included, has the exact V of its ray origin (no V = 0 lines: an origin on the
    crease lies on the wall's plane, where every ray hits the wall at t = 0, unless it is kept
    an origin offset inside its triangle)."""
    from baker.meshes.load import load_mesh
    from baker.rays.raytrace import origin_offset
    from baker.texels.rasterizer import rasterize

    n, R = 128, 64
    b = bake(tmp_path, "floor-wall", "--resolution", str(R), "--rays", str(n), "--weighting", weighting)
    mesh = load_mesh(scene_path("floor-wall"))
    gbuf = rasterize(mesh, R)
    offset = origin_offset(mesh.vertices)
    points, _, geo = gbuf.geometry(inset=offset)
    got = b.visibility.reshape(-1)[gbuf.texels]
    assert got.min() > 0.3                          # nothing on the floor or the wall is that closed
    floor = (geo[:, 1] > 0.5) & (points[:, 0] > 0)
    crease = floor & (points[:, 0] < 0.5 / R)       # the band along the wall's foot
    assert crease.sum() >= R // 2
    expected, _ = analytic.floor_and_wall_expected(points[floor] + [0, offset, 0], weighting=weighting)
    err = got[floor] - expected
    assert abs(err.mean()) < 5 * sd(0.5, n, floor.sum()) and np.abs(err).max() < 5 * sd(0.5, n)
    at_crease = got[crease]
    assert np.abs(at_crease - 0.5).max() < 5 * sd(0.5, n) + 0.01


def test_crease_texels_without_the_inset_are_black(tmp_path, monkeypatch):
    """Negative control: with ray origins on the triangles' edges the crease band bakes V = 0."""
    import baker.rays.raytrace

    monkeypatch.setattr(baker.rays.raytrace, "origin_offset", lambda vertices: 0.0)
    b = bake(tmp_path, "floor-wall", "--resolution", "64", "--rays", "32")
    assert (b.visibility[b.coverage] == 0).sum() >= 32
