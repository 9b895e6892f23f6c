"""Ready-to-run scenes made by our own generators (meshes and procedural environments).

* `scenes.facemask.make_face_mask()`: the showcase face mask (37,538 triangles, UVs, normals).
* `scenes.analytic`: open plane, floor and wall, sphere over plane, with exact answers.
* `scenes.environments`: procedural HDR equirect maps `PROFILES` (overcast, clear-sky, interior, carport).
* `scenes.library.scene_path(name)`: the named scene as a cached file (.glb mesh or .exr map).
"""
