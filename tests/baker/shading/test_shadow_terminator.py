"""The shadow terminator in texture space (vm-lights): on a smooth low-poly sphere under a small
low sun, the exact answer of the smooth shape is that the sphere shadows none of its own points
whose normal faces the light (tests/terminator_scene.py); the shadow rays start from the curved
surface (baker.rays.light_visibility.terminator_origins), so the lights' visibility of every texel
with N·l above the sun's radius is 1, where the flat triangles' origins leave faceted bands of 0.
A plate between the sun and the sphere still casts its shadow; flat faces are untouched."""

from __future__ import annotations

import numpy as np
import pytest

import terminator_scene as ts
from baker.rays.light_visibility import (SMOOTH_FACE_TOLERANCE, light_visibility, smooth_faces,
                                         terminator_origins)
from baker.rays.raytrace import Occluder
from baker.shading import shade as shading
from baker.shading.surface import bundle_mesh, surface_texels, texel_geometry

ALBEDO = 0.7
MARGIN = 0.02        # N·l above the sun's disc (sin 0.5° = 0.0087): fully lit on the smooth sphere
BAND = 0.3           # ... and below this: the band along the terminator


@pytest.fixture(scope="module", params=[1, 2], ids=["80-faces", "320-faces"])
def sphere(request, tmp_path_factory):
    """(bundle, the sphere's texels' visibility of the sun (k,), their normals (k, 3), the
    surface) for the smooth icosphere with the plate; the visibility from the vm-lights map."""
    mesh = ts.smooth_sphere(request.param, plate=True)
    bundle = ts.bundle_of(mesh, tmp_path_factory.mktemp(f"terminator{request.param}"))
    rgb = shading.shade_vm_lights(bundle, np.zeros((16, 32, 3), np.float32), [ts.sun_light()], 0.0, ALBEDO)
    surface = surface_texels(bundle)
    on = surface.face < mesh.metadata["sphere_faces"]
    normal = surface.normal[on]
    facing = np.maximum(normal @ ts.SUN, 0.0)
    direct = rgb.reshape(-1, 3)[surface.index[on]].astype(np.float64)
    vis = np.divide(direct, ALBEDO / np.pi * facing[:, None] * np.asarray(ts.SUN_POWER),
                    out=np.zeros_like(direct), where=facing[:, None] > 1e-6)
    return bundle, vis[:, 0], normal, surface, on


def terminator_band(normal):
    """The texels along the terminator that face the sun by more than its radius, clear of the
    plate's shadow and its edge."""
    cosine = normal @ ts.SUN
    _, clearance = ts.plate_hit(normal)
    return (cosine > MARGIN) & (cosine < BAND) & (clearance < -0.03)


def test_no_self_shadow_along_the_terminator_of_a_smooth_sphere(sphere):
    bundle, vis, normal, surface, on = sphere
    band = terminator_band(normal)
    assert band.sum() > 1000
    error = 1.0 - vis[band]
    print(f"texture space, N·l in ({MARGIN}, {BAND}): visibility error mean {error.mean():.2e}, "
          f"max {error.max():.2e} over {band.sum()} texels")
    assert error.max() < 1e-5                          # exact: every one of the 64 rays escapes
    lit = (normal @ ts.SUN > MARGIN) & (ts.plate_hit(normal)[1] < -0.03)
    assert (1.0 - vis[lit]).max() < 1e-5               # the whole lit side, not only the band


def test_the_flat_triangles_origins_leave_faceted_bands(sphere):
    """The teeth: the same texels traced from the flat triangle (the rule before the terminator
    offset) are shadowed in bands: several per cent of the band's visibility is lost."""
    bundle, vis, normal, surface, on = sphere
    band = terminator_band(normal)
    mesh = bundle_mesh(bundle)
    flat = light_visibility(Occluder(mesh.vertices, mesh.faces), surface.position[on][band],
                            surface.geometric_normal[on][band], ts.SUN, np.radians(ts.SUN_RADIUS_DEG))
    print(f"from the flat triangles: error mean {(1 - flat).mean():.3f}, "
          f"{(flat < 0.5).mean():.1%} of the band in shadow")
    assert (1.0 - flat).mean() > 0.02 and (flat == 0.0).sum() > 50


