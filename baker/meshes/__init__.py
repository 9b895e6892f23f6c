"""Mesh input: a file becomes one validated `Mesh` (positions, faces, unit normals, UVs).

    mesh           the Mesh every stage works on
    load           load_mesh: read, flatten, validate, weld, drop degenerate faces, normals
    readers        read_mesh: the fast numpy readers for the usual shapes, by format
    obj, ply, stl  one reader per format (trimesh reads the rest, and OFF)
    ascii_numbers  ascii numbers parsed a block of lines at a time
    polygons       polygons to triangles in trimesh's order
    weld           equal vertices merged, unused vertices dropped
    faces          per-face geometry in blocks: normals, corner angles, degenerate faces
    normals        crease normals (angle-weighted, split at the crease angle)
    tangents       MikkTSpace tangents per face corner (glTF's TANGENT)
glTF sources are read whole by baker.gltf.source.
"""
