"""The vm-transfer mode's GL resources: the bundle's shadowed SH transfer as one RGBA16F texture
array, and the residual's SH coefficients, rotated about +Y, as a uniform array.

The 25 coefficients T_0..T_24 (baker.rays.visibility, transfer.exr) are packed 4 to a layer, in
order, into LAYERS = 7 layers (the last holds T_24 and three zeros) of one `sampler2DArray`: one
texture unit for all of them, filtered and mip-mapped like the VM (rows flipped so that t = v).
Half floats are what transfer.exr holds, so nothing is lost in the upload.  The residual's
coefficients (baker.environments.shn.residual_coefficients: the same split as the lights') are
computed once per scene; per frame they are rotated exactly (baker.common.sh.sh_rotate_y) and
written as `sh_coeffs[28]` (the last three zero), the shader's Σ_k T_k L_k being then
shaders/sh_transfer.glsl's seven fetches and 25 multiply-adds.
"""

from __future__ import annotations

import numpy as np

from baker.common.errors import UserError
from baker.common.sh import TRANSFER_COEFFICIENTS, sh_rotate_y

LAYERS = 7                                   # ⌈25 / 4⌉
PADDED = 4 * LAYERS                          # 28 coefficients, the last three zero


def packed_layers(transfer: np.ndarray) -> np.ndarray:
    """(LAYERS, R, R, 4) float16 of an (R, R, 25) transfer map, row 0 at the top flipped to
    GL's t = v: layer j holds T_4j … T_4j+3."""
    r = transfer.shape[0]
    padded = np.zeros((r, r, PADDED), dtype=np.float32)
    padded[..., :TRANSFER_COEFFICIENTS] = transfer
    return np.ascontiguousarray(padded[::-1].reshape(r, r, LAYERS, 4).transpose(2, 0, 1, 3)
                                .astype(np.float16))


def rotated_coefficients(coeffs: np.ndarray, alpha: float) -> np.ndarray:
    """(PADDED, 3) float32: the residual's coefficients (25, 3) rotated by α about +Y, zero-padded."""
    out = np.zeros((PADDED, 3), dtype=np.float32)
    out[:TRANSFER_COEFFICIENTS] = sh_rotate_y(coeffs, alpha)
    return out


class TransferMaps:
    """One scene's transfer texture array and residual coefficients; `bind` per draw."""

    def __init__(self, ctx, scene):
        if scene.transfer is None:
            raise UserError("mode vm-transfer needs a bundle baked with --transfer (transfer.exr)")
        if scene.residual_sh is None:
            from baker.environments.shn import residual_coefficients
            from .numpy_shading import MAX_SHADOWED_LIGHTS

            scene.residual_sh = residual_coefficients(scene.environment, MAX_SHADOWED_LIGHTS)[1]
        layers = packed_layers(scene.transfer)
        r = layers.shape[1]
        self.texture = ctx.texture_array((r, r, LAYERS), 4, layers.tobytes(), dtype="f2")
        self.texture.repeat_x = self.texture.repeat_y = False
        self.texture.build_mipmaps()
        self.coeffs = np.asarray(scene.residual_sh, dtype=np.float64)

    def bind(self, prog, unit: int, alpha: float) -> None:
        self.texture.use(unit)
        if "transfer_map" in prog:
            prog["transfer_map"] = unit
            prog["sh_coeffs"].write(rotated_coefficients(self.coeffs, alpha).tobytes())

    def release(self) -> None:
        self.texture.release()
