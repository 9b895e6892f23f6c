"""Memory of the per-texel stages: bounded by what they keep, not by R² float64 maps.

Peaks are numpy's own allocations (tracemalloc traces them), measured on each stage alone;
the bounds are the stage's documented storage plus a fixed allowance for bounded chunks, far
below what the full-map float64 versions took (the numbers in each test's comment).
"""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

from baker.common import parallel
from baker.rays import sampling
from baker.texels.filtering import chart_blur, pull_push_fill
from baker.texels.rasterizer import rasterize
from baker.common.images import read_image, write_png
from baker.meshes.mesh import Mesh
from baker.rays.raytrace import Occluder
from baker.rays.visibility import RaySettings, visibility_at_points

MiB = 1 << 20


def peak_bytes(fn):
    """(result, peak traced bytes) of fn()."""
    tracemalloc.start()
    try:
        result = fn()
        return result, tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def grid_mesh(n=40, lo=0.05, hi=0.95):
    """An n × n vertex grid over [lo, hi]² in UV, a gentle height field in 3-D."""
    u, v = np.meshgrid(np.linspace(lo, hi, n), np.linspace(lo, hi, n))
    uvs = np.stack([u.ravel(), v.ravel()], axis=1)
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    verts = np.stack([uvs[:, 0], 0.1 * np.sin(6 * uvs[:, 0]) * np.cos(5 * uvs[:, 1]), uvs[:, 1]], 1)
    normals = np.tile([0.0, 1.0, 0.0], (len(verts), 1))
    return Mesh(vertices=verts, faces=faces, normals=normals, uvs=uvs, name="grid",
                source_sha256="", skipped_degenerate=0)


def test_gbuffer_keeps_32_bytes_per_covered_texel_and_rasterises_in_bounded_memory(monkeypatch):
    # one thread: with more, up to 2 chunks per thread are in flight (a fixed allowance), but
    # fewer at the smaller size when it has fewer chunks, which the slope would not cancel
    monkeypatch.setattr(parallel, "WORKERS", 1)
    mesh = grid_mesh()
    peaks, shares = [], []
    for R in (512, 1024):
        g, peak = peak_bytes(lambda: rasterize(mesh, R))
        k = len(g.texels)
        assert k > 0.75 * R * R
        kept = g.texels.nbytes + g.texel_face.nbytes + g.texel_barycentric.nbytes + g.texel_coverage.nbytes
        assert kept == 32 * k
        peaks.append(peak)
        shares.append(k / (R * R))
    # bytes per extra texel (the chunks' fixed allowance cancels): the full-map float64
    # rasteriser took ~330; now ≤ 16 of int32/float32 work maps plus the 32 per covered texel
    slope = (peaks[1] - peaks[0]) / (1024 ** 2 - 512 ** 2)
    assert slope < 16 + 32 * shares[1], slope


def test_geometry_of_a_tile_is_a_slice_of_the_whole():
    g = rasterize(grid_mesh(12), 64)
    position, normal, geo = g.geometry()
    a, b = 100, 357
    tile = g.geometry(a, b)
    for whole, part in zip((position, normal, geo), tile):
        np.testing.assert_array_equal(whole[a:b], part)
    np.testing.assert_array_equal(g.texel_position, position)
    np.testing.assert_array_equal(g.position.reshape(-1, 3)[g.texels], position)
    assert (g.position.reshape(-1, 3)[~g.valid.reshape(-1)] == 0).all()


@pytest.mark.slow
def test_ray_stage_holds_no_offset_table_and_no_per_ray_array_beyond_blocks():
    """A texel index far into a huge map costs nothing: offsets are drawn per block."""
    plane = grid_mesh(8)
    occ = Occluder(plane.vertices, plane.faces, threads=2)
    k = 20_000
    rng = np.random.default_rng(3)
    position = np.zeros((k, 3))
    position[:, [0, 2]] = rng.uniform(0.2, 0.8, (k, 2))
    position[:, 1] = 0.5                                     # above the height field
    up = np.tile([0.0, 1.0, 0.0], (k, 1))
    count = 8192 ** 2                                        # the largest map the CLI allows
    ids = np.sort(rng.choice(count, k, replace=False))
    settings = RaySettings(rays=64, threads=2)
    res, peak = peak_bytes(lambda: visibility_at_points(occ, position, up, up, ids, settings, count))
    # the R² offset table alone was 1 GiB here; now: results (k × 20 bytes) and, per thread,
    # one block of BLOCK_RAYS rays (≈ 40 bytes each) with its offsets
    assert peak < 20 * k + 2 * 60 * (1 << 17) + 4 * MiB, peak
    offsets = sampling.texel_offsets_at(ids, 0)
    assert offsets.shape == (k, 2)
    assert (res.rays == 64).all() and np.isfinite(res.visibility).all()


