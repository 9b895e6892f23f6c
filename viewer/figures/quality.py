"""Figure 4's numbers (seed §2): diffuse shading models against the physically accurate one.

For one mesh baked twice at the same resolution (the seed's uniform VM and a cosine-weighted
VM, the latter with its shadowed SH transfer for vm-transfer) and one environment, every model is evaluated in texture space over the texels with
surface (baker.shading.surface.texel_geometry's mask), at several environment rotations, against the
ray-traced reference (baker.shading.reference.shade_reference, which reports its own noise):

    relative RMSE  sqrt(Σ (X − R)² / Σ R²)      bias  (Σ X − Σ R) / Σ R

(baker.shading.metrics.ErrorSums) over texels and colour channels at each rotation (`per_rotation`),
then averaged over the rotations (`pooled`: the mean of the per-rotation values, so that a
dim, back-lit rotation counts as much as a bright one).  One rotation of a sunny sky can
favour either model (a sun in front of the mask hardly casts a shadow on it, one behind it
does), so the table averages several.  The reference's noise adds in quadrature to every
model's RMSE (E[measured²] = true² + noise²): the table prints it (the largest over the
rotations) so a reader can tell a difference from noise.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from baker.environments import shn
from baker.environments.defaults import DEFAULT_MAX_LIGHTS
from baker.shading import reference, shade as shading
from baker.shading.metrics import ErrorSums
from baker.common.shading_models import DEFAULT_ALBEDO
from baker.shading.surface import texel_geometry

MODELS = ("no-occlusion", "vm-uniform", "vm-cosine", "vm-lights-uniform", "vm-lights-cosine",
          "vm-transfer")
MODEL_LABELS = {"no-occlusion": "no occlusion", "vm-uniform": "uniform VM (seed)",
                "vm-cosine": "cosine-weighted VM", "vm-lights-uniform": "uniform VM + lights",
                "vm-lights-cosine": "cosine VM + lights", "vm-transfer": "lights + SH transfer",
                "reference": "reference"}


@dataclass
class EnvironmentQuality:
    """The comparison for one environment; `maps` holds the texture-space radiance of each
    model (and 'reference') at `image_rotation`, for pictures."""

    name: str
    pooled: dict
    per_rotation: list
    noise: float            # the reference's relative noise, the largest over the rotations
    samples: int
    texels: int
    seconds: float
    lights: list = field(default_factory=list)    # baker.environments.lights.Light split off the environment
    maps: dict = field(default_factory=dict)
    mask: np.ndarray | None = None

    @property
    def light_fraction(self) -> float:
        """The share of the environment's power that its compact lights hold."""
        return float(sum(light.fraction for light in self.lights))

    def record(self) -> dict:
        return {"environment": self.name, "models": self.pooled, "reference_noise": self.noise,
                "reference_samples": self.samples, "texels": self.texels,
                "lights": [light.as_dict() for light in self.lights],
                "light_fraction": self.light_fraction,
                "seconds": round(self.seconds, 2), "per_rotation": self.per_rotation}


