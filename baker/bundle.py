"""The bake bundle: a folder holding a mesh, its visibility map and the bake's record.

Layout (DESIGN.md, "Files"):
    mesh.glb           a glTF source: the source asset itself (baker.gltf_asset) plus ao.png as
                       every baked material's occlusionTexture on the baked UV set (a generated
                       atlas is a new TEXCOORD_k) and TANGENT; other sources: one node, the
                       mesh as baked; extras.vismap records the baked UV set and primitives
    visibility.exr     float32, one part, channels (header "vismap:channels" says the same):
                         R, G, B    V, the visibility (AO) in [0, 1], the same value in all three,
                                    so any viewer, Blender's image loader included, shows the AO
                         coverage   1 where a texel holds surface values, 0 in the gutters (whose
                                    V and bent are filled in from the charts, for filtering)
                         bent_x, bent_y, bent_z   the unit bent normal B, object space
                       No channel name has a dot and there is no second part: either makes
                       Blender load it as a multilayer image (imb_exr_is_multi), which bpy sees
                       as 0×0; viewers that know R, G, B, A skip the named channels.  No A: EXR
                       colour is premultiplied, so A = coverage would brighten chart edges
                       wherever a renderer filters the map.  Header attributes "vismap:*":
                       version, parameters, conventions, channels.  Version 1 (channels
                       "visibility", "bent.x", "bent.y", "bent.z", "coverage") is still read.
    ao.png             16-bit grey V, linear (gAMA 1.0, no sRGB chunk)
    bent_normals.png   8-bit RGB 0.5·B + 0.5, linear (gAMA 1.0, no sRGB chunk)
    bent_normals_tangent.png, bent_normals_tangent.exr
                       B in the frame of mesh.glb's TANGENT (baker.tangent_space): 16-bit
                       0.5·b + 0.5 and float32 R, G, B; OpenGL or DirectX green (bake.json's
                       "normal_convention").  Written by bakes, optional in a bundle.
    bake.json          parameters and statistics (see `REQUIRED_KEYS`); "bundle_mesh" records
                       mesh.glb as read back (triangles, vertices, bounds, UV area and bounds),
                       so a mesh.glb that another tool re-exported is refused saying what changed
    shaded/            texture-space results of `vismap shade` (written by baker.shading)

Map orientation: row 0 of every map is the TOP of the texture, i.e. v = 1 in OpenGL's UV
convention (trimesh's, after its load-time flip of glTF's v).  Texel (row r, column c) has
its centre at u = (c + ½)/R, v = 1 − (r + ½)/R.  A GL upload must flip rows.

Writes are atomic: everything goes to a temporary folder beside the target, which then
replaces the previous bundle in one exchange (baker.folders); an interrupted bake leaves the
old bundle intact.  vismap replaces only its own bundles: a folder holding anything else
(`foreign_entries`) is refused.

Length: the reader checks every file against bake.json and, for a mesh.glb that is not the
one baked, says what changed (`mesh_mismatch`, from the record `mesh_record` wrote); both
belong with the format they check.
"""

from __future__ import annotations

import json
import os
import shlex
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import folders
from .folders import sha256_file  # noqa: F401  (the bundle's hashes; re-exported)
from .errors import UserError
from .images import current_umask, read_image, write_exr, write_png

BUNDLE_VERSION = 2
READ_VERSIONS = (1, 2)          # version 1: the same files, visibility.exr with the old names
VISIBILITY_CHANNELS = ("R", "G", "B", "coverage", "bent_x", "bent_y", "bent_z")
CHANNEL_MEANINGS = ("R, G, B: visibility V in [0, 1] (ambient occlusion), the same in all three; "
                    "coverage: 1 where a texel holds surface values, 0 in gutters (filled in); "
                    "bent_x, bent_y, bent_z: unit bent normal, object space")
