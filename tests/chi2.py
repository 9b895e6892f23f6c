"""χ² goodness-of-fit harness for direction samplers (after Mitsuba's chi2.py), shared by the
hemisphere warps (tests/baker/rays/test_sampling.py) and the environment sampler
(tests/baker/environments/test_environment_sampler.py).

Directions are binned on a grid of cells of equal solid angle: equal steps in cos θ and in φ
about a pole, over the hemisphere about the pole or over the whole sphere.  The counts are
compared with each cell's probability under the pdf the sampler exports:

* `Grid.probabilities(pdf)` integrates a smooth pdf over each cell by Gauss–Legendre in
  (cos θ, φ) (dω = d cos θ dφ, so the rule is exact for pdfs polynomial in cos θ, φ);
* `Grid.piecewise_probabilities(pdf, cos_breaks, phi_breaks)` integrates exactly a pdf that is
  constant on each rectangle of another (cos θ, φ) grid, such as an equirect map's pixels: the
  two grids are overlaid and the pdf is read at the centre of each piece of the overlay.

`p_value(counts, probabilities, grid)` pools every cell whose expected count is below 5 into
one cell, rejects outright (p = 0) when a cell of probability 0 holds samples, and returns
scipy's χ² p-value of the rest.  It prints a report (the worst cells and a map of the
residuals), which pytest shows only when the test fails.  The callers choose the thresholds:
p > 1e-3 passes a sampler, p < 1e-6 is asked of the power checks (samples of one distribution
against another's pdf).

Frames (`pole`):
    "z": cos θ = d.z, φ = atan2(d.y, d.x)        the warps' local frame (baker.rays.sampling)
    "y": cos θ = d.y, φ = atan2(d.x, −d.z)       baker.environments.equirect's θ and φ, so an equirect pixel
                                                  is a rectangle of the (cos θ, φ) plane
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

__all__ = ["Grid", "p_value", "MIN_EXPECTED"]

MIN_EXPECTED = 5.0     # cells expecting fewer samples are pooled into one (Mitsuba's rule)

# pole: (cos θ of d, φ of d before mod 2π, components of d from cos θ, sin θ, φ)
_FRAMES = {
    "z": (lambda d: d[..., 2], lambda d: np.arctan2(d[..., 1], d[..., 0]),
          lambda c, s, p: (s * np.cos(p), s * np.sin(p), c)),
    "y": (lambda d: d[..., 1], lambda d: np.arctan2(d[..., 0], -d[..., 2]),
          lambda c, s, p: (s * np.sin(p), c, -s * np.cos(p))),
}


@dataclass(frozen=True)
class Grid:
    """n_cos × n_phi cells of equal solid angle about `pole`; cos θ ∈ [0, 1] (the hemisphere
    about the pole) or, with sphere=True, [−1, 1].  Cell k = i_cos · n_phi + i_phi, i_cos
    counted from the lowest cos θ."""

    n_cos: int
    n_phi: int
    pole: str = "z"
    sphere: bool = False

    def __post_init__(self):
        if self.pole not in _FRAMES:
            raise ValueError(f"pole must be one of {sorted(_FRAMES)}, not {self.pole!r}")

    @property
    def lo(self) -> float:
        return -1.0 if self.sphere else 0.0

    @property
    def size(self) -> int:
        return self.n_cos * self.n_phi

    @property
    def cos_edges(self) -> np.ndarray:
        return self.lo + (1 - self.lo) * (np.arange(self.n_cos + 1) / self.n_cos)

    @property
    def phi_edges(self) -> np.ndarray:
        return 2 * np.pi * np.arange(self.n_phi + 1) / self.n_phi

    def __str__(self) -> str:
        domain = "sphere" if self.sphere else "hemisphere"
        return f"{self.n_cos} cos θ × {self.n_phi} φ cells, {domain} about +{self.pole.upper()}"

    # --- binning ------------------------------------------------------------------------------

    def _index(self, cos_t, phi) -> np.ndarray:
        """Cell of each (cos θ, φ), φ already in [0, 2π]."""
        ic = np.minimum(((cos_t - self.lo) / (1 - self.lo) * self.n_cos).astype(int), self.n_cos - 1)
        ip = np.minimum((phi / (2 * np.pi) * self.n_phi).astype(int), self.n_phi - 1)
        return ic * self.n_phi + ip

    def counts(self, dirs: np.ndarray) -> np.ndarray:
        """Counts of unit directions (..., 3) per cell, (size,).  A direction that is not finite,
        not unit length, or outside the domain (below the hemisphere) fails the test."""
        d = np.asarray(dirs)
        if not np.issubdtype(d.dtype, np.floating):
            d = d.astype(np.float64)
        d = d.reshape(-1, 3)
        cos_of, phi_of, _ = _FRAMES[self.pole]
        finite = np.isfinite(d).all(axis=1)
        assert finite.all(), f"{(~finite).sum()} of {len(d)} directions are not finite"
        norm_error = np.abs(np.linalg.norm(d.astype(np.float64), axis=1) - 1)
        assert norm_error.max(initial=0) < 1e-5, (
            f"{(norm_error >= 1e-5).sum()} directions are not unit length (worst |‖d‖ − 1| = "
            f"{norm_error.max():.3g})")
        cos_t = cos_of(d)
        below = cos_t < self.lo - 1e-9
        assert not below.any(), (
            f"{below.sum()} of {len(d)} directions lie outside the {self}, e.g. {d[below][:3].tolist()}")
        cos_t = np.maximum(cos_t, self.lo)
        phi = np.mod(phi_of(d), 2 * np.pi)
        return np.bincount(self._index(cos_t, phi), minlength=self.size)

    # --- cell probabilities -------------------------------------------------------------------

    def directions(self, cos_t: np.ndarray, phi: np.ndarray) -> np.ndarray:
        """Unit directions (..., 3) of (cos θ, φ) in this grid's frame (broadcast)."""
        r = np.sqrt(1 - cos_t ** 2)
        return np.stack(np.broadcast_arrays(*_FRAMES[self.pole][2](cos_t, r, phi)), axis=-1)

    def probabilities(self, pdf, order: int = 5) -> np.ndarray:
        """∫ pdf dω over each cell, (size,), by order×order-point Gauss–Legendre per cell.

        pdf maps unit directions (..., 3) to the solid-angle density (...).  For a pdf that is
        discontinuous inside cells use `piecewise_probabilities`.
        """
        x, w = np.polynomial.legendre.leggauss(order)
        cos_t = self.lo + (1 - self.lo) * (
            (np.arange(self.n_cos)[:, None] + 0.5 + 0.5 * x[None, :]) / self.n_cos)    # (n_cos, o)
        phi = 2 * np.pi * (np.arange(self.n_phi)[:, None] + 0.5 + 0.5 * x[None, :]) / self.n_phi
        d = self.directions(cos_t[:, None, :, None], phi[None, :, None, :])
        weights = np.outer(w, w) * 0.25 * ((1 - self.lo) / self.n_cos) * (2 * np.pi / self.n_phi)
        return (pdf(d) * weights).sum(axis=(2, 3)).ravel()

    def piecewise_probabilities(self, pdf, cos_breaks, phi_breaks) -> np.ndarray:
        """Exact ∫ pdf dω over each cell, (size,), for a pdf constant on every rectangle
        [cos_breaks[a], cos_breaks[a+1]] × [phi_breaks[b], phi_breaks[b+1]] of this grid's
        (cos θ, φ) plane (breaks in any order; φ in [0, 2π]).

        The cells and the rectangles are overlaid; on each piece of the overlay the pdf is read
        once, at the piece's centre, and multiplied by the piece's solid angle Δcos θ · Δφ.
        """
        cos_e = _overlay(self.cos_edges, cos_breaks, self.lo, 1.0)
        phi_e = _overlay(self.phi_edges, phi_breaks, 0.0, 2 * np.pi)
        cos_c, phi_c = 0.5 * (cos_e[:-1] + cos_e[1:]), 0.5 * (phi_e[:-1] + phi_e[1:])
        density = np.asarray(pdf(self.directions(cos_c[:, None], phi_c[None, :])), dtype=np.float64)
        mass = density * np.diff(cos_e)[:, None] * np.diff(phi_e)[None, :]
        cell = self._index(cos_c[:, None], phi_c[None, :])
        return np.bincount(cell.ravel(), weights=mass.ravel(), minlength=self.size)


