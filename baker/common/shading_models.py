"""The texture-space shading models by name, and the defaults every part shares.

docs/conventions.md, "Shading models": "vm" (ρ/π)·V·E(B), "no-occlusion" (ρ/π)·E(N) and "reference"
(ρ/π)∫L·Vis·max(0, N·ω)dω; and "vm-lights", the VM on the environment's residual plus its
compact lights with ray-traced soft shadows (baker.shading.shade); and "vm-transfer", those
lights and the residual through the bundle's shadowed SH transfer (`vismap bake --transfer`).  The baker (baker.shading.shade, baker.shading.reference, baker.bundle.shaded),
the command line and the viewer take their albedo default and check from here.
"""

from __future__ import annotations

import math

from .errors import UserError

MODELS = ("vm", "no-occlusion", "reference", "vm-lights", "vm-transfer")
DEFAULT_ALBEDO = 0.8
DEFAULT_SAMPLES = 256          # reference: per texel, both strategies and both halves together


def check_albedo(albedo: float) -> None:
    """UserError unless the albedo ρ is finite and 0 ≤ ρ ≤ 1."""
    if not (math.isfinite(albedo) and 0.0 <= albedo <= 1.0):
        raise UserError(f"albedo {albedo} must be between 0 and 1")