# per version: the channels holding V (all equal), B (x, y, z) and coverage
_LAYOUTS = {1: (("visibility",), ("bent.x", "bent.y", "bent.z"), "coverage"),
            2: (("R", "G", "B"), ("bent_x", "bent_y", "bent_z"), "coverage")}
BUNDLE_FILES = ("mesh.glb", "visibility.exr", "ao.png", "bent_normals.png", "bake.json")
OPTIONAL_FILES = ("bent_normals_tangent.png", "bent_normals_tangent.exr")   # baker.tangent_space
REQUIRED_KEYS = ("version", "resolution", "rays", "weighting", "adaptive", "seed", "texels",
                 "rays_cast", "seconds", "rays_per_second", "total_seconds", "mesh_sha256",
                 "uv_source", "bundle_mesh_sha256")


@dataclass
class Bundle:
    """A bundle read back from disk.

    visibility: (R, R) float32 in [0, 1];  bent: (R, R, 3) float32 unit vectors, object space;
    coverage: (R, R) bool, texels that hold surface values (baked or conservatively covered);
    meta: the bake.json dictionary.  `mesh()` loads mesh.glb (trimesh, with UVs);
    texel_geometry: baker.texels' re-rasterised surface, kept here once computed.
    """

    path: Path
    meta: dict
    visibility: np.ndarray
    bent: np.ndarray
    coverage: np.ndarray
    _mesh: object = field(default=None, repr=False)
    texel_geometry: object = field(default=None, repr=False)

    @property
    def resolution(self) -> int:
        return int(self.meta["resolution"])

    def mesh(self):
        """The baked mesh as a trimesh.Trimesh with `visual.uv` (OpenGL v-up), loaded once."""
        if self._mesh is None:
            self._mesh = load_bundle_mesh(self.path / "mesh.glb")
        return self._mesh

    def look(self):
        """The asset's own colours for the viewer (baker.look.Look), for `mesh()`'s faces."""
        from .gltf_asset import read_look

        return read_look(self.path / "mesh.glb", self.mesh())


def load_bundle_arrays(path: Path):
    """mesh.glb's flattened arrays, without trimesh (baker.gltf_bundle.load_bundle_arrays)."""
    from .gltf_bundle import load_bundle_arrays as load

    return load(path)


def load_bundle_mesh(path: Path):
    """mesh.glb as one flattened trimesh.Trimesh whose `visual.uv` are the baked UVs (baker.gltf_asset)."""
    from .gltf_asset import load_bundle_mesh as load

    return load(path)


def is_bundle(path: Path) -> bool:
    """True when `path` is a folder holding bake.json and nothing vismap did not write."""
    path = Path(path)
    return (path / "bake.json").is_file() and not foreign_entries(path)


def foreign_entries(path: Path) -> list[str]:
    """The entries of folder `path` that are not a bundle's (BUNDLE_FILES, shaded/ with the
    names baker.shaded_store writes), as relative names; [] for a bundle or an empty folder."""
    from .shaded_store import SHADED_DIR, is_own_entry

    foreign = []
    for entry in sorted(Path(path).iterdir()):
        if entry.name in BUNDLE_FILES + OPTIONAL_FILES and entry.is_file():
            continue
        if entry.name == SHADED_DIR and entry.is_dir() and not entry.is_symlink():
            foreign += [f"{SHADED_DIR}/{e.name}" for e in sorted(entry.iterdir())
                        if not (is_own_entry(e.name) and e.is_file())]
            continue
        foreign.append(entry.name + ("/" if entry.is_dir() else ""))
    return foreign


