"""The Embree wrapper (baker.rays.raytrace.Occluder) against a plain numpy ray–triangle intersector.

As trimesh checks its ray back ends against each other: random rays against a small random
mesh (placed far from the origin and scaled, so the wrapper's recentring matters), compared
with Möller–Trumbore in float64.  Rays that pass within a small margin of a triangle's edge,
graze its plane or end near max_distance are ambiguous in float32 and left out; every other
ray must agree.
"""

from __future__ import annotations

import numpy as np
import pytest

from baker.rays import raytrace
from baker.rays.raytrace import ORIGIN_OFFSET, Occluder

MARGIN = 1e-4      # barycentric / parallel-ness margin (float32 has ~1e-7)


def random_mesh(rng, triangles=40, centre=(50.0, -20.0, 7.0), size=10.0):
    """A soup of random triangles in a box of side `size` about `centre` (vertices, faces)."""
    corner = rng.uniform(-0.5, 0.5, size=(triangles, 1, 3))
    tris = corner + rng.uniform(-0.25, 0.25, size=(triangles, 3, 3))
    vertices = (tris.reshape(-1, 3) * size + np.asarray(centre))
    return vertices, np.arange(3 * triangles).reshape(-1, 3)


def moller_trumbore(origins, directions, vertices, faces):
    """Per (ray, triangle): t along the ray and whether the pair is ambiguous (k, m) each.

    t is NaN where the ray's line misses the triangle (or is parallel to it); hits behind
    the origin have t < 0.  Back faces count (no culling), as in Embree.
    """
    v0, v1, v2 = (vertices[faces[:, i]] for i in range(3))
    e1, e2 = v1 - v0, v2 - v0
    d = directions[:, None, :]
    p = np.cross(d, e2[None])
    det = np.einsum("mj,kmj->km", e1, p)
    scale = (np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1))[None] * np.linalg.norm(d, axis=2)
    parallel = np.abs(det) < MARGIN * scale
    inv = 1.0 / np.where(parallel, 1.0, det)
    s = origins[:, None, :] - v0[None]
    u = np.einsum("kmj,kmj->km", s, p) * inv
    q = np.cross(s, e1[None])
    v = np.einsum("kj,kmj->km", directions, q) * inv
    t = np.einsum("mj,kmj->km", e2, q) * inv
    bary = np.minimum(np.minimum(u, v), 1.0 - u - v)
    inside = ~parallel & (bary >= 0)
    ambiguous = ~parallel & (np.abs(bary) < MARGIN)
    return np.where(inside, t, np.nan), ambiguous


def unit(rng, k):
    d = rng.normal(size=(k, 3))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


@pytest.fixture
def scene(rng):
    vertices, faces = random_mesh(rng)
    return vertices, faces, Occluder(vertices, faces, threads=1)


def random_rays(vertices, faces, rng, k=4000):
    """k rays from around the mesh in random directions, with the exact hit distances (k, m)
    and where the exact answer is too close to call."""
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    origins = rng.uniform(lo - 2, hi + 2, size=(k, 3))
    directions = unit(rng, k)
    t, ambiguous = moller_trumbore(origins, directions, vertices, faces)
    return origins, directions, t, ambiguous


def test_occluded_matches_moller_trumbore(scene, rng):
    vertices, faces, occ = scene
    origins, directions, t, ambiguous = random_rays(vertices, faces, rng)
    eps = MARGIN * occ.diagonal
    ambiguous |= (np.abs(t) < eps)          # origin (nearly) on a triangle
    expected = (t > 0).any(axis=1)
    clear = ~ambiguous.any(axis=1)
    assert clear.mean() > 0.95
    assert min(expected[clear].sum(), (~expected[clear]).sum()) > 300   # both hits and misses
    got = occ.occluded(origins, directions)
    np.testing.assert_array_equal(got[clear], expected[clear])
    # back faces occlude too: some of the agreed hits are on the triangle's back side
    n = np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]], vertices[faces[:, 2]] - vertices[faces[:, 0]])
    first = np.argmin(np.where(t > 0, t, np.inf), axis=1)
    from_behind = np.einsum("kj,kj->k", directions, n[first]) > 0
    assert (got & clear & from_behind).any() and (got & clear & ~from_behind).any()


