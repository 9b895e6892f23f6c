"""EnvironmentSampler (the importance sampler behind baker.shading.reference) by χ² against the pdf it
exports, pdf_omega[pixel_of(d)], integrated exactly over the cells (tests/chi2.py), as the
warps are in test_sampling.py: on a constant map, on one bright pixel (over a dim floor, and
alone), on a smooth random map, and a black map (uniform fallback); with power checks (other
samples against the same pdf fail), the pdf's normalisation over the sphere, and the pixel of
each sampled direction.

The geometry the checks rely on (pixel edges, exact solid angles, centres) is written here from
the equirect convention, not taken from baker: +Y up, θ from +Y, φ = atan2(d.x, −d.z),
d = (sin θ sin φ, cos θ, −sin θ cos φ), row j spans θ ∈ [πj/H, π(j+1)/H], column i spans
φ ∈ [2πi/W, 2π(i+1)/W].
"""

from __future__ import annotations

import numpy as np
import pytest

import chi2

from baker.environments.sampler import EnvironmentSampler

REC709 = np.array([0.2126, 0.7152, 0.0722])
PASS, POWER = 1e-3, 1e-6          # p > PASS for the right pdf, p < POWER for a wrong one


# --- the convention, independently of baker ----------------------------------------------------

def cos_breaks(h: int) -> np.ndarray:
    return np.cos(np.pi * np.arange(h + 1) / h)


def phi_breaks(w: int) -> np.ndarray:
    return 2 * np.pi * np.arange(w + 1) / w


def solid_angles(h: int, w: int) -> np.ndarray:
    """Exact solid angle of every pixel, (H·W,): Δφ · (cos θ_top − cos θ_bottom)."""
    c = cos_breaks(h)
    return np.repeat((2 * np.pi / w) * (c[:-1] - c[1:]), w)


def angles(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """θ ∈ [0, π] and φ ∈ [0, 2π) of unit directions (..., 3)."""
    return np.arccos(np.clip(d[..., 1], -1, 1)), np.mod(np.arctan2(d[..., 0], -d[..., 2]), 2 * np.pi)


def centres(h: int, w: int, columns: float = 0.0) -> np.ndarray:
    """Directions of the pixel centres (H, W, 3), moved by `columns` pixels in φ."""
    t = np.pi * (np.arange(h) + 0.5) / h
    p = 2 * np.pi * (np.arange(w) + 0.5 + columns) / w
    t, p = np.meshgrid(t, p, indexing="ij")
    return np.stack([np.sin(t) * np.sin(p), np.cos(t), -np.sin(t) * np.cos(p)], axis=-1)


# --- maps and sampling ------------------------------------------------------------------------

def constant_map(h, w, value=(0.7, 0.5, 0.3)):
    return np.broadcast_to(np.asarray(value, dtype=np.float32), (h, w, 3)).copy()


def bright_pixel_map(h, w, row, col, floor=0.01, bright=(2.0, 0.6, 0.3)):
    radiance = constant_map(h, w, (floor,) * 3)
    radiance[row, col] += np.asarray(bright, dtype=np.float32)
    return radiance


def smooth_map(h, w, seed):
    """A few random coloured lobes over a dim floor: a dynamic range of about 100."""
    rng = np.random.default_rng(seed)
    mu = rng.normal(size=(4, 3))
    mu /= np.linalg.norm(mu, axis=1, keepdims=True)
    sharp = rng.uniform(2.0, 8.0, 4)
    colour = rng.uniform(0.2, 1.0, (4, 3))
    lobes = np.exp(sharp * (centres(h, w) @ mu.T - 1.0))               # (H, W, 4)
    return (0.02 + lobes @ colour).astype(np.float32)


def draw(sampler: EnvironmentSampler, n: int, seed: int):
    u = np.random.default_rng(seed).random((n, 3))
    return sampler.sample(u[:, 0], u[:, 1], u[:, 2])


def exported_pdf(sampler: EnvironmentSampler):
    return lambda d: sampler.pdf_omega[sampler.pixel_of(d)]


def cell_probabilities(grid: chi2.Grid, sampler: EnvironmentSampler) -> np.ndarray:
    """The exported pdf integrated exactly over the grid's cells (it is constant per pixel)."""
    h, w = sampler.shape
    return grid.piecewise_probabilities(exported_pdf(sampler), cos_breaks(h), phi_breaks(w))


def chi2_p(grid, dirs, sampler, title=""):
    return chi2.p_value(grid.counts(dirs), cell_probabilities(grid, sampler), grid, title)


def pixel_chi2_p(pix, sampler, title="pixels"):
    """χ² of the chosen pixels against the exported pdf × each pixel's exact solid angle."""
    h, w = sampler.shape
    counts = np.bincount(np.ravel(pix), minlength=h * w)
    return chi2.p_value(counts, sampler.pdf_omega * solid_angles(h, w), None, title)


SPHERE = chi2.Grid(24, 42, pole="y", sphere=True)      # ~1000 cells, 3 columns per 14-wide pixel


# --- the harness itself -----------------------------------------------------------------------

def test_exact_cell_probabilities_equal_the_overlap_formula():
    """Grid.piecewise_probabilities of a pixel map equals Σ_p pdf_p · |Δcos ∩| · |Δφ ∩|, written
    out independently; Gauss–Legendre (inexact at the pixel edges) misses by far more."""
    h, w = 7, 14
    s = EnvironmentSampler.build(bright_pixel_map(h, w, 2, 5))

    def overlap(a, b):          # (len(a)−1, len(b)−1) lengths of interval intersections
        a, b = np.sort(a), np.sort(b)
        return np.clip(np.minimum(a[1:, None], b[None, 1:]) - np.maximum(a[:-1, None], b[None, :-1]),
                       0, None)

    by_cos = overlap(SPHERE.cos_edges, cos_breaks(h))[:, ::-1]    # pixel rows run down in cos θ
    by_phi = overlap(SPHERE.phi_edges, phi_breaks(w))
    expected = (by_cos @ s.pdf_omega.reshape(h, w) @ by_phi.T).ravel()
    got = cell_probabilities(SPHERE, s)
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-15)
    assert abs(got.sum() - 1) < 1e-12
    assert np.abs(SPHERE.probabilities(exported_pdf(s)) - expected).max() > 1e-4   # negative control