def check_output_folder(path: Path, force: bool) -> None:
    """Refuse a target that is not a folder vismap may replace: anything but a bundle, an empty
    folder or (with `force`) bundle files without bake.json.  Tries the write (a folder created
    and removed beside it), puts back a bundle an interrupted replace left aside and removes
    dead temporary folders.  Called before any work, so nothing is wasted."""
    path = Path(path)
    try:
        folders.recover(path)
        if path.is_symlink() or (path.exists() and not path.is_dir()):
            raise UserError(f"{path}: output exists and is not a folder")
        if path.is_dir():
            foreign = foreign_entries(path)
            if foreign:
                shown = ", ".join(foreign[:5]) + (f" and {len(foreign) - 5} more" if len(foreign) > 5 else "")
                raise UserError(f"{path}: not a vismap bundle, it holds {shown}; vismap replaces "
                                "only its own bundles, even with --force (choose another -o)")
            if any(path.iterdir()) and not (path / "bake.json").is_file() and not force:
                raise UserError(f"{path}: an incomplete bundle (no bake.json); use --force to replace it")
    except OSError as exc:
        raise UserError(f"{path}: cannot read the output folder ({exc.strerror or exc})") from None
    folders.probe_writable(path)
    folders.remove_stale(path)


def write_bundle(out: str | os.PathLike, mesh, visibility: np.ndarray, bent: np.ndarray,
                 coverage: np.ndarray, meta: dict, force: bool = False, asset=None,
                 normal_convention: str = "opengl", report=None, gbuffer=None) -> Path:
    """Write a complete bundle atomically and return its path.

    mesh: trimesh.Trimesh with `visual.uv` (OpenGL v-up; unused, may be None, when `asset` is
    given); visibility (R, R), bent (R, R, 3),
    coverage (R, R) bool, all with row 0 at the top (v = 1).  meta: bake.json content; version
    and bundle_mesh_sha256 are filled in here.  asset: the baker.mesh.Mesh as baked, when the
    bundle's glTF should keep its source asset (baker.gltf_asset.write_glb); with it, the
    tangent-space bent normals (baker.tangent_space) are written too, in `normal_convention`
    ("opengl" or "directx"; None: object space only), and mesh.glb gets their TANGENT.  report(line): what the writer
    says (an occlusion texture replaced, a fallback).  gbuffer: the bake's G-buffer of `asset`,
    when it kept it, so the tangent frames need no second rasterise.
    """
    out = Path(out)
    check_output_folder(out, force)
    res = visibility.shape[0]
    if visibility.shape != (res, res) or bent.shape != (res, res, 3) or coverage.shape != (res, res):
        raise ValueError("visibility, bent and coverage must be (R, R), (R, R, 3), (R, R)")
    try:
        with folders.temp_folder(out) as tmp:
            _write_files(tmp, mesh, visibility, bent, coverage, meta, asset, normal_convention, report,
                         gbuffer)
            folders.swap_in(tmp, out)
    except OSError as exc:
        raise UserError(f"{out}: cannot write the bundle ({exc.strerror or exc})") from None
    return out


