"""A small multi-object glTF scene for the tests of keeping the source asset (baker.gltf.writer).

Written with pygltflib (not with vismap's own writer, so the tests compare two writers):

    Scene "Scene"
      Root        translation (0.25, 0, -0.5); a camera child "Camera"
        Ground    mesh "Ground": a 4 × 4-quad plane, 4 × 4 units at y = 0, material "Floor"
                  (base-colour texture 2 × 2 sRGB, factor FLOOR_FACTOR), TEXCOORD_0 (the
                  texture's UVs), TEXCOORD_1 (a second layout, rotated and scaled into
                  [0.1, 0.9]², shifted by `uv1_shift` whole tiles), COLOR_0 (normalized bytes)
        Objects   rotation 90° about +Y
          BoxA    mesh "Box" (unit cube, flat normals, no UVs, material "Paint", doubleSided),
                  translation (-1, 0.5, 0), scale (0.5, 1, 0.8): non-uniform
          BoxB    the same mesh "Box" again (instanced twice): the occluder beside BoxA,
                  translation (0.6, 0.75, 0), rotation 30° about +Y, scale (-1, 1.5, 1): a mirror

BoxB stands 0.85 units from BoxA's +x face (in Objects' space), so that face is darker than
BoxA's -x face, which looks at open ground.
"""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np

FLOOR_FACTOR = [1.0, 0.5, 0.25, 1.0]
PAINT_FACTOR = [0.8, 0.1, 0.1, 1.0]
TEXTURE_SRGB = np.array([[[255, 0, 0, 255], [0, 255, 0, 255]],
                         [[0, 0, 255, 255], [128, 128, 128, 255]]], np.uint8)   # row 0 = top
GRID = 4
BOX_A = {"translation": [-1.0, 0.5, 0.0], "scale": [0.5, 1.0, 0.8]}
BOX_B = {"translation": [0.6, 0.75, 0.0], "scale": [-1.0, 1.5, 1.0],
         "rotation": [0.0, math.sin(math.radians(15)), 0.0, math.cos(math.radians(15))]}
OBJECTS_ROTATION = [0.0, math.sin(math.radians(45)), 0.0, math.cos(math.radians(45))]
ROOT_TRANSLATION = [0.25, 0.0, -0.5]


def ground_arrays(uv1_shift=(0, 0)):
    """(positions, TEXCOORD_0, TEXCOORD_1, COLOR_0 bytes, triangle indices) of the ground, glTF
    conventions (v down)."""
    s = np.linspace(0.0, 1.0, GRID + 1)
    u, v = np.meshgrid(s, s)
    u, v = u.reshape(-1), v.reshape(-1)
    positions = np.column_stack([4 * u - 2, np.zeros_like(u), 4 * v - 2]).astype(np.float32)
    uv0 = np.column_stack([u, v]).astype(np.float32)
    uv1 = (np.column_stack([0.1 + 0.8 * v, 0.1 + 0.8 * (1 - u)]) + uv1_shift).astype(np.float32)
    colour = np.column_stack([np.round(255 * u), np.round(255 * v), np.full_like(u, 64),
                              np.full_like(u, 255)]).astype(np.uint8)
    i = np.arange(GRID)
    a = (i[:, None] * (GRID + 1) + i[None, :]).reshape(-1)     # lower-left corner of each quad
    b, c, d = a + 1, a + GRID + 1, a + GRID + 2
    # counter-clockwise seen from +y: x grows with u, z with v
    faces = np.concatenate([np.stack([a, c, b], 1), np.stack([b, c, d], 1)]).astype(np.uint16)
    return positions, uv0, uv1, colour, faces


