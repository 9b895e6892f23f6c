"""Error metrics of a shaded map X against a reference R, over the texels that hold surface.

    relative RMSE  sqrt(Σ (X − R)² / Σ R²)        bias  (Σ X − Σ R) / Σ R

summed over texels and colour channels (NaN where the reference is all zero).  `ErrorSums`
accumulates the sums, so several maps (rotations, environments) can be pooled into one
figure; `compare_maps` is one map's.  Both the `shade --compare` verb and Figure 4 use them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass
class ErrorSums:
    """Running sums Σ(X − R)², ΣR², ΣX, ΣR for the relative RMSE and the bias."""

    sq_err: float = 0.0
    sq_ref: float = 0.0
    sum_x: float = 0.0
    sum_ref: float = 0.0

    def add(self, x: np.ndarray, r: np.ndarray) -> "ErrorSums":
        """Add candidate values x and reference values r (same shape, float64); returns self."""
        self.sq_err += float(((x - r) ** 2).sum())
        self.sq_ref += float((r ** 2).sum())
        self.sum_x += float(x.sum())
        self.sum_ref += float(r.sum())
        return self

    def result(self) -> dict:
        """{"rel_rmse", "bias"} of everything added."""
        return {"rel_rmse": math.sqrt(self.sq_err / self.sq_ref) if self.sq_ref > 0 else float("nan"),
                "bias": (self.sum_x - self.sum_ref) / self.sum_ref if self.sum_ref > 0 else float("nan")}


def compare_maps(candidate: np.ndarray, reference: np.ndarray, mask: np.ndarray) -> dict:
    """Relative RMSE and bias over the masked texels, all channels, and the texel count."""
    x = np.asarray(candidate, dtype=np.float64)[mask]
    r = np.asarray(reference, dtype=np.float64)[mask]
    return dict(ErrorSums().add(x, r).result(), texels=int(mask.sum()))
