"""Diffuse shading in texture space: the seed's diffuse shaded maps and its two comparisons.

Every map here is (R, R, 3) float32 linear RADIANCE of a Lambertian surface of albedo ρ,
before exposure and tone mapping, with row 0 at the top of the texture (baker.bundle) —
exactly the shading models of DESIGN.md:

* "vm" (seed §1, Figure 3 row 3):  (ρ/π) · V · E_α(B), one bilinear lookup of the cosine-filtered
  map per texel (E_α(n) = E(R_y(−α) n), baker.equirect.sample_bilinear: GL_LINEAR, REPEAT in
  u, CLAMP_TO_EDGE in v).  Computed for every texel: the bundle's V and B are gutter-filled,
  so the shaded map is mip-safe too.  A `--weighting cosine` bundle gives V_cos · E(B_cos).
* "no-occlusion":  (ρ/π) · E_α(N), N the shading normal re-rasterised from the bundle's mesh.
* "reference":  (ρ/π) ∫ L_α(ω) Vis(ω) max(0, N·ω) dω, Monte Carlo over the full-resolution
  environment (taken as constant over each pixel) with multiple importance sampling of the
  environment (pixels ∝ luminance × solid angle, uniform in solid angle inside a pixel) and of
  the cosine lobe about N, balance heuristic.  Rays start at the surface point offset along the
  geometric normal (Occluder.offset_origins); a direction below the geometric surface counts
  as occluded.  Two independent halves of the samples give the estimate's own noise.
Texels without surface (gutters) of "no-occlusion" and "reference" are filled by pull-push
from the surface texels, like the VM.

Stored results (`<bundle>/shaded/`): one EXR per (environment sha256, rotation in degrees
rounded to 0.001 after reduction to [0, 360), model), listed in `index.json` (written
atomically under a lock).  The stored map is the radiance for the albedo recorded with it;
`find_shaded(..., albedo=ρ)` rescales (radiance is linear in ρ).
"""

from __future__ import annotations

import contextlib
import json
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import equirect, sampling
from .bundle import Bundle, sha256_file
from .envmap import luminance
from .errors import UserError
from .images import atomic_path, read_image, srgb_preview, write_exr, write_png
from .irradiance import irradiance_map

MODELS = ("vm", "no-occlusion", "reference")
DEFAULT_ALBEDO = 0.8
DEFAULT_SAMPLES = 256          # per texel, both strategies and both halves together
SHADED_DIR = "shaded"
INDEX_NAME = "index.json"
INDEX_VERSION = 1
ROTATION_DECIMALS = 3
_BLOCK_TEXELS = 1024           # reference: texels per batch (fixed: results do not depend on threads)
# Fraction of covered texels where the re-rasterised coverage may differ from the bundle's.  The
# bake rasterises exactly the float32 mesh that mesh.glb stores, so in practice none differ.
_MISMATCH_TOLERANCE = 0.001


# --- geometry ---------------------------------------------------------------------------------

@dataclass
class TexelGeometry:
    """Per-texel surface of a bundle, re-rasterised from its mesh: (R, R, 3) float64 arrays.

    mask: (R, R) bool texels with surface values both in the bundle and in the G-buffer.
    """

    position: np.ndarray
    normal: np.ndarray
    geometric_normal: np.ndarray
    mask: np.ndarray


_GEOMETRY_CACHE: dict[tuple[str, str], TexelGeometry] = {}


def bundle_mesh(bundle: Bundle):
    """The bundle's mesh as a baker.mesh.Mesh (positions, faces, vertex normals, UVs)."""
    from .mesh import Mesh

    tm = bundle.mesh()
    uv = getattr(tm.visual, "uv", None)
    if uv is None or len(uv) != len(tm.vertices):
        raise UserError(f"{bundle.path}: mesh.glb has no UVs (not a vismap bundle mesh)")
    normals = np.asarray(tm.vertex_normals, dtype=np.float64)
    return Mesh(vertices=np.asarray(tm.vertices, dtype=np.float64),
                faces=np.asarray(tm.faces, dtype=np.int64), normals=normals,
                uvs=np.asarray(uv, dtype=np.float64), name=str(bundle.path.name),
                source_sha256=str(bundle.meta.get("mesh_sha256", "")), skipped_degenerate=0)