def test_harness_rejects_what_cannot_happen():
    """A sample in a cell of probability 0 rejects (p = 0); directions below the hemisphere,
    and probabilities that do not sum to 1, fail the test."""
    grid = chi2.Grid(4, 8)
    probabilities = np.zeros(grid.size)
    probabilities[-8:] = 1 / 8                                     # only the top band
    counts = np.full(grid.size, 0)
    counts[-8:] = 100
    assert chi2.p_value(counts, probabilities, grid) > PASS
    counts[0] = 1
    assert chi2.p_value(counts, probabilities, grid) == 0.0
    with pytest.raises(AssertionError, match="outside"):
        grid.counts(np.array([[0.0, 0.6, -0.8]]))
    with pytest.raises(AssertionError, match="sum to"):
        chi2.p_value(counts, probabilities * 0.9, grid)


# --- χ² of the samples against the exported pdf -----------------------------------------------

@pytest.mark.parametrize("shape", [(8, 16), (7, 14), (9, 13)])
def test_constant_map_is_uniform_on_the_sphere(shape):
    """pdf = 1/4π everywhere; samples pass χ² about +Y (exact cells) and about +Z (a frame
    unrelated to the pixels), and fail against per-pixel-uniform sampling (the Ω factor)."""
    h, w = shape
    s = EnvironmentSampler.build(constant_map(h, w))
    np.testing.assert_allclose(s.pdf_omega, 1 / (4 * np.pi), rtol=1e-12)
    dirs, pix = draw(s, 100_000, seed=10)
    grid_y = chi2.Grid(16, 32, pole="y", sphere=True)
    np.testing.assert_allclose(cell_probabilities(grid_y, s), 1 / grid_y.size, rtol=1e-10)
    assert chi2_p(grid_y, dirs, s, "about +Y") > PASS
    grid_z = chi2.Grid(16, 32, pole="z", sphere=True)
    assert chi2.p_value(grid_z.counts(dirs), grid_z.probabilities(exported_pdf(s)), grid_z,
                        "about +Z") > PASS
    per_pixel = np.full(h * w, 1 / (h * w))                        # wrong: P_p equal, not ∝ Ω_p
    assert chi2.p_value(np.bincount(pix, minlength=h * w), per_pixel, None, "power") < POWER


def test_bright_pixel_over_a_floor():
    """About half the mass in one pixel of a 7×14 map: the directions, and the pixels chosen,
    follow the exported pdf; the bright pixel is resolved by 15 cells."""
    h, w = 7, 14
    s = EnvironmentSampler.build(bright_pixel_map(h, w, 2, 5))
    mass = s.pdf_omega * solid_angles(h, w)
    assert 0.3 < mass[2 * w + 5] < 0.7
    dirs, pix = draw(s, 200_000, seed=11)
    assert chi2_p(SPHERE, dirs, s, "directions") > PASS
    assert pixel_chi2_p(pix, s) > PASS
    # power: the same samples against the pdf of the bright pixel one column over
    moved = EnvironmentSampler.build(bright_pixel_map(h, w, 2, 6))
    assert chi2_p(SPHERE, dirs, moved, "power: moved pixel") < POWER
    assert pixel_chi2_p(pix, moved, "power: moved pixel") < POWER


