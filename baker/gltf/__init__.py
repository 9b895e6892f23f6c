"""glTF: the source asset read whole, and the bundle's mesh.glb written and read back.

    source    a glTF/GLB document, its buffers and every triangle primitive instance
    draco     KHR_draco_mesh_compression decoded into plain accessors (DracoPy)
    glb       the binary side of writing: buffer views, accessors, the GLB container
    writer    mesh.glb: the source asset kept whole plus the occlusion texture and TANGENT
    readback  mesh.glb read back: the flattened mesh the maps belong to, its tangents, its look
    texture_image  a texture decoded for the viewer, bounded by its declared size
    look      materials, base colours, textures and vertex colours as the viewer shows them
    sides     which faces are double-sided (traced on both sides by the bake)
    materials what the materials say to the bake per face corner: cut-outs (MASK, BLEND)
"""
