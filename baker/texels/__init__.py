"""The texels of the map and the surface behind each, and what is done to them in texture space.

    gbuffer        the G-buffer: covered texels, their face, barycentrics and coverage
    rasterizer     rasterize: the mesh's UV layout into a G-buffer (exact spans, conservative)
    coverage       closest points of the band texels, 4×4-subsample coverage
    charts         UV charts (connected faces in UV space)
    filtering      chart-aware blur, gutter fill, box mip chain (seed §4)
    tangent_space  per-texel tangent frames, bent normals in tangent space, engine encodings
    normal_map     the asset's normal map applied to the texels' shading normals
"""