@pytest.mark.parametrize("row, col", [(0, 0), (3, 13), (6, 7)])
def test_single_pixel_holds_every_sample(row, col):
    """A map black but for one pixel (a pole cap, the equator's last column, the other cap):
    every sample lies in that pixel's solid angle, uniformly in solid angle.  In a cap, where
    sin θ varies most, θ-uniform directions inside the same pixel are told apart (the cells
    resolve the pixel's inside); on the equator the two differ by ~1 %, below this test's power."""
    h, w = 7, 14
    p = row * w + col
    s = EnvironmentSampler.build(bright_pixel_map(h, w, row, col, floor=0.0))
    expected_pdf = np.zeros(h * w)
    expected_pdf[p] = 1 / solid_angles(h, w)[p]
    np.testing.assert_allclose(s.pdf_omega, expected_pdf, rtol=1e-12, atol=0)
    dirs, pix = draw(s, 50_000, seed=12)
    assert (pix == p).all() and (s.pixel_of(dirs) == p).all()
    theta, phi = angles(dirs)
    eps = 1e-12
    assert (theta >= np.pi * row / h - eps).all() and (theta <= np.pi * (row + 1) / h + eps).all()
    phi = np.where(phi < 2 * np.pi * col / w - np.pi, phi + 2 * np.pi, phi)   # the last column ends at 2π
    assert (phi >= 2 * np.pi * col / w - eps).all() and (phi <= 2 * np.pi * (col + 1) / w + eps).all()
    fine = chi2.Grid(56, 112, pole="y", sphere=True)               # 8 columns per pixel
    assert chi2_p(fine, dirs, s, "uniform in solid angle") > PASS
    # negative control: uniform in θ rather than cos θ inside the pixel
    u = np.random.default_rng(13).random((len(dirs), 2))
    t = np.pi * (row + u[:, 0]) / h
    f = 2 * np.pi * (col + u[:, 1]) / w
    wrong = np.stack([np.sin(t) * np.sin(f), np.cos(t), -np.sin(t) * np.cos(f)], axis=-1)
    assert (s.pixel_of(wrong) == p).all()
    if row in (0, h - 1):
        assert chi2_p(fine, wrong, s, "power: uniform in θ") < POWER


def test_smooth_random_map():
    """A smooth random 11×22 map: directions and pixels pass; the samples fail against another
    random map's pdf, and a sampler that forgets the solid angle (pixels ∝ luminance alone) fails
    against this one's."""
    h, w = 11, 22
    s = EnvironmentSampler.build(smooth_map(h, w, seed=1))
    grid = chi2.Grid(22, 44, pole="y", sphere=True)
    dirs, pix = draw(s, 200_000, seed=14)
    assert chi2_p(grid, dirs, s, "directions") > PASS
    assert pixel_chi2_p(pix, s) > PASS
    other = EnvironmentSampler.build(smooth_map(h, w, seed=2))
    assert chi2_p(grid, dirs, other, "power: another map") < POWER
    omega = solid_angles(h, w).reshape(h, w, 1)
    no_omega = EnvironmentSampler.build(smooth_map(h, w, seed=1) / omega)   # picks ∝ Y, not Y·Ω
    wrong_dirs, wrong_pix = draw(no_omega, 200_000, seed=15)
    assert chi2_p(grid, wrong_dirs, s, "power: no Ω factor") < POWER
    assert pixel_chi2_p(wrong_pix, s, "power: no Ω factor") < POWER


def test_pixel_probability_is_luminance_times_solid_angle():
    """P_p = Y_p Ω_p / Σ Y Ω with Rec. 709 luminance (not, say, the mean of RGB)."""
    h, w = 9, 13
    radiance = np.random.default_rng(16).uniform(0, 1, (h, w, 3)).astype(np.float32)
    radiance[..., 1] *= np.linspace(0.1, 1, w, dtype=np.float32)       # vary colour, not only Y
    s = EnvironmentSampler.build(radiance)
    y = radiance.reshape(-1, 3).astype(np.float64) @ REC709
    omega = solid_angles(h, w)
    mass = s.pdf_omega * omega
    np.testing.assert_allclose(mass, y * omega / (y * omega).sum(), rtol=1e-12)
    mean_rgb = radiance.reshape(-1, 3).astype(np.float64).mean(axis=1) * omega
    assert np.abs(mass - mean_rgb / mean_rgb.sum()).max() > 1e-3      # negative control