def _overlay(edges: np.ndarray, breaks, lo: float, hi: float, tol: float = 1e-12) -> np.ndarray:
    """Sorted union of a grid's edges and a pdf's breaks inside [lo, hi]; edges closer than tol
    merged (a sliver of width < tol carries no measurable mass)."""
    b = np.asarray(breaks, dtype=np.float64).ravel()
    e = np.sort(np.concatenate([edges, b[(b > lo) & (b < hi)]]))
    e = e[np.r_[True, np.diff(e) > tol]]
    e[0], e[-1] = lo, hi
    return e


# --- the test ---------------------------------------------------------------------------------

def p_value(counts: np.ndarray, probabilities: np.ndarray, grid: Grid | None = None,
            title: str = "") -> float:
    """χ² p-value of `counts` (size,) against cell `probabilities` (size,), which must sum to 1.

    Cells expecting fewer than MIN_EXPECTED samples are pooled into one cell; a sample in a cell
    of probability 0 rejects at once (p = 0).  Prints a report (see module docstring); `grid`
    labels the cells in it.
    """
    counts = np.asarray(counts).ravel()
    probabilities = np.asarray(probabilities, dtype=np.float64).ravel()
    assert counts.shape == probabilities.shape, (counts.shape, probabilities.shape)
    expected = probabilities * counts.sum()
    small = expected < MIN_EXPECTED
    obs = np.r_[counts[~small], counts[small].sum()] if small.any() else counts
    exp = np.r_[expected[~small], expected[small].sum()] if small.any() else expected
    keep = exp > 0
    assert abs(exp.sum() - obs.sum()) < 1e-6 * obs.sum(), (
        f"cell probabilities sum to {probabilities.sum():.9g}, not 1")
    impossible = (probabilities <= 0) & (counts > 0)
    if impossible.any():
        statistic, dof, p = np.inf, keep.sum() - 1, 0.0
    else:
        assert keep.sum() >= 2, "fewer than two cells left after pooling: use more samples"
        statistic, p = (float(v) for v in stats.chisquare(obs[keep], exp[keep]))
        dof = keep.sum() - 1
    print(_report(counts, expected, small, impossible, grid, title, statistic, dof, p))
    return p


