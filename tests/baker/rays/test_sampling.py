"""The sampler against the seed's own C++ class; the warps (sample, pdf, inverse) by χ²,
round trips and known values; the fused hot path against the two-step form."""

from __future__ import annotations

import shutil
import struct
import subprocess

import numpy as np
import pytest

import chi2
from baker.rays import sampling

SEED_CPP = r"""
#include <cstdio>
#include <cstdlib>
class Halton {
    float _invBases[2];
    float _prev[2];
    float halton(float baseRec, float prev) const {
        float r = 1 - prev - 1e-10;
        if (baseRec < r) return prev + baseRec;
        float h = baseRec;
        float hh;
        do {
            hh = h;
            h *= baseRec;
        } while (h >= r);
        return prev + hh + h - 1;
    }
public:
    void Reset() { _prev[0] = _prev[1] = 0; }
    Halton() { _invBases[0] = 1./2; _invBases[1] = 1./3; Reset(); }
    void GetNext(float out[2]) {
        out[0] = halton(_invBases[0], _prev[0]);
        out[1] = halton(_invBases[1], _prev[1]);
        _prev[0] = out[0];
        _prev[1] = out[1];
    }
};
int main(int argc, char** argv) {
    int n = atoi(argv[1]);
    Halton h;
    float out[2];
    for (int i = 0; i < n; ++i) { h.GetNext(out); fwrite(out, sizeof(float), 2, stdout); }
    return 0;
}
"""


def f32(x: float) -> float:
    """Round a Python float to the nearest float32 (exact emulation of one float op)."""
    return struct.unpack("f", struct.pack("f", x))[0]


class SeedHalton:
    """A direct transcription of the seed's class (§3.1), float32 by explicit rounding.

    Each float op is computed in double (exact for sums and products of two floats here) and
    rounded once to float32, which is what the C++ does with FLT_EVAL_METHOD = 0.
    """

    def __init__(self):
        self.inv = (f32(1.0 / 2), f32(1.0 / 3))
        self.prev = [0.0, 0.0]

    @staticmethod
    def halton(base_rec, prev):
        r = f32(f32(1 - prev) - 1e-10)
        if base_rec < r:
            return f32(prev + base_rec)
        h = base_rec
        while True:
            hh = h
            h = f32(h * base_rec)
            if not h >= r:
                break
        return f32(f32(f32(prev + hh) + h) - 1)

    def get_next(self):
        out = [self.halton(self.inv[0], self.prev[0]), self.halton(self.inv[1], self.prev[1])]
        self.prev = out
        return out


def radical_inverse(i: int, base: int) -> float:
    r, f = 0.0, 1.0 / base
    while i:
        r += f * (i % base)
        i //= base
        f /= base
    return r


def test_halton_equals_transcription_of_seed_class():
    ref = SeedHalton()
    expected = np.array([ref.get_next() for _ in range(10_000)], dtype=np.float32)
    got = sampling.halton_2d(10_000)
    assert got.dtype == np.float32 and got.shape == (10_000, 2)
    np.testing.assert_array_equal(got, expected)
    assert tuple(got[0]) == (np.float32(0.5), np.float32(1 / 3))


@pytest.mark.skipif(shutil.which("g++") is None, reason="needs g++ to compile the seed's class")
def test_halton_equals_compiled_seed_class(tmp_path):
    src = tmp_path / "halton.cpp"
    src.write_text(SEED_CPP)
    exe = tmp_path / "halton"
    subprocess.run(["g++", "-O2", "-o", str(exe), str(src)], check=True)
    out = subprocess.run([str(exe), "10000"], check=True, capture_output=True).stdout
    compiled = np.frombuffer(out, dtype=np.float32).reshape(-1, 2)
    np.testing.assert_array_equal(sampling.halton_2d(10_000), compiled)


def test_halton_drift_is_the_seeds():
    """The class drifts from the exact radical inverse by about 1e-3 within 10,000 points."""
    got = sampling.halton_2d(10_000).astype(np.float64)
    exact = np.array([[radical_inverse(i, 2), radical_inverse(i, 3)] for i in range(1, 10_001)])
    drift = np.abs(got - exact).max(axis=0)
    assert drift[0] < 1e-6            # base 2 is exact in binary floating point
    assert 1e-4 < drift[1] < 2e-3     # base 3 drifts, as the seed's does


