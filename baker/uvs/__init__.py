"""UVs for the bake and the texel grid they land on.

    grid          the texel grid: UV to texel coordinates, texel centres (row 0 at the top)
    triangles     2-D triangles on the grid: edge functions, (triangle, texel) candidates
    plan          can the mesh's own UVs be baked into, and how (overlaps, tiles, seams)
    atlas         ensure_uvs: keep the mesh's UVs, or build an xatlas atlas
    atlas_cache   xatlas' result kept on disk, keyed by everything that decides it
    xatlas_worker the child process that runs xatlas (killed with its parent)
"""