def test_a_real_occluder_still_casts_its_shadow(sphere):
    bundle, vis, normal, surface, on = sphere
    hit, clearance = ts.plate_hit(normal)
    umbra = hit & (clearance > 0.03)
    assert umbra.sum() > 100
    np.testing.assert_array_equal(vis[umbra], 0.0)


def test_terminator_origins_lie_on_or_outside_the_smooth_sphere():
    """Hanika's point: on the sphere's faces, p' is never inside the circumscribed sphere (and
    never more than the faces' sagitta outside it); it moves along the outer side; a point on
    a corner stays where it is and counts as on the curved surface."""
    mesh = ts.smooth_sphere(1)
    rng = np.random.default_rng(4)
    f = rng.integers(0, len(mesh.faces), 5000)
    b = rng.dirichlet([1.0, 1.0, 1.0], 5000)
    b[:50] = np.eye(3)[rng.integers(0, 3, 50)]                 # corners
    corners = np.asarray(mesh.vertices)[np.asarray(mesh.faces)[f]]
    normals = np.asarray(mesh.vertex_normals)[np.asarray(mesh.faces)[f]]
    p = np.einsum("kj,kjd->kd", b, corners)
    q, moved = terminator_origins(p, b, corners, normals)
    assert moved.all()
    r = np.linalg.norm(q - ts.CENTRE, axis=1) / ts.RADIUS
    assert r.min() > 1.0 - 1e-12 and r.max() < 1.06
    np.testing.assert_allclose(q[:50], p[:50], atol=1e-15)
    assert (np.linalg.norm(p[50:] - ts.CENTRE, axis=1) < ts.RADIUS).all()   # p itself is inside


def test_flat_faces_keep_their_points_bit_for_bit():
    """Where vertex normals equal the face normal (a box, a single triangle, float32 normals
    of flat faces, or normals flipped to the back) the origin is p exactly and not 'moved', so a
    flat mesh's vm-lights map is the same bytes; a bend above the tolerance does move."""
    import trimesh

    box = trimesh.creation.box()
    tri = np.asarray(box.vertices)[np.asarray(box.faces)]
    n = np.repeat(np.asarray(box.face_normals)[:, None, :], 3, axis=1).astype(np.float32).astype(np.float64)
    rng = np.random.default_rng(1)
    b = rng.dirichlet([1.0, 1.0, 1.0], len(tri))
    p = np.einsum("kj,kjd->kd", b, tri)
    for normals in (n, -n, 3.0 * n):
        q, moved = terminator_origins(p, b, tri, normals)
        assert not moved.any() and not smooth_faces(tri, normals).any()
        assert q.tobytes() == p.tobytes()
    bent = n.copy()
    bent[:, 0] = bent[:, 0] + 10 * SMOOTH_FACE_TOLERANCE * np.cross(bent[:, 0], tri[:, 1] - tri[:, 0])
    assert smooth_faces(tri, bent).all()


def test_flat_scene_vm_lights_map_is_unchanged(tmp_path):
    """The sphere over the plane's plane texels (flat) get the same visibility as traced from the
    flat triangle with the geometric horizon: the terminator offset changes nothing there."""
    from scenes.analytic import sphere_over_plane

    mesh = sphere_over_plane(subdivisions=1, n_plane=4)
    bundle = ts.bundle_of(mesh, tmp_path)
    l = np.array([0.6, 0.5, 0.3]) / np.linalg.norm([0.6, 0.5, 0.3])
    sun = ts.sun_light(l)
    rgb = shading.shade_vm_lights(bundle, np.zeros((16, 32, 3), np.float32), [sun], 0.0, ALBEDO, rays=16)
    surface = surface_texels(bundle)
    plane = np.abs(surface.position[:, 1]) < 1e-9
    m = bundle_mesh(bundle)
    lit = np.flatnonzero(plane)
    origin, horizon = shading.shadow_ray_starts(surface, m, lit)
    assert origin.tobytes() == surface.position[lit].tobytes()
    assert horizon.tobytes() == surface.geometric_normal[lit].tobytes()
    geo = texel_geometry(bundle)
    assert geo.face.shape == (bundle.resolution,) * 2 and (geo.face[geo.mask] >= 0).all()
    np.testing.assert_allclose(geo.barycentric[geo.mask].sum(axis=1), 1.0, atol=1e-6)
    assert np.isfinite(rgb).all()