def _write_files(tmp: Path, mesh, visibility, bent, coverage, meta: dict, asset=None,
                 normal_convention: str = "opengl", report=None, gbuffer=None) -> None:
    """Write the bundle's files into the (temporary) folder `tmp`.

    The PNGs are written on a second thread while this one computes the tangent frames and
    writes the EXRs (OpenEXR compresses on its own threads): OIIO's PNG writer is
    single-threaded and releases the GIL.  The frames come first, so that the tangent PNG,
    the longest, is queued early; at 4096² this takes ~0.6× one file after another."""
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(1, thread_name_prefix="vismap-png") as pngs:
        ao = pngs.submit(write_png, tmp / "ao.png", visibility, bits=16, colour="linear")
        written = [ao, pngs.submit(write_png, tmp / "bent_normals.png", bent, bits=8,
                                   colour="linear", scale=0.5, offset=0.5)]
        tangents = None
        if asset is not None and asset.uvs is not None and normal_convention is not None:
            from .tangent_space import bundle_tangents, write_tangent_maps

            tangents, tangent_bent = bundle_tangents(asset, bent, normal_convention, gbuffer)
            written.append(write_tangent_maps(tmp, tangent_bent, normal_convention, pngs))
            del tangent_bent                  # the PNG's future holds it until written
            meta = dict(meta, normal_convention=normal_convention)
        write_exr(tmp / "visibility.exr", [visibility, visibility, visibility, coverage, bent],
                  VISIBILITY_CHANNELS, {   # interleaved a block of rows at a time (baker.images)
            "vismap:version": BUNDLE_VERSION,
            "vismap:parameters": json.dumps({k: meta.get(k) for k in (
                "resolution", "rays", "weighting", "adaptive", "seed", "uv_source")}),
            "vismap:conventions": "row 0 = top (v=1); B in object space, +Y up; V in [0,1]",
            "vismap:channels": CHANNEL_MEANINGS,
        })
        ao.result()
        _write_glb(tmp / "mesh.glb", mesh, tmp / "ao.png", asset, tangents, report)
        for done in written:
            done.result()                     # a failed write raises here
    meta = dict(meta, version=BUNDLE_VERSION, bundle_mesh_sha256=sha256_file(tmp / "mesh.glb"),
                bundle_mesh=mesh_record(load_bundle_arrays(tmp / "mesh.glb")))
    text = json.dumps(meta, indent=2, sort_keys=True, allow_nan=False)  # NaN is not JSON
    (tmp / "bake.json").write_text(text + "\n")
    os.chmod(tmp / "bake.json", 0o666 & ~current_umask())


def _write_glb(path: Path, mesh, ao_png: Path, asset=None, corner_tangents=None, report=None) -> None:
    """Write mesh.glb (baker.gltf_asset.write_glb): the mesh, or the source asset, with the AO."""
    from .gltf_asset import write_glb

    write_glb(path, mesh, ao_png, asset=asset, corner_tangents=corner_tangents, report=report)


def read_bundle(path: str | os.PathLike, check_mesh: bool = True) -> Bundle:
    """Read and validate a bundle: its version, its files, and that map and mesh belong together."""
    path = Path(path)
    if not path.is_dir():
        raise UserError(f"{path}: no such bundle folder")
    meta_path = path / "bake.json"
    if not meta_path.is_file():
        raise UserError(f"{path}: not a vismap bundle (no bake.json)")
    try:
        meta = json.loads(meta_path.read_text(), parse_constant=_no_constant)
    except (OSError, ValueError) as exc:
        raise UserError(f"{meta_path}: unreadable bake.json ({exc})") from None
    except RecursionError:
        raise UserError(f"{meta_path}: unreadable bake.json (nested too deeply)") from None
    if not isinstance(meta, dict):
        raise UserError(f"{meta_path}: not a bake record (expected a JSON object)")
    version = meta.get("version")
    if version not in READ_VERSIONS or isinstance(version, bool):
        raise UserError(f"{path}: bundle version {version!r}, this vismap reads versions "
                        f"{', '.join(map(str, READ_VERSIONS))}; bake it again")
    missing = [k for k in REQUIRED_KEYS if k not in meta]
    if missing:
        raise UserError(f"{meta_path}: missing keys {', '.join(missing)}")
    res = meta["resolution"]
    if not isinstance(res, int) or isinstance(res, bool) or res < 1:
        raise UserError(f"{meta_path}: resolution {res!r} is not a positive integer")
    for name in BUNDLE_FILES:
        if not (path / name).is_file():
            raise UserError(f"{path}: bundle is missing {name}")
    if check_mesh:
        digest = sha256_file(path / "mesh.glb")
        if digest != meta["bundle_mesh_sha256"]:
            raise UserError(mesh_mismatch(path, meta, digest))
    exr = path / "visibility.exr"
    pixels, attrs = read_image(exr)
    if attrs.get("vismap:version") != version:
        raise UserError(f"{exr}: wrong or missing vismap:version (bake.json says {version})")
    v_names, b_names, c_name = _LAYOUTS[version]
    names = attrs["channelnames"]
    try:
        v_index = [names.index(c) for c in v_names]
        b_index = [names.index(c) for c in b_names]
        c_index = names.index(c_name)
    except ValueError:
        expected = ", ".join(v_names + b_names + (c_name,))
        raise UserError(f"{exr}: channels {', '.join(names)}, expected {expected}") from None
    if pixels.shape[:2] != (res, res):
        raise UserError(f"{exr}: size {pixels.shape[1]}×{pixels.shape[0]}, bake.json says {res}")
    v = pixels[:, :, v_index[0]]
    if any(not np.array_equal(pixels[:, :, i], v, equal_nan=True) for i in v_index[1:]):
        raise UserError(f"{exr}: channels {', '.join(v_names)} differ, they all hold V "
                        "(an edited map; bake it again)")
    bundle = Bundle(path=path, meta=meta, visibility=v, bent=pixels[:, :, b_index],
                    coverage=pixels[:, :, c_index] > 0.5)
    _check_maps(exr, pixels[:, :, v_index[:1] + b_index + [c_index]], bundle)
    return bundle