def _report(counts, expected, small, impossible, grid, title, statistic, dof, p) -> str:
    """The table printed by p_value: summary, the worst cells, and (with a grid) a map."""
    n = int(counts.sum())
    where = f"cells of {grid}" if grid is not None else "cells"
    lines = [f"χ² test{': ' + title if title else ''}: {n} samples in {counts.size} {where}; "
             f"{small.sum()} cells expecting < {MIN_EXPECTED:g} pooled into one; "
             f"χ² = {statistic:.1f}, {dof} dof, p = {p:.3g}"]
    if impossible.any():
        lines.append(f"REJECTED: {counts[impossible].sum()} samples in {impossible.sum()} cells "
                     "of probability 0")
    with np.errstate(divide="ignore", invalid="ignore"):
        residual = np.where(expected > 0, (counts - expected) / np.sqrt(expected),
                            np.where(counts > 0, np.inf, 0.0))
    worst = np.argsort(-np.abs(residual), kind="stable")[:10]
    lines.append("worst cells, by (observed − expected) / √expected:")
    head = "    cell" + ("   cos θ range      φ range (°)  " if grid is not None else "  ")
    lines.append(head + "  observed    expected  residual")
    for k in worst:
        label = f"{k:8d}"
        if grid is not None:
            ic, ip = divmod(int(k), grid.n_phi)
            ce, pe = grid.cos_edges, np.degrees(grid.phi_edges)
            label += f"  [{ce[ic]:+.3f}, {ce[ic + 1]:+.3f}]  [{pe[ip]:5.1f}, {pe[ip + 1]:5.1f}]"
        pooled = " (pooled)" if small[k] else ""
        lines.append(f"{label}  {counts[k]:8d}  {expected[k]:10.2f}  {residual[k]:+8.2f}{pooled}")
    if grid is not None:
        lines.append("residual map (rows: cos θ from +1 down; columns: φ from 0): ' ' |r| < 2, "
                     "'+'/'-' 2 to 4, '#'/'=' over 4, '.' pooled, '!' samples where p = 0")
        r = residual.reshape(grid.n_cos, grid.n_phi)
        s = small.reshape(r.shape)
        bad = impossible.reshape(r.shape)
        for i in range(grid.n_cos - 1, -1, -1):
            row = []
            for j in range(grid.n_phi):
                v = r[i, j]
                row.append("!" if bad[i, j] else "." if s[i, j] else " " if abs(v) < 2 else
                           ("+" if v > 0 else "-") if abs(v) < 4 else ("#" if v > 0 else "="))
            lines.append(f"  {grid.cos_edges[i + 1]:+.3f} |{''.join(row)}|")
    return "\n".join(lines)
