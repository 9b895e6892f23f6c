"""The bake's shadowed SH transfer map (`vismap bake --transfer`): the covered texels' T_k
(baker.rays.visibility) filled into an (R, R, 25) map as V is (baker.pipeline.bake's
`_filled_maps`: blurred within charts, gutters by pull-push), and bake.json's record of it
(docs/bundle-format.md, "transfer.exr")."""

from __future__ import annotations

import numpy as np

from ..common.sh import TRANSFER_BANDS, TRANSFER_COEFFICIENTS
from ..texels.filtering import chart_blur, pull_push_fill


def transfer_record() -> dict:
    """bake.json's "transfer": what transfer.exr holds."""
    return {"bands": TRANSFER_BANDS, "coefficients": TRANSFER_COEFFICIENTS,
            "basis": "real SH about +Y, k = l*l + l + m (baker.common.sh)",
            "definition": "T_k = integral of V(w) max(0, N.w) Y_k(w) dw, world frame"}


def filled_transfer(point, texels: np.ndarray, valid: np.ndarray, chart: np.ndarray | None,
                    blur: float) -> np.ndarray | None:
    """The (R, R, 25) float32 transfer map of the covered `texels` (flat indices) from
    point.transfer (k, 25), which it releases; None for a bake without it."""
    if point.transfer is None:
        return None
    res = valid.shape[0]
    values = np.zeros((res * res, point.transfer.shape[1]), dtype=np.float32)
    values[texels] = point.transfer
    point.transfer = None                     # in `values` now: not held twice through the fill
    values = values.reshape(res, res, -1)
    if blur > 0:
        values = chart_blur(values, chart, blur)
    return pull_push_fill(values, valid, out=values)
