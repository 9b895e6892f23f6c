"""Parametric test surfaces shared by the tangent tests: a grid of cells on s, t in [0, 1]."""

from __future__ import annotations

import numpy as np


def grid_chart(nu, nv, surface, normal, uv, offset=0):
    """(P, N, UV, F) of a (nu × nv)-cell grid: surface(s, t), normal(s, t), uv(s, t) on s, t in
    [0, 1], two triangles per cell wound counter-clockwise seen from `normal`; face indices
    start at `offset`."""
    s, t = np.meshgrid(np.linspace(0, 1, nu + 1), np.linspace(0, 1, nv + 1), indexing="ij")
    P, N, UV = surface(s, t).reshape(-1, 3), normal(s, t).reshape(-1, 3), uv(s, t).reshape(-1, 2)
    a = (np.arange(nu)[:, None] * (nv + 1) + np.arange(nv)[None]).reshape(-1)
    b = a + nv + 1
    F = np.concatenate([np.stack([a, b, b + 1], 1), np.stack([a, b + 1, a + 1], 1)])
    fn = np.cross(P[F[:, 1]] - P[F[:, 0]], P[F[:, 2]] - P[F[:, 0]])
    flip = (fn * N[F].sum(axis=1)).sum(axis=1) < 0
    F[flip] = F[flip][:, ::-1]
    return P, N, UV, F + offset


def shell_glb(path, inward: bool, double_sided: bool):
    """An icosphere of radius 1 with smooth normals (inverted with its faces when inward) and
    one material, as a GLB."""
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=2)
    if inward:
        sphere.invert()
    material = trimesh.visual.material.PBRMaterial(name="shell", baseColorFactor=[200, 40, 40, 255],
                                                   doubleSided=double_sided)
    sphere.visual = trimesh.visual.TextureVisuals(material=material)
    path.write_bytes(sphere.export(file_type="glb"))
    return path


def normal_mapped_plane_gltf(path, rgb, scale=None, transform=None, sampler=None):
    """A 2 × 2 plane y = 0 facing +Y (x, z in [−1, 1]) as a .gltf with data: URIs: TEXCOORD_0
    u = (x + 1)/2 along +X and v up toward −Z (glTF t = (z + 1)/2), so its MikkTSpace frame is
    T = +X, B = −Z, N = +Y; its material's normalTexture is the image `rgb` ((H, W, 3) uint8,
    row 0 = glTF t = 0), with `scale`, KHR_texture_transform `transform` and glTF `sampler`;
    rgb None: the same plane and material without a normalTexture."""
    import base64
    import io
    import json

    from PIL import Image

    position = np.array([[-1, 0, -1], [1, 0, -1], [1, 0, 1], [-1, 0, 1]], np.float32)
    normal = np.tile(np.array([0, 1, 0], np.float32), (4, 1))
    texcoord = ((position[:, [0, 2]] + 1) / 2).astype(np.float32)
    indices = np.array([0, 3, 2, 0, 2, 1], np.uint16)
    blob = b"".join(a.tobytes() for a in (position, normal, texcoord, indices))
    png = io.BytesIO()
    if rgb is not None:
        Image.fromarray(np.asarray(rgb, np.uint8), "RGB").save(png, format="PNG")
    info = {"index": 0}
    if scale is not None:
        info["scale"] = scale
    if transform is not None:
        info["extensions"] = {"KHR_texture_transform": transform}
    doc = {
        "asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0, "name": "plane"}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "NORMAL": 1, "TEXCOORD_0": 2},
                                    "indices": 3, "material": 0}]}],
        "materials": [{"name": "mapped", "normalTexture": info}],
        "textures": [{"source": 0, **({"sampler": 0} if sampler else {})}],
        "images": [{"uri": "data:image/png;base64," + base64.b64encode(png.getvalue()).decode()}],
        "buffers": [{"byteLength": len(blob),
                     "uri": "data:application/octet-stream;base64," + base64.b64encode(blob).decode()}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 48},
                        {"buffer": 0, "byteOffset": 48, "byteLength": 48},
                        {"buffer": 0, "byteOffset": 96, "byteLength": 32},
                        {"buffer": 0, "byteOffset": 128, "byteLength": 12}],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3",
             "min": [-1, 0, -1], "max": [1, 0, 1]},
            {"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC3"},
            {"bufferView": 2, "componentType": 5126, "count": 4, "type": "VEC2"},
            {"bufferView": 3, "componentType": 5123, "count": 6, "type": "SCALAR"}],
    }
    if sampler:
        doc["samplers"] = [sampler]
    if rgb is None:
        for key in ("textures", "images"):
            del doc[key]
        del doc["materials"][0]["normalTexture"]
    if transform is not None:
        doc["extensionsUsed"] = ["KHR_texture_transform"]
    path.write_text(json.dumps(doc))
    return path


def write_obj(path, P, UV, F, N=None):
    """An OBJ of positions, UVs, faces (0-based) and, when given, vertex normals."""
    lines = [f"v {p[0]:.9f} {p[1]:.9f} {p[2]:.9f}" for p in P]
    lines += [f"vt {t[0]:.9f} {t[1]:.9f}" for t in UV]
    if N is not None:
        lines += [f"vn {n[0]:.9f} {n[1]:.9f} {n[2]:.9f}" for n in N]
    corner = "{0}/{0}/{0}" if N is not None else "{0}/{0}"
    lines += ["f " + " ".join(corner.format(i) for i in f) for f in np.asarray(F) + 1]
    path.write_text("\n".join(lines) + "\n")
    return path


def bump_height(x, z):
    """The HIGH plane's bump of bump_pair: 0.25 high at (0.5, 0.5)."""
    return 0.25 * np.exp(-((x - 0.5) ** 2 + (z - 0.5) ** 2) / 0.03)


def _up(s, t):
    return np.broadcast_to([0.0, 1.0, 0.0], s.shape + (3,))


def flat_plane(path, height: float, cells: int = 4):
    """The unit square at y = height, normal +Y, uv = (x, 1 − z), as an OBJ."""
    P, N, UV, F = grid_chart(cells, cells, lambda s, t: np.stack([s, np.full_like(s, height), t], -1),
                             _up, lambda s, t: np.stack([s, 1 - t], -1))
    return write_obj(path, P, UV, F, N)


def bump_plane(path, cells: int = 36):
    """A plane over [−0.1, 1.1]² at y = bump_height(x, z), smooth normals left to the loader."""
    def surface(s, t):
        x, z = -0.1 + 1.2 * s, -0.1 + 1.2 * t
        return np.stack([x, bump_height(x, z), z], -1)

    P, _, UV, F = grid_chart(cells, cells, surface, _up, lambda s, t: np.stack([s, t], -1))
    return write_obj(path, P, UV, F)
