"""vismap baker: offline visibility maps (Neulander) and cosine-filtered environments.

The packages in pipeline order (a package imports only those above it; tests/system/test_layout.py):

    common/        helpers every stage shares: errors, number checks, image files, folders
                   written whole, progress, array work in blocks, the shading models' names
    gltf/          glTF read whole (source, Draco), the bundle's mesh.glb written and read back,
                   the asset's look (materials, textures, vertex colours)
    meshes/        mesh input: readers per format, welding, face geometry, crease normals,
                   MikkTSpace tangents, `load_mesh`
    uvs/           the texel grid, the mesh's own UVs checked, the xatlas atlas and its cache
    texels/        the texel G-buffer (rasteriser, coverage, charts), filtering, tangent space
    rays/          sampling (Halton, warps), Embree, visibility V and B, tiles, resume, cluster
    environments/  equirect maps, SH9, irradiance, cone irradiance, compact lights, importance
                   sampling
    bundle/        the bake bundle: its spec, reading, writing, mismatch diagnosis, shaded store
    shading/       texture-space shading: vm, no-occlusion, vm-lights, the ray-traced reference
    pipeline/      the whole bake (mesh file → bundle), bake-many, cost estimates

The conventions every part shares (axes, equirect mapping, rotation, irradiance, shading models)
are in docs/conventions.md; the bundle's files in docs/bundle-format.md.
"""

__version__ = "0.1.0"