def evaluate(name: str, uniform, cosine, radiance: np.ndarray, E: np.ndarray, rotations,
             samples: int, image_rotation: float | None = None, threads: int | None = None,
             albedo: float = DEFAULT_ALBEDO, log=None) -> EnvironmentQuality:
    """Compare the models for bundles `uniform` and `cosine` (same mesh and resolution) under an
    environment (radiance, its irradiance map E), at `rotations` (degrees); `log(line)` reports
    each rotation."""
    start = time.perf_counter()
    mask = texel_geometry(uniform).mask
    cos_mask = texel_geometry(cosine).mask
    if cos_mask.shape != mask.shape:
        raise ValueError("the uniform and cosine bundles must have the same resolution")
    mask = mask & cos_mask
    noises = []
    per_rotation, maps, used = [], {}, samples
    lights, E_res, cone = shading.residual_lighting(radiance, cone=True)   # the cosine bundle's
    sh_res = shn.residual_coefficients(radiance, DEFAULT_MAX_LIGHTS)[1]       # vm-transfer's
    for rot in rotations:
        alpha = math.radians(rot)
        ref = reference.shade_reference(uniform, radiance, alpha, albedo, samples, seed=0, threads=threads)
        candidates = {"no-occlusion": shading.shade_no_occlusion(uniform, E, alpha, albedo),
                      "vm-uniform": shading.shade_vm(uniform, E, alpha, albedo),
                      "vm-cosine": shading.shade_vm(cosine, E, alpha, albedo),
                      "vm-lights-uniform": shading.shade_vm_lights(uniform, E_res, lights, alpha,
                                                                   albedo, threads=threads),
                      "vm-lights-cosine": shading.shade_vm_lights(cosine, E_res, lights, alpha,
                                                                  albedo, threads=threads, cone=cone),
                      "vm-transfer": shading.shade_vm_transfer(cosine, sh_res, lights, alpha, albedo,
                                                               threads=threads)}
        used = ref.samples
        r = ref.rgb[mask].astype(np.float64)
        entry = {"rotation_deg": float(rot), "reference_noise": ref.noise, "models": {}}
        for model, rgb in candidates.items():
            x = rgb[mask].astype(np.float64)
            entry["models"][model] = ErrorSums().add(x, r).result()
        noises.append(ref.noise)
        if log is not None:
            log(f"    {name} at {rot:g}°: reference {ref.seconds:.1f} s, noise {100 * ref.noise:.1f} %; rel. RMSE "
                + ", ".join(f"{MODEL_LABELS[m]} {100 * entry['models'][m]['rel_rmse']:.1f} %" for m in MODELS))
        per_rotation.append(entry)
        if image_rotation is not None and float(rot) == float(image_rotation):
            maps = dict(candidates, reference=ref.rgb)
    return EnvironmentQuality(
        name=name, pooled=_mean_over_rotations(per_rotation), per_rotation=per_rotation,
        noise=max(noises, default=0.0),
        samples=used, texels=int(mask.sum()), seconds=time.perf_counter() - start,
        lights=lights, maps=maps, mask=mask)


def _mean_over_rotations(per_rotation: list) -> dict:
    return {m: {k: float(np.mean([e["models"][m][k] for e in per_rotation])) for k in ("rel_rmse", "bias")}
            for m in MODELS}


def _pct(x: float, signed: bool = False) -> str:
    return f"{100 * x:+.1f} %" if signed else f"{100 * x:.1f} %"


def markdown(results: list[EnvironmentQuality], heading: str, setup: str) -> str:
    """The Figure 4 table (pooled) and the per-rotation relative RMSE, as Markdown."""
    lines = [f"### {heading}", "", setup, "",
             "| environment | lights' share | " + " | ".join(f"{MODEL_LABELS[m]} rel. RMSE | bias" for m in MODELS)
             + " | reference noise |",
             "|---|---:|" + "---:|---:|" * len(MODELS) + "---:|"]
    for q in results:
        best = min(MODELS, key=lambda m: q.pooled[m]["rel_rmse"])
        cells = [(f"**{_pct(q.pooled[m]['rel_rmse'])}**" if m == best else _pct(q.pooled[m]["rel_rmse"]))
                 + f" | {_pct(q.pooled[m]['bias'], True)}" for m in MODELS]
        lines.append(f"| {q.name} | {_pct(q.light_fraction)} ({len(q.lights)}) | " + " | ".join(cells)
                     + f" | {_pct(q.noise)} |")
    if len(results) > 1:
        mean = {m: float(np.mean([q.pooled[m]["rel_rmse"] for q in results])) for m in MODELS}
        lines.append("| mean | | " + " | ".join(f"{_pct(mean[m])} | " for m in MODELS) + " |")
    lines += ["", "Relative RMSE per environment rotation:", "",
              "| environment | rotation | " + " | ".join(MODEL_LABELS[m] for m in MODELS)
              + " | reference noise |",
              "|---|---:|" + "---:|" * len(MODELS) + "---:|"]
    for q in results:
        for e in q.per_rotation:
            lines.append(f"| {q.name} | {e['rotation_deg']:g}° | "
                         + " | ".join(_pct(e["models"][m]["rel_rmse"]) for m in MODELS)
                         + f" | {_pct(e['reference_noise'])} |")
    return "\n".join(lines) + "\n"


def caption(q: EnvironmentQuality, model: str, rotation: float) -> str:
    """Two caption lines for a Figure 4 picture: its own numbers at the pictured rotation."""
    if model == "reference":
        for e in q.per_rotation:
            if e["rotation_deg"] == float(rotation):
                return f"noise {_pct(e['reference_noise'])}\n{q.samples} samples/texel"
        return ""
    for e in q.per_rotation:
        if e["rotation_deg"] == float(rotation):
            m = e["models"][model]
            return f"RMSE {_pct(m['rel_rmse'])}\nbias {_pct(m['bias'], True)}"
    return ""