# --- normalisation, pixels, the black map -----------------------------------------------------

MAPS = {
    "constant 7x14": lambda: constant_map(7, 14),
    "bright pixel 7x14": lambda: bright_pixel_map(7, 14, 2, 5),
    "single pixel 9x13": lambda: bright_pixel_map(9, 13, 0, 12, floor=0.0),
    "smooth 11x22": lambda: smooth_map(11, 22, seed=3),
    "black 7x14": lambda: np.zeros((7, 14, 3), np.float32),
}


@pytest.mark.parametrize("name", MAPS)
def test_pdf_integrates_to_one_over_the_sphere(name):
    """Σ pdf_omega · Ω = 1 with the exact pixel solid angles (and over the χ² cells); with the
    midpoint solid angles (2π/W)(π/H) sin θ it does not (the check can tell them apart)."""
    radiance = MAPS[name]()
    h, w = radiance.shape[:2]
    s = EnvironmentSampler.build(radiance)
    assert (s.pdf_omega >= 0).all()
    assert abs((s.pdf_omega * solid_angles(h, w)).sum() - 1) < 1e-12
    assert abs(cell_probabilities(SPHERE, s).sum() - 1) < 1e-12
    theta = np.pi * (np.arange(h) + 0.5) / h
    midpoint = np.repeat((2 * np.pi / w) * (np.pi / h) * np.sin(theta), w)
    assert abs((s.pdf_omega * midpoint).sum() - 1) > 1e-3


@pytest.mark.parametrize("shape", [(7, 14), (9, 13), (8, 16)])
def test_sampled_direction_lies_in_the_pixel_returned(shape):
    """pixel_of(sample) is the pixel sample returned, and the direction lies inside that pixel's
    θ and φ range; pixel_of maps every pixel centre to its pixel.  Negative control: the same
    directions lie outside the range of the pixel two columns over, and the centres moved by
    one column map to the next pixels."""
    h, w = shape
    s = EnvironmentSampler.build(smooth_map(h, w, seed=4))
    dirs, pix = draw(s, 100_000, seed=17)
    np.testing.assert_allclose(np.linalg.norm(dirs, axis=-1), 1, atol=1e-12)
    np.testing.assert_array_equal(s.pixel_of(dirs), pix)
    row, col = np.divmod(pix, w)
    theta, phi = angles(dirs)
    eps = 1e-12

    def inside(r, c):
        p = np.where((c == w - 1) & (phi < np.pi / w), phi + 2 * np.pi, phi)
        return ((theta >= np.pi * r / h - eps) & (theta <= np.pi * (r + 1) / h + eps)
                & (p >= 2 * np.pi * c / w - eps) & (p <= 2 * np.pi * (c + 1) / w + eps))

    assert inside(row, col).all()
    assert not inside(row, (col + 2) % w).any()
    ids = np.arange(h * w).reshape(h, w)
    np.testing.assert_array_equal(s.pixel_of(centres(h, w)), ids)
    np.testing.assert_array_equal(s.pixel_of(centres(h, w, columns=1)), np.roll(ids, -1, axis=1))


@pytest.mark.parametrize("fill", [0.0, -1.0])
def test_black_map_falls_back_to_uniform(fill):
    """A map with no positive luminance (black, or negative) is sampled uniformly on the sphere;
    one faint pixel (1e-30) is enough to turn the fallback off."""
    h, w = 7, 14
    radiance = np.full((h, w, 3), fill, np.float32)
    s = EnvironmentSampler.build(radiance)
    assert not s.lit.any()
    np.testing.assert_allclose(s.pdf_omega, 1 / (4 * np.pi), rtol=1e-12)
    dirs, pix = draw(s, 100_000, seed=18)
    assert chi2_p(SPHERE, dirs, s, "fallback") > PASS
    assert pixel_chi2_p(pix, s) > PASS
    bright = EnvironmentSampler.build(bright_pixel_map(h, w, 2, 5))
    assert chi2_p(SPHERE, dirs, bright, "power: bright pixel's pdf") < POWER
    radiance[4, 9] = 1e-30
    faint = EnvironmentSampler.build(radiance)
    assert faint.lit[4 * w + 9] and faint.lit.sum() == 1
    _, faint_pix = draw(faint, 1000, seed=19)
    assert (faint_pix == 4 * w + 9).all()
