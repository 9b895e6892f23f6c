"""Error metrics of a shaded map against a reference, over the texels that hold surface."""

from __future__ import annotations

import numpy as np


def compare_maps(candidate: np.ndarray, reference: np.ndarray, mask: np.ndarray) -> dict:
    """Relative RMSE sqrt(Σ(X − R)² / Σ R²) and bias (ΣX − ΣR)/ΣR over masked texels, all channels."""
    x = np.asarray(candidate, dtype=np.float64)[mask]
    r = np.asarray(reference, dtype=np.float64)[mask]
    den = float((r ** 2).sum())
    tot = float(r.sum())
    return {"rel_rmse": float(np.sqrt(((x - r) ** 2).sum() / den)) if den > 0 else float("nan"),
            "bias": float((x.sum() - tot) / tot) if tot > 0 else float("nan"),
            "texels": int(mask.sum())}