def box_arrays():
    """(positions, normals, triangle indices) of a unit cube with flat faces, 24 vertices."""
    positions, normals, faces = [], [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            n = np.zeros(3)
            n[axis] = sign
            t = np.roll(n, 1) if sign > 0 else -np.roll(n, 1)
            b = np.cross(n, t)
            base = len(positions)
            for du, dv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                positions.append(0.5 * (n + du * t + dv * b))
                normals.append(n)
            faces += [[base, base + 1, base + 2], [base, base + 2, base + 3]]
    return (np.array(positions, np.float32), np.array(normals, np.float32),
            np.array(faces, np.uint16))


def texture_png() -> bytes:
    from PIL import Image

    out = io.BytesIO()
    Image.fromarray(TEXTURE_SRGB, "RGBA").save(out, format="PNG")
    return out.getvalue()


def scene_glb(objects=("ground", "boxes"), uv1_shift=(0, 0), ground_tangents=False) -> bytes:
    """The scene above as GLB bytes (only the objects named: "ground", "boxes"); with
    `ground_tangents` the ground has its own TANGENT, (1, 0, 0, 1) at every vertex."""
    import pygltflib as g

    blob = bytearray()
    views, accessors = [], []

    def add(array: np.ndarray, ctype: int, kind: str, target: int | None, normalized=False, bounds=False):
        blob.extend(b"\0" * (-len(blob) % 4))
        views.append(g.BufferView(buffer=0, byteOffset=len(blob), byteLength=array.nbytes, target=target))
        blob.extend(np.ascontiguousarray(array).tobytes())
        a = g.Accessor(bufferView=len(views) - 1, componentType=ctype, count=len(array), type=kind,
                       normalized=normalized)
        if bounds:
            a.min, a.max = array.min(axis=0).tolist(), array.max(axis=0).tolist()
        accessors.append(a)
        return len(accessors) - 1

    meshes, nodes = [], []
    nodes.append(g.Node(name="Root", translation=ROOT_TRANSLATION, children=[], extras={"role": "root"}))
    if "ground" in objects:
        p, uv0, uv1, colour, faces = ground_arrays(uv1_shift)
        prim = g.Primitive(attributes=g.Attributes(
            POSITION=add(p, g.FLOAT, "VEC3", g.ARRAY_BUFFER, bounds=True),
            TEXCOORD_0=add(uv0, g.FLOAT, "VEC2", g.ARRAY_BUFFER),
            TEXCOORD_1=add(uv1, g.FLOAT, "VEC2", g.ARRAY_BUFFER),
            COLOR_0=add(colour, g.UNSIGNED_BYTE, "VEC4", g.ARRAY_BUFFER, normalized=True)),
            indices=add(faces.reshape(-1), g.UNSIGNED_SHORT, "SCALAR", g.ELEMENT_ARRAY_BUFFER),
            material=0, mode=g.TRIANGLES)
        if ground_tangents:
            prim.attributes.NORMAL = add(np.tile(np.float32([0, 1, 0]), (len(p), 1)), g.FLOAT, "VEC3",
                                         g.ARRAY_BUFFER)
            prim.attributes.TANGENT = add(np.tile(np.float32([1, 0, 0, 1]), (len(p), 1)), g.FLOAT,
                                          "VEC4", g.ARRAY_BUFFER)
        meshes.append(g.Mesh(name="Ground", primitives=[prim]))
        nodes.append(g.Node(name="Ground", mesh=len(meshes) - 1))
        nodes[0].children.append(len(nodes) - 1)
    if "boxes" in objects:
        p, n, faces = box_arrays()
        prim = g.Primitive(attributes=g.Attributes(
            POSITION=add(p, g.FLOAT, "VEC3", g.ARRAY_BUFFER, bounds=True),
            NORMAL=add(n, g.FLOAT, "VEC3", g.ARRAY_BUFFER)),
            indices=add(faces.reshape(-1), g.UNSIGNED_SHORT, "SCALAR", g.ELEMENT_ARRAY_BUFFER),
            material=1, mode=g.TRIANGLES)
        meshes.append(g.Mesh(name="Box", primitives=[prim]))
        nodes.append(g.Node(name="Objects", rotation=OBJECTS_ROTATION, children=[]))
        objects_node = len(nodes) - 1
        nodes[0].children.append(objects_node)
        for name, trs in (("BoxA", BOX_A), ("BoxB", BOX_B)):
            nodes.append(g.Node(name=name, mesh=len(meshes) - 1, **trs))
            nodes[objects_node].children.append(len(nodes) - 1)
    nodes.append(g.Node(name="Camera", camera=0, translation=[0.0, 2.0, 6.0]))
    nodes[0].children.append(len(nodes) - 1)
    png = texture_png()
    blob.extend(b"\0" * (-len(blob) % 4))
    views.append(g.BufferView(buffer=0, byteOffset=len(blob), byteLength=len(png)))
    blob.extend(png)
    doc = g.GLTF2(
        asset=g.Asset(version="2.0", generator="scenes.gltf_scene", copyright="vismap tests"),
        scene=0, scenes=[g.Scene(name="Scene", nodes=[0])], nodes=nodes, meshes=meshes,
        cameras=[g.Camera(type="perspective", perspective=g.Perspective(yfov=0.8, znear=0.1))],
        materials=[
            g.Material(name="Floor", pbrMetallicRoughness=g.PbrMetallicRoughness(
                baseColorFactor=FLOOR_FACTOR, baseColorTexture=g.TextureInfo(index=0),
                metallicFactor=0.0, roughnessFactor=0.8)),
            g.Material(name="Paint", doubleSided=True, extras={"paint": "red"},
                       pbrMetallicRoughness=g.PbrMetallicRoughness(
                           baseColorFactor=PAINT_FACTOR, metallicFactor=0.0, roughnessFactor=0.5))],
        textures=[g.Texture(name="Checker", sampler=0, source=0)],
        samplers=[g.Sampler(magFilter=g.NEAREST, minFilter=g.NEAREST, wrapS=g.CLAMP_TO_EDGE,
                            wrapT=g.CLAMP_TO_EDGE)],
        images=[g.Image(name="checker", bufferView=len(views) - 1, mimeType="image/png")],
        accessors=accessors, bufferViews=views, buffers=[g.Buffer(byteLength=len(blob))],
        extras={"made_by": "scenes.gltf_scene"})
    doc.set_binary_blob(bytes(blob))
    return b"".join(doc.save_to_bytes())


def write_scene(path: str | Path, **options) -> Path:
    """Write `scene_glb(**options)` to `path`."""
    path = Path(path)
    path.write_bytes(scene_glb(**options))
    return path


# ----------------------------------------------------------------------------------------
# small single-purpose assets: a card with a texture transform, a vertex-coloured box without
# material, a grid whose vertices are shuffled, a cube of shared corners (tests of
# baker.gltf.readback.read_look and of the writer's vertex order)

#: the card's texture, 4 × 4 texels, row 0 = top: texel (r, c) has R = 40 + 60·c, G = 40 + 60·r,
#: B 220 or 20 by parity (sRGB), so that place and orientation show
CARD_TEXTURE_SRGB = np.stack(np.broadcast_arrays(
    40 + 60 * np.arange(4)[None, :], 40 + 60 * np.arange(4)[:, None],
    np.where((np.arange(4)[:, None] + np.arange(4)[None, :]) % 2 == 0, 220, 20),
    np.full((4, 4), 255)), axis=-1).astype(np.uint8)
#: the box's face colours (linear RGBA; COLOR_0 of each face's four vertices), faces in
#: box_arrays' order: -x, +x, -y, +y, -z, +z
BOX_FACE_COLOURS = np.array([[0.9, 0.1, 0.1, 1.0], [0.1, 0.8, 0.2, 1.0], [0.1, 0.2, 0.9, 0.5],
                             [0.9, 0.8, 0.1, 1.0], [0.1, 0.8, 0.8, 1.0], [0.8, 0.2, 0.8, 1.0]],
                            np.float32)


class _Document:
    """A glTF being built with pygltflib: one buffer of views and accessors."""

    def __init__(self):
        import pygltflib as g

        self.g = g
        self.blob = bytearray()
        self.views, self.accessors = [], []

    def add(self, array: np.ndarray, ctype: int, kind: str, target: int | None, normalized=False,
            bounds=False) -> int:
        g = self.g
        self.blob.extend(b"\0" * (-len(self.blob) % 4))
        self.views.append(g.BufferView(buffer=0, byteOffset=len(self.blob), byteLength=array.nbytes,
                                       target=target))
        self.blob.extend(np.ascontiguousarray(array).tobytes())
        a = g.Accessor(bufferView=len(self.views) - 1, componentType=ctype, count=len(array),
                       type=kind, normalized=normalized)
        if bounds:
            a.min, a.max = array.min(axis=0).tolist(), array.max(axis=0).tolist()
        self.accessors.append(a)
        return len(self.accessors) - 1

    def image_view(self, png: bytes) -> int:
        self.blob.extend(b"\0" * (-len(self.blob) % 4))
        self.views.append(self.g.BufferView(buffer=0, byteOffset=len(self.blob), byteLength=len(png)))
        self.blob.extend(png)
        return len(self.views) - 1

    def glb(self, **parts) -> bytes:
        g = self.g
        doc = g.GLTF2(asset=g.Asset(version="2.0", generator="scenes.gltf_scene"), scene=0,
                      accessors=self.accessors, bufferViews=self.views,
                      buffers=[g.Buffer(byteLength=len(self.blob))], **parts)
        doc.set_binary_blob(bytes(self.blob))
        return b"".join(doc.save_to_bytes())


def card_arrays(grid: int = 3):
    """(positions, TEXCOORD_0, TEXCOORD_1, triangle indices) of the card: the square [−1, 1]² at
    z = 0 facing +Z in `grid` × `grid` quads.  TEXCOORD_0 shows the image upright from the front
    (u = (x + 1)/2, v = (1 − y)/2, glTF's v down); TEXCOORD_1 is another layout,
    (0.25 + 0.5·v0, 0.75 − 0.5·u0)."""
    s = np.linspace(-1.0, 1.0, grid + 1)
    x, y = np.meshgrid(s, s)
    x, y = x.reshape(-1), y.reshape(-1)
    positions = np.column_stack([x, y, np.zeros_like(x)]).astype(np.float32)
    uv0 = np.column_stack([(x + 1) / 2, (1 - y) / 2])
    uv1 = np.column_stack([0.25 + 0.5 * uv0[:, 1], 0.75 - 0.5 * uv0[:, 0]])
    i = np.arange(grid)
    a = (i[:, None] * (grid + 1) + i[None, :]).reshape(-1)
    b, c, d = a + 1, a + grid + 1, a + grid + 2
    faces = np.concatenate([np.stack([a, b, d], 1), np.stack([a, d, c], 1)]).astype(np.uint16)
    return positions, uv0.astype(np.float32), uv1.astype(np.float32), faces


def card_glb(transform: dict | None = None, texcoord: int = 0, required=(), unlit: bool = False,
             grid: int = 3) -> bytes:
    """The card (card_arrays) with NORMAL +Z, TEXCOORD_0 and TEXCOORD_1 and one material "Card"
    whose base-colour texture is CARD_TEXTURE_SRGB (sampler NEAREST, REPEAT) on set `texcoord`,
    with `transform` as its KHR_texture_transform (offset, rotation, scale, texCoord) when given.
    required: extensionsRequired (each also in extensionsUsed); unlit: the material carries
    KHR_materials_unlit (used)."""
    from PIL import Image

    g = _Document()
    p, uv0, uv1, faces = card_arrays(grid)
    prim = g.g.Primitive(attributes=g.g.Attributes(
        POSITION=g.add(p, g.g.FLOAT, "VEC3", g.g.ARRAY_BUFFER, bounds=True),
        NORMAL=g.add(np.tile(np.float32([0, 0, 1]), (len(p), 1)), g.g.FLOAT, "VEC3", g.g.ARRAY_BUFFER),
        TEXCOORD_0=g.add(uv0, g.g.FLOAT, "VEC2", g.g.ARRAY_BUFFER),
        TEXCOORD_1=g.add(uv1, g.g.FLOAT, "VEC2", g.g.ARRAY_BUFFER)),
        indices=g.add(faces.reshape(-1), g.g.UNSIGNED_SHORT, "SCALAR", g.g.ELEMENT_ARRAY_BUFFER),
        material=0, mode=g.g.TRIANGLES)
    out = io.BytesIO()
    Image.fromarray(CARD_TEXTURE_SRGB, "RGBA").save(out, format="PNG")
    used = list(required)
    info = g.g.TextureInfo(index=0, texCoord=texcoord)
    if transform is not None:
        info.extensions = {"KHR_texture_transform": dict(transform)}
        used.append("KHR_texture_transform")
    material = g.g.Material(name="Card", pbrMetallicRoughness=g.g.PbrMetallicRoughness(
        baseColorTexture=info, metallicFactor=0.0, roughnessFactor=1.0))
    if unlit:
        material.extensions = {"KHR_materials_unlit": {}}
        used.append("KHR_materials_unlit")
    parts = {}
    if used:
        parts["extensionsUsed"] = sorted(set(used))
    if required:
        parts["extensionsRequired"] = list(required)
    return g.glb(scenes=[g.g.Scene(nodes=[0])], nodes=[g.g.Node(name="Card", mesh=0)],
                 meshes=[g.g.Mesh(name="Card", primitives=[prim])], materials=[material],
                 textures=[g.g.Texture(sampler=0, source=0)],
                 samplers=[g.g.Sampler(magFilter=g.g.NEAREST, minFilter=g.g.NEAREST,
                                       wrapS=g.g.REPEAT, wrapT=g.g.REPEAT)],
                 images=[g.g.Image(bufferView=g.image_view(out.getvalue()), mimeType="image/png")],
                 **parts)


def vertex_colour_box_glb(width: int = 4, material: bool = False, plain_box: bool = False) -> bytes:
    """The glTF sample BoxVertexColors' case: the unit cube of box_arrays (24 vertices, flat
    normals, no UVs) with COLOR_0 (float, RGBA or RGB by `width`) of BOX_FACE_COLOURS per face
    and no material (`material`: an empty one, {}).  plain_box: a second cube beside it, 1.5
    units along +x, without material or COLOR_0."""
    g = _Document()
    p, n, faces = box_arrays()
    colour = np.repeat(BOX_FACE_COLOURS[:, :width], 4, axis=0)
    prim = g.g.Primitive(attributes=g.g.Attributes(
        POSITION=g.add(p, g.g.FLOAT, "VEC3", g.g.ARRAY_BUFFER, bounds=True),
        NORMAL=g.add(n, g.g.FLOAT, "VEC3", g.g.ARRAY_BUFFER),
        COLOR_0=g.add(colour, g.g.FLOAT, f"VEC{width}", g.g.ARRAY_BUFFER)),
        indices=g.add(faces.reshape(-1), g.g.UNSIGNED_SHORT, "SCALAR", g.g.ELEMENT_ARRAY_BUFFER),
        material=0 if material else None, mode=g.g.TRIANGLES)
    meshes, nodes = [g.g.Mesh(name="ColouredBox", primitives=[prim])], [g.g.Node(name="ColouredBox", mesh=0)]
    if plain_box:
        plain = g.g.Primitive(attributes=g.g.Attributes(
            POSITION=g.add(p, g.g.FLOAT, "VEC3", g.g.ARRAY_BUFFER, bounds=True),
            NORMAL=g.add(n, g.g.FLOAT, "VEC3", g.g.ARRAY_BUFFER)),
            indices=g.add(faces.reshape(-1), g.g.UNSIGNED_SHORT, "SCALAR", g.g.ELEMENT_ARRAY_BUFFER),
            mode=g.g.TRIANGLES)
        meshes.append(g.g.Mesh(name="PlainBox", primitives=[plain]))
        nodes.append(g.g.Node(name="PlainBox", mesh=1, translation=[1.5, 0.0, 0.0]))
    return g.glb(scenes=[g.g.Scene(nodes=list(range(len(nodes))))], nodes=nodes, meshes=meshes,
                 **({"materials": [g.g.Material()]} if material else {}))


def shuffled_grid_glb(seed: int = 5) -> bytes:
    """The ground's grid (ground_arrays: positions, TEXCOORD_0, triangles) with NORMAL +Y and its
    vertices stored in a shuffled order (seeded), no material: with its UVs kept, nothing
    forces the writer to split a vertex, and no order of first use is the stored order."""
    g = _Document()
    positions, uv0, _, _, faces = ground_arrays()
    order = np.random.default_rng(seed).permutation(len(positions))      # stored i = old order[i]
    new_index = np.empty_like(order)
    new_index[order] = np.arange(len(order))
    prim = g.g.Primitive(attributes=g.g.Attributes(
        POSITION=g.add(positions[order], g.g.FLOAT, "VEC3", g.g.ARRAY_BUFFER, bounds=True),
        NORMAL=g.add(np.tile(np.float32([0, 1, 0]), (len(order), 1)), g.g.FLOAT, "VEC3", g.g.ARRAY_BUFFER),
        TEXCOORD_0=g.add(uv0[order], g.g.FLOAT, "VEC2", g.g.ARRAY_BUFFER)),
        indices=g.add(new_index[faces].astype(np.uint16).reshape(-1), g.g.UNSIGNED_SHORT, "SCALAR",
                      g.g.ELEMENT_ARRAY_BUFFER), mode=g.g.TRIANGLES)
    return g.glb(scenes=[g.g.Scene(nodes=[0])], nodes=[g.g.Node(name="Grid", mesh=0)],
                 meshes=[g.g.Mesh(name="Grid", primitives=[prim])])


def shared_cube_glb() -> bytes:
    """A cube of 8 shared corner vertices (POSITION only: no NORMAL, no UVs), faces wound
    outwards: its crease normals and a generated atlas must split every corner."""
    g = _Document()
    corners = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)],
                       np.float32)
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    faces = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))], np.uint16)
    prim = g.g.Primitive(attributes=g.g.Attributes(
        POSITION=g.add(corners, g.g.FLOAT, "VEC3", g.g.ARRAY_BUFFER, bounds=True)),
        indices=g.add(faces.reshape(-1), g.g.UNSIGNED_SHORT, "SCALAR", g.g.ELEMENT_ARRAY_BUFFER),
        mode=g.g.TRIANGLES)
    return g.glb(scenes=[g.g.Scene(nodes=[0])], nodes=[g.g.Node(name="Cube", mesh=0)],
                 meshes=[g.g.Mesh(name="Cube", primitives=[prim])])
