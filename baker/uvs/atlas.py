"""UVs for the bake: keep the mesh's own when they are usable, else build an atlas (xatlas).

Whether the mesh's own UVs are usable, and how, is baker.uvs.plan's (`plan_uvs`; re-exported
here).  xatlas keeps the faces' order (`build_atlas` checks it), so a
glTF mesh's per-face provenance (baker.meshes.mesh.Mesh) stays valid.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import tempfile
from dataclasses import replace

import numpy as np

from . import atlas_cache
from ..common import children, folders
from ..common.errors import UserError
from ..meshes.mesh import Mesh
from .plan import overlap_resolution, plan_uvs

UV_MODES = ("auto", "keep", "atlas")
def ensure_uvs(mesh: Mesh, mode: str = "auto", resolution: int = 400,
               padding: int = 2, report=None) -> tuple[Mesh, str]:
    """(mesh with UVs, uv_source): "mesh" when its own UVs were kept (charts moved by whole
    tiles into [0,1]² when they lay outside: `plan_uvs`), "xatlas" when built.

    mode "keep": the mesh's UVs or a UserError saying why they cannot be used; "atlas": always
    build; "auto": keep them when usable, else build.  `report(line)`, when given, is told why
    the mesh's UVs were not used, what was tolerated, and whether the atlas came from the cache.
    """
    if mode not in UV_MODES:
        raise UserError(f"--uv must be one of {', '.join(UV_MODES)}, not {mode!r}")
    if mode in ("keep", "auto"):
        plan = plan_uvs(mesh, overlap_resolution(len(mesh.faces), resolution))
        if plan.problem is None:
            if plan.note and report:
                report(plan.note)
            return (mesh if plan.uvs is mesh.uvs else replace(mesh, uvs=plan.uvs)), "mesh"
        if mode == "keep" and plan.problem == "overlapping":
            # the artist asked for their own layout: bake it, saying what the overlap costs
            if report:
                why = plan.reason.removeprefix("UVs from xatlas: the mesh's UVs are ")
                report(f"UVs kept (--uv keep) although they are {why}: each such texel holds "
                       "one of the overlapping surfaces; --uv auto would build an atlas")
            return (mesh if plan.uvs is mesh.uvs else replace(mesh, uvs=plan.uvs)), "mesh"
        if mode == "keep":
            why = plan.reason.removeprefix("UVs from xatlas: ")
            raise UserError(f"{mesh.name}: --uv keep, but {why}; "
                            "use --uv auto or --uv atlas to build an atlas")
        if report:
            report(plan.reason)
    elif report and mesh.uvs is not None:
        report("UVs from xatlas: --uv atlas")
    return build_atlas(mesh, resolution, padding, report), "xatlas"


# xatlas crashes (SIGSEGV) on some inputs, e.g. trimesh's icosphere(6) (jpcy/xatlas#146: its
# planar-chart growth is numerically fragile).  So it runs in a child process; when the child
# dies, it is retried on positions jittered by a tiny deterministic amount (the UVs are laid
# out for the jittered surface, which is indistinguishable at texel scale; the mesh keeps its
# exact positions).  xatlas works in float32 with absolute epsilons and never returns on huge
# coordinates (an icosphere scaled by 1e18): it gets the positions centred and scaled to a
# unit bounding-box diagonal (an atlas does not depend on the scale), and a time limit.
_JITTERS = (0.0, 3e-5, 3e-4, 1e-3)     # fractions of the bounding-box diagonal
WORKER_COMMAND = (sys.executable, "-m", "baker.uvs.xatlas_worker")  # + IN.npz OUT.npz
TIMEOUT_ENV = "VISMAP_CHILD_TIMEOUT"   # seconds; overrides `child_timeout`
PARENT_ENV = "VISMAP_PARENT_PID"       # the worker exits when its parent is gone
_TEMP_PREFIX = "vismap-xatlas-"


def child_timeout(faces: int) -> float:
    """Seconds a child process may run for a mesh of `faces` triangles: generous (xatlas
    takes about 3 s for 37k triangles), or the value of $VISMAP_CHILD_TIMEOUT."""
    text = os.environ.get(TIMEOUT_ENV)
    if text:
        try:
            value = float(text)
        except ValueError:
            value = float("nan")
        if not (math.isfinite(value) and value > 0):
            raise UserError(f"${TIMEOUT_ENV}={text!r} must be a positive number of seconds")
        return value
    return max(60.0, 2e-3 * faces)


def run_child(command: list[str], timeout: float) -> tuple[int | None, str]:
    """Run a child process to its end or for at most `timeout` seconds: (exit status or None
    when it ran out of time, stderr).  It is killed whenever this call does not return
    normally (Ctrl-C, SIGTERM: baker.common.children), and dies with this process
    (baker.uvs.xatlas_worker sets PR_SET_PDEATHSIG from $VISMAP_PARENT_PID)."""
    env = dict(os.environ, **{PARENT_ENV: str(os.getpid())})
    with children.child(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                        text=True, env=env) as proc:
        try:
            _, err = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            return None, ""
        return proc.returncode, err


# what the worker is told besides the mesh, and what decides its result: part of the cache key
_WORKER_OPTIONS = {"max_charts_area_fraction": 32, "jitters": _JITTERS}


def _run_xatlas(positions, indices, normals, resolution, padding, report=None):
    """The worker's result (vmapping, indices, uv, size): from the atlas cache when it holds
    this very input (baker.uvs.atlas_cache), else from the xatlas child, then cached."""
    lo, hi = positions.min(axis=0), positions.max(axis=0)
    diag = float(np.linalg.norm(hi - lo))
    if not (math.isfinite(diag) and diag > 0):
        raise UserError("the mesh's extent is zero or not finite; xatlas cannot lay it out")
    unit = (positions - 0.5 * (lo + hi)) / diag
    key = None
    if atlas_cache.enabled():
        atlas_cache.max_bytes(report)       # a bad cap said now, before xatlas' seconds
        key = atlas_cache.atlas_key(unit.astype(np.float32), indices, normals, resolution, padding,
                                    _WORKER_OPTIONS)
        out = atlas_cache.load(key, len(positions), len(indices), mesh=(positions, indices))
        if out is not None:
            if report:
                report(f"atlas: from the cache ({atlas_cache.entry_path(key)})")
            return out
    out = _run_worker(unit, indices, normals, resolution, padding)
    if key is not None and atlas_cache.valid(out, len(positions), len(indices)) and \
            atlas_cache.serves(out, positions, indices):
        stored = atlas_cache.store(key, out, report=report)
        if report:
            report("atlas: built by xatlas" + (", cached for the next bake" if stored else
                                               " (the atlas cache could not be written)"))
    return out


def _run_worker(unit, indices, normals, resolution, padding):
    rng = np.random.default_rng(20261213)
    noise = rng.standard_normal(unit.shape)
    timeout = child_timeout(len(indices))
    errors = []
    folders.remove_stale_in(tempfile.gettempdir(), _TEMP_PREFIX)  # left by a killed parent
    with folders.locked_temp_dir(_TEMP_PREFIX) as tmp:
        src, dst = tmp / "in.npz", tmp / "out.npz"
        for jitter in _JITTERS:
            pos = (unit + jitter * noise).astype(np.float32)
            np.savez(src, positions=pos, indices=indices, normals=normals, resolution=resolution,
                     padding=padding,
                     max_charts_area_fraction=_WORKER_OPTIONS["max_charts_area_fraction"])
            code, _ = run_child([*WORKER_COMMAND, str(src), str(dst)], timeout)
            if code is None:
                raise UserError(f"xatlas did not finish within {timeout:g} s for {len(indices)} "
                                f"triangles; give the mesh its own non-overlapping UVs and use "
                                f"--uv keep (or allow more time with ${TIMEOUT_ENV})")
            if code == 0 and dst.exists():
                with np.load(dst) as out:
                    return {k: out[k] for k in out.files}
            errors.append(code)
    raise UserError(f"xatlas could not build a UV atlas for this mesh (it crashed, exit "
                    f"{errors}); give the mesh its own non-overlapping UVs and use --uv keep")


def build_atlas(mesh: Mesh, resolution: int = 400, padding: int = 2, report=None) -> Mesh:
    """A new mesh with an xatlas UV atlas packed for `resolution` texels with `padding`
    texels between charts (bilinear-safe).  Vertices are split along chart seams
    (positions and normals remapped through xatlas' vertex mapping); faces keep their order.
    The same input gives the same atlas whether from xatlas or from the cache."""
    R = int(resolution)
    out = _run_xatlas(np.asarray(mesh.vertices, dtype=np.float64),
                      np.ascontiguousarray(mesh.faces, dtype=np.uint32),
                      np.ascontiguousarray(mesh.normals, dtype=np.float32), R, int(padding), report)
    width, height, atlas_count, _ = (int(x) for x in out["size"])
    new_faces = np.asarray(out["indices"], dtype=np.int64)
    if atlas_count != 1 or new_faces.shape != mesh.faces.shape:
        raise UserError(f"{mesh.name}: xatlas could not pack the mesh into one atlas; give the "
                        "mesh its own non-overlapping UVs and use --uv keep")
    texel = np.asarray(out["uv"], dtype=np.float64) * np.array([width, height])
    # one uniform scale (square texels): the atlas' larger side becomes the map's side; the
    # worker accepts atlases up to R / 0.8, so chart gaps keep ≥ 0.8 of their 2·padding + 1
    # texels, more than the two one-texel conservative bands that meet there
    uvs = texel / max(width, height, 1)
    uvs = np.clip(uvs, 0.0, 1.0)
    vmapping = np.asarray(out["vmapping"], dtype=np.int64)
    if not np.array_equal(vmapping[new_faces], mesh.faces):
        # xatlas keeps faces and corners in order (so per-face provenance stays valid): checked
        raise UserError(f"{mesh.name}: xatlas reordered the faces; use --uv keep with the "
                        "mesh's own UVs")
    return replace(mesh, vertices=mesh.vertices[vmapping], normals=mesh.normals[vmapping],
                   faces=new_faces, uvs=uvs, uv_set=None)