def test_halton_prefix_is_stable():
    np.testing.assert_array_equal(sampling.halton_2d(37), sampling.halton_2d(5000)[:37])


# --- the warps: χ² against the pdf each exports, round trips, known values -----------------

NZ, NPHI = 10, 21          # equal-solid-angle cells: equal steps in z = cos θ and in φ
GRID = chi2.Grid(NZ, NPHI)  # over the +Z hemisphere (tests/chi2.py)


def _cells(dirs: np.ndarray) -> np.ndarray:
    """Counts of directions (..., 3) per (z, φ) cell, (NZ·NPHI,)."""
    return GRID.counts(dirs)


def _cell_probabilities(pdf) -> np.ndarray:
    """∫ pdf dω over each cell (dω = dz dφ), by 5×5-point Gauss–Legendre per cell."""
    return GRID.probabilities(pdf)


def _chi2_p(counts: np.ndarray, probabilities: np.ndarray) -> float:
    """χ² p-value, cells with expected count < 5 pooled into one (as Mitsuba's χ² test does)."""
    return chi2.p_value(counts, probabilities, GRID)


@pytest.mark.parametrize("weighting", ["uniform", "cosine"])
def test_warp_chi2_against_its_exported_pdf(weighting):
    """i.i.d. ξ through the exported sample function, binned, against the exported pdf."""
    warp = sampling.WARPS[weighting]
    dirs = warp.sample(np.random.default_rng(5).random((200_000, 2)))
    assert _chi2_p(_cells(dirs), _cell_probabilities(warp.pdf)) > 1e-3


@pytest.mark.parametrize("weighting", ["uniform", "cosine"])
def test_bake_directions_chi2_against_the_exported_pdf(weighting, rng):
    """The bake's canonical directions (Halton + per-texel offsets) follow the same pdf."""
    offsets = rng.random((4000, 2))
    dirs = sampling.canonical_directions(sampling.halton_2d(25), offsets, weighting)
    assert _chi2_p(_cells(dirs), _cell_probabilities(sampling.WARPS[weighting].pdf)) > 1e-3


def test_chi2_detects_the_wrong_warp():
    """The χ² test has power: cosine-warped points fail against the uniform pdf and back, with
    few enough samples (3000) that the cosine pdf's horizon cells are pooled, where the right
    pdf still passes."""
    xi = np.random.default_rng(6).random((3000, 2))
    cosine_cells = _cell_probabilities(sampling.WARPS["cosine"].pdf)
    assert (cosine_cells * len(xi) < 5).sum() > 20                 # pooling is exercised
    for sample, pdf in (("cosine", "uniform"), ("uniform", "cosine")):
        counts = _cells(sampling.WARPS[sample].sample(xi))
        assert _chi2_p(counts, _cell_probabilities(sampling.WARPS[pdf].pdf)) < 1e-6
    assert _chi2_p(_cells(sampling.cosine_hemisphere(xi)), cosine_cells) > 1e-3


@pytest.mark.parametrize("weighting", ["uniform", "cosine"])
def test_pdf_integrates_to_one_and_vanishes_below(weighting):
    pdf = sampling.WARPS[weighting].pdf
    assert abs(_cell_probabilities(pdf).sum() - 1) < 1e-12
    below = np.array([[0.6, 0.0, -0.8], [0.0, 0.0, -1.0]])
    np.testing.assert_array_equal(pdf(below), 0.0)


@pytest.mark.parametrize("weighting", ["uniform", "cosine"])
def test_warp_round_trips(weighting, rng):
    warp = sampling.WARPS[weighting]
    xi = rng.random((10_000, 2))
    d = warp.sample(xi)
    np.testing.assert_allclose(np.linalg.norm(d, axis=-1), 1.0, atol=1e-12)
    back = warp.inverse(d)
    dphi = np.abs((back[:, 0] - xi[:, 0] + 0.5) % 1.0 - 0.5)      # ξ₁ is an angle: compare mod 1
    assert dphi.max() < 1e-9 and np.abs(back[:, 1] - xi[:, 1]).max() < 1e-12
    d2 = np.concatenate([rng.normal(size=(5000, 2)), np.abs(rng.normal(size=(5000, 1)))], axis=1)
    d2 /= np.linalg.norm(d2, axis=1, keepdims=True)
    np.testing.assert_allclose(warp.sample(warp.inverse(d2)), d2, atol=1e-12)


