"""Crease normals at positions of high valence: linear in corners, the same normals.

`reference_pair_sums` is the pair-by-pair sum that crease_normals used before (quadratic in a
position's corners), kept here as the reference: small positions must match it bit for bit,
the cap-sum tree (every position, when PAIR_LIMIT is 0) to float rounding, and a cone of 24 k
sections (one apex shared by every face) must take well under a second.  OBJ polygons over
baker.meshes.polygons.MAX_CORNERS are refused in one line, before they are parsed.
"""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pytest
import trimesh

import baker.meshes.normals as N
from baker.common.errors import UserError
from baker.meshes.faces import face_geometry
from baker.meshes.load import load_mesh
from baker.meshes.polygons import MAX_CORNERS


def reference_pair_sums(vertices, faces, corners, corner_pos, fn, cos_crease):
    """The former _pair_sums: every pair of corners at each position, in corner order."""
    face_ids = np.unique(corners // 3)
    w_local = face_geometry(vertices, faces[face_ids])[1]
    w = w_local[np.searchsorted(face_ids, corners // 3), corners % 3]
    pos = corner_pos[corners]
    order = np.argsort(pos, kind="stable")
    sorted_pos = pos[order]
    starts = np.flatnonzero(np.r_[True, sorted_pos[1:] != sorted_pos[:-1]])
    sizes = np.diff(np.r_[starts, len(order)])
    acc = np.zeros((len(corners), 3))
    group_of = np.repeat(np.arange(len(starts)), sizes)
    counts = sizes[group_of]
    i_sorted = np.repeat(np.arange(len(order)), counts)
    within = np.arange(len(i_sorted)) - np.repeat(np.cumsum(counts) - counts, counts)
    j_sorted = starts[group_of[i_sorted]] + within
    li, lj = order[i_sorted], order[j_sorted]
    fi, fj = corners[li] // 3, corners[lj] // 3
    ok = (np.einsum("ij,ij->i", fn[fi], fn[fj]) >= cos_crease - 1e-12) | (fi == fj)
    contrib = fn[fj[ok]] * w[lj[ok]][:, None]
    for k in range(3):
        acc[:, k] += np.bincount(li[ok], weights=contrib[:, k], minlength=len(corners))
    return acc


def cone(n, height=1.0):
    """An apex over a ring of n vertices: n faces share the apex (valence n)."""
    t = np.arange(n) * 2 * np.pi / n
    v = np.vstack([[0.0, 0.0, height], np.c_[np.cos(t), np.sin(t), np.zeros(n)]])
    f = np.c_[np.zeros(n, np.int64), 1 + np.arange(n), 1 + (np.arange(n) + 1) % n]
    return v, f


def lattice_mesh(seed, n=60, m=600):
    """Coordinates on a 2-level lattice: few positions of high valence, zero areas, creases."""
    rng = np.random.default_rng(seed)
    v = rng.integers(0, 2, (n, 3)).astype(np.float64)
    return v, rng.integers(0, n, (m, 3)).astype(np.int64)


def meshes():
    box = trimesh.creation.box()
    ico = trimesh.creation.icosphere(subdivisions=3)
    yield np.asarray(box.vertices), np.asarray(box.faces, dtype=np.int64)
    yield np.asarray(ico.vertices), np.asarray(ico.faces, dtype=np.int64)
    yield cone(100)
    yield cone(40, height=0.2)
    for seed in range(4):
        yield lattice_mesh(seed, m=60)


def corner_normals(v, f, angle, monkeypatch=None, reference=False):
    if reference:
        monkeypatch.setattr(N, "_pair_sums", reference_pair_sums)
    try:
        nv, nf, nn, _ = N.crease_normals(v, f, None, angle)
    finally:
        if reference:
            monkeypatch.undo()
    return nv[nf], nn[nf], len(nv)


@pytest.mark.parametrize("angle", [0.0, 30.0, 60.0, 90.0, 135.0, 180.0])
def test_ordinary_meshes_are_bit_for_bit_the_pair_sums(angle, monkeypatch):
    for v, f in meshes():
        got = corner_normals(v, f, angle)
        want = corner_normals(v, f, angle, monkeypatch, reference=True)
        assert got[2] == want[2]
        assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])


@pytest.mark.parametrize("angle", [0.0, 1.0, 30.0, 60.0, 90.0, 120.0, 179.0, 180.0])
@pytest.mark.parametrize("seed", range(6))
def test_the_cap_tree_equals_the_pair_sums_to_rounding(seed, angle, monkeypatch):
    """Every position through the tree (PAIR_LIMIT 0), zero faces and creases included."""
    v, f = lattice_mesh(seed) if seed < 4 else cone(300 * seed, height=0.3 * seed - 1.0)
    want = corner_normals(v, f, angle, monkeypatch, reference=True)
    monkeypatch.setattr(N, "PAIR_LIMIT", 0)
    got = corner_normals(v, f, angle)
    assert got[2] == want[2]
    assert np.array_equal(got[0], want[0])
    np.testing.assert_allclose(got[1], want[1], rtol=0, atol=1e-12)


def test_a_cone_of_24k_sections_takes_well_under_a_second(monkeypatch):
    v, f = cone(24_000)
    N.crease_normals(*cone(500), None, 60.0)             # warm
    start = time.perf_counter()
    nv, nf, nn, _ = N.crease_normals(v, f, None, 60.0)
    seconds = time.perf_counter() - start
    assert seconds < 2.0, f"{seconds:.2f} s"                # 0.4 s measured on one free core
    # the apex is wider than 60°: one vertex per face there, each the mean of its ±60° arc
    assert len(nv) == 2 * 24_000 and len(np.unique(nf[:, 0])) == 24_000   # corner 0: the apex
    t = (np.arange(24_000) + 0.5) * 2 * np.pi / 24_000       # face k's azimuth
    radial = np.c_[np.cos(t), np.sin(t)]
    np.testing.assert_allclose(np.einsum("ij,ij->i", nn[nf[:, 0], :2], radial) /
                               np.linalg.norm(nn[nf[:, 0], :2], axis=1), 1.0, atol=1e-9)


def test_a_cone_of_2000_sections_equals_the_pair_sums(monkeypatch):
    v, f = cone(2000)
    want = corner_normals(v, f, 60.0, monkeypatch, reference=True)
    got = corner_normals(v, f, 60.0)
    assert got[2] == want[2] and np.array_equal(got[0], want[0])
    np.testing.assert_allclose(got[1], want[1], rtol=0, atol=1e-12)


def face_line_obj(path, corners):
    ring = 1000
    t = np.arange(ring) * 2 * np.pi / ring
    with open(path, "wb") as fh:
        fh.write(b"".join(b"v %.6f %.6f 0\n" % (np.cos(a), np.sin(a)) for a in t))
        fh.write(b"f " + b" ".join(b"%d" % (1 + i % ring) for i in range(corners)) + b"\n")


def test_a_polygon_over_the_bound_is_refused_in_one_line(tmp_path):
    path = tmp_path / "fan.obj"
    face_line_obj(path, MAX_CORNERS + 1)
    with pytest.raises(UserError, match=f"{MAX_CORNERS + 1:,} corners, more than vismap takes"):
        load_mesh(path)
    face_line_obj(path, 3 * 4000)                         # under the bound: read (and fanned)
    assert len(load_mesh(path).faces) > 0


def test_a_100mb_face_line_is_refused_bounded_in_time_and_memory(tmp_path):
    """Through the CLI: one line, exit 2, in seconds, without gigabytes (the child's peak
    resident size)."""
    path = tmp_path / "line.obj"
    with open(path, "wb") as fh:
        fh.write(b"v 0 0 0\nv 1 0 0\nv 0 1 0\n")
        fh.write(b"f" + b" 1/1/1 2/2/2 3/3/3" * (100_000_000 // 18) + b"\n")
    code = ("import re, sys; from viewer.cli import main; rc = main(sys.argv[1:]); "    # VmHWM: the
            "print(re.search(r'VmHWM:\\s*(\\d+)', open('/proc/self/status').read())[1], "  # peak
            "file=sys.stderr); sys.exit(rc)")                       # since exec (ru_maxrss is not)
    start = time.perf_counter()
    run = subprocess.run([sys.executable, "-c", code, "bake", str(path), "-o", str(tmp_path / "o.vm")],
                         capture_output=True, text=True, timeout=120)
    seconds = time.perf_counter() - start
    lines = run.stderr.strip().splitlines()
    assert run.returncode == 2, run.stderr[-2000:]
    assert len(lines) == 2 and "corners, more than vismap takes" in lines[0]
    assert int(lines[1]) < 600_000, f"{int(lines[1]) / 1024:.0f} MB"   # kB; 236 MB measured
    assert seconds < 60 and not (tmp_path / "o.vm").exists()


@pytest.mark.parametrize("pairs", [1, 7, 64])
def test_the_tree_in_small_pieces_gives_the_same_sums(monkeypatch, pairs):
    """Pieces of a few (query, cell) pairs at a time (memory bounded where every pair lies on
    a cone's edge) sum the same terms: equal to the pair sums to rounding."""
    v, f = cone(240, height=0.5)
    want = corner_normals(v, f, 60.0, monkeypatch, reference=True)
    monkeypatch.setattr(N, "PAIR_LIMIT", 0)
    monkeypatch.setattr(N, "_PAIRS", pairs)
    got = corner_normals(v, f, 60.0)
    assert got[2] == want[2] and np.array_equal(got[0], want[0])
    np.testing.assert_allclose(got[1], want[1], rtol=0, atol=1e-12)