def mesh_record(mesh) -> dict:
    """What bake.json keeps of mesh.glb as read back (load_bundle_mesh): triangle and vertex
    counts, position bounds and, of the baked UVs, their total area and bounds (None without
    UVs).  Order-free, so a merge or reorder of vertices keeps the UV part; `mesh_mismatch`
    compares it with a changed mesh.glb.  mesh: a trimesh or baker.gltf_bundle.BundleArrays."""
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    faces = np.asarray(mesh.faces, dtype=np.int64).reshape(-1, 3)
    uv = getattr(mesh, "uv", None) if not hasattr(mesh, "visual") else getattr(mesh.visual, "uv", None)
    record = {"triangles": int(len(faces)), "vertices": int(len(vertices)),
              "bounds": _bounds(vertices), "uv": None}
    if uv is not None and len(uv) == len(vertices) and len(vertices):
        uv = np.asarray(uv, dtype=np.float64)[:, :2]
        corner = uv[faces]
        edge1, edge2 = corner[:, 1] - corner[:, 0], corner[:, 2] - corner[:, 0]
        area = 0.5 * np.abs(edge1[:, 0] * edge2[:, 1] - edge1[:, 1] * edge2[:, 0]).sum()
        record["uv"] = {"area": float(area), "bounds": _bounds(uv)}
    return record


def _bounds(points: np.ndarray) -> list:
    """[[min...], [max...]] of an (N, D) array as plain floats ([] when empty)."""
    if not len(points):
        return []
    return [points.min(axis=0).tolist(), points.max(axis=0).tolist()]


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
        found = mesh_record(load_bundle_mesh(glb))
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


def _no_constant(name: str):
    """json.loads hook: NaN and Infinity are not JSON (vismap writes with allow_nan=False)."""
    raise ValueError(f"{name} is not a JSON number")


def _check_maps(where: Path, channels: np.ndarray, bundle: Bundle) -> None:
    """UserError unless the maps are finite, V in [0, 1] and B unit length where covered."""
    if not np.isfinite(channels).all():
        raise UserError(f"{where}: holds NaN or infinite values (a corrupt map; bake it again)")
    if not bundle.coverage.any():
        raise UserError(f"{where}: no texel is covered (a corrupt map; bake it again)")
    v = bundle.visibility
    if v.min() < -1e-6 or v.max() > 1 + 1e-6:
        raise UserError(f"{where}: visibility outside [0, 1] (a corrupt map; bake it again)")
    length = np.linalg.norm(bundle.bent[bundle.coverage], axis=-1)
    if np.abs(length - 1).max() > 1e-3:
        raise UserError(f"{where}: bent normals are not unit vectors (zero or scaled: "
                        "a corrupt map; bake it again)")
