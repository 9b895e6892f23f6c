"""The bundle's mesh.glb: written from the baked mesh (and, for a glTF source, the source asset),
read back as the flattened mesh the maps belong to and the look the viewer shows.

(Issue 10 is turning this into "the source asset plus the occlusion texture".)
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .errors import UserError
from .look import Look, plain_look


def write_glb(path: Path, mesh, ao_png: Path, asset=None) -> None:
    """Export the mesh with its UVs, normals and the AO map as the glTF occlusionTexture.

    mesh: trimesh.Trimesh with the baked UVs; asset: the baker.mesh.Mesh as baked (unused yet).
    The occlusion image is ao.png's 16-bit grey V as it is (glTF reads occlusion from R, which a
    grey PNG gives, and as linear whatever the PNG says; Pillow re-encodes it without colour
    chunks)."""
    import trimesh
    from PIL import Image

    with Image.open(ao_png) as ao_image:
        ao_image.load()
    if ao_image.mode != "I;16":
        raise ValueError(f"{ao_png}: expected a 16-bit grey PNG, got mode {ao_image.mode}")
    material = trimesh.visual.material.PBRMaterial(
        baseColorFactor=[255, 255, 255, 255], metallicFactor=0.0, roughnessFactor=1.0,
        occlusionTexture=ao_image)
    baked = trimesh.Trimesh(vertices=mesh.vertices, faces=mesh.faces,
                            vertex_normals=mesh.vertex_normals, process=False,
                            visual=trimesh.visual.TextureVisuals(uv=mesh.visual.uv, material=material))
    data = baked.export(file_type="glb", include_normals=True)
    path.write_bytes(data)


def load_bundle_mesh(path: Path):
    """Load mesh.glb as one trimesh.Trimesh with UVs (no processing: vertices stay as written)."""
    import trimesh

    try:
        scene = trimesh.load(str(path), force="scene", process=False)
        meshes = [g for g in scene.dump()] if hasattr(scene, "dump") else [scene]
    except Exception as exc:  # trimesh raises many types for a corrupt file
        raise UserError(f"{path}: unreadable mesh ({exc.__class__.__name__}: {exc})") from None
    if len(meshes) != 1:
        raise UserError(f"{path}: expected one mesh in the bundle, found {len(meshes)}")
    if not np.isfinite(np.asarray(meshes[0].vertices, dtype=np.float32)).all():
        raise UserError(f"{path}: vertices are NaN or infinite (a corrupt mesh; bake it again)")
    return meshes[0]


def read_look(path: Path, mesh) -> Look:
    """The asset's materials for the faces and vertices of `mesh` (load_bundle_mesh(path))."""
    return plain_look(len(mesh.vertices), len(mesh.faces))