def test_max_distance(scene, rng):
    vertices, faces, occ = scene
    origins, directions, t, ambiguous = random_rays(vertices, faces, rng)
    max_distance = 0.3 * occ.diagonal
    eps = MARGIN * occ.diagonal
    ambiguous |= (np.abs(t) < eps) | (np.abs(t - max_distance) < eps)
    clear = ~ambiguous.any(axis=1)
    expected = ((t > 0) & (t < max_distance)).any(axis=1)
    unlimited = (t > 0).any(axis=1)
    assert (clear & unlimited & ~expected).sum() > 30          # hits beyond max_distance exist
    got = occ.occluded(origins, directions, max_distance=max_distance)
    np.testing.assert_array_equal(got[clear], expected[clear])
    # an infinite distance is the same as none
    np.testing.assert_array_equal(occ.occluded(origins, directions, max_distance=np.inf),
                                  occ.occluded(origins, directions))


def test_chunks_and_threads_do_not_change_answers(scene, rng, monkeypatch):
    vertices, faces, occ = scene
    origins = rng.uniform(vertices.min(axis=0), vertices.max(axis=0), size=(1000, 3))
    directions = unit(rng, 1000)
    whole = occ.occluded(origins, directions)
    monkeypatch.setattr(raytrace, "CHUNK_RAYS", 97)
    np.testing.assert_array_equal(occ.occluded(origins, directions, threads=3), whole)
    np.testing.assert_array_equal(occ.occluded(origins.astype(np.float32), directions), whole)


def test_offset_origins_formula(scene, rng):
    vertices, _, occ = scene
    assert occ.diagonal == pytest.approx(np.linalg.norm(vertices.max(axis=0) - vertices.min(axis=0)))
    p = rng.normal(size=(10, 3))
    n = unit(rng, 10)
    np.testing.assert_allclose(occ.offset_origins(p, n), p + ORIGIN_OFFSET * occ.diagonal * n, rtol=0,
                               atol=1e-12)


def test_offset_origins_cure_self_hits(scene, rng):
    """Rays leaving random surface points through the offset origin: exactly the float64 answer.

    The offset point is off the triangle's plane by ORIGIN_OFFSET × diagonal, on the side the
    ray leaves to, so Möller–Trumbore (float64) never finds the start triangle; Embree in
    float32 must not either (no self-hits), and must find the other triangles.
    """
    vertices, faces, occ = scene
    k = 4000
    f = rng.integers(0, len(faces), k)
    b = rng.dirichlet(np.ones(3), k)
    tri = vertices[faces[f]]
    points = np.einsum("kj,kjd->kd", b, tri)
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    directions = unit(rng, k)
    side = np.sign(np.einsum("kj,kj->k", directions, n))
    grazing = np.abs(np.einsum("kj,kj->k", directions, n)) < 0.05
    origins = occ.offset_origins(points, side[:, None] * n)
    t, ambiguous = moller_trumbore(origins, directions, vertices, faces)
    own = np.zeros_like(ambiguous)
    own[np.arange(k), f] = True
    # the start triangle is behind the offset origin (t < 0 or no crossing), never ambiguous
    assert not (t[own & ~grazing[:, None]] > -0.5 * ORIGIN_OFFSET * occ.diagonal).any()
    eps = MARGIN * occ.diagonal
    ambiguous |= np.abs(t) < eps
    clear = ~(ambiguous & ~own).any(axis=1) & ~grazing
    assert clear.mean() > 0.8
    expected = (t > 0).any(axis=1)
    assert 0.05 < expected[clear].mean() < 0.95
    np.testing.assert_array_equal(occ.occluded(origins, directions)[clear], expected[clear])
    # without the offset, float32 does report self-hits on some rays: the offset is needed
    assert occ.occluded(points, directions)[clear & ~expected].any()