def test_warp_known_values():
    s3 = np.sqrt(0.75)
    xi = np.array([[0.0, 0.0], [0.25, 0.5], [0.5, 0.25], [0.75, 1.0]])
    np.testing.assert_allclose(sampling.uniform_hemisphere(xi),
                               [[1, 0, 0], [0, s3, 0.5], [-np.sqrt(1 - 0.0625), 0, 0.25], [0, 0, 1]],
                               atol=1e-15)
    np.testing.assert_allclose(sampling.cosine_hemisphere(xi),
                               [[1, 0, 0], [0, np.sqrt(0.5), np.sqrt(0.5)], [-s3, 0, 0.5], [0, 0, 1]],
                               atol=1e-15)
    d = np.array([[1.0, 0, 0], [0, s3, 0.5], [0, 0, 1]])
    np.testing.assert_allclose(sampling.uniform_hemisphere_pdf(d), 1 / (2 * np.pi))
    np.testing.assert_allclose(sampling.cosine_hemisphere_pdf(d), [0, 0.5 / np.pi, 1 / np.pi])
    np.testing.assert_allclose(sampling.uniform_hemisphere_inverse(d[1:2]), [[0.25, 0.5]])
    np.testing.assert_allclose(sampling.cosine_hemisphere_inverse(d[1:2]), [[0.25, 0.25]])


@pytest.mark.parametrize("weighting", ["uniform", "cosine"])
def test_canonical_directions_are_the_exported_warp(weighting, rng):
    """The bake's directions are WARPS[w].sample((h + o) mod 1), to float32 rounding."""
    points, offsets = sampling.halton_2d(64), rng.random((50, 2))
    xi = np.mod(points.astype(np.float64)[None, :, :] + offsets[:, None, :], 1.0)
    np.testing.assert_allclose(sampling.canonical_directions(points, offsets, weighting),
                               sampling.WARPS[weighting].sample(xi), atol=2e-6)