def texel_geometry(bundle: Bundle) -> TexelGeometry:
    """Position, shading and geometric normals per texel (baker.gbuffer.rasterize), cached.

    Raises UserError when the re-rasterised coverage disagrees with the bundle's on more than
    0.1 % of its texels (the mesh and the map do not belong together); `mask` is where both agree
    that there is surface.
    """
    from .gbuffer import rasterize

    key = (str(Path(bundle.path).resolve()), str(bundle.meta.get("bundle_mesh_sha256")))
    if key in _GEOMETRY_CACHE and _GEOMETRY_CACHE[key].mask.shape[0] == bundle.resolution:
        return _GEOMETRY_CACHE[key]
    gbuf = rasterize(bundle_mesh(bundle), bundle.resolution)
    covered = bundle.coverage
    differ = int((gbuf.valid != covered).sum())
    if differ > _MISMATCH_TOLERANCE * max(int(covered.sum()), 1):
        raise UserError(f"{bundle.path}: the mesh does not match the visibility map "
                        f"({differ} of {int(covered.sum())} covered texels differ)")
    geo = TexelGeometry(position=gbuf.position, normal=gbuf.normal,
                        geometric_normal=gbuf.geometric_normal, mask=gbuf.valid & covered)
    _GEOMETRY_CACHE.clear()
    _GEOMETRY_CACHE[key] = geo
    return geo


def _fill_gutters(rgb: np.ndarray, mask: np.ndarray) -> np.ndarray:
    from .filtering import pull_push_fill

    if mask.all() or not mask.any():
        return rgb
    return pull_push_fill(rgb, mask).astype(np.float32)


# --- vm and no-occlusion --------------------------------------------------------------------

def shade_vm_texels(visibility: np.ndarray, bent: np.ndarray, E: np.ndarray,
                    rotation: float = 0.0, albedo: float = DEFAULT_ALBEDO) -> np.ndarray:
    """(ρ/π) · V · E(R_y(−α) B): V (...), B (..., 3) unit, E an equirect irradiance map."""
    lookup = equirect.environment_lookup_direction(bent, rotation) if rotation else bent
    e = equirect.sample_bilinear(np.asarray(E, dtype=np.float32), lookup)
    return ((albedo / np.pi) * np.asarray(visibility)[..., None] * e).astype(np.float32)


def shade_vm(bundle: Bundle, E: np.ndarray, rotation: float = 0.0,
             albedo: float = DEFAULT_ALBEDO) -> np.ndarray:
    """The diffuse shaded map (R, R, 3) float32 of the bundle's VM under irradiance map E."""
    return shade_vm_texels(bundle.visibility, bundle.bent, E, rotation, albedo)


def shade_no_occlusion(bundle: Bundle, E: np.ndarray, rotation: float = 0.0,
                       albedo: float = DEFAULT_ALBEDO) -> np.ndarray:
    """(ρ/π) · E(R_y(−α) N) per texel (R, R, 3) float32, gutters filled."""
    geo = texel_geometry(bundle)
    rgb = np.zeros(geo.mask.shape + (3,), dtype=np.float32)
    rgb[geo.mask] = shade_vm_texels(np.ones(int(geo.mask.sum())), geo.normal[geo.mask], E,
                                    rotation, albedo)
    return _fill_gutters(rgb, geo.mask)


# --- reference ----------------------------------------------------------------------------------

