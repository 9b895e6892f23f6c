"""What changed in a bundle's mesh.glb that is not the one baked: compared with the record
bake.json keeps of it (bundle.spec.mesh_record), in one line with the command that bakes the
source again."""

from __future__ import annotations

import shlex
from pathlib import Path

import numpy as np

from ..common.errors import UserError
from . import spec
from .spec import mesh_record


def mesh_mismatch(path: Path, meta: dict, digest: str) -> str:
    """The one line for a mesh.glb whose bytes are not the bake's: what changed (triangles,
    vertices, bounds, UVs, compared with bake.json's "bundle_mesh", or its "triangles" for a
    version 1 bundle), the two hashes, and the command that bakes the source again.  Loads
    mesh.glb, so call it only once the hash differs."""
    glb = path / "mesh.glb"
    want = meta.get("bundle_mesh") if isinstance(meta.get("bundle_mesh"), dict) else {}
    if "triangles" not in want:
        want = dict(want, triangles=meta.get("triangles"))
    refused = None
    try:
        found = mesh_record(spec.load_bundle_mesh(glb))
    except UserError as exc:     # not the bundle's mesh (e.g. no baked UVs): what trimesh sees
        refused = " ".join(str(exc).removeprefix(f"{glb}: ").split())   # one line
        found = _plain_record(glb)
    except (AttributeError, TypeError, ValueError, IndexError) as exc:   # no triangle mesh
        refused, found = f"not a triangle mesh ({exc.__class__.__name__})", None
    if found is None:
        changes = f"it cannot be read: {refused}"
    else:
        changes = _changes(found, want)
        if refused and found["uv"] is not None:
            changes += f"; vismap cannot use it ({refused})"
    old = meta.get("bundle_mesh_sha256")
    old = f"{old[:12]}…" if isinstance(old, str) else repr(old)
    source = meta.get("mesh")           # the source's file name; where it lies, only the user knows
    if not (isinstance(source, str) and source and source.isprintable()):
        source = "SOURCE"
    flags = "".join(f" --{k} {meta[k]}" for k in ("resolution", "rays")
                    if isinstance(meta.get(k), int) and not isinstance(meta.get(k), bool))
    command = f"vismap bake {shlex.quote(source)} -o {shlex.quote(str(path))}{flags}"
    return (f"{path}: mesh.glb does not match bake.json (mesh and map do not belong together): "
            f"{changes}; sha256 {digest[:12]}…, bake.json says {old}; if another tool re-exported "
            f"it, bake the source again: {command}")


def _plain_record(glb: Path) -> dict | None:
    """`mesh_record` of mesh.glb as trimesh reads any glTF (every primitive, in world space),
    for a mesh.glb that load_bundle_mesh refuses; None when it is no triangle mesh at all."""
    import trimesh

    try:
        record = mesh_record(trimesh.load(str(glb), force="mesh", process=False))
    except Exception:  # trimesh raises many types for a corrupt file, or one without triangles
        return None
    return record if record["triangles"] else None


def _changes(found: dict, want: dict) -> str:
    """What differs between two `mesh_record`s (`want` may hold only some keys), in words."""
    changes, same = [], []
    for key in ("triangles", "vertices"):
        if isinstance(want.get(key), int):
            if found[key] != want[key]:
                changes.append(f"{found[key]:,} {key} where the bake wrote {want[key]:,}")
            else:
                same.append(f"{found[key]:,} {key}")
    if "bounds" in want:
        if _close(found["bounds"], want["bounds"]):
            same.append("bounding box")
        else:
            changes.append("a different bounding box (moved, rotated or scaled)")
    if found["uv"] is None:
        changes.append("no UVs (the baked UVs were dropped)")
    elif isinstance(want.get("uv"), dict):
        w = want["uv"]
        if _close([found["uv"]["area"]], [w.get("area")]) and _close(found["uv"]["bounds"],
                                                                      w.get("bounds")):
            same.append("UVs")
        else:
            area = w.get("area") if isinstance(w.get("area"), (int, float)) else float("nan")
            changes.append(f"different UVs (UV area {found['uv']['area']:.4g} where the "
                           f"baked UVs cover {area:.4g})")
    if not changes:
        return (f"its {', '.join(same) or 'mesh'} are the bake's as far as bake.json tells, "
                "but not its bytes (rewritten by another tool?)")
    return f"it has {', '.join(changes)}" + (f" (the same: {', '.join(same)})" if same else "")


def _close(a, b, tol: float = 1e-5) -> bool:
    """Nested lists of numbers equal within `tol`, relative to their largest magnitude (float32
    round trips of another tool's re-export pass); False for malformed or differently shaped."""
    try:
        a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    except (TypeError, ValueError):
        return False
    if a.shape != b.shape:
        return False
    scale = max(1.0, float(np.abs(b).max())) if b.size else 1.0
    return bool(np.all(np.abs(a - b) <= tol * scale))