@pytest.mark.parametrize("weighting", ["uniform", "cosine"])
def test_mean_direction_of_full_hemisphere_is_normal(weighting, rng):
    """Unoccluded, B → N, and faster than Monte Carlo would (Halton error ~ 1/n, MC ~ 1/√n)."""
    normals = rng.normal(size=(500, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    offsets = rng.random((500, 2))

    def mean_angle(n):
        local = sampling.canonical_directions(sampling.halton_2d(n), offsets, weighting)
        mean = sampling.to_world(local, normals).mean(axis=1)
        mean /= np.linalg.norm(mean, axis=1, keepdims=True)
        return np.degrees(np.arccos(np.clip(np.sum(mean * normals, axis=1), -1, 1))).mean()

    # One MC standard error of the tangential mean at n rays: √(E[x²]/n) / E[z], in degrees.
    mc_error = lambda n: np.degrees(np.sqrt((1 / 3 if weighting == "uniform" else 1 / 4) / n)
                                    / (0.5 if weighting == "uniform" else 2 / 3))
    e100, e4096 = mean_angle(100), mean_angle(4096)
    assert e100 < 0.4 * mc_error(100)
    assert e4096 < 0.1 * mc_error(4096)
    assert e100 / e4096 > 2 * np.sqrt(4096 / 100)
    local = sampling.canonical_directions(sampling.halton_2d(4096), offsets, weighting)
    # the exact expected heights: E[z] = 1/2 (uniform), 2/3 (cosine)
    np.testing.assert_allclose(local[..., 2].mean(), 0.5 if weighting == "uniform" else 2 / 3, atol=1e-3)


def test_directions_are_unit_and_in_hemisphere(rng):
    local = sampling.canonical_directions(sampling.halton_2d(64), rng.random((100, 2)), "uniform")
    np.testing.assert_allclose(np.linalg.norm(local, axis=-1), 1.0, atol=1e-6)
    assert local[..., 2].min() >= 0


def test_frames_are_orthonormal_and_right_handed(rng):
    n = rng.normal(size=(1000, 3))
    n[:3] = [[0, 0, 1], [0, 0, -1], [0, 1, 0]]
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    t, b = sampling.tangent_frames(n)
    for u, v in ((t, b), (t, n), (b, n)):
        np.testing.assert_allclose(np.sum(u * v, axis=1), 0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(t, axis=1), 1, atol=1e-12)
    np.testing.assert_allclose(np.cross(t, b), n, atol=1e-12)


def test_directions_are_pure_function_of_texel_sample_seed():
    """pbrt's ConsistentValues: regenerate in another order and batching; require equality."""
    offsets = sampling.texel_offsets(50, seed=7)
    points = sampling.halton_2d(40)
    whole = sampling.canonical_directions(points, offsets, "uniform")
    order = np.random.default_rng(0).permutation(50)
    parts = np.concatenate([sampling.canonical_directions(points[s:s + 8], offsets[order], "uniform")
                            for s in range(0, 40, 8)], axis=1)
    np.testing.assert_array_equal(parts, whole[order])
    np.testing.assert_array_equal(sampling.texel_offsets(50, 7), offsets)
    assert not np.array_equal(sampling.texel_offsets(50, 8), offsets)


@pytest.mark.parametrize("weighting", ["uniform", "cosine"])
def test_fused_world_directions_equal_the_two_step_form(weighting, rng):
    """The bake's fused hot path against canonical_directions + to_world (float32 rounding)."""
    normals = rng.normal(size=(300, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    geo = normals + 0.3 * rng.normal(size=(300, 3))
    geo /= np.linalg.norm(geo, axis=1, keepdims=True)
    points, offsets = sampling.halton_2d(64), rng.random((300, 2))
    world, above = sampling.world_directions(points, offsets, weighting, normals, geo)
    expected = sampling.to_world(sampling.canonical_directions(points, offsets, weighting), normals)
    assert world.dtype == np.float32 and world.shape == (300, 64, 3)
    # float32 rounding, amplified by d√(1−z²)/dz = −z/√(1−z²) for rays near the normal
    np.testing.assert_allclose(world, expected, atol=1e-5)
    height = np.einsum("ksj,kj->ks", expected.astype(np.float64), geo)
    clear = np.abs(height) > 1e-5
    np.testing.assert_array_equal(above[clear], height[clear] > 0)
    assert 0.02 < (~above).mean() < 0.5   # the tilted geometric normals do cut the hemisphere


def test_cone_warp_chi2_round_trip_and_normalisation():
    """The lights' cone warp against its exported pdf (the cone edge on a cell edge, z = 0.8)."""
    cos_max = 0.8
    pdf = lambda d: sampling.uniform_cone_pdf(d, cos_max)   # noqa: E731
    probabilities = _cell_probabilities(pdf)
    assert abs(probabilities.sum() - 1) < 1e-12
    xi = np.random.default_rng(9).random((100_000, 2))
    dirs = sampling.uniform_cone(xi, cos_max)
    assert dirs[..., 2].min() >= cos_max - 1e-12
    assert _chi2_p(_cells(dirs), probabilities) > 1e-3
    assert _chi2_p(_cells(sampling.uniform_cone(xi, 0.9)), probabilities) < 1e-6   # power
    np.testing.assert_allclose(sampling.uniform_cone_inverse(dirs, cos_max), xi, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(dirs, axis=-1), 1.0, atol=1e-12)


def test_offsets_of_some_texels_are_rows_of_the_whole_table(rng):
    """texel_offsets_at draws only what it is asked for, and draws exactly the table's rows."""
    count = 300_000
    table = sampling.texel_offsets(count, 11)
    for ids in (np.arange(0), np.arange(5), np.array([count - 1, 0, 7, 7, 150_000]),
                rng.choice(count, 4000), np.arange(17, count, 97), np.array([count - 1])):
        np.testing.assert_array_equal(sampling.texel_offsets_at(ids, 11), table[ids])
    assert not np.array_equal(sampling.texel_offsets_at([3], 12), table[[3]])