@dataclass
class EnvironmentSampler:
    """Piecewise-constant importance sampling of an equirect map by luminance × solid angle.

    pdf in solid angle of a direction in pixel p: P_p / Ω_p, P_p = w_p / Σ w, w_p = Y_p Ω_p.
    """

    radiance: np.ndarray     # (H, W, 3) float32
    lit: np.ndarray          # (H·W,) bool, pixels with any radiance
    cdf: np.ndarray          # (H·W,) float64, last = 1
    pdf_omega: np.ndarray    # (H·W,) float64 solid-angle pdf of each pixel's directions
    cos_edges: np.ndarray    # (H + 1,) cos θ at the row edges

    @classmethod
    def build(cls, radiance: np.ndarray) -> "EnvironmentSampler":
        radiance = np.ascontiguousarray(radiance, dtype=np.float32)
        h, w = radiance.shape[:2]
        omega = equirect.exact_pixel_solid_angles(h, w).reshape(-1)
        weight = np.maximum(luminance(radiance.astype(np.float64)).reshape(-1), 0.0) * omega
        # A pixel with colour but zero luminance cannot exist for non-negative RGB; a map that is
        # black everywhere falls back to uniform sampling.
        if not weight.sum() > 0:
            weight = omega.copy()
        total = weight.sum()
        cdf = np.cumsum(weight) / total
        cdf[-1] = 1.0
        edges = np.cos(np.pi * np.arange(h + 1) / h)
        lit = radiance.reshape(-1, 3).max(axis=1) > 0.0
        return cls(radiance, lit, cdf, weight / total / omega, edges)

    @property
    def shape(self) -> tuple[int, int]:
        return self.radiance.shape[:2]

    def sample(self, u_pixel: np.ndarray, u_phi: np.ndarray, u_cos: np.ndarray):
        """(directions (..., 3) in the map's frame, pixel index (...,)) from three uniforms."""
        h, w = self.shape
        # Binary search of sorted keys is several times faster (cache); the result is the same.
        flat = np.ravel(u_pixel)
        order = np.argsort(flat)
        pix = np.empty(flat.shape, dtype=np.int64)
        pix[order] = np.searchsorted(self.cdf, flat[order], side="right")
        pix = np.minimum(pix, h * w - 1).reshape(np.shape(u_pixel))
        row, col = np.divmod(pix, w)
        phi = 2.0 * np.pi * (col + u_phi) / w
        c0, c1 = self.cos_edges[row], self.cos_edges[row + 1]
        cos_t = c0 + u_cos * (c1 - c0)
        sin_t = np.sqrt(np.maximum(0.0, 1.0 - cos_t * cos_t))
        d = np.stack([sin_t * np.sin(phi), cos_t, -sin_t * np.cos(phi)], axis=-1)
        return d, pix

    def pixel_of(self, d: np.ndarray) -> np.ndarray:
        """Index of the pixel containing each unit direction (..., 3) (same cells as `sample`)."""
        h, w = self.shape
        u, v = equirect.uv_from_direction(d)
        col = np.minimum((u * w).astype(np.int64), w - 1)
        row = np.minimum((v * h).astype(np.int64), h - 1)
        return row * w + col


@dataclass
class ReferenceResult:
    """rgb: (R, R, 3) float32 radiance (gutters filled); halves: the two independent estimates
    on the surface texels (k, 3); noise: relative RMS noise of rgb, rms(A − B)/2 / rms(rgb),
    over surface texels and channels; rays: rays traced; samples: per texel."""

    rgb: np.ndarray
    halves: tuple[np.ndarray, np.ndarray]
    mask: np.ndarray
    noise: float
    samples: int
    rays: int
    seconds: float


def _reference_block(occluder, sampler: EnvironmentSampler, position, normal, geo_normal,
                     rotation: float, n_env: int, n_cos: int, rng: np.random.Generator):
    """One MIS estimate of ∫ L Vis max(0, N·ω) dω for m texels; returns ((m, 3), rays traced)."""
    m = len(position)
    rot_world = equirect.rotation_y(rotation)       # map frame -> world: ω = R_y(α) d
    # Strategy 1: the environment.  The pixel choice is stratified over the texel's n_env samples
    # (sample k draws its CDF value in [k, k+1)/n_env): a sun holding 75 % of the power then gets
    # 75 % of them, ±1, instead of a binomial count.  Each sample stays uniform: unbiased.
    strata = np.arange(n_env)[None, :]
    u_pix = (strata + rng.random((m, n_env))) / n_env
    d_env, pix_env = sampler.sample(u_pix, rng.random((m, n_env)), rng.random((m, n_env)))
    w_env = d_env @ rot_world.T
    # Strategy 2: cosine about N (pdf cos/π), Latin-hypercube stratified in (ξ1, ξ2).
    strata = np.arange(n_cos)[None, :]
    xi2 = (strata + rng.random((m, n_cos))) / n_cos
    xi1 = (rng.permuted(np.broadcast_to(strata, (m, n_cos)), axis=1) + rng.random((m, n_cos))) / n_cos
    r = np.sqrt(xi2)
    t, b = sampling.tangent_frames(normal)
    lx, ly, lz = r * np.cos(2.0 * np.pi * xi1), r * np.sin(2.0 * np.pi * xi1), np.sqrt(1.0 - xi2)
    w_cos = (lx[..., None] * t[:, None, :] + ly[..., None] * b[:, None, :]
             + lz[..., None] * normal[:, None, :])
    pix_cos = sampler.pixel_of(w_cos @ rot_world)     # d = R_y(−α) ω = ω @ R_y(α)
    omega = np.concatenate([w_env, w_cos], axis=1)    # (m, n, 3) world directions
    pix = np.concatenate([pix_env, pix_cos], axis=1)
    cos_n = np.einsum("mkd,md->mk", omega, normal)
    cos_g = np.einsum("mkd,md->mk", omega, geo_normal)
    # Balance heuristic: f / (n_env p_env + n_cos p_cos), summed over all samples of both.
    denom = n_env * sampler.pdf_omega[pix] + n_cos * np.maximum(cos_n, 0.0) / np.pi
    radiance = sampler.radiance.reshape(-1, 3)[pix]                   # (m, n, 3)
    live = (cos_n > 0.0) & (cos_g > 0.0) & (denom > 0.0) & sampler.lit[pix]
    weight = np.where(live, cos_n / np.where(denom > 0.0, denom, 1.0), 0.0)
    idx = np.flatnonzero(live)
    if len(idx):
        origins = occluder.offset_origins(position, geo_normal)
        mi = idx // omega.shape[1]
        blocked = occluder.occluded(origins[mi], omega.reshape(-1, 3)[idx])
        weight.reshape(-1)[idx[blocked]] = 0.0
    return np.einsum("mk,mkc->mc", weight, radiance), len(idx)


