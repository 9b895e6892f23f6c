"""Writing a bundle whole: the maps, mesh.glb and bake.json built in a temporary folder beside
the target, which then replaces the previous bundle in one exchange (common.folders), so an
interrupted bake leaves the old bundle intact (docs/bundle-format.md)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from ..common import folders
from ..common.errors import UserError
from ..common.folders import sha256_file
from ..common.images import current_umask, write_exr, write_png
from ..gltf.materials import has_normal_texture
from .spec import (BUNDLE_VERSION, CHANNEL_MEANINGS, NORMAL_PNG, PLAIN_VERSION, PROJECTION_CHANNEL,
                   PROJECTION_MEANING, TRANSFER_CHANNELS, TRANSFER_FILE, TRANSFER_MEANINGS,
                   VISIBILITY_CHANNELS, foreign_entries, load_bundle_arrays, mesh_record)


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
                 normal_convention: str = "opengl", report=None, gbuffer=None, projection=None,
                 normal=None, transfer: np.ndarray | None = None) -> Path:
    """Write a complete bundle atomically and return its path.

    transfer: the (R, R, 25) shadowed SH transfer, written as transfer.exr (half floats) in a
    version-3 bundle; without it the bundle is version 2 (baker.bundle.spec.PLAIN_VERSION).

    mesh: trimesh.Trimesh with `visual.uv` (OpenGL v-up; unused, may be None, when `asset` is
    given); visibility (R, R), bent (R, R, 3),
    coverage (R, R) bool, all with row 0 at the top (v = 1).  meta: bake.json content; version
    and bundle_mesh_sha256 are filled in here.  asset: the baker.meshes.mesh.Mesh as baked, when the
    bundle's glTF should keep its source asset (baker.gltf.writer.write_glb); with it, the
    tangent-space bent normals (baker.texels.tangent_space) are written too, in `normal_convention`
    ("opengl" or "directx"; None: object space only), and mesh.glb gets their TANGENT.  report(line): what the writer
    says (an occlusion texture replaced, a fallback).  gbuffer: the bake's G-buffer of `asset`,
    when it kept it, so the tangent frames need no second rasterise.  A --from bake
    (baker.pipeline.projection): projection (R, R) float32 1/0, visibility.exr's `projection` channel;
    normal (R, R, 3) HIGH's object-space normal, written in LOW's tangent space as normal.png
    (with the tangent maps) and wired as mesh.glb's normalTexture.
    """
    out = Path(out)
    check_output_folder(out, force)
    res = visibility.shape[0]
    if visibility.shape != (res, res) or bent.shape != (res, res, 3) or coverage.shape != (res, res):
        raise ValueError("visibility, bent and coverage must be (R, R), (R, R, 3), (R, R)")
    if transfer is not None and transfer.shape != (res, res, len(TRANSFER_CHANNELS)):
        raise ValueError("transfer must be (R, R, 25)")
    try:
        with folders.temp_folder(out) as tmp:
            _write_files(tmp, mesh, visibility, bent, coverage, meta, asset, normal_convention, report,
                         gbuffer, projection, normal, transfer)
            folders.swap_in(tmp, out)
    except OSError as exc:
        raise UserError(f"{out}: cannot write the bundle ({exc.strerror or exc})") from None
    return out


def _write_files(tmp: Path, mesh, visibility, bent, coverage, meta: dict, asset=None,
                 normal_convention: str = "opengl", report=None, gbuffer=None, projection=None,
                 normal=None, transfer=None) -> None:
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
        tangents = normal_job = None          # normal.png: written with the tangent-space maps only
        if asset is not None and asset.uvs is not None and normal_convention is not None:
            from ..texels.tangent_space import bundle_tangents, write_tangent_maps

            tangents, tangent_bent = bundle_tangents(asset, bent, normal_convention, gbuffer)
            written.append(write_tangent_maps(tmp, tangent_bent, normal_convention, pngs))
            del tangent_bent                  # the PNG's future holds it until written
            meta = dict(meta, normal_convention=normal_convention)
            if normal is not None:            # HIGH's normal in LOW's tangent space, 16-bit RGB
                from ..texels.tangent_space import tangent_space_bent

                normal_job = pngs.submit(write_png, tmp / NORMAL_PNG, tangent_space_bent(
                    asset, tangents, normal, normal_convention, gbuffer), bits=16,
                    colour="linear", scale=0.5, offset=0.5)
                written.append(normal_job)
        elif asset is not None and asset.uvs is not None and has_normal_texture(asset):
            from ..texels.tangent_space import asset_corner_tangents

            tangents = asset_corner_tangents(asset)    # the asset's normal maps need TANGENT
        channels, names, meanings = [visibility, visibility, visibility, coverage, bent], \
            VISIBILITY_CHANNELS, CHANNEL_MEANINGS
        if projection is not None:
            channels, names = channels + [projection], names + (PROJECTION_CHANNEL,)
            meanings = f"{meanings}; {PROJECTION_MEANING}"
        version = PLAIN_VERSION if transfer is None else BUNDLE_VERSION
        if transfer is not None:
            write_exr(tmp / TRANSFER_FILE, transfer, TRANSFER_CHANNELS, {
                "vismap:version": version, "vismap:channels": TRANSFER_MEANINGS}, half=True)
        write_exr(tmp / "visibility.exr", channels,
                  names, {   # interleaved a block of rows at a time (baker.common.images)
            "vismap:version": version,
            "vismap:parameters": json.dumps({k: meta.get(k) for k in (
                "resolution", "rays", "weighting", "adaptive", "seed", "uv_source")}),
            "vismap:conventions": "row 0 = top (v=1); B in object space, +Y up; V in [0,1]",
            "vismap:channels": meanings,
        })
        ao.result()
        normal_png = None
        if normal_job is not None:
            normal_job.result()               # normal.png, before mesh.glb embeds it
            normal_png = tmp / NORMAL_PNG
        _write_glb(tmp / "mesh.glb", mesh, tmp / "ao.png", asset, tangents, report, normal_png)
        for done in written:
            done.result()                     # a failed write raises here
    meta = dict(meta, version=version, bundle_mesh_sha256=sha256_file(tmp / "mesh.glb"),
                bundle_mesh=mesh_record(load_bundle_arrays(tmp / "mesh.glb")))
    text = json.dumps(meta, indent=2, sort_keys=True, allow_nan=False)  # NaN is not JSON
    (tmp / "bake.json").write_text(text + "\n")
    os.chmod(tmp / "bake.json", 0o666 & ~current_umask())


def _write_glb(path: Path, mesh, ao_png: Path, asset=None, corner_tangents=None, report=None,
               normal_png: Path | None = None) -> None:
    """Write mesh.glb (baker.gltf.writer.write_glb): the mesh, or the source asset, with the AO
    (and the normal map of a --from bake)."""
    from ..gltf.writer import write_glb

    write_glb(path, mesh, ao_png, asset=asset, corner_tangents=corner_tangents, report=report,
              normal_png=normal_png)