def test_pull_push_fill_in_float32_in_place():
    R = 1024
    rng = np.random.default_rng(0)
    valid = np.zeros((R, R), dtype=bool)
    valid[100:700, 200:900] = True
    values = np.where(valid[..., None], rng.random((R, R, 4)), 0).astype(np.float32)
    keep = values[valid].copy()
    expected = pull_push_fill(values.astype(np.float64), valid)
    out, peak = peak_bytes(lambda: pull_push_fill(values, valid, out=values))
    assert out is values and out.dtype == np.float32
    np.testing.assert_array_equal(out[valid], keep)
    np.testing.assert_allclose(out, expected, rtol=0, atol=2e-6)
    # float64 with full-size temporaries took ~165 bytes per texel; in float32 in place: the
    # pyramid (a third of the 20-byte level) and quarter-size temporaries
    assert peak < 12 * R * R, peak / (R * R)


def test_chart_blur_keeps_float32():
    chart = np.zeros((64, 64), dtype=int)
    chart[:, 32:] = 1
    values = np.random.default_rng(1).random((64, 64, 4)).astype(np.float32)
    out = chart_blur(values, chart, 2.0)
    assert out.dtype == np.float32
    np.testing.assert_allclose(out, chart_blur(values.astype(np.float64), chart, 2.0), atol=2e-6)


@pytest.mark.parametrize("bits", [8, 16])
def test_png_writer_converts_in_blocks_to_the_same_values(tmp_path, bits):
    R = 1024
    rng = np.random.default_rng(2)
    pixels = rng.random((R, R, 3)).astype(np.float32) * 1.2 - 0.1     # clipped to [0, 1]
    path = tmp_path / "x.png"
    _, peak = peak_bytes(lambda: write_png(path, pixels, bits=bits, colour="linear"))
    top = 2 ** bits - 1
    back, _ = read_image(path)
    want = np.round(np.clip(pixels.astype(np.float64), 0, 1) * top) / top
    np.testing.assert_array_equal(np.round(back.astype(np.float64) * top), np.round(want * top))
    # the float64 copy of the whole image alone was 24 bytes per texel; now the integer image
    # and one block of rows
    assert peak < (bits // 8) * 3 * R * R + 40 * MiB, peak / (R * R)


def test_exr_from_planes_is_the_same_file_without_the_interleaved_copy(tmp_path, monkeypatch):
    import baker.common.images as images

    R = 512
    rng = np.random.default_rng(4)
    v = rng.random((R, R)).astype(np.float32)
    cov = rng.random((R, R)) > 0.5
    b = rng.normal(size=(R, R, 3)).astype(np.float32)
    names = ("V", "V2", "V3", "C", "X", "Y", "Z")
    images.write_exr(tmp_path / "a.exr", np.dstack([v, v, v, cov, b]).astype(np.float32), names)
    monkeypatch.setattr(images, "EXR_BLOCK_VALUES", 7 * R * 37)        # blocks of 37 rows
    _, peak = peak_bytes(lambda: images.write_exr(tmp_path / "b.exr", [v, v, v, cov, b], names))
    assert (tmp_path / "a.exr").read_bytes() == (tmp_path / "b.exr").read_bytes()
    assert peak < 7 * 4 * R * R / 4, peak / (R * R)              # the interleaved copy: 28 B/texel


def test_png_scale_and_offset_give_the_same_file(tmp_path):
    b = np.random.default_rng(5).normal(size=(300, 200, 3)).astype(np.float32)
    write_png(tmp_path / "a.png", 0.5 * b + 0.5, bits=8, colour="linear")
    write_png(tmp_path / "b.png", b, bits=8, colour="linear", scale=0.5, offset=0.5)
    assert (tmp_path / "a.png").read_bytes() == (tmp_path / "b.png").read_bytes()