def shade_reference(bundle: Bundle, radiance: np.ndarray, rotation: float = 0.0,
                    albedo: float = DEFAULT_ALBEDO, samples: int = DEFAULT_SAMPLES, seed: int = 0,
                    threads: int | None = None, progress=None) -> ReferenceResult:
    """The physically accurate direct lighting (ρ/π) ∫ L_α Vis max(0, N·ω) dω per texel.

    samples per texel (rounded up to a multiple of 4): half from each strategy, in two
    independent halves (RNG streams (seed, block, half)), so the result depends only on the
    inputs and the seed, not on threads.  radiance: the full-resolution environment.
    """
    from .raytrace import Occluder, default_threads

    samples = max(4, int(-(-int(samples) // 4) * 4))
    per = samples // 4
    geo = texel_geometry(bundle)
    mesh = bundle_mesh(bundle)
    occluder = Occluder(mesh.vertices, mesh.faces, threads=1)
    sampler = EnvironmentSampler.build(radiance)
    texels = np.flatnonzero(geo.mask.reshape(-1))
    pos = geo.position.reshape(-1, 3)[texels]
    nrm = geo.normal.reshape(-1, 3)[texels]
    gnm = geo.geometric_normal.reshape(-1, 3)[texels]
    halves = [np.zeros((len(texels), 3)), np.zeros((len(texels), 3))]
    blocks = list(range(0, len(texels), _BLOCK_TEXELS))
    rays = [0] * len(blocks)
    lock = threading.Lock()
    start = time.perf_counter()

    def work(bi: int) -> None:
        s = blocks[bi]
        e = min(s + _BLOCK_TEXELS, len(texels))
        for half in (0, 1):
            rng = np.random.default_rng([int(seed), bi, half])
            est, n = _reference_block(occluder, sampler, pos[s:e], nrm[s:e], gnm[s:e], rotation,
                                      per, per, rng)
            halves[half][s:e] = est
            rays[bi] += n
        if progress is not None:
            with lock:
                progress.advance(e - s)

    n_threads = threads or default_threads()
    if n_threads <= 1:
        for bi in range(len(blocks)):
            work(bi)
    else:
        with ThreadPoolExecutor(n_threads) as pool:
            list(pool.map(work, range(len(blocks))))
    scale = albedo / np.pi
    a, b = halves[0] * scale, halves[1] * scale
    mean = 0.5 * (a + b)
    rgb = np.zeros(geo.mask.shape + (3,), dtype=np.float32)
    rgb.reshape(-1, 3)[texels] = mean
    rms = float(np.sqrt(np.mean(mean ** 2))) if len(texels) else 0.0
    noise = float(np.sqrt(np.mean((a - b) ** 2)) / 2.0 / rms) if rms > 0 else 0.0
    return ReferenceResult(rgb=_fill_gutters(rgb, geo.mask), halves=(a, b), mask=geo.mask,
                           noise=noise, samples=samples, rays=int(sum(rays)),
                           seconds=time.perf_counter() - start)


# --- one entry point ----------------------------------------------------------------------------

@dataclass
class Shaded:
    """A shaded map and how it was made (`info` goes into the index and the EXR header)."""

    rgb: np.ndarray
    model: str
    info: dict


def shade(bundle: Bundle, radiance: np.ndarray, model: str, rotation_deg: float = 0.0,
          albedo: float = DEFAULT_ALBEDO, samples: int = DEFAULT_SAMPLES, seed: int = 0,
          threads: int | None = None, E: np.ndarray | None = None, progress=None) -> Shaded:
    """Shade `bundle` under the environment `radiance` (equirect, full resolution) by `model`.

    E: the environment's exact irradiance map (irradiance_map defaults) when already computed.
    """
    if model not in MODELS:
        raise UserError(f"unknown shading model {model!r} (choose {', '.join(MODELS)})")
    check_albedo(albedo)
    alpha = np.radians(float(rotation_deg))
    start = time.perf_counter()
    info = {"model": model, "albedo": float(albedo), "rotation_deg": normalise_rotation(rotation_deg),
            "weighting": bundle.meta.get("weighting")}
    if model == "reference":
        result = shade_reference(bundle, radiance, alpha, albedo, samples, seed, threads, progress)
        info.update(samples=result.samples, seed=int(seed), noise=result.noise, rays=result.rays)
        rgb = result.rgb
    else:
        if E is None:
            E = irradiance_map(radiance)
            info.update(irradiance="exact 128x64")
        else:
            info.update(irradiance=f"given {E.shape[1]}x{E.shape[0]}")
        rgb = (shade_vm if model == "vm" else shade_no_occlusion)(bundle, E, alpha, albedo)
    info["seconds"] = round(time.perf_counter() - start, 4)
    return Shaded(rgb=rgb, model=model, info=info)


def check_albedo(albedo: float) -> None:
    if not (np.isfinite(albedo) and 0.0 <= albedo <= 1.0):
        raise UserError(f"albedo {albedo} must be between 0 and 1")


# --- storage in the bundle ------------------------------------------------------------------------

def normalise_rotation(rotation_deg: float) -> float:
    """Rotation in degrees reduced to [0, 360) and rounded to 0.001 (the storage key)."""
    r = round(float(rotation_deg) % 360.0, ROTATION_DECIMALS)
    return 0.0 if r >= 360.0 else r + 0.0


def _shaded_dir(bundle_path) -> Path:
    return Path(bundle_path) / SHADED_DIR


def _file_name(env_sha256: str, rotation_deg: float, model: str) -> str:
    return f"{model}-{env_sha256[:16]}-rot{normalise_rotation(rotation_deg):07.3f}.exr"


@contextlib.contextmanager
def _index_lock(folder: Path):
    import fcntl

    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / ".lock", "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _read_index(folder: Path) -> list[dict]:
    try:
        data = json.loads((folder / INDEX_NAME).read_text())
    except (OSError, ValueError):
        return []
    if not isinstance(data, dict) or data.get("version") != INDEX_VERSION:
        return []
    return [e for e in data.get("entries", []) if isinstance(e, dict)]


def _bundle_meta(bundle_path) -> dict:
    try:
        return json.loads((Path(bundle_path) / "bake.json").read_text())
    except (OSError, ValueError):
        return {}


def store_shaded(bundle_path, env_sha256: str, rotation_deg: float, model: str, rgb: np.ndarray,
                 info: dict | None = None, png: bool = True) -> Path:
    """Write a shaded map into `<bundle>/shaded/` and record it in index.json; returns its path.

    rgb (R, R, 3) linear radiance (row 0 at the top).  An entry with the same key is replaced.
    info: extra fields for the entry (albedo — default DEFAULT_ALBEDO —, samples, noise, ...).
    """
    if model not in MODELS:
        raise ValueError(f"unknown model {model!r}")
    folder = _shaded_dir(bundle_path)
    rot = normalise_rotation(rotation_deg)
    name = _file_name(env_sha256, rot, model)
    meta = _bundle_meta(bundle_path)
    entry = {"albedo": DEFAULT_ALBEDO, **(info or {})}
    entry.update(file=name, model=model, env_sha256=env_sha256, rotation_deg=rot,
                 resolution=int(rgb.shape[0]), bundle_mesh_sha256=meta.get("bundle_mesh_sha256"),
                 weighting=meta.get("weighting"), created=time.strftime("%Y-%m-%dT%H:%M:%S"))
    attrs = {"vismap:kind": "shaded", "vismap:entry": json.dumps(entry, sort_keys=True),
             "vismap:conventions": "linear radiance (albedo/pi) x model, row 0 = top (v=1)"}
    with _index_lock(folder):
        write_exr(folder / name, rgb, ("R", "G", "B"), attrs)
        if png:
            write_png((folder / name).with_suffix(".png"), srgb_preview(rgb))
        entries = [e for e in _read_index(folder)
                   if not (e.get("env_sha256") == env_sha256 and e.get("rotation_deg") == rot
                           and e.get("model") == model)]
        entries.append(entry)
        entries.sort(key=lambda e: (e.get("model", ""), e.get("env_sha256", ""), e.get("rotation_deg", 0.0)))
        with atomic_path(folder / INDEX_NAME) as tmp:
            tmp.write_text(json.dumps({"version": INDEX_VERSION, "entries": entries}, indent=2) + "\n")
    return folder / name


def list_shaded(bundle_path) -> list[dict]:
    """The index entries of the shaded maps stored in the bundle that are still current
    (mesh unchanged, file present): dicts with model, env_sha256, rotation_deg, albedo, file..."""
    folder = _shaded_dir(bundle_path)
    current = _bundle_meta(bundle_path).get("bundle_mesh_sha256")
    return [e for e in _read_index(folder)
            if e.get("bundle_mesh_sha256") == current and (folder / str(e.get("file"))).is_file()]


def find_shaded(bundle_path, env_sha256: str, rotation_deg: float, model: str,
                albedo: float | None = None) -> np.ndarray | None:
    """The stored (R, R, 3) float32 map for this key, or None when there is none.

    albedo: rescale the stored radiance to this albedo (None: as stored).
    """
    rot = normalise_rotation(rotation_deg)
    for entry in list_shaded(bundle_path):
        if entry.get("env_sha256") == env_sha256 and entry.get("model") == model \
                and entry.get("rotation_deg") == rot:
            pixels, _ = read_image(_shaded_dir(bundle_path) / entry["file"])
            rgb = np.ascontiguousarray(pixels[:, :, :3], dtype=np.float32)
            stored = float(entry.get("albedo", DEFAULT_ALBEDO))
            if albedo is not None and stored > 0 and albedo != stored:
                rgb = rgb * np.float32(albedo / stored)
            return rgb
    return None


def describe_shaded(bundle_path) -> str:
    """One line listing what is stored (for 'no shaded map matches' messages)."""
    entries = list_shaded(bundle_path)
    if not entries:
        return "no shaded maps are stored in this bundle (run vismap shade)"
    parts = [f"{e['model']} env {e['env_sha256'][:12]} rot {e['rotation_deg']:g}°" for e in entries]
    return "stored: " + "; ".join(parts)


# --- comparison and output ------------------------------------------------------------------------

def compare_maps(candidate: np.ndarray, reference: np.ndarray, mask: np.ndarray) -> dict:
    """Relative RMSE sqrt(Σ(X − R)² / Σ R²) and bias (ΣX − ΣR)/ΣR over masked texels, all channels."""
    x = np.asarray(candidate, dtype=np.float64)[mask]
    r = np.asarray(reference, dtype=np.float64)[mask]
    den = float((r ** 2).sum())
    tot = float(r.sum())
    return {"rel_rmse": float(np.sqrt(((x - r) ** 2).sum() / den)) if den > 0 else float("nan"),
            "bias": float((x.sum() - tot) / tot) if tot > 0 else float("nan"),
            "texels": int(mask.sum())}


def write_shaded_outputs(path, rgb: np.ndarray, info: dict, mask: np.ndarray | None = None) -> tuple[Path, Path]:
    """Write OUT.exr (linear radiance, info in the header) and OUT.png (tone-mapped) atomically."""
    path = Path(path)
    write_exr(path, rgb, ("R", "G", "B"), {"vismap:kind": "shaded",
                                           "vismap:entry": json.dumps(info, sort_keys=True)})
    png = path.with_suffix(".png")
    write_png(png, srgb_preview(rgb, mask))
    return path, png


__all__ = [
    "MODELS", "DEFAULT_ALBEDO", "DEFAULT_SAMPLES", "TexelGeometry", "texel_geometry",
    "shade_vm_texels", "shade_vm", "shade_no_occlusion", "shade_reference", "ReferenceResult",
    "EnvironmentSampler", "shade", "Shaded", "store_shaded", "find_shaded", "list_shaded",
    "describe_shaded", "normalise_rotation", "compare_maps", "write_shaded_outputs",
]
